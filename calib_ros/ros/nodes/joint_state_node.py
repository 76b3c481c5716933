# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The joint-state node: publishes the boom and mast sensor readings on ``joint_states``.

Sources (parameter ``source``):

* ``twin`` (default): drives the digital twin of ``robot`` (the roof bolter's, or a serial
  arm's) through a pose plan, move, settle, dwell, next (the paper's 80 poses x 6 passes, or
  ``plan_file``), sampled at ``rate_hz`` of simulated
  time and run ``real_time_factor`` times faster than real time (beyond :data:`MAX_WAKES_HZ`
  readings a second of wall time, several readings a wake). ``after_plan`` says what
  follows: stop publishing, hold the last pose, or visit fresh poses for ever. With ``plan``
  ``guided`` the plan is the calibrator's guidance instead: ``n_poses`` visits, each to the
  newest ``calibrator/next_pose`` once the last dwell is over (holding the pose until a newer
  one comes), or fewer where ``calibrator/campaign`` says "enough" first (``stop_when_enough``).
* ``csv``: the joint columns of a CSV with a ``stamp`` column, at their recorded spacing.
* ``can``: CAN frames (python-can: socketcan, virtual, udp_multicast, ...) decoded by the
  machine's CAN description (``can_map``: a byte map, a DBC file's signals or CANopen
  devices' EDS files, :mod:`calib_ros.can`); a decoded value outside the robot's limits is
  not published (the rule of :mod:`calib_ros.kinematics.limits`, which says when a scale
  looks like degrees or millimetres), nor one older than ``stale_s`` or of a device that
  stopped; ``diagnostics`` names the joints that hold it back, every second.

Joint names, types and limits come from the robot description (parameter ``robot``).

``joint_state_node/progress`` (std_msgs/String, JSON, transient local) tells where the plan is.
"""

from collections import Counter
import json
import math
from pathlib import Path
import time

from calib_ros.ros.framework.executable import run_node
from calib_ros.ros.framework.lifecycle import ManagedNode
from calib_ros.ros.wire import qos
from calib_ros.ros.wire.can_source import CanSource
from calib_ros.ros.wire.conversions import (
    array_to_joint_state, joint_state_to_array, MessageRejected)
from calib_ros.sim.protocol import make_twin, MotionConfig, PlanRunner
from calib_ros.workflow.dataset import read_joint_columns
from calib_ros.workflow.playback import RowPlayer
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

NS = 1_000_000_000
#: Seconds between the CAN source's diagnostics.
DIAGNOSTICS_PERIOD_S = 1.0


#: The twin's timer wakes at most this often (Hz of wall time), and each wake publishes the
#: readings due since the last: every wake of rclpy's executor costs CPU whatever it does, in
#: this node and in its subscribers, which take a wake's readings as one batch.
MAX_WAKES_HZ = 50.0
#: A wake publishes at most this many readings: a fifth of the publisher's keep-last depth,
#: so that no burst overwrites one a reliable subscriber has not taken. Faster than
#: MAX_WAKES_HZ times this, the twin's machine time runs slower than asked.
MAX_READINGS_PER_WAKE = qos.SENSOR_OUTPUT.depth // 5


class JointStateNode(ManagedNode):
    """
    Publishes ``sensor_msgs/JointState`` from the twin, a CSV file or a CAN bus.

    A managed node (:mod:`calib_ros.ros.framework.lifecycle`): configure reads the
    parameters, the plan or the file and opens the CAN bus; activate publishes, from where it
    stopped (the twin's machine time stands still while the node is inactive).
    """

    def __init__(self, **kwargs):
        super().__init__('joint_state_node', **kwargs)

    def configure(self):
        params = self.params
        declare = params.declare
        self._source = declare('source', 'twin', 'Where the readings come from.',
                               choices=['twin', 'csv', 'can'], read_only=True)
        self._robot = params.declare_robot()
        self._rate_hz = declare('rate_hz', 50.0, 'Readings per second of (simulated) time.',
                                low=0.1, high=10000.0, read_only=True)
        self._speed = declare('real_time_factor', 1.0, 'How much faster than real time the '
                              'twin and csv sources run.', low=0.01, high=1000.0, read_only=True)
        declare('seed', 0, 'Seed of the twin (machine and plan).', low=0, read_only=True)
        declare('twin_config', '', 'Twin YAML file (empty: the default twin of the robot).',
                read_only=True)
        declare('n_poses', 80, 'Poses of the generated plan.', low=1, read_only=True)
        declare('repeats', 6, 'Passes over the plan, each in a new order.', low=1,
                read_only=True)
        declare('plan_file', '', 'CSV of poses (header: the joint names) instead of a '
                'generated plan.', read_only=True)
        declare('plan', 'protocol', 'Twin: protocol (the generated plan or plan_file, '
                'repeats passes) or guided (n_poses visits to calibrator/next_pose, each the '
                'newest once the last dwell is over).', choices=['protocol', 'guided'],
                read_only=True)
        declare('stop_when_enough', True, 'Guided: end the plan where calibrator/campaign '
                'says enough, before n_poses.')
        declare('move_s', 2.0, 'Seconds of one move.', low=0.01, read_only=True)
        declare('settle_s', 0.5, 'Seconds of settling after a move.', low=0.0, read_only=True)
        declare('dwell_s', 1.5, 'Seconds of dwell at each pose.', low=0.01, read_only=True)
        declare('wait_for_subscribers', 0, 'Twin: start the plan once joint_states has this '
                'many subscribers (so late-discovered nodes miss nothing).', low=0,
                read_only=True)
        declare('start_delay_s', 0.0, 'Twin: seconds to wait after the subscribers matched '
                'before the plan starts (as ros2 bag play --delay: the subscribers need a '
                'moment to match back).', low=0.0, read_only=True)
        declare('after_plan', 'stop', 'After the plan: stop, hold the last pose, or visit '
                'fresh poses; may change while the node runs (hold, then fresh: new poses '
                'from where the arm holds).', choices=['stop', 'hold', 'fresh'])
        declare('csv_path', '', 'CSV with stamp and joint columns (source csv).',
                read_only=True)
        declare('can_interface', 'socketcan', 'python-can interface (source can).',
                read_only=True)
        declare('can_channel', 'can0', 'python-can channel (source can).', read_only=True)
        declare('can_map', '', 'CAN description (source can): a YAML byte map, or the signals '
                'of a DBC file, or the EDS files of CANopen devices, per joint.', read_only=True)
        declare('stale_s', 0.5, 'A CAN joint reading older than this stops publishing.',
                low=0.001, read_only=True)

        self._publisher = self.create_publisher(JointState, 'joint_states', qos.SENSOR_OUTPUT)
        self._progress_pub = self.create_publisher(String, 'joint_state_node/progress',
                                                   qos.LATCHED)
        self._start_ns = self.get_clock().now().nanoseconds
        self._published = 0
        self.counts = Counter()
        self._last_progress = None
        {'twin': self._configure_twin, 'csv': self._configure_csv,
         'can': self._configure_can}[self._source]()

    def activate(self):
        if self._last_progress is not None:
            self._progress(**self._last_progress)   # latched: what a late subscriber sees
        {'twin': self._start_twin, 'csv': self._start_csv, 'can': self._start_can}[self._source]()

    def cleanup(self):
        """Close the CAN bus, if open."""
        can, self._can = getattr(self, '_can', None), None
        if can is not None:
            can.close()

    def _get(self, name):
        return self.get_parameter(name).value

    def _publish(self, stamp_ns, positions):
        self._publisher.publish(array_to_joint_state(stamp_ns, positions,
                                                     self._robot.joint_names))
        self._published += 1

    def _progress(self, **fields):
        self._last_progress = fields
        self._progress_pub.publish(String(data=json.dumps(fields)))

    # -- twin ------------------------------------------------------------------------------------
    def _configure_twin(self):
        self._twin = make_twin(self._robot, self._get('seed'), self._get('twin_config'))
        self._motion = MotionConfig(self._get('move_s'), self._get('settle_s'),
                                    self._get('dwell_s'))
        self._plan_rng = np.random.default_rng(self._get('seed'))
        self._guided = self._get('plan') == 'guided'
        self._target, self._visited_target, self._guided_visits = None, None, 0
        self._plan_done, self._sim_s, self._last_visit = False, 0.0, -1
        n_visits = self._configure_guided() if self._guided else self._configure_protocol()
        self._last_progress = {'visit': 0, 'n_visits': n_visits, 'phase': 'move',
                               'done': False}
        self._waiting = self._get('wait_for_subscribers') > 0 or self._get('start_delay_s') > 0
        self._matched_ns = None

    def _start_twin(self):
        if self._guided:
            self.create_subscription(JointState, 'calibrator/next_pose', self._on_next_pose,
                                     qos.LATCHED)
            self.create_subscription(String, 'calibrator/campaign', self._on_campaign,
                                     qos.LATCHED)
        readings_hz = self._rate_hz * self._speed
        self._readings_per_wake = min(max(1, math.ceil(readings_hz / MAX_WAKES_HZ)),
                                      MAX_READINGS_PER_WAKE)
        self.create_timer(self._readings_per_wake / readings_hz, self._tick_twin)

    def _configure_protocol(self) -> int:
        """Plan the whole campaign now (generated or plan_file); return its visits."""
        plan_file = self._get('plan_file')
        if plan_file:
            _, poses = read_joint_columns(plan_file, self._robot, stamped=False)
            self.get_logger().info(f'plan: {len(poses)} poses from {Path(plan_file).resolve()}')
        else:
            poses = self._twin.plan_poses(self._get('n_poses'), self._plan_rng)
        self._runner = PlanRunner(self._twin, poses, self._get('repeats'), self._motion,
                                  self._plan_rng)
        self.get_logger().info(
            f'twin source: {self._runner.n_visits} visits, {self._runner.duration_s:.0f} s '
            f'of machine time at {self._rate_hz:g} Hz, {self._speed:g}x real time')
        return self._runner.n_visits

    def _configure_guided(self) -> int:
        """Follow calibrator/next_pose, one pose at a time; return the most visits."""
        self._runner, self._enough = None, False
        n_poses = self._get('n_poses')
        self.get_logger().info(f'twin source: guided, {n_poses} visits to calibrator/next_pose '
                               f'at {self._rate_hz:g} Hz, {self._speed:g}x real time')
        return n_poses

    def _on_next_pose(self, msg):
        """Keep the newest guided pose, if it names every joint within its limits."""
        robot = self._robot
        try:
            stamp_ns, joints = joint_state_to_array(msg, robot.joint_names, robot.joint_limits,
                                                    robot.joint_types)
        except MessageRejected as err:
            self.counts[f'next_pose_rejected:{err.reason}'] += 1
            self.get_logger().warning(f'calibrator/next_pose refused: {err}')
            return
        self._target = (stamp_ns, joints)

    def _on_campaign(self, msg):
        try:
            self._enough = bool(json.loads(msg.data)['enough'])
        except (ValueError, KeyError, TypeError):
            self.counts['campaign_unreadable'] += 1

    def _guided_limit(self) -> int:
        """Return how many guided visits the plan has: fewer once the campaign has enough."""
        if self._enough and self._get('stop_when_enough') and self._guided_visits:
            return self._guided_visits
        return self._get('n_poses')

    def _next_guided_visit(self) -> bool:
        """Move to a newer guided pose once the last dwell is over; return whether there is one."""
        runner = self._runner
        over = runner is None or self._sim_s >= runner.end_s
        if over and self._target is not None and self._target[0] != self._visited_target \
                and self._guided_visits < self._guided_limit():
            home = None if runner is None else runner.state_at(self._sim_s)[0]
            self._runner = PlanRunner(self._twin, self._target[1][None], 1, self._motion,
                                      self._plan_rng, home=home, start_s=self._sim_s)
            self._visited_target = self._target[0]
            self._guided_visits += 1
            self._progress(visit=self._guided_visits, n_visits=self._get('n_poses'),
                           phase='move', done=False)
        return self._runner is not None

    def _tick_twin(self):
        for _ in range(self._readings_per_wake):
            if not self._twin_reading():
                return

    def _twin_reading(self) -> bool:
        """Publish the twin's next reading; return False where there is none to publish now."""
        if self._waiting:
            wanted = self._get('wait_for_subscribers')
            now_ns = self.get_clock().now().nanoseconds
            if self._matched_ns is None:
                if self._publisher.get_subscription_count() < wanted:
                    return False
                self._matched_ns = now_ns
                self.get_logger().info(f'{wanted} subscribers matched')
            if now_ns - self._matched_ns < self._get('start_delay_s') * NS:
                return False
            self._waiting = False
            self._start_ns = now_ns
            self.get_logger().info('starting the plan')
        if self._guided and not self._next_guided_visit():
            return False   # no guided pose yet: nothing to publish
        actual, phase, visit = self._runner.state_at(self._sim_s)
        if self._guided and phase == 'done' and self._guided_visits < self._guided_limit():
            phase = 'hold'   # until the next guided pose
        if phase == 'done':
            after = self._get('after_plan')
            if not self._plan_done:
                self._plan_done = True
                visits = self._guided_visits if self._guided else self._runner.n_visits
                self._progress(visit=visits, n_visits=visits, phase='done', done=True,
                               after_plan=after)
                self.get_logger().info(f'plan done after {self._published} joint states; '
                                       f'after_plan: {after}')
            if after == 'stop':
                return False
            if after == 'fresh':
                # New poses, never in the plan, from where the arm stands.
                poses = self._twin.plan_poses(10, self._plan_rng)
                self._runner = PlanRunner(self._twin, poses, 1, self._motion, self._plan_rng,
                                          home=actual, start_s=self._sim_s)
                actual, phase, visit = self._runner.state_at(self._sim_s)
        elif visit != self._last_visit and not self._plan_done and not self._guided:
            self._last_visit = visit
            self._progress(visit=visit, n_visits=self._runner.n_visits, phase=phase,
                           done=False)
        stamp_ns = self._start_ns + int(round(self._sim_s * NS))
        self._publish(stamp_ns, self._twin.read_sensors(actual))
        self._sim_s += 1.0 / self._rate_hz
        return True

    # -- csv -------------------------------------------------------------------------------------
    def _configure_csv(self):
        path = Path(self._get('csv_path')).expanduser().resolve()
        stamps, joints = read_joint_columns(path, self._robot)
        self._player = RowPlayer(stamps, joints, self._speed)
        self.get_logger().info(f'csv source: {len(stamps)} rows from {path}')

    def _start_csv(self):
        self._player.resume(time.monotonic())
        self.create_timer(0.5 / self._rate_hz, self._tick_csv)

    def _tick_csv(self):
        for offset_s, joints in self._player.due(time.monotonic()):
            self._publish(self._start_ns + int(round(offset_s * NS)), joints)

    # -- can -------------------------------------------------------------------------------------
    def _configure_can(self):
        self._can = CanSource(self._get('can_map'), self._robot, self._get('can_interface'),
                              self._get('can_channel'), self._get('stale_s'), self.get_logger())
        self._diagnostics = self.create_publisher(DiagnosticArray, 'diagnostics',
                                                  qos.DIAGNOSTICS)

    def _start_can(self):
        self.create_timer(1.0 / self._rate_hz, self._tick_can)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)

    def _tick_can(self):
        positions = self._can.reading()
        if positions is not None:
            self._publish(self.get_clock().now().nanoseconds, positions)

    def _publish_diagnostics(self):
        stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(DiagnosticArray(header=Header(stamp=stamp),
                                                  status=[self._can.status()]))


def main(args=None):
    """Run the joint-state node (``ros2 run calib_ros joint_state_node``)."""
    run_node(JointStateNode, args)


if __name__ == '__main__':
    main()
