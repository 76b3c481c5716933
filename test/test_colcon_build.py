# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""``colcon build`` installs what ``ros2 run`` and ``ros2 launch`` need; ``colcon test`` runs."""

import ast
import os
from pathlib import Path
import re
import shutil
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]
EXECUTABLES = ('calibrator', 'joint_state_node', 'tracker_bridge')
REPLAY = 'bag_replay'


def _tracked_files():
    listed = subprocess.run(['git', 'ls-files', '--cached', '--others', '--exclude-standard'],
                            cwd=ROOT, capture_output=True, text=True, check=True)
    return [name for name in listed.stdout.split() if (ROOT / name).is_file()]


def test_colcon_build_installs_the_ros2_run_layout(tmp_path):
    colcon = Path(sys.executable).parent / 'colcon'
    assert colcon.exists(), 'colcon-common-extensions is a test dependency'
    source = tmp_path / 'src' / 'calib_ros'
    for name in _tracked_files():
        (source / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, source / name)
    env = {**os.environ, 'PATH': f'{colcon.parent}{os.pathsep}{os.environ["PATH"]}'}
    result = subprocess.run(
        [str(colcon), 'build', '--base-paths', str(tmp_path / 'src'),
         '--build-base', str(tmp_path / 'build'), '--install-base', str(tmp_path / 'install')],
        cwd=tmp_path, capture_output=True, text=True, env=env, timeout=300, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    prefix = tmp_path / 'install' / 'calib_ros'
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' /
            'calib_ros').is_file()
    assert (prefix / 'share' / 'calib_ros' / 'package.xml').is_file()
    assert (prefix / 'share' / 'calib_ros' / 'launch' / 'calibration.launch.py').is_file()
    assert (prefix / 'share' / 'calib_ros' / 'config' / 'calibration.yaml').is_file()
    # The launch file (launch is not on PyPI: checked with the real ros2 launch elsewhere)
    # compiles and starts only executables that the install provides.
    launch = prefix / 'share' / 'calib_ros' / 'launch' / 'calibration.launch.py'
    tree = ast.parse(launch.read_text(encoding='utf-8'))
    started = {node.value for node in ast.walk(tree) if isinstance(node, ast.Constant)
               and node.value in EXECUTABLES}
    assert started == set(EXECUTABLES)
    for name in EXECUTABLES:
        executable = prefix / 'lib' / 'calib_ros' / name
        assert executable.is_file() and os.access(executable, os.X_OK), executable
        assert executable.read_text(encoding='utf-8').startswith('#!')
        assert not (prefix / 'bin' / name).exists()
    assert os.access(prefix / 'lib' / 'calib_ros' / REPLAY, os.X_OK)
    # The installed package runs from the install space (as ros2 run would start it).
    site = next(prefix.glob('lib/python3*/site-packages'))
    probe = subprocess.run(
        [sys.executable, '-c', 'import calib_ros.ros.nodes.calibrator as m; print(m.__file__)'],
        cwd=tmp_path, capture_output=True, text=True, check=False,
        env={**os.environ, 'PYTHONPATH': str(site)})
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.strip().startswith(str(site))

    # colcon test runs the fast tier (test/conftest.py) from the package: here a part of it,
    # two lint tests and one module, for the suite's time (the README says what all of it
    # runs), and a live test that the tier must leave out. Its results are colcon's own, read
    # with colcon test-result. flake8, which the fast tier runs already, is seen selected.
    selected = 'pep257 or copyright or test_relm or test_ros_health'
    result = subprocess.run(
        [str(colcon), 'test', '--base-paths', str(tmp_path / 'src'),
         '--build-base', str(tmp_path / 'build'), '--install-base', str(tmp_path / 'install'),
         '--packages-select', 'calib_ros', '--pytest-args', '-k', selected, '-p',
         'no:randomly'],
        cwd=tmp_path, capture_output=True, text=True, env=env, timeout=600, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    results = subprocess.run(
        [str(colcon), 'test-result', '--test-result-base', str(tmp_path / 'build'),
         '--verbose'], cwd=tmp_path, capture_output=True, text=True, env=env, check=False)
    assert results.returncode == 0, results.stdout + results.stderr
    summary = results.stdout.strip().splitlines()[-1]
    tests, errors, failures, skipped = (int(n) for n in re.findall(r'(\d+) \w+', summary))
    assert errors == failures == 0 and tests - skipped >= 30, results.stdout
    # The fast tier's selection: the lint tests and test_relm are among them, the live test
    # of model health, selected, is not.
    report = (tmp_path / 'build' / 'calib_ros' / 'pytest.xml').read_text(encoding='utf-8')
    assert 'test_ros_health' not in report and 'test_relm' in report
    assert all(f'test_{lint}' in report for lint in ('pep257', 'copyright'))
    collected = subprocess.run(
        [sys.executable, '-m', 'pytest', '--collect-only', '-q', '-p', 'no:randomly',
         '-p', 'no:cacheprovider', 'test/test_flake8.py', 'test/test_ros_health.py'],
        cwd=source, capture_output=True, text=True, env={**env, 'COLCON': '1'}, timeout=120,
        check=False)
    assert collected.returncode == 0, collected.stdout + collected.stderr
    tests = [line for line in collected.stdout.splitlines() if '::' in line]
    assert tests == ['test/test_flake8.py::test_flake8'], collected.stdout
