# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The campaign runner: drives an arm through its calibration poses, by its controller.

For arms driven by ros2_control (or any controller that takes
``trajectory_msgs/JointTrajectory``): each pose of ``plan_file``, or with ``plan: guided``
each newest ``calibrator/next_pose``, is sent to ``controller_topic`` as a one-point
trajectory at ``velocity_scale`` of the joints' ``max_velocities``; once ``joint_states``
has settled within ``settle_tolerance`` of it for ``settle_s`` the arm dwells ``dwell_s``
(the calibrator stores its sample there), and the next pose is taken
(:mod:`calib_ros.workflow.campaign_run`). A guided pose is left only once
``calibrator/campaign`` counts a sample more than when the arm got there, and the next is the
one planned with it: a plan heard before, made on a sample of some other pose (where the arm
stood before the first move), would skip this one. It stops by itself at the end of the plan,
after ``n_poses`` visits, or where ``calibrator/campaign`` says "enough"
(``stop_when_enough``).

``campaign_runner/pause``, ``resume`` and ``abort`` (std_srvs/Trigger) are the operator's:
pause and abort command the arm to hold where it is. ``campaign_runner/progress``
(std_msgs/String, JSON, transient local) says where the campaign is.
"""

import json

from builtin_interfaces.msg import Duration
from calib_ros.errors import ConfigError
from calib_ros.ros.framework.executable import run_node
from calib_ros.ros.framework.params import ParameterDeclarations
from calib_ros.ros.wire import qos
from calib_ros.ros.wire.conversions import joint_state_to_array, MessageRejected
from calib_ros.workflow.campaign_run import ABORTED, CampaignRun, DONE, PAUSED, RunConfig, WAITING
from calib_ros.workflow.dataset import read_joint_columns
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

NS = 1_000_000_000
#: Rate of the runner's checks of the arm (its progress is published on each event).
TICK_HZ = 20.0
#: Joint speeds assumed where ``max_velocities`` is not given: rad/s, m/s (a hydraulic boom's).
DEFAULT_SPEEDS = {'revolute': 0.5, 'prismatic': 0.1}


class CampaignRunner(Node):
    """Sends the campaign's poses to the arm's controller and waits for each to be reached."""

    def __init__(self, **kwargs):
        super().__init__('campaign_runner', **kwargs)
        params = ParameterDeclarations(self)
        declare = params.declare
        self._robot = robot = params.declare_robot()
        self._plan = declare('plan', 'guided', 'Where the poses come from: guided (each newest '
                             'calibrator/next_pose) or file (plan_file, in order).',
                             choices=['guided', 'file'], read_only=True)
        plan_file = declare('plan_file', '', 'CSV of poses (header: the joint names), for '
                            'plan file.', read_only=True)
        self._n_poses = declare('n_poses', 80, 'Most poses visited (guided; a plan file ends '
                                'with its poses).', low=1, read_only=True)
        controller = declare('controller_topic', 'joint_trajectory_controller/joint_trajectory',
                             'The trajectory topic of the controller (trajectory_msgs/'
                             'JointTrajectory).', read_only=True)
        speeds = declare('max_velocities', [DEFAULT_SPEEDS[kind] for kind in robot.joint_types],
                         'The top speed of each joint, rad/s or m/s (the default: '
                         f'{DEFAULT_SPEEDS["revolute"]} rad/s, {DEFAULT_SPEEDS["prismatic"]} '
                         'm/s).', read_only=True)
        config = RunConfig(
            max_velocities=tuple(float(v) for v in speeds),
            velocity_scale=declare('velocity_scale', 0.3, 'Share of max_velocities a move '
                                   'takes at most.', low=0.01, high=1.0, read_only=True),
            limit_margin=declare('limit_margin', 0.05, 'Share of the range of each joint kept '
                                 'clear of its limits: a pose beyond is refused.', low=0.0,
                                 high=0.49, read_only=True),
            settle_tolerance=declare('settle_tolerance', 0.002, 'A pose is reached once every '
                                     'joint has stayed this close to it (rad or m) for '
                                     'settle_s.', low=1e-9, high=1.0, read_only=True),
            settle_s=declare('settle_s', 0.5, 'Seconds every joint must stay within '
                             'settle_tolerance of the pose for it to count as reached.',
                             low=0.0, read_only=True),
            dwell_s=declare('dwell_s', 2.0, 'Seconds of dwell at each reached pose: longer '
                            'than dwell_s of the calibrator.', low=0.01, read_only=True),
            move_timeout_s=declare('move_timeout_s', 60.0, 'A pose not reached within this '
                                   'is counted unreached and left (s).', low=0.1,
                                   read_only=True))
        declare('stop_when_enough', True, 'End the campaign where calibrator/campaign says '
                'enough.')
        declare('start_paused', False, 'Wait for campaign_runner/resume before the first '
                'pose.', read_only=True)
        self.add_on_set_parameters_callback(params.validate)
        try:
            self._run = CampaignRun(robot.joint_names, robot.joint_limits, config)
        except ConfigError as err:
            raise ConfigError(f'campaign_runner: {err}') from err
        self._poses = []
        if self._plan == 'file':
            if not plan_file:
                raise ConfigError('campaign_runner: plan file needs plan_file')
            _, self._poses = read_joint_columns(plan_file, robot, stamped=False)
            self._n_poses = len(self._poses)
        self._joints = None          # the newest reading
        self._next_pose = None       # (stamp ns, joints) of the newest calibrator/next_pose
        self._visited_stamp = None   # the stamp of the guided pose visited last
        # calibrator/campaign's newest samples and next_pose, and its samples where the arm
        # reached the guided pose it visits (None before the first is reached).
        self._stored, self._planned, self._stored_on_arrival = 0, None, None
        self._visits, self._enough, self._reason = 0, False, ''
        self._trajectories = 0
        self._controller = self.create_publisher(JointTrajectory, controller, qos.COMMAND)
        self._progress_pub = self.create_publisher(String, 'campaign_runner/progress',
                                                   qos.LATCHED)
        self.create_subscription(JointState, 'joint_states', self._on_joint_state,
                                 qos.SENSOR_INPUT)
        self.create_subscription(String, 'calibrator/campaign', self._on_campaign,
                                 qos.LATCHED)
        if self._plan == 'guided':
            self.create_subscription(JointState, 'calibrator/next_pose', self._on_next_pose,
                                     qos.LATCHED)
        for name, handler in (('pause', self._on_pause), ('resume', self._on_resume),
                              ('abort', self._on_abort)):
            self.create_service(Trigger, f'campaign_runner/{name}', handler)
        if self.get_parameter('start_paused').value:
            self._run.state = PAUSED
        self.create_timer(1.0 / TICK_HZ, self._tick)
        self.get_logger().info(f'campaign runner: {self._plan} plan, at most {self._n_poses} '
                               f'poses, to {self._controller.topic_name}')
        self._publish_progress('started')

    # -- inputs ----------------------------------------------------------------------------------
    def _read(self, msg, topic):
        """Return (stamp ns, joints) of a JointState within the robot's limits, or None."""
        robot = self._robot
        try:
            return joint_state_to_array(msg, robot.joint_names, robot.joint_limits,
                                        robot.joint_types)
        except MessageRejected as err:
            self.get_logger().warning(f'{topic} refused: {err}', throttle_duration_sec=5.0)
            return None

    def _on_joint_state(self, msg):
        read = self._read(msg, 'joint_states')
        if read is not None:
            self._joints = read[1]

    def _on_next_pose(self, msg):
        read = self._read(msg, 'calibrator/next_pose')
        if read is not None:
            self._next_pose = read

    def _on_campaign(self, msg):
        try:
            campaign = json.loads(msg.data)
            self._enough = bool(campaign['enough'])
            self._stored = int(campaign.get('samples', self._stored))
            planned = campaign.get('next_pose')
            self._planned = None if planned is None else \
                [float(planned[name]) for name in self._robot.joint_names]
        except (ValueError, KeyError, TypeError, AttributeError):
            self.get_logger().warning('calibrator/campaign unreadable', throttle_duration_sec=5.0)

    # -- the run ---------------------------------------------------------------------------------
    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds / NS

    def _tick(self):
        run = self._run
        if self._joints is None or run.state in (DONE, ABORTED, PAUSED):
            return
        event = run.update(self._joints, self._now_s())
        if event == 'reached' and self._stored_on_arrival is None:
            # Once per visit: a sample stored while the arm crept and settled again counts.
            self._stored_on_arrival = self._stored
        if event:
            self._publish_progress(event)
        if run.state == WAITING:
            self._take_next_pose()

    def _take_next_pose(self):
        run = self._run
        if self._enough and self.get_parameter('stop_when_enough').value:
            return self._finish('the calibrator has enough')
        if self._visits >= self._n_poses:
            return self._finish(f'{self._visits} poses visited')
        if self._controller.get_subscription_count() == 0:
            # The commands are volatile: one sent before the controller's subscription is
            # matched is lost, and the arm would never move (its joint states coming in say
            # nothing of the other direction).
            self.get_logger().info(f'waiting for the controller on '
                                   f'{self._controller.topic_name}', throttle_duration_sec=5.0)
            return None
        if self._plan == 'file':
            pose = self._poses[self._visits]
        elif not self._guided_pose_due():
            return None   # the calibrator plans the next pose once the sample is stored
        else:
            self._visited_stamp, pose = self._next_pose
            self._stored_on_arrival = None
        self._visits += 1
        command = run.start_pose(pose, self._joints, self._now_s())
        if command is None:
            self.get_logger().warning(f'pose {self._visits} refused: {run.refusals[-1]}')
            self._publish_progress('refused')
            return None
        self._send(command)
        self._publish_progress('commanded')
        return None

    def _guided_pose_due(self) -> bool:
        """Whether the newest next_pose is a new visit, planned on this pose's sample."""
        if self._next_pose is None or self._next_pose[0] == self._visited_stamp:
            return False
        if self._stored_on_arrival is None:
            return True   # the first pose, or one left unreached: nothing to wait for
        return self._stored > self._stored_on_arrival and (
            self._planned is None or list(self._next_pose[1]) == self._planned)

    def _finish(self, reason):
        self._run.finish()
        self._reason = reason
        self.get_logger().info(f'campaign done: {reason}; {dict(self._run.counts)}')
        self._publish_progress('done')

    def _send(self, command):
        point = JointTrajectoryPoint(positions=[float(v) for v in command.target],
                                     velocities=[0.0] * len(command.target))
        seconds = int(command.duration_s)
        point.time_from_start = Duration(sec=seconds,
                                         nanosec=int((command.duration_s - seconds) * NS))
        # A zero stamp: start now (ros2_control's joint trajectory controller reads it so).
        self._controller.publish(JointTrajectory(joint_names=list(self._robot.joint_names),
                                                 points=[point]))
        self._trajectories += 1

    def _publish_progress(self, event):
        run = self._run
        progress = {'state': run.state, 'event': event, 'plan': self._plan,
                    'visit': self._visits, 'n_poses': self._n_poses,
                    'counts': dict(run.counts), 'trajectories_sent': self._trajectories,
                    'target': None if run.target is None else dict(zip(
                        self._robot.joint_names, run.target.tolist())),
                    'distance': {} if self._joints is None else run.distance(self._joints),
                    'last_refusal': run.refusals[-1] if run.refusals else '',
                    'reason': self._reason}
        self._progress_pub.publish(String(data=json.dumps(progress)))

    # -- the operator's services -----------------------------------------------------------------
    def _operate(self, response, action, verb):
        if self._joints is None:
            response.success, response.message = False, 'no joint state yet'
            return response
        state = self._run.state
        command = action(self._joints, self._now_s())
        if command is not None:
            self._send(command)
        changed = self._run.state != state
        response.success = changed
        response.message = f'{verb}: {self._run.state}' if changed else \
            f'nothing to {verb} while {state}'
        if changed:
            self._publish_progress(verb)
        return response

    def _on_pause(self, request, response):
        return self._operate(response, self._run.pause, 'pause')

    def _on_resume(self, request, response):
        return self._operate(response, self._run.resume, 'resume')

    def _on_abort(self, request, response):
        response = self._operate(response, self._run.abort, 'abort')
        if response.success:
            self._reason = 'aborted'
            self._publish_progress('abort')
        return response


def main(args=None):
    """Run the campaign runner (``ros2 run calib_ros campaign_runner``)."""
    run_node(CampaignRunner, args)


if __name__ == '__main__':
    main()
