# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The live demo: the three nodes as separate processes on the twin, a campaign, a recalibration.

``python -m calib_ros demo`` starts ``joint_state_node`` (the twin's readings through the
paper's protocol, faster than real time), ``tracker_bridge`` (a tracker on the twin) and
``calibrator`` over Fast DDS, all with calib_ros's localhost discovery profile, shows the
campaign's progress and how many of its dwells the calibrator stored, calls
``calibrator/recalibrate`` through an rclpy client, prints the held-out metrics, and then
switches the twin to fresh poses (``after_plan``, as ``ros2 param set`` would) to show live
nominal-vs-corrected errors at poses the calibration has never seen. Those dwells are checks of
the new model: it prints the model's health (``calibrator/verify``) and draws the RViz markers
it received (``calibrator/markers``) to ``markers.png`` beside the logs. It fails (exit 1),
saying why, when the recalibration fails or no fresh pose could be measured.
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

from calib_ros.kinematics.robot import load_robot
from calib_ros.kinematics.roof_bolter import RoofBolterKinematics
from calib_ros.metrics import AXES
from calib_ros.reporting.tables import format_table
from calib_ros.ros.framework.discovery import localhost_environment
from calib_ros.ros.framework.executable import stop_taking_signals
from calib_ros.ros.wire import qos
from calib_ros.ros.wire.conversions import (
    joint_state_to_array, MessageRejected, point_to_array, stamp_to_ns)
from calib_ros.ros.wire.markers import marker_layers
from calib_ros.workflow.pairing import PairingConfig, SamplePairer
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

#: The calibrator's pose rate in the demo: a fresh dwell lasts 50 ms of wall time at 30x.
DEMO_PUBLISH_RATE_HZ = 100.0
#: Wall seconds tracker points may lag their joint states (the calibrator's default, in stamps).
POINT_LAG_S = 0.5
#: How long the stored count may take to reach the plan's dwells after the plan is done.
SETTLE_S = 15.0


def node_command(executable: str, parameters: dict) -> list:
    """Return the command line that runs the node ``executable`` with ROS parameters."""
    command = [sys.executable, '-m', f'calib_ros.ros.nodes.{executable}', '--ros-args']
    for name, value in parameters.items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        command += ['-p', f'{name}:={text}']
    return command


class _Watcher:
    """The demo's own node: progress, then poses and points of the fresh poses, the client."""

    def __init__(self, node, joint_names):
        self.node = node
        self.joint_names = joint_names
        self.samples_stored = 0
        self.progress = {}
        self.poses = {'nominal': deque(maxlen=5000), 'corrected': deque(maxlen=5000)}
        self.pairer = SamplePairer(len(joint_names), PairingConfig())
        self.fresh = []
        node.create_subscription(DiagnosticArray, 'diagnostics', self._on_diagnostics,
                                 qos.DIAGNOSTICS)
        node.create_subscription(String, 'joint_state_node/progress', self._on_progress,
                                 qos.LATCHED)
        self.client = node.create_client(Trigger, 'calibrator/recalibrate')
        self.verify = node.create_client(Trigger, 'calibrator/verify')
        self.markers = []
        node.create_subscription(MarkerArray, 'calibrator/markers', self.markers.append,
                                 qos.LATCHED)

    def watch_fresh_poses(self):
        """Start listening to the readings, points and poses (not needed before: less load)."""
        node = self.node
        node.create_subscription(JointState, 'joint_states', self._on_joint_state,
                                 qos.SENSOR_INPUT)
        node.create_subscription(PointStamped, 'tracker/points', self._on_point,
                                 qos.SENSOR_INPUT)
        for kind in self.poses:
            node.create_subscription(PoseStamped, f'calibrator/{kind}_pose',
                                     lambda msg, kind=kind: self._on_pose(kind, msg),
                                     qos.SENSOR_INPUT)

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
            stamp_ns, joints = joint_state_to_array(msg, self.joint_names)
        except MessageRejected:
            return
        self._keep(self.pairer.add_joint_state(stamp_ns, joints))

    def _on_point(self, msg):
        try:
            self._keep(self.pairer.add_point(*point_to_array(msg, 'base_link')))
        except MessageRejected:
            return

    def _keep(self, sample):
        if sample is not None:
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
        try:
            rclpy.spin_once(node, timeout_sec=0.05)
        except Exception:   # noqa: B902 - whatever rclpy raises under a shut-down context
            # A Ctrl-C lands in rclpy's handler, which shuts the context down under the
            # executor: its errors then (no valid context, a handle gone) are the interrupt.
            if node.context.ok():
                raise
            raise KeyboardInterrupt from None
        if tick is not None:
            tick()
    return True


def run_demo(real_time_factor=30.0, n_poses=80, repeats=6, fresh_poses=5, out=None,
             stream=sys.stdout, robot='roof_bolter', method=None, guided=False) -> int:
    """
    Run the demo on ``robot``'s twin; return 0 on success, 1 on a failure it explains.

    ``method`` defaults to elga-relm for a roof bolter and adjoint-ridge for another arm. Node
    logs go to ``out`` (default: a temporary directory). ``guided``: the campaign follows the
    calibrator's next poses, at most ``n_poses``, until it says enough.
    """
    def say(text):
        print(text, file=stream, flush=True)

    description = load_robot(robot)
    if Path(str(robot)).is_file():
        robot = str(Path(robot).resolve())   # the nodes may start elsewhere
    if method is None:
        method = 'elga-relm' if isinstance(description, RoofBolterKinematics) else 'adjoint-ridge'
    workdir = Path(out or tempfile.mkdtemp(prefix='calib_ros_demo_')).resolve()
    workdir.mkdir(parents=True, exist_ok=True)
    env = localhost_environment(dict(os.environ))
    localhost_environment()   # this process's own participant, too
    commands = {
        # The twin runs faster than the clock, so its stamps run ahead of it by design, and
        # the half second of stamps that tracker points may lag is 17 ms of wall time at 30x:
        # the lag is allowed in wall time instead, as on the machine.
        'calibrator': node_command('calibrator', {
            'data_dir': workdir / 'data', 'max_stamp_future_s': 0.0, 'robot': robot,
            'method': method, 'publish_rate_hz': DEMO_PUBLISH_RATE_HZ,
            'max_point_lag_s': POINT_LAG_S * real_time_factor}),
        'tracker_bridge': node_command('tracker_bridge', {'wait_for_subscribers': 1,
                                                          'robot': robot}),
        'joint_state_node': node_command('joint_state_node', {
            'n_poses': n_poses, 'repeats': repeats, 'real_time_factor': real_time_factor,
            'rate_hz': 10.0, 'wait_for_subscribers': 2, 'start_delay_s': 0.5,
            'after_plan': 'hold', 'robot': robot,
            **({'plan': 'guided', 'repeats': 1} if guided else {})}),
    }
    visit_s = 4.0
    n_visits = n_poses * (1 if guided else repeats)
    plan_wall_s = n_visits * visit_s / real_time_factor
    campaign = f'up to {n_poses} guided poses (calibrator/next_pose)' if guided else \
        f'{n_poses} poses x {repeats} passes'
    say(f'calib_ros demo: {campaign} on the digital twin of {description.name} at '
        f'{real_time_factor:g}x real time (about {plan_wall_s:.0f} s), method {method}; logs '
        f'in {workdir}')
    processes = {}
    interrupted = False
    rclpy.init()
    node = rclpy.create_node('calib_ros_demo')
    try:
        for name, command in commands.items():
            log = open(workdir / f'{name}.log', 'w', encoding='utf-8')
            processes[name] = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT,
                                               env=env)
        watcher = _Watcher(node, description.joint_names)
        last_print = [0.0]

        def show_progress():
            if time.monotonic() - last_print[0] > 2.0:
                last_print[0] = time.monotonic()
                visit = watcher.progress.get('visit', 0)
                say(f'  visit {visit:4d}/{n_visits}   samples stored {watcher.samples_stored:4d}')
            dead = [name for name, p in processes.items() if p.poll() is not None]
            if dead:
                raise RuntimeError(f'{dead} exited; see the logs in {workdir}')

        started = time.monotonic()
        if not _spin_until(node, lambda: watcher.progress.get('done'), plan_wall_s + 90.0,
                           show_progress):
            say(f'the plan did not finish within {plan_wall_s + 90.0:.0f} s; see the logs in '
                f'{workdir}')
            return 1
        # The arm holds its last pose now: what is stored is the campaign's, once its last
        # samples are in (the last dwell's diagnostics arrive within a second or two). A
        # guided campaign may have ended early, where the calibrator said enough.
        n_visits = watcher.progress.get('n_visits', n_visits)
        _spin_until(node, lambda: watcher.samples_stored >= n_visits, SETTLE_S, show_progress)
        stored = watcher.samples_stored
        if guided:   # the start pose, held until the first guided pose came, is a dwell too
            until = ', until the calibrator said enough' if n_visits < n_poses else \
                f' (all {n_poses}: the calibrator did not say enough)'
            say(f'  campaign over in {time.monotonic() - started:.0f} s: {n_visits} guided '
                f'poses{until}; {stored} dwells stored')
        else:
            say(f'  campaign over in {time.monotonic() - started:.0f} s: {stored} of '
                f'{n_visits} dwells stored ({100.0 * stored / n_visits:.1f} %)')
        if not watcher.client.wait_for_service(timeout_sec=20.0):
            say('calibrator/recalibrate is not available')
            return 1
        say('calling calibrator/recalibrate ...')
        called = time.monotonic()
        response = _trigger(node, watcher.client, 120.0)
        if response is None or not response.success:
            say(f'recalibration failed: {response.message if response else "no answer"}')
            return 1
        say(f'  answered in {time.monotonic() - called:.2f} s')
        report = json.loads(response.message)
        _print_report(report, say)
        status = _live_errors(node, watcher, fresh_poses, say)
        if status == 0:
            status = _health(node, watcher, workdir, say)
        # The calibrator writes the HTML report after its answer; it is done by now, or soon.
        page = Path(report['report_html'])
        if _spin_until(node, page.exists, 60.0):
            say(f'report with figures: {page}')
        else:
            say(f'the report was not written within 60 s (see {workdir / "calibrator.log"})')
        return status
    except (KeyboardInterrupt, ExternalShutdownException):
        # Ctrl-C: as an exception where it lands, or through rclpy's handler, which shuts the
        # context down under a waiting executor.
        say('interrupted')
        interrupted = True
        return 130
    finally:
        stop_taking_signals()   # stopping: a second Ctrl-C waits too
        node.destroy_node()
        rclpy.try_shutdown()
        _stop(processes.values(), interrupted)


def _stop(processes, interrupted):
    """Stop the nodes with SIGINT (a terminal's Ctrl-C may have reached them already)."""
    if interrupted:
        _wait_all(processes, 10.0)
    for process in processes:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
    _wait_all(processes, 20.0)
    for process in processes:
        if process.poll() is None:
            process.kill()


def _wait_all(processes, timeout_s):
    deadline = time.monotonic() + timeout_s
    for process in processes:
        try:
            process.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            return


def _live_errors(node, watcher, fresh_poses, say) -> int:
    """Send the twin to fresh poses and print their live errors; 1 if none could be measured."""
    watcher.watch_fresh_poses()
    client = AsyncParameterClient(node, 'joint_state_node')
    if not client.wait_for_services(timeout_sec=20.0):
        say('joint_state_node does not answer parameter calls: no fresh poses')
        return 1
    future = client.set_parameters([Parameter('after_plan', value='fresh')])
    rclpy.spin_until_future_complete(node, future, timeout_sec=20.0)
    results = future.result()
    if results is None or not results.results[0].successful:
        say(f'joint_state_node refused after_plan:=fresh: {results}')
        return 1
    say(f'live errors at {fresh_poses} fresh poses (never in the campaign), mm:')
    # The first fresh dwell may have begun before this process's subscriptions matched.
    _spin_until(node, lambda: len(watcher.fresh) >= fresh_poses + 1, 60.0)
    rows = []
    for sample in watcher.fresh[1:fresh_poses + 1]:
        errors = watcher.errors_at(sample)
        if len(errors) == 2:
            rows.append(errors)
            say('  pose {:d}: nominal |e| {:7.2f}   corrected |e| {:6.2f}'.format(
                len(rows), np.linalg.norm(errors['nominal']) * 1e3,
                np.linalg.norm(errors['corrected']) * 1e3))
    if not rows:
        say(f'no live errors: {len(watcher.fresh)} fresh dwells seen, none with both a nominal '
            'and a corrected pose in its window; see the calibrator log')
        return 1
    nominal = np.mean([np.linalg.norm(r['nominal']) for r in rows]) * 1e3
    corrected = np.mean([np.linalg.norm(r['corrected']) for r in rows]) * 1e3
    say(f'  mean distance error: nominal {nominal:.2f} mm -> corrected {corrected:.2f} mm')
    return 0


def _trigger(node, client, timeout_s):
    """Call a std_srvs/Trigger service; return its response (None: no answer in time)."""
    future = client.call_async(Trigger.Request())
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
    return future.result()


def _health(node, watcher, workdir, say) -> int:
    """Print the model's health after the fresh dwells; draw the markers; 1 on no answer."""
    # The fresh dwells are checks once the calibrator's diagnostics have seen them (1 Hz).
    _spin_until(node, lambda: False, 1.5)
    response = _trigger(node, watcher.verify, 20.0)
    if response is None or not response.success:
        say(f'calibrator/verify: {response.message if response else "no answer"}')
        return 1
    health = json.loads(response.message)
    expected = health['expected_rms_mm']
    say(f'model health (calibrator/verify): {health["verdict"]} after {health["checks"]} '
        f'check dwells, RMS {health["rms_mm"] or float("nan"):.2f} mm against '
        f'{expected or float("nan"):.2f} mm on the held-out poses')
    # The markers are refreshed at most every markers_period_s: the newest with every check.
    _spin_until(node, lambda: watcher.markers and len(marker_layers(watcher.markers[-1]).get(
        'checks', ((),))[0]) >= health['checks'], 15.0)
    if watcher.markers:
        from calib_ros.reporting.plots import marker_picture   # matplotlib: only at the end
        layers = marker_layers(watcher.markers[-1])
        path = marker_picture(layers, workdir / 'markers.png', title=(
            f'calibrator/markers: {len(layers["measured"][0])} samples, '
            f'{len(layers.get("checks", ((),))[0])} of them checks of the model'))
        say(f'RViz markers (config/calibration.rviz shows them live) drawn: {path}')
    return 0


def _print_report(report, say):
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
