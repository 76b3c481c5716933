# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The package as a ROS user runs it: colcon build, then the real ``ros2 launch`` and ``ros2 param``.

ros2cli, launch and launch_ros are not on PyPI; ``scripts/ros2cli-kit`` builds them from their
Jazzy sources (the kit in ``../shared/tools/ros2cli``) into a venv of their own, once, with
calib_ros's requirements and xacro. The package is built there with colcon, and
``urdf_calibration.launch.py`` starts the three nodes on the IRB120's URDF, passed through
xacro as ``robot_description``: they come up with the URDF's joints.
"""

import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import time

from calib_ros.kinematics.robot import load_robot
from calib_ros.ros.framework.executable import STACK_DUMP_SIGNAL
from calib_ros.ros.wire import qos
import pytest
from ros_harness import CalibratorWatch, DISCOVERY_S
from sensor_msgs.msg import JointState
import yaml

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT.parent / 'shared' / 'data' / 'abb-irb120-faro' / 'irb120_model.urdf'


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """Yield (kit venv, colcon workspace) with calib_ros built and installed."""
    if not URDF.exists():
        pytest.fail(f'{URDF} is missing: the suite needs ../shared beside the checkout')
    kit = subprocess.run(['bash', str(ROOT / 'scripts' / 'ros2cli-kit')], capture_output=True,
                         text=True, timeout=1800, check=False)
    assert kit.returncode == 0, kit.stderr[-3000:]
    venv = Path(kit.stdout.strip().splitlines()[-1])
    workspace = tmp_path_factory.mktemp('ws')
    listed = subprocess.run(['git', 'ls-files', '--cached', '--others', '--exclude-standard'],
                            cwd=ROOT, capture_output=True, text=True, check=True)
    for name in listed.stdout.split():
        if (ROOT / name).is_file():
            (workspace / 'src' / 'calib_ros' / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, workspace / 'src' / 'calib_ros' / name)
    build = _in_kit(venv, workspace, 'colcon build --packages-select calib_ros', timeout=600)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    yield venv, workspace
    # `ros2 lifecycle` starts the ROS 2 daemon of this worker's domain, as it would on a
    # machine, and the daemon outlives it: stopped here, so that no run leaves one behind.
    _in_kit(venv, workspace, 'ros2 daemon stop')


def _kit_shell(venv, workspace, command) -> list:
    """Return a bash command line that runs ``command`` in the kit with the workspace."""
    setup = workspace / 'install' / 'setup.bash'
    source = f'source {venv}/bin/activate' + (f' && source {setup}' if setup.exists() else '')
    return ['bash', '-c', f'{source} && cd {workspace} && {command}']


def _in_kit(venv, workspace, command, timeout=120):
    # The kit's own Python, not this suite's venv.
    environment = {key: value for key, value in os.environ.items()
                   if key not in ('VIRTUAL_ENV', 'PYTHONPATH')}
    environment['PATH'] = os.pathsep.join(
        part for part in environment['PATH'].split(os.pathsep)
        if not part.startswith(str(Path(sys.executable).parent)))
    return subprocess.run(_kit_shell(venv, workspace, command), capture_output=True, text=True,
                          timeout=timeout, check=False, env=environment)


def _where_the_nodes_are(log_path) -> str:
    """
    Return the launch's log after every node it started printed its threads' stacks.

    For a bring-up that did not come: the log then says where each node was waiting
    (STACK_DUMP_SIGNAL). A node already gone is skipped; the log says how it ended.
    """
    for pid in re.findall(r'process started with pid \[(\d+)\]',
                          log_path.read_text(encoding='utf-8')):
        try:
            os.kill(int(pid), STACK_DUMP_SIGNAL)
        except ProcessLookupError:
            pass
    time.sleep(2.0)
    return log_path.read_text(encoding='utf-8')[-12000:]


def test_the_urdf_launch_brings_up_the_nodes_with_the_urdfs_joints(workspace, graph):
    venv, ws = workspace
    robot = load_robot(URDF, 'base_link', 'link_6')
    joints = []
    graph.helper.create_subscription(JointState, 'joint_states', joints.append,
                                     qos.SENSOR_INPUT)
    watch = CalibratorWatch(graph)
    environment = {key: value for key, value in os.environ.items()
                   if key not in ('VIRTUAL_ENV', 'PYTHONPATH')}
    # The data set's URDF starts with a blank line, which xacro refuses before the XML
    # declaration (calib_ros's own reader takes it): the launch gets it without.
    urdf = ws / 'irb120.urdf'
    urdf.write_text(URDF.read_text(encoding='utf-8').lstrip(), encoding='utf-8')
    log = open(ws / 'launch.log', 'w', encoding='utf-8')
    launch = subprocess.Popen(
        _kit_shell(venv, ws, f'exec ros2 launch calib_ros urdf_calibration.launch.py '
                             f'urdf:={urdf} base_link:=base_link tip_link:=link_6 '
                             f'data_dir:={ws / "data"}'),
        stdout=log, stderr=subprocess.STDOUT, env=environment, start_new_session=True)
    try:
        assert graph.spin_until(lambda: joints, 120.0), _where_the_nodes_are(ws / 'launch.log')
        # joint_state_node publishes the URDF's joints, and the calibrator takes them.
        assert tuple(joints[-1].name) == robot.joint_names
        assert graph.spin_until(lambda: 'received/joint_states' in watch.values(), 60.0)
        assert watch.diagnostics[-1].status[0].hardware_id == robot.name
        assert not [key for key in watch.values() if key.startswith('rejected/')]
        # The real ros2 param: the parameters the launch file set from its arguments, in one
        # call (each waits its whole spin time for discovery).
        answer = _in_kit(venv, ws, 'ros2 param dump --no-daemon --spin-time 5 /calibrator')
        assert answer.returncode == 0, answer.stdout + answer.stderr
        dumped = yaml.safe_load('\n'.join(_said(answer.stdout)))
        dumped = dumped['/calibrator']['ros__parameters']
        assert (dumped['tip_link'], dumped['method']) == ('link_6', 'adjoint-ridge'), dumped
    finally:
        _stop(launch)
        log.close()
    output = (ws / 'launch.log').read_text(encoding='utf-8')
    assert 'Traceback' not in output, output[-3000:]
    assert launch.returncode == 0, output[-3000:]


def _said(stream) -> list:
    """
    Return the lines of a ros2 command's output that are its own.

    Fast DDS logs to the same streams ('RTPS_...': where tests run side by side, a shared
    memory port that another process holds).
    """
    return [line for line in stream.splitlines() if line.strip() and 'RTPS_' not in line]


def _stop(process):
    """Stop a process group with SIGINT, as Ctrl-C does; SIGKILL it if it hangs."""
    os.killpg(process.pid, signal.SIGINT)
    try:
        process.wait(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)


def _lifecycle(venv, ws, command, listing=()) -> str:
    """
    Return what ``ros2 lifecycle <command>`` says (a failed transition: on stderr).

    On a busy machine the command's discovery may not have seen the node yet ("Node not
    found", or a listing without the ``listing`` nodes): it is asked again, for a minute.
    """
    deadline = time.monotonic() + DISCOVERY_S
    while True:
        answer = _in_kit(venv, ws, f'ros2 lifecycle {command}', timeout=120)
        # What it says is on stdout, else (a failure) on stderr.
        said = [_said(stream) for stream in (answer.stdout, answer.stderr)]
        output = '\n'.join(said[0] or said[1][-1:])
        unseen = output == 'Node not found' or not set(listing) <= set(output.split())
        if not unseen or time.monotonic() > deadline:
            assert answer.returncode == 0 and set(listing) <= set(output.split()), output
            return output


def test_the_launch_brings_the_nodes_up_through_their_lifecycle_and_ros2_lifecycle_drives_them(
        workspace, graph, tmp_path):
    venv, ws = workspace
    watch = CalibratorWatch(graph)
    environment = {key: value for key, value in os.environ.items()
                   if key not in ('VIRTUAL_ENV', 'PYTHONPATH')}
    parameters = tmp_path / 'calibration.yaml'
    config = yaml.safe_load((ROOT / 'config' / 'calibration.yaml').read_text(encoding='utf-8'))
    config['calibrator']['ros__parameters']['data_dir'] = str(tmp_path / 'data')
    parameters.write_text(yaml.safe_dump(config), encoding='utf-8')
    log = open(tmp_path / 'launch.log', 'w', encoding='utf-8')
    launch = subprocess.Popen(
        _kit_shell(venv, ws, f'exec ros2 launch calib_ros calibration.launch.py '
                             f'params_file:={parameters}'),
        stdout=log, stderr=subprocess.STDOUT, env=environment, start_new_session=True)
    broken, broken_log = None, open(tmp_path / 'broken.log', 'w', encoding='utf-8')
    try:
        # The launch takes each node to active, the calibrator first.
        assert graph.spin_until(lambda: 'received/joint_states' in watch.values(), 120.0), \
            _where_the_nodes_are(tmp_path / 'launch.log')
        _lifecycle(venv, ws, 'nodes', listing=('/calibrator', '/joint_state_node',
                                               '/tracker_bridge'))
        for node in ('/calibrator', '/tracker_bridge', '/joint_state_node'):
            assert _lifecycle(venv, ws, f'get {node}') == 'active [3]'
        order = [(tmp_path / 'launch.log').read_text(encoding='utf-8').find(
            f'[{node}]: robot roof_bolter' if node == 'calibrator' else f'[{node}]: twin source')
            for node in ('calibrator', 'tracker_bridge', 'joint_state_node')]
        assert -1 not in order and order == sorted(order), order
        # Inactive, the calibrator says nothing; active again, it goes on.
        assert _lifecycle(venv, ws, 'set /calibrator deactivate') == 'Transitioning successful'
        assert _lifecycle(venv, ws, 'get /calibrator') == 'inactive [2]'
        graph.spin_until(lambda: False, 1.5)
        heard = len(watch.diagnostics)
        graph.spin_until(lambda: False, 3.0)
        assert len(watch.diagnostics) == heard, 'an inactive calibrator published diagnostics'
        assert _lifecycle(venv, ws, 'set /calibrator activate') == 'Transitioning successful'
        assert graph.spin_until(lambda: len(watch.diagnostics) > heard, 30.0)
        # A node whose configure fails stays unconfigured and alive, and says why.
        broken = subprocess.Popen(
            _kit_shell(venv, ws, f'exec ros2 run calib_ros calibrator --ros-args -r '
                                 f'__node:=calibrator_broken -p autostart:=false '
                                 f'-p robot:={tmp_path / "missing.yaml"}'),
            stdout=broken_log, stderr=subprocess.STDOUT, env=environment,
            start_new_session=True)
        _lifecycle(venv, ws, 'nodes', listing=('/calibrator_broken',))
        assert _lifecycle(venv, ws, 'get /calibrator_broken') == 'unconfigured [1]'
        assert _lifecycle(venv, ws, 'set /calibrator_broken configure') == 'Transitioning failed'
        assert _lifecycle(venv, ws, 'get /calibrator_broken') == 'unconfigured [1]'
        assert broken.poll() is None
    finally:
        for process in (launch, broken):
            if process is not None:
                _stop(process)
        log.close()
        broken_log.close()
    assert 'cannot configure: ' in (tmp_path / 'broken.log').read_text(encoding='utf-8')
    output = (tmp_path / 'launch.log').read_text(encoding='utf-8')
    assert 'Traceback' not in output, output[-3000:]
    assert launch.returncode == 0, output[-3000:]
