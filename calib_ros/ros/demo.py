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

"""
The live demo: the three nodes as separate processes on the twin, a campaign, a recalibration.

``python -m calib_ros demo`` starts ``joint_state_node`` (the twin's readings through the
paper's protocol, faster than real time), ``tracker_bridge`` (a tracker on the twin) and
``calibrator`` over Fast DDS, shows the campaign's progress, calls
``calibrator/recalibrate`` through an rclpy client, prints the held-out metrics, and then shows
live nominal-vs-corrected errors at fresh poses the calibration has never seen.
"""

from collections import deque
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

from calib_ros.core.kinematics import JOINT_NAMES
from calib_ros.core.metrics import AXES
from calib_ros.core.pairing import PairingConfig, SamplePairer
from calib_ros.ros import qos
from calib_ros.ros.conversions import (
    joint_state_to_array, MessageRejected, point_to_array, stamp_to_ns)
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
import numpy as np
import rclpy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger


def node_command(module: str, parameters: dict) -> list:
    """Return the command line that runs ``calib_ros.ros.<module>`` with ROS parameters."""
    command = [sys.executable, '-m', f'calib_ros.ros.{module}', '--ros-args']
    for name, value in parameters.items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        command += ['-p', f'{name}:={text}']
    return command


class _Watcher:
    """The demo's own node: progress, poses and points, and the recalibrate client."""

    def __init__(self, node):
        self.node = node
        self.samples_stored = 0
        self.progress = {}
        self.poses = {'nominal': deque(maxlen=5000), 'corrected': deque(maxlen=5000)}
        self.pairer = SamplePairer(len(JOINT_NAMES), PairingConfig())
        self.fresh = []
        self.watch_fresh = False
        node.create_subscription(DiagnosticArray, 'diagnostics', self._on_diagnostics,
                                 qos.DIAGNOSTICS)
        node.create_subscription(String, 'joint_state_node/progress', self._on_progress,
                                 qos.LATCHED)
        node.create_subscription(JointState, 'joint_states', self._on_joint_state,
                                 qos.SENSOR_INPUT)
        node.create_subscription(PointStamped, 'tracker/points', self._on_point,
                                 qos.SENSOR_INPUT)
        for kind in self.poses:
            node.create_subscription(PoseStamped, f'calibrator/{kind}_pose',
                                     lambda msg, kind=kind: self._on_pose(kind, msg),
                                     qos.SENSOR_INPUT)
        self.client = node.create_client(Trigger, 'calibrator/recalibrate')

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name == 'calibrator':
                values = {kv.key: kv.value for kv in status.values}
                self.samples_stored = int(values.get('samples_stored', 0))

    def _on_progress(self, msg):
        self.progress = json.loads(msg.data)

    def _on_pose(self, kind, msg):
        position = msg.pose.position
        self.poses[kind].append((stamp_to_ns(msg.header.stamp),
                                 np.array([position.x, position.y, position.z])))

    def _on_joint_state(self, msg):
        try:
            stamp_ns, joints = joint_state_to_array(msg, JOINT_NAMES)
        except MessageRejected:
            return
        self._keep(self.pairer.add_joint_state(stamp_ns, joints))

    def _on_point(self, msg):
        try:
            self._keep(self.pairer.add_point(*point_to_array(msg, 'base_link')))
        except MessageRejected:
            return

    def _keep(self, sample):
        if sample is not None and self.watch_fresh:
            self.fresh.append(sample)

    def errors_at(self, sample):
        """Return {kind: error vector (m)} of the poses published during ``sample``'s window."""
        errors = {}
        for kind, poses in self.poses.items():
            inside = [p for stamp, p in poses
                      if sample.stamp_start_ns <= stamp <= sample.stamp_end_ns]
            if inside:
                errors[kind] = np.mean(inside, axis=0) - sample.position
        return errors


def _spin_until(node, condition, timeout_s, tick=None):
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        rclpy.spin_once(node, timeout_sec=0.05)
        if tick is not None:
            tick()
    return True


def run_demo(real_time_factor=30.0, n_poses=80, repeats=6, fresh_poses=5, out=None,
             stream=sys.stdout) -> int:
    """Run the demo; return 0 on success. Node logs go to ``out`` (default: a temp dir)."""
    def say(text):
        print(text, file=stream, flush=True)

    workdir = Path(out or tempfile.mkdtemp(prefix='calib_ros_demo_')).resolve()
    workdir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    commands = {
        # The twin runs faster than the clock, so its stamps run ahead of it by design.
        'calibrator': node_command('calibrator_node', {'data_dir': workdir / 'data',
                                                       'max_stamp_future_s': 0.0}),
        'tracker_bridge': node_command('tracker_bridge', {'wait_for_subscribers': 1}),
        'joint_state_node': node_command('joint_state_node', {
            'n_poses': n_poses, 'repeats': repeats, 'real_time_factor': real_time_factor,
            'rate_hz': 10.0, 'wait_for_subscribers': 3, 'start_delay_s': 0.5,
            'after_plan': 'fresh'}),
    }
    visit_s = 4.0
    plan_wall_s = n_poses * repeats * visit_s / real_time_factor
    say(f'calib_ros demo: {n_poses} poses x {repeats} passes on the digital twin at '
        f'{real_time_factor:g}x real time (about {plan_wall_s:.0f} s); logs in {workdir}')
    processes = {}
    rclpy.init()
    node = rclpy.create_node('calib_ros_demo')
    try:
        for name, command in commands.items():
            log = open(workdir / f'{name}.log', 'w', encoding='utf-8')
            processes[name] = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT,
                                               env=env)
        watcher = _Watcher(node)
        last_print = [0.0]
        n_visits = n_poses * repeats

        def show_progress():
            if time.monotonic() - last_print[0] > 2.0:
                last_print[0] = time.monotonic()
                visit = watcher.progress.get('visit', 0)
                say(f'  visit {visit:4d}/{n_visits}   samples stored {watcher.samples_stored:4d}')
            dead = [name for name, p in processes.items() if p.poll() is not None]
            if dead:
                raise RuntimeError(f'{dead} exited; see the logs in {workdir}')

        done = _spin_until(node, lambda: watcher.progress.get('done') and
                           watcher.samples_stored >= n_visits,
                           plan_wall_s + 60.0, show_progress)
        say(f'  campaign over: {n_visits} dwells, {watcher.samples_stored} samples stored '
            '(the calibrator keeps pairing the fresh poses that follow the plan)'
            + ('' if done else '; timed out waiting for the rest'))
        if not watcher.client.wait_for_service(timeout_sec=10.0):
            raise RuntimeError('calibrator/recalibrate is not available')
        say('calling calibrator/recalibrate ...')
        future = watcher.client.call_async(Trigger.Request())
        watcher.watch_fresh = True
        rclpy.spin_until_future_complete(node, future, timeout_sec=120.0)
        response = future.result()
        if response is None or not response.success:
            say(f'recalibration failed: {response.message if response else "no answer"}')
            return 1
        _print_report(json.loads(response.message), say)
        watcher.fresh.clear()
        say(f'live errors at {fresh_poses} fresh poses (never in the campaign), mm:')
        _spin_until(node, lambda: len(watcher.fresh) >= fresh_poses + 1, 60.0)
        # The first fresh dwell may straddle the swap of the model: skip it.
        rows = []
        for sample in watcher.fresh[1:fresh_poses + 1]:
            errors = watcher.errors_at(sample)
            if len(errors) == 2:
                rows.append(errors)
                say('  pose {:d}: nominal |e| {:7.2f}   corrected |e| {:6.2f}'.format(
                    len(rows), np.linalg.norm(errors['nominal']) * 1e3,
                    np.linalg.norm(errors['corrected']) * 1e3))
        if rows:
            nominal = np.mean([np.linalg.norm(r['nominal']) for r in rows]) * 1e3
            corrected = np.mean([np.linalg.norm(r['corrected']) for r in rows]) * 1e3
            say(f'  mean distance error: nominal {nominal:.2f} mm -> corrected {corrected:.2f} mm')
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        for process in processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in processes.values():
            try:
                process.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                process.kill()


def _print_report(report, say):
    from calib_ros.cli import format_table
    say(f'recalibrated: model {report["model_id"]}, {report["n_train"]} training samples, '
        f'{report["n_test"]} held-out samples at {report["n_test_poses"]} poses never '
        f'trained on (split by pose), solved in {report["solve_s"]:.2f} s')
    headers = ['held-out poses', *(f'{m} {a}' for m in ('RMSE', 'MAE', 'MAXE') for a in AXES)]
    rows = [[label, *report[key]['rmse'], *report[key]['mae'], *report[key]['maxe']]
            for label, key in (('before (design, mm)', 'before'),
                               ('after (calibrated, mm)', 'after'))]
    rows.append(['reduction (%)', *report['reduction_pct']['rmse'],
                 *report['reduction_pct']['mae'], *report['reduction_pct']['maxe']])
    say(format_table(headers, rows))
    for warning in report['warnings']:
        say(f'warning: {warning}')
    say(f'report with figures: {report["report_html"]}')
