# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
``rosdep install`` resolves package.xml as on a ROS 2 Jazzy machine (ubuntu:noble).

The real rosdep (PyPI) reads the snapshot of the rosdep database and the Jazzy distribution
in ``../shared/data/rosdistro`` offline, as its README says, and simulates the install of
the package laid out as a colcon workspace's ``src/calib_ros``.
"""

import os
from pathlib import Path
import re
import shutil
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]
SNAPSHOT = ROOT.parent / 'shared' / 'data' / 'rosdistro'


def _rosdep(tmp_path, *args):
    rosdep = Path(sys.executable).parent / 'rosdep'
    assert rosdep.exists(), 'rosdep is a test dependency (setup.py)'
    sources = tmp_path / 'sources.list.d'
    sources.mkdir(exist_ok=True)
    (sources / '20-default.list').write_text(
        f'yaml file://{SNAPSHOT}/rosdep/base.yaml\nyaml file://{SNAPSHOT}/rosdep/python.yaml\n',
        encoding='utf-8')
    environment = {**os.environ, 'ROSDEP_SOURCE_PATH': str(sources),
                   'ROSDISTRO_INDEX_URL': f'file://{SNAPSHOT}/index.yaml',
                   'ROS_HOME': str(tmp_path / 'ros_home')}
    return subprocess.run([str(rosdep), *args], env=environment, capture_output=True,
                          text=True, timeout=120)


def test_rosdep_install_resolves_every_key_and_brings_the_bag_libraries(tmp_path):
    assert SNAPSHOT.is_dir(), f'{SNAPSHOT}: ../shared is not checked out beside the repository'
    updated = _rosdep(tmp_path, 'update', '--rosdistro', 'jazzy')
    assert updated.returncode == 0, updated.stdout + updated.stderr
    package = tmp_path / 'src' / 'calib_ros'
    package.mkdir(parents=True)
    shutil.copy(ROOT / 'package.xml', package)
    # --reinstall: the plan of a machine that has none of them (this one has them in .venv).
    plan = _rosdep(tmp_path, 'install', '--simulate', '--reinstall', '--from-paths',
                   str(tmp_path / 'src'), '--ignore-src', '--rosdistro', 'jazzy', '--os',
                   'ubuntu:noble', '-y')
    assert plan.returncode == 0, plan.stdout + plan.stderr
    assert 'Cannot locate rosdep definition' not in plan.stdout + plan.stderr
    # rosbags, and mcap with zstandard (mcap-ros2-support's dependencies), from pip.
    installs = re.findall(r'pip3 install -U -I (\S+)', plan.stdout)
    assert {'rosbags', 'mcap-ros2-support'} <= set(installs), plan.stdout
    assert 'apt-get install -y ros-jazzy-rclpy' in plan.stdout


def test_a_key_rosdep_cannot_resolve_fails_the_check(tmp_path):
    """The check can fail: the key that broke `rosdep install` before."""
    _rosdep(tmp_path, 'update', '--rosdistro', 'jazzy')
    package = tmp_path / 'src' / 'calib_ros'
    package.mkdir(parents=True)
    text = (ROOT / 'package.xml').read_text(encoding='utf-8')
    (package / 'package.xml').write_text(text.replace(
        '<test_depend>python-deap-pip</test_depend>', '<test_depend>python3-deap</test_depend>'),
        encoding='utf-8')
    plan = _rosdep(tmp_path, 'install', '--simulate', '--from-paths', str(tmp_path / 'src'),
                   '--ignore-src', '--rosdistro', 'jazzy', '--os', 'ubuntu:noble', '-y')
    assert plan.returncode != 0
    assert 'Cannot locate rosdep definition for [python3-deap]' in plan.stdout + plan.stderr
