# Copyright 2026 The calib_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""Test configuration shared by the whole suite."""

import os
from pathlib import Path
import random
import signal
import subprocess
import sys

from calib_ros.ros.discovery import localhost_environment
import pytest

# scikit-learn's estimator checks include an array-API check that needs SciPy's array API
# mode, which must be switched on before SciPy is first imported.
os.environ.setdefault('SCIPY_ARRAY_API', '1')
# One BLAS thread a process: the suite runs a pytest-xdist worker per core, and two BLAS
# threads in each on the small matrices here spin against each other (as the command line
# and the calibrator's worker also limit it). Set before numpy loads, for the workers and
# every process they start.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
os.environ.setdefault('OMP_NUM_THREADS', '1')

# ROS tests talk over Fast DDS on this machine only, in a domain of their own, so that two
# suites (or a demo) running at once do not hear each other. Child processes inherit both.
# Every process of a test (and the nodes it starts) loads calib_ros's localhost discovery
# profile: fast, reliable discovery on one busy host.
localhost_environment()
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 90)))
# pytest-xdist's workers (gw0, gw1, ...) inherit the domain: each moves to one of its own.
if os.environ.get('PYTEST_XDIST_WORKER', '').startswith('gw'):
    os.environ['ROS_DOMAIN_ID'] = str(int(os.environ['ROS_DOMAIN_ID']) + 1 +
                                      int(os.environ['PYTEST_XDIST_WORKER'][2:]))


@pytest.fixture
def graph():
    """Return an rclpy context's :class:`ros_harness.Graph`, shut down after the test."""
    import rclpy
    from ros_harness import Graph
    rclpy.init()
    graph = Graph()
    yield graph
    graph.close()
    rclpy.shutdown()


@pytest.fixture
def processes(tmp_path):
    """
    Start installed executables with ROS parameters: ``start(name, **parameters)``.

    Each logs to ``tmp_path/<name>.log``; at the end each gets SIGINT and must exit with 0.
    A parameter whose value is a path or a number is passed as its text.
    """
    started = []
    bin_dir = Path(sys.executable).parent

    def start(name, **parameters):
        path = bin_dir / name
        assert path.exists(), f'{path}: the console script is not installed (pip install -e .)'
        command = [str(path), '--ros-args']
        for key, value in parameters.items():
            text = str(value).lower() if isinstance(value, bool) else str(value)
            command += ['-p', f'{key}:={text}']
        log = open(tmp_path / f'{name}.log', 'w', encoding='utf-8')
        started.append((subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT), log))
        return started[-1][0]

    yield start
    for process, _ in started:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
    for process, log in started:
        try:
            # Under load, DDS teardown of three participants can take some seconds.
            status = process.wait(timeout=30)
            assert status == 0, f'{log.name}: exit status {status}; its end:\n' + \
                Path(log.name).read_text(encoding='utf-8', errors='replace')[-3000:]
        finally:
            if process.poll() is None:
                process.kill()   # never leave a process behind to load the next tests
            log.close()
