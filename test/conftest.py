# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Test configuration shared by the whole suite."""

import gc
import os
from pathlib import Path
import random
import signal
import subprocess
import sys

from calib_ros.ros.framework.discovery import localhost_environment
import pytest

# One BLAS thread a process: the suite runs a pytest-xdist worker per core, and two BLAS
# threads in each on the small matrices here spin against each other (as the command line
# and the calibrator's worker also limit it). Set before numpy loads, for the workers and
# every process they start.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
os.environ.setdefault('OMP_NUM_THREADS', '1')
# scikit-learn's estimator checks (test_relm) include an array-API check that needs SciPy's
# array API mode, which SciPy reads once, at its first import (after the BLAS setting above:
# it loads numpy): on here, in the test processes alone. The nodes, workers and commands the
# tests start inherit the environment and run as a user runs them, without it (each would
# spend time at import on it too).
if 'SCIPY_ARRAY_API' not in os.environ:
    os.environ['SCIPY_ARRAY_API'] = '1'
    import scipy._lib._array_api_override  # noqa: F401 - where SciPy reads the mode
    del os.environ['SCIPY_ARRAY_API']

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


#: The suite's tiers, as pytest markers. ``./scripts/test --fast`` (and ``colcon test``) runs
#: the tests in none of FAST_EXCLUDES: no process, no middleware, no build, no fit of seconds,
#: in about a minute.
TIERS = {
    'ros': 'talks over the ROS 2 middleware in this process (rclpy)',
    'process': 'starts processes: nodes, the command line, a worker, a converter',
    'build': 'builds or installs the package (colcon, rosdep)',
    'bench': 'runs the benchmark scripts',
    'data': 'reads the shared data beside the checkout (../shared)',
    'sweep': 'a wide property sweep over random arms and pose sets',
    'heavy': "fits of several seconds each: auto's race, whole campaigns through the CLI",
}
FAST_EXCLUDES = ('ros', 'process', 'build', 'bench', 'sweep', 'heavy')
#: The tiers of every test in a module; the fixtures add theirs (``graph``: ros,
#: ``processes``: process), and a test may carry its own marker.
MODULE_TIERS = {
    'test_bags': ('ros', 'process'),
    'test_bench_scripts': ('bench', 'process'),
    'test_colcon_build': ('build', 'process'),
    'test_fuzz_bags': ('process',),
    'test_irb120_example': ('data',),
    'test_no_fit_dies': ('sweep',),
    'test_paper_headline': ('data',),
    'test_ros2_launch': ('ros', 'process', 'build'),
    'test_ros_kill': ('ros', 'process'),
    'test_ros_lifecycle': ('ros', 'process'),
    'test_rosdep': ('build', 'process', 'data'),
    'test_wait_thread': ('ros',),
}
FIXTURE_TIERS = {'graph': 'ros', 'processes': 'process'}


def pytest_addoption(parser):
    """Add ``--fast`` (the fast tier only) and ``--slow`` (all the others)."""
    parser.addoption('--fast', action='store_true', help='run only the tests in none of the '
                     f'tiers {", ".join(FAST_EXCLUDES)} (no process, no middleware)')
    parser.addoption('--slow', action='store_true', help='run only the tests that --fast '
                     'leaves out')


def pytest_configure(config):
    """Declare the tiers; select the fast tier for ``--fast`` and under ``colcon test``."""
    for name, meaning in TIERS.items():
        config.addinivalue_line('markers', f'{name}: {meaning}')
    # colcon runs pytest with COLCON=1 from an install space, where the executables that
    # the process tier starts are not on this interpreter's path.
    if config.getoption('fast') or (os.environ.get('COLCON') and not config.option.markexpr):
        config.option.markexpr = fast_expression()
    elif config.getoption('slow'):
        config.option.markexpr = ' or '.join(FAST_EXCLUDES)
    if config.option.markexpr == fast_expression():
        os.environ['CALIB_ROS_TEST_TIER'] = 'fast'


def fast_expression() -> str:
    """Return the marker expression of the fast tier."""
    return 'not (' + ' or '.join(FAST_EXCLUDES) + ')'


def pytest_collection_modifyitems(items):
    """Mark each test with its module's tiers and its fixtures'."""
    for item in items:
        tiers = set(MODULE_TIERS.get(item.module.__name__.rsplit('.', 1)[-1], ()))
        tiers |= {tier for name, tier in FIXTURE_TIERS.items() if name in item.fixturenames}
        for tier in sorted(tiers):
            item.add_marker(getattr(pytest.mark, tier))


@pytest.fixture(autouse=True)
def _fast_tier_starts_no_process(monkeypatch):
    """In the fast tier, a test that starts a process or rclpy fails, naming its tier."""
    if os.environ.get('CALIB_ROS_TEST_TIER') != 'fast':
        return
    popen = subprocess.Popen.__init__

    def refuse(self, args, *rest, **options):
        command = args if isinstance(args, (list, tuple)) else [args]
        if Path(str(command[0])).name != 'git':   # the lint tests list the files with git
            raise AssertionError(f'the fast tier started {command[:3]}: mark the test '
                                 '`process`')
        popen(self, args, *rest, **options)
    monkeypatch.setattr(subprocess.Popen, '__init__', refuse)
    try:
        import rclpy
    except ImportError:
        return
    monkeypatch.setattr(rclpy, 'init', lambda *a, **k: (_ for _ in ()).throw(
        AssertionError('the fast tier started rclpy: mark the test `ros`')))


#: Installed for the tests alone (setup.py's ``test`` extra), never by calib_ros's own
#: dependencies: the processes the tests start do not see them.
TEST_ONLY_PACKAGES = ('pandas',)


@pytest.fixture(scope='session', autouse=True)
def _started_processes_see_only_the_runtime_dependencies(tmp_path_factory):
    """
    Hide the test-only packages from the processes the tests start, as a user's install has none.

    scikit-learn imports pandas whenever it finds it (a fifth of a second at every start of a
    node, a worker or the command line), and a process of calib_ros that came to need it
    would fail here as on the machine. The tests' own process keeps it (scikit-learn's
    estimator checks check DataFrame inputs with it), and so do the workers of the nodes it
    runs itself, which take its import path.
    """
    hidden = tmp_path_factory.mktemp('test-only-packages-hidden')
    for name in TEST_ONLY_PACKAGES:
        (hidden / name).mkdir()
        (hidden / name / '__init__.py').write_text(
            f'raise ImportError("{name} is installed for the tests alone; the processes '
            'they start run without it")\n', encoding='utf-8')
    path = os.environ.get('PYTHONPATH')
    os.environ['PYTHONPATH'] = os.pathsep.join(filter(None, [str(hidden), path]))
    yield
    if path is None:
        del os.environ['PYTHONPATH']
    else:
        os.environ['PYTHONPATH'] = path


@pytest.fixture
def record_choices(monkeypatch):
    """
    Return ``record(module)``: ``module``'s ``choose`` then records what a gate chose from.

    Each call appends ``(pose_cv, chosen, vetoed)`` to the list ``record`` returns, and
    chooses as :func:`calib_ros.methods.selection.choose` does.
    """
    from calib_ros.methods import selection

    def record(module) -> list:
        calls = []

        def recording(pose_cv, extrapolation_cv=None, geometric=None, order=None):
            chosen, vetoed = selection.choose(pose_cv, extrapolation_cv, geometric, order)
            calls.append((pose_cv, chosen, vetoed))
            return chosen, vetoed

        monkeypatch.setattr(module, 'choose', recording)
        return calls
    return record


def _read_only(experiment):
    """Return ``experiment`` with every array read-only: a test that changes one fails."""
    for part in (experiment.train, experiment.test, experiment.all_samples):
        for array in vars(part).values():
            array.setflags(write=False)
    return experiment


@pytest.fixture(scope='session')
def paper_experiment():
    """Return the paper's protocol on the default roof-bolter twin (seed 0, sample split)."""
    from calib_ros.sim.twin import RoofBolterTwin
    return _read_only(RoofBolterTwin().experiment())


@pytest.fixture(scope='session')
def pose_split_experiment():
    """Return the same protocol with whole poses held out (50 train, 10 test; seed 0)."""
    from calib_ros.sim.twin import RoofBolterTwin
    from calib_ros.sim.twin_config import TwinConfig
    return _read_only(RoofBolterTwin(TwinConfig(split='pose')).experiment())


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
    # A node's callbacks hold it in reference cycles, and it holds its context, whose DDS
    # participant ends only when the context is freed: by the cycle collector, whenever it
    # runs. A participant left alive goes on announcing its nodes and services to the next
    # tests' processes (Graph.close says how the in-process calibrator's lived on, until
    # test_ros2_launch's lifecycle bring-up after test_ros_calibrator on one worker was never
    # answered).
    gc.collect()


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
