# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The numerical core and the CLI import no ROS: they run where rclpy is absent."""

from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]

PROBE = r"""
import importlib, pkgutil, sys

class NoRos:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in {'rclpy', 'rosidl_runtime_py', 'std_msgs', 'sensor_msgs',
                                  'geometry_msgs', 'std_srvs', 'diagnostic_msgs',
                                  'visualization_msgs'}:
            raise ImportError(f'{name} is blocked: the core must not import ROS')
        return None

sys.meta_path.insert(0, NoRos())
import calib_ros
count = 0
for module in pkgutil.walk_packages(calib_ros.__path__, 'calib_ros.'):
    if not module.name.startswith(('calib_ros.ros', 'calib_ros.__main__')):
        importlib.import_module(module.name)
        count += 1
assert 'rclpy' not in sys.modules
# conftest hides the test-only packages from the processes the tests start: all of the core
# imports without them, as on a user's install.
assert 'pandas' not in sys.modules
print('ok', count)
"""


@pytest.mark.process
def test_core_imports_without_ros():
    result = subprocess.run([sys.executable, '-c', PROBE], cwd=ROOT, capture_output=True,
                            text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith('ok ')
    assert int(result.stdout.split()[1]) >= 9


#: The nodes that convert what the machine sends: they fit nothing, so they start without
#: scikit-learn (a second of start-up, and its memory, on the machine's controller).
CONVERTERS = ('calib_ros.ros.nodes.tracker_bridge', 'calib_ros.ros.nodes.joint_state_node',
              'calib_ros.ros.nodes.bag_replay', 'calib_ros.ros.nodes.campaign_runner')


@pytest.mark.process
@pytest.mark.parametrize('module', CONVERTERS)
def test_the_converting_nodes_start_without_scikit_learn(module):
    probe = (f'import sys, {module}\n'
             "print(sorted(name for name in sys.modules if name.split('.')[0] == 'sklearn'))")
    result = subprocess.run([sys.executable, '-c', probe], cwd=ROOT, capture_output=True,
                            text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == '[]'
