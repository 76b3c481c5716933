# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Targets to compensated commands: the calibrator's ``calibrator/target`` path.

A target point (geometry_msgs/PointStamped) becomes the joint command
(``calibrator/compensated_command``, sensor_msgs/JointState) whose calibrated mast end reaches
it (:func:`~calib_ros.workflow.compensation.solve_command`), from the newest joint readings.
It runs on a node and executor of its own (the calibrator's ``<name>_commands``): the
solver's executor is held by a recalibration for the whole solve, and a machine's commands
must not wait for it.
"""

from calib_ros.errors import CalibrationError
from calib_ros.ros.wire import qos
from calib_ros.ros.wire.conversions import array_to_joint_state, MessageRejected, point_to_array
from calib_ros.workflow.compensation import solve_command
from geometry_msgs.msg import PointStamped
from sensor_msgs.msg import JointState


class CommandPath:
    """
    Answers ``calibrator/target`` on ``node`` with compensated commands.

    ``inputs`` is the sensor path (:class:`~calib_ros.ros.calibrator.inputs.InputPath`): its
    newest readings start the solve, and it counts a refused target. ``model`` returns the
    active model (None: none yet).
    """

    def __init__(self, node, kinematics, frame_id, inputs, model):
        self._kinematics, self._frame_id, self._inputs, self._model = \
            kinematics, frame_id, inputs, model
        self._publisher = node.create_publisher(JointState, 'calibrator/compensated_command',
                                                qos.POSE_OUTPUT)
        node.create_subscription(PointStamped, 'calibrator/target', self._on_target,
                                 qos.SENSOR_INPUT)

    def _on_target(self, msg):
        """Publish the joint command whose calibrated mast end reaches the target point."""
        robot = self._kinematics
        try:
            stamp_ns, target = point_to_array(msg, self._frame_id, *self._inputs.stamp_check())
            model = self._model()
            if model is None:
                raise MessageRejected('no_model', 'no calibration model yet: recalibrate first')
            start = self._inputs.last_joints if self._inputs.last_joints is not None else \
                robot.joint_limits.mean(axis=1)
            try:
                command, _, _ = solve_command(model.predict, target, start,
                                              robot.joint_limits)
            except CalibrationError as err:
                raise MessageRejected('unreachable', str(err)) from err
        except MessageRejected as err:
            self._inputs.reject('calibrator/target', err)
            return
        self._publisher.publish(array_to_joint_state(stamp_ns, command, robot.joint_names))
