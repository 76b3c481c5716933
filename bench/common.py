# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Shared helpers of the benchmarks: the paper's problem on the twin, a timer, results files."""

from datetime import datetime, timezone
from pathlib import Path
import platform
import signal
import statistics
import subprocess
import sys
import tempfile
import time

from calib_ros.kinematics.robot import load_robot
from calib_ros.methods.elga import GeometricObjective
from calib_ros.methods.elga_relm import ElgaRelmCalibration
from calib_ros.sim.twin import RoofBolterTwin
from calib_ros.sim.twin_config import TwinConfig
from calib_ros.workflow.dataset import read_csv

ROOT = Path(__file__).resolve().parents[1]
IRB120 = ROOT / 'examples' / 'abb_irb120'
#: The real IRB120 + FARO measurements, beside the checkout.
IRB120_DATA = ROOT.parent / 'shared' / 'data' / 'abb-irb120-faro'


def paper_problem(seed=0):
    """Return the twin, its 300/60 experiment and the ELGA objective on the training set."""
    twin = RoofBolterTwin(TwinConfig(seed=seed))
    experiment = twin.experiment()
    train = experiment.train
    objective = GeometricObjective(twin.kinematics, train.readings, train.measured)
    return twin, experiment, objective


def residual_problem(seed=0):
    """Return ELGA-calibrated positions and residuals (train and test) for the RELM benches."""
    _, experiment, _ = paper_problem(seed)
    train, test = experiment.train, experiment.test
    elga = ElgaRelmCalibration(use_relm=False, seed=seed).fit(train.readings, train.measured)
    p_train, p_test = elga.predict_geometric(train.readings), elga.predict_geometric(
        test.readings)
    return p_train, train.measured - p_train, p_test, test.measured - p_test


def irb120_dataset(smr=1) -> tuple:
    """
    Return (the IRB120's robot, its dataset): the FARO data of one SMR, 982 poses.

    Converted as a user would, by ``examples/abb_irb120/convert.py`` from
    ``../shared/data/abb-irb120-faro``; the points are in the tracker's frame.
    """
    robot = load_robot(IRB120 / 'irb120.yaml')
    with tempfile.TemporaryDirectory() as scratch:
        csv = Path(scratch) / 'all.csv'
        subprocess.run([sys.executable, str(IRB120 / 'convert.py'), '--data', str(IRB120_DATA),
                        '--smr', str(smr), '--out', str(csv)], check=True, capture_output=True)
        return robot, read_csv(csv, robot)


class Processes:
    """Start installed executables with ROS parameters; stop them all with SIGINT."""

    def __init__(self, log_dir):
        self.log_dir, self.started = Path(log_dir), []

    def __call__(self, name, **parameters):
        command = [str(Path(sys.executable).parent / name), '--ros-args']
        for key, value in parameters.items():
            text = str(value).lower() if isinstance(value, bool) else str(value)
            command += ['-p', f'{key}:={text}']
        log = open(self.log_dir / f'{name}.log', 'w', encoding='utf-8')
        self.started.append((subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT),
                             log))

    def stop(self):
        for process, _ in self.started:
            process.send_signal(signal.SIGINT)
        for process, log in self.started:
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
            log.close()


def run_record(**figures) -> dict:
    """Return a results file's head (the commit, the date, the machine) with ``figures``."""
    commit = subprocess.run(['git', 'rev-parse', 'HEAD'], cwd=Path(__file__).parent,
                            text=True, capture_output=True).stdout.strip()
    return {'commit': commit, 'date': datetime.now(timezone.utc).isoformat(timespec='seconds'),
            'machine': f'{platform.node()} {platform.machine()} {platform.processor()}',
            **figures}


def median_seconds(function, repeats):
    """Run ``function`` once to warm up, then ``repeats`` times; return the median time."""
    function()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


#: How the results files name a twin and a method, and how their tables do.
CASE_LABELS = {'roof_bolter/elga-relm': 'roof bolter / ELGA-RELM',
               'roof_bolter/lm-relm': 'roof bolter / LM-RELM',
               'iiwa/adjoint-ridge': 'iiwa / adjoint-ridge', 'irb120/lm': 'IRB120 / lm'}


def markdown_table(headers, rows) -> str:
    """Return a Markdown table of ``headers`` and ``rows`` (cells as text)."""
    lines = ['| ' + ' | '.join(headers) + ' |', '|' + '---|' * len(headers)]
    lines += ['| ' + ' | '.join(str(cell) for cell in row) + ' |' for row in rows]
    return '\n'.join(lines) + '\n'


def listed(values, form='{}') -> str:
    """Return ``values`` as one cell: 'a, b, c'."""
    return ', '.join(form.format(value) for value in values)
