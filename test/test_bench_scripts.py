# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The benchmark scripts run and print their verdicts (their timings are not asserted)."""

import json
from pathlib import Path
import subprocess
import sys

import pytest

BENCH = Path(__file__).resolve().parents[1] / 'bench'
#: bench_load.py's and bench_soak.py's joint states and tracker points (Hz) here: a fifth of
#: their 1 kHz. The figures at full load are the benches' own runs'; here, the CPU they take
#: would slow the suite's other tests.
LIGHT_LOAD = ('--joint-rate', '200', '--point-rate', '200')
#: bench_load.py's method here: the rigid fit. The test asserts the script's figures, not a
#: fit's, and lm's two fits of the 480 stored samples (the model it starts with, the
#: recalibration half-way) cost seconds of CPU.
LIGHT_METHOD = ('--method', 'rigid')


@pytest.mark.parametrize('script, arguments, expected', [
    ('bench_elga.py', ['--repeats', '1', '--no-auto'],
     ['ELGA 30 x 50 (ours)', 'DEAP / ours', 'target >= 5x', 'fit lm-relm']),
    ('bench_relm.py', ['--repeats', '2', '--twins', '1', '--mlp-seeds', '1'],
     ['RELM fit (1 BLAS thread)', 'MLPRegressor / RELM', 'RELM, λ by sixfold CV']),
    ('bench_correction.py', ['--calls', '20'],
     ['nominal pose', 'lm-relm', 'adjoint-ridge', '% of 5 ms']),
    # ELGA-RELM: the fastest fits, for the learning curve of the stopping rule.
    ('bench_campaign.py', ['--seeds', '1', '--cases', 'roof_bolter/elga-relm', '--sizes',
                           '10,80'],
     ['roof_bolter/elga-relm seed 0: within 10 %', 'guided-d', 'enough at',
      'geometric half alone', 'guided / paper', 'the rule said enough at']),
    ('bench_campaign_floor.py', ['--plans', '2', '--cases', 'roof_bolter/elga-relm'],
     ['roof_bolter/elga-relm seed 0:', "half the paper plan's", 'best of 2 plans',
      'half-size plans reached the target in']),
    # Its live part is test_ros_health's (the same ros_harness.KnockedRun).
    ('bench_health.py', ['--twins', '', '--offline-seeds', '2', '--poses', '40',
                         '--offline-repeats', '2'],
     ['offline, 2 unchanged roof bolters (40 poses x 2, 60 fresh dwells each): WARN or ERROR',
      'tests']),
    # The iiwa's knock: its adjoint-ridge fits are the cheapest of the bench's.
    ('bench_heal.py', ['--knocks', 'iiwa/adjoint-ridge/A2', '--seeds', '1', '--poses', '40',
                       '--max-dwells', '14', '--false-twins', '1'],
     ['iiwa/adjoint-ridge/A2 seed 0: healed after', 'a perfect heal', 'false heals: 0 of 1',
      'the floor: a perfect heal clearly better than the active model within 15 dwells: 1 of 1']),
    ('bench_small_data.py', ['--sets', '1', '--seeds', '1', '--methods', 'rigid,lm'],
     ['IRB120, 37 poses, mean held-out RMS (mm): rigid', 'lm / best method: at most',
      'lm / rigid: at most', '8-joint twin, 37 poses, mean held-out RMS / noise floor']),
    ('bench_extrapolation.py', ['--cases', 'torso,roof_bolter', '--sets', '1', '--methods',
                                'lm,elga'],
     ['**torso**', '**roof_bolter**', 'plain fit', 'plain paper 8', 'out / plain fit', '`lm`',
      '`elga`']),
    # lm's solve on 60 poses takes some 50 ms: targets at 100 Hz fall in it. The targets'
    # subscription is best effort (it takes any publisher, as the sensor inputs do), so on the
    # suite's busy machine a target may be lost: the bench counts them, the test does not (a
    # fresh clone's CI at a load of 3.8 lost some).
    ('bench_harmonic_floor.py', ['--cases', 'torso', '--sets', '1', '--sigmas', '1'],
     ['torso 0: chosen', 'sigma 1 mrad', 'all / plain fit', 'chosen by LOO']),
    ('bench_commands.py', ['--method', 'lm', '--poses', '60', '--rest', '2', '--rate', '100'],
     ['lm recalibration on 60 stored poses', 'during the solve', 'Unanswered: ',
      'p99 during / (2 x p99 at rest + 20 ms)']),
    ('bench_soak.py', ['--minutes', '0.25', '--every', '30', *LIGHT_LOAD],
     # A dwell whose stream the loaded machine's publisher itself broke is the publisher's
     # loss; one lost while it kept its schedule is the calibrator's.
     ['dwells stored', '0 of them while the publisher kept its schedule', 'MiB at the start',
      'Dwell -> stored p99', 'recalibration at']),
    ('bench_load.py', ['--duration', '6', *LIGHT_METHOD, '--stages', '--json',
                       *LIGHT_LOAD],
     ['"dwells_planned"', '"dwells_stored"', '"calibrator_cpu_pct"', '"latency_p99_ms"',
      '"hop_p99_ms"', '"kinematics and model"']),
])
def test_bench_script_runs(script, arguments, expected):
    result = subprocess.run([sys.executable, str(BENCH / script), *arguments], cwd=BENCH,
                            capture_output=True, text=True, check=False, timeout=300)
    assert result.returncode == 0, result.stderr
    for text in expected:
        assert text in result.stdout


def test_bench_auto_times_both_commands_on_a_campaign_given_to_it(tmp_path):
    """``--data``: a campaign of 30 training poses, as ``simulate`` writes one for a user."""
    config = tmp_path / 'twin.yaml'
    config.write_text('n_poses: 40\nrepeats: 2\nn_train: 60\nn_test: 20\n', encoding='utf-8')
    subprocess.run([sys.executable, '-m', 'calib_ros', 'simulate', '--config', str(config),
                    '--out', str(tmp_path)], check=True, capture_output=True, timeout=120)
    result = subprocess.run([sys.executable, str(BENCH / 'bench_auto.py'), '--repeats', '1',
                             '--data', str(tmp_path / 'train.csv')], cwd=BENCH,
                            capture_output=True, text=True, check=False, timeout=300)
    assert result.returncode == 0, result.stderr
    assert '60 samples, roof_bolter: calibrate --method lm' in result.stdout
    assert '--method auto' in result.stdout and 'auto / lm =' in result.stdout


def test_bench_load_floor_replaces_the_pose_alone():
    """``--floor``: the node sends fixed corrected poses, and no pose that needs the model."""
    result = subprocess.run([sys.executable, str(BENCH / 'bench_load.py'), '--duration', '6',
                             *LIGHT_METHOD, '--floor', '--json', *LIGHT_LOAD], cwd=BENCH,
                            capture_output=True, text=True, check=False, timeout=300)
    assert result.returncode == 0, result.stderr
    line = json.loads(result.stdout.splitlines()[-1])
    assert line['pose_work'] is False
    assert line['corrected_poses'] > 0
    assert line['covariance_poses'] == line['nominal_poses'] == 0
    assert line['dwells_stored'] > 0   # pairing and the store run as in the calibrator


def test_bench_load_refuses_two_calibrators():
    result = subprocess.run([sys.executable, str(BENCH / 'bench_load.py'), '--stages',
                             '--floor'], capture_output=True, text=True, check=False,
                            timeout=60)
    assert result.returncode == 2
    assert 'not allowed with argument' in result.stderr


def test_the_recorded_experiments_are_what_the_code_prints_now(tmp_path):
    """bench/results/experiments.json (rendered to docs/results.md) has not drifted."""
    recorded = json.loads((BENCH / 'results' / 'experiments.json').read_text(encoding='utf-8'))
    result = subprocess.run([sys.executable, str(BENCH / 'bench_experiments.py'), '--json',
                             str(tmp_path / 'now.json')], cwd=BENCH, capture_output=True,
                            text=True, check=False, timeout=300)
    assert result.returncode == 0, result.stderr
    assert 'x lower; twin floor' in result.stdout and 'after adjoint-ridge' in result.stdout
    now = json.loads((tmp_path / 'now.json').read_text(encoding='utf-8'))
    for table, statistics in (('table4', ('rmse', 'maxe', 'rmse_total')),
                              ('adjoint_table2', ('mean', 'std', 'max'))):
        assert now[table]['rows'].keys() == recorded[table]['rows'].keys()
        for row, figures in now[table]['rows'].items():
            for statistic in statistics:
                assert figures[statistic] == pytest.approx(
                    recorded[table]['rows'][row][statistic], rel=1e-6), (table, row, statistic)
