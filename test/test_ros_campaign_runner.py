# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
campaign_runner live: a simulated controller driven through guided poses and a plan file.

The controller lags, overshoots and is noisy (test/sim_controller.py, a process of its own);
the runner takes it through the calibrator's guided poses and through a plan file, with the
operator's pause, resume and abort.

The twin's tracker measures where the controller's joint states put the arm, so what the
calibrator stores is what the runner made the arm do. The counts: poses commanded, reached,
dwelt (the runner's), trajectories sent and received (the runner's and the controller's
log), samples stored at each commanded pose (the calibrator's store).
"""

import json
from pathlib import Path
import signal
import subprocess
import sys

from calib_ros.kinematics.robot import load_robot
from calib_ros.ros.nodes.campaign_runner import CampaignRunner
from calib_ros.ros.wire import qos
from calib_ros.ros.wire.conversions import array_to_joint_state, joint_state_to_array
from calib_ros.workflow.sample_store import SampleStore
import numpy as np
import pytest
from rclpy.parameter import Parameter
from ros_harness import CalibratorWatch
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

ROBOT = load_robot('roof_bolter')
HERE = Path(__file__).parent
#: Fast moves for a short test: a stiff arm (top speeds, rad/s or m/s) and a short dwell.
FAST = {'max_velocities': '[1.0,1.0,0.4,1.0,1.0,1.0]', 'velocity_scale': 1.0,
        'settle_tolerance': 0.002, 'settle_s': 0.3, 'dwell_s': 1.2}


class Controller:
    """test/sim_controller.py as a process: its trajectories received, from its log."""

    def __init__(self, tmp_path, **options):
        self.log_path = tmp_path / 'sim_controller.log'
        self._log = open(self.log_path, 'w', encoding='utf-8')
        command = [sys.executable, str(HERE / 'sim_controller.py')]
        for key, value in options.items():
            command += [f'--{key}', str(value)]
        self.process = subprocess.Popen(command, stdout=self._log, stderr=subprocess.STDOUT)

    def received(self) -> int:
        return self.log_path.read_text(encoding='utf-8').count(']: trajectory ')

    def stop(self):
        self.process.send_signal(signal.SIGINT)
        try:
            assert self.process.wait(timeout=30) == 0, self.log_path.read_text()[-2000:]
        finally:
            if self.process.poll() is None:
                self.process.kill()
            self._log.close()


class Progress:
    """campaign_runner/progress as the test's helper node hears it, and the joint states."""

    def __init__(self, graph):
        self.messages, self.joints = [], []
        graph.helper.create_subscription(String, 'campaign_runner/progress', self._on_progress,
                                         qos.LATCHED)
        graph.helper.create_subscription(JointState, 'joint_states', self._on_joints,
                                         qos.SENSOR_INPUT)

    def _on_progress(self, msg):
        # With the joint states heard so far: where in them each event came.
        self.messages.append({**json.loads(msg.data), 'at_joint_state': len(self.joints)})

    def _on_joints(self, msg):
        self.joints.append(joint_state_to_array(msg, ROBOT.joint_names)[1])

    def last(self) -> dict:
        return self.messages[-1] if self.messages else {}

    def commanded_targets(self) -> np.ndarray:
        return np.array([[m['target'][name] for name in ROBOT.joint_names]
                         for m in self.commanded()])

    def commanded(self) -> list:
        return [m for m in self.messages if m['event'] == 'commanded']

    def overshoots(self) -> list:
        """Return how far past its target the most moved joint went, on each move."""
        joints, found = np.array(self.joints), []
        moves = self.commanded()
        for move, after in zip(moves, moves[1:] + [{'at_joint_state': len(joints)}]):
            segment = joints[move['at_joint_state']:after['at_joint_state']]
            target = np.array([move['target'][name] for name in ROBOT.joint_names])
            start = segment[0]
            j = int(np.argmax(np.abs(target - start)))
            found.append(float(np.max(np.sign(target[j] - start[j]) *
                                      (segment[:, j] - target[j]))))
        return found


@pytest.fixture
def controller(tmp_path):
    made = []

    def start(**options):
        made.append(Controller(tmp_path, **options))
        return made[-1]
    yield start
    for each in made:
        each.stop()


def test_the_runner_drives_a_lagging_overshooting_arm_through_the_guided_poses(
        tmp_path, graph, processes, controller):
    watch, progress = CalibratorWatch(graph), Progress(graph)
    arm = controller()
    processes('calibrator', data_dir=tmp_path / 'data', max_stamp_future_s=0.5,
              max_point_lag_s=2.0, plan_learning_curve=False, dwell_s=0.6)
    processes('tracker_bridge', wait_for_subscribers=1)
    processes('campaign_runner', plan='guided', n_poses=6, **FAST)
    assert graph.spin_until(lambda: progress.last().get('state') == 'done', 120.0), \
        progress.last()
    counts = progress.last()['counts']
    assert counts == {'commanded': 6, 'reached': 6, 'dwelt': 6, 'unreached': 0, 'refused': 0}
    assert progress.last()['reason'] == '6 poses visited'
    assert progress.last()['trajectories_sent'] == 6
    assert graph.spin_until(lambda: arm.received() == 6, 10.0), arm.received()
    targets = progress.commanded_targets()
    assert len(targets) == 6
    # Each commanded pose was stored (the arm held still there for the calibrator's dwell;
    # twice where the arm crept on by more than the calibrator's joint tolerance after its
    # first sample); any other sample is where the arm stood before the first move.
    assert graph.spin_until(lambda: watch.stored() >= 6, 20.0), watch.values()
    graph.spin_until(lambda: False, 1.5)
    store = SampleStore(tmp_path / 'data' / 'samples.sqlite3', ROBOT.joint_names,
                        ROBOT.joint_types)
    stored = store.dataset().joints
    store.close()
    distance = np.max(np.abs(stored[:, None, :] - targets[None]), axis=2)
    at_targets = distance.min(axis=1) <= FAST['settle_tolerance']
    assert set(np.argmin(distance[at_targets], axis=1)) == set(range(6))
    others = stored[~at_targets]
    assert np.abs(others - progress.joints[0]).max(initial=0.0) <= 0.002
    # The poses were the calibrator's guided ones: distinct, within the joints' limits.
    assert len({tuple(np.round(t, 3)) for t in targets}) == 6
    limits = np.asarray(ROBOT.joint_limits)
    assert np.all(targets >= limits[:, 0]) and np.all(targets <= limits[:, 1])
    # The arm overshot the tolerance on its way: the runner waited for it to settle.
    assert max(progress.overshoots()) > FAST['settle_tolerance'], progress.overshoots()


def test_pause_resume_abort_and_a_refused_pose_with_a_plan_file(
        tmp_path, graph, processes, controller):
    progress = Progress(graph)
    limits = np.asarray(ROBOT.joint_limits)
    middle, span = limits.mean(axis=1), limits[:, 1] - limits[:, 0]
    plan = [middle + 0.2 * span, middle + 0.48 * span, middle - 0.2 * span, middle + 0.1 * span,
            middle - 0.1 * span]   # the second is beyond the limits less the margin
    path = tmp_path / 'plan.csv'
    path.write_text(','.join(ROBOT.joint_names) + '\n' + ''.join(
        ','.join(f'{v:.6f}' for v in pose) + '\n' for pose in plan), encoding='utf-8')
    arm = controller()
    processes('campaign_runner', plan='file', plan_file=path, **FAST)
    service = {name: graph.helper.create_client(Trigger, f'campaign_runner/{name}')
               for name in ('pause', 'resume', 'abort')}

    def at(visit, state):
        return lambda: progress.last().get('visit') == visit and \
            progress.last().get('state') == state

    # The first pose is dwelt on; the second refused, not moved to; the third is paused
    # mid-move and held short of its target, then resumed and reached.
    assert graph.spin_until(at(3, 'moving'), 60.0), progress.last()
    assert progress.last()['counts']['refused'] == 1
    assert 'boom_swing' in progress.last()['last_refusal']
    answer = graph.call(service['pause'], Trigger.Request())
    assert answer.success and answer.message == 'pause: paused'
    graph.spin_until(lambda: False, 1.0)
    held = np.array(progress.joints[-20:])
    assert np.ptp(held, axis=0).max() < 1e-3   # it holds still ...
    assert np.abs(held[-1] - plan[2]).max() > 0.01   # ... short of the target
    assert not graph.call(service['pause'], Trigger.Request()).success
    assert graph.call(service['resume'], Trigger.Request()).success
    assert graph.spin_until(at(4, 'moving'), 60.0), progress.last()
    assert progress.last()['counts']['dwelt'] == 2
    # Aborted on the way to the fourth: it holds, and sends nothing more.
    answer = graph.call(service['abort'], Trigger.Request())
    assert answer.success and answer.message == 'abort: aborted'
    graph.spin_until(lambda: False, 1.5)
    last = progress.last()
    assert last['state'] == 'aborted' and last['reason'] == 'aborted'
    assert last['counts'] == {'commanded': 3, 'reached': 2, 'dwelt': 2, 'unreached': 0,
                              'refused': 1}
    # Three poses, the pause's hold, the resume's move again, the abort's hold: 6 trajectories.
    assert last['trajectories_sent'] == 6
    assert graph.spin_until(lambda: arm.received() == 6, 10.0), arm.received()
    assert not graph.call(service['resume'], Trigger.Request()).success


def _guided_runner(graph) -> tuple:
    """Return an in-process guided runner, its progress, and the trajectories it sends."""
    runner = graph.add(CampaignRunner(parameter_overrides=[
        Parameter('plan', value='guided'), Parameter('settle_s', value=0.1),
        Parameter('dwell_s', value=0.2)]))
    trajectories = []
    graph.helper.create_subscription(JointTrajectory,
                                     'joint_trajectory_controller/joint_trajectory',
                                     trajectories.append, qos.COMMAND)
    return runner, Progress(graph), trajectories


def _calibrator_and_arm(graph) -> tuple:
    """Return publishers of what the runner hears: the joint states, next_pose, campaign."""
    return (graph.helper.create_publisher(JointState, 'joint_states', qos.SENSOR_OUTPUT),
            graph.helper.create_publisher(JointState, 'calibrator/next_pose', qos.LATCHED),
            graph.helper.create_publisher(String, 'calibrator/campaign', qos.LATCHED))


def test_the_runner_ends_the_campaign_where_the_calibrator_says_enough(graph):
    runner, progress, trajectories = _guided_runner(graph)
    joint_states, next_pose, campaign = _calibrator_and_arm(graph)
    pose = np.asarray(ROBOT.joint_limits).mean(axis=1) + 0.05
    stamp = graph.helper.get_clock().now().nanoseconds

    def publish_at(joints):
        joint_states.publish(array_to_joint_state(graph.helper.get_clock().now().nanoseconds,
                                                  joints, ROBOT.joint_names))
    next_pose.publish(array_to_joint_state(stamp, pose, ROBOT.joint_names))
    campaign.publish(String(data=json.dumps({'enough': False})))
    # The arm (this test) goes where it is sent: the pose is dwelt on.
    assert graph.spin_until(lambda: publish_at(pose - 0.05) or trajectories, 10.0)
    assert list(trajectories[0].points[0].positions) == pytest.approx(pose.tolist())
    campaign.publish(String(data=json.dumps({'enough': True})))
    assert graph.spin_until(lambda: publish_at(pose) or progress.last().get('state') == 'done',
                            10.0), progress.last()
    assert progress.last()['reason'] == 'the calibrator has enough'
    assert progress.last()['counts']['dwelt'] == 1 and len(trajectories) == 1
    # A newer next pose is not taken once the campaign is done.
    next_pose.publish(array_to_joint_state(stamp + 1, pose + 0.01, ROBOT.joint_names))
    graph.spin_until(lambda: publish_at(pose) and False, 1.0)
    assert len(trajectories) == 1 and runner._run.state == 'done'


def test_a_guided_pose_is_left_only_once_its_sample_is_stored_and_the_next_planned_with_it(
        graph):
    # The calibrator stored a sample where the arm stood before its first move, and planned
    # anew, while the arm was on its way to the first pose: that plan is not the next visit.
    runner, progress, trajectories = _guided_runner(graph)
    joint_states, next_pose, campaign = _calibrator_and_arm(graph)
    start = np.asarray(ROBOT.joint_limits).mean(axis=1)
    first, stale, planned = start + 0.05, start - 0.05, start + 0.08
    stamp = graph.helper.get_clock().now().nanoseconds

    def publish_at(joints):
        joint_states.publish(array_to_joint_state(graph.helper.get_clock().now().nanoseconds,
                                                  joints, ROBOT.joint_names))

    def plan(samples, pose, offset):
        campaign.publish(String(data=json.dumps({
            'enough': False, 'samples': samples,
            'next_pose': dict(zip(ROBOT.joint_names, pose.tolist()))})))
        if offset is not None:
            next_pose.publish(array_to_joint_state(stamp + offset, pose, ROBOT.joint_names))

    plan(0, first, 0)
    assert graph.spin_until(lambda: publish_at(start) or trajectories, 10.0)
    plan(1, stale, 1)
    assert graph.spin_until(lambda: publish_at(start) or runner._stored == 1, 10.0)
    assert graph.spin_until(lambda: publish_at(first) or any(
        m['event'] == 'dwelt' for m in progress.messages), 10.0), progress.last()
    graph.spin_until(lambda: publish_at(first) and False, 1.0)
    assert len(trajectories) == 1, 'left the first pose on a plan made before its sample'
    # The sample of the first pose is stored; its plan's next_pose is still on its way.
    plan(2, planned, None)
    graph.spin_until(lambda: publish_at(first) and False, 0.5)
    assert len(trajectories) == 1
    next_pose.publish(array_to_joint_state(stamp + 2, planned, ROBOT.joint_names))
    assert graph.spin_until(lambda: publish_at(first) or len(trajectories) == 2, 10.0)
    assert list(trajectories[1].points[0].positions) == pytest.approx(planned.tolist())
    assert progress.last()['counts']['dwelt'] == 1
