# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibrator's sensor path: its two inputs read, checked and paired, its poses published.

The inputs are taken where they queued (the input thread, a poll timer or the executor: the
node decides); the poses of the newest joint state are computed and published as soon as it
is read, and the messages are checked at once with numpy and fed to the pairing in stamp order
in batches, half-way between two poses (bench/README.md, "Poses first, pairing in batches").
The poses are written as CDR bytes (:class:`calib_ros.ros.wire.cdr.PoseWriter`).
"""

import os
import time

from calib_ros.kinematics.registration import quaternions_xyzw
from calib_ros.methods.contract import HasPositionCovariance, PlacesBase, resolved
from calib_ros.ros.wire import qos
from calib_ros.ros.wire.batching import MAX_BATCH, read_views, take_queued
from calib_ros.ros.wire.cdr import JointStateReader, PoseWriter, read_point_stamped
from calib_ros.ros.wire.conversions import (
    joint_states_to_arrays, MessageRejected, points_to_arrays)
from geometry_msgs.msg import PointStamped, PoseStamped, PoseWithCovarianceStamped
import numpy as np
from sensor_msgs.msg import JointState

#: The orientation variance (rad^2) of corrected poses: not estimated (positions only).
ORIENTATION_UNKNOWN = 1e6
#: A message whose bytes cannot be read as its type.
UNDECODABLE = MessageRejected('undecodable', "the bytes do not decode as the topic's type")
#: Longest an input message waits, read but not yet checked and paired (s).
MAX_DEFER_S = 0.05
#: Let another thread that is ready to run have this core first (no such call on Windows).
_yield_cpu = getattr(os, 'sched_yield', lambda: None)


class InputPath:
    """
    Take the joint states and tracker points, publish the poses, feed the session.

    ``node`` owns the publishers, the clock and the parameters; ``session`` is fed under
    ``lock``, which the node's callbacks hold too. ``model()`` is the active model (None
    before the first), ``position_variance()`` its per-axis variances (3,) m^2 for models
    that predict no covariance. :meth:`attach` gives the two raw subscriptions.
    """

    def __init__(self, node, session, lock, kinematics, frame_id, model, position_variance):
        self._node = node
        self._session = session
        self._lock = lock
        self._kinematics = kinematics
        self._frame_id = frame_id
        self._model = model
        self._position_variance = position_variance
        self._corrected_pub = node.create_publisher(PoseStamped, 'calibrator/corrected_pose',
                                                    qos.POSE_OUTPUT)
        self._corrected_cov_pub = node.create_publisher(
            PoseWithCovarianceStamped, 'calibrator/corrected_pose_cov', qos.POSE_OUTPUT)
        self._nominal_pub = node.create_publisher(PoseStamped, 'calibrator/nominal_pose',
                                                  qos.POSE_OUTPUT)
        # Raw: the bytes are read by calib_ros.ros.wire.cdr, not built into rclpy messages.
        self._joint_reader = JointStateReader()
        self._pose_writer = PoseWriter(frame_id)
        self._joint_sub = self._point_sub = None
        self._publish_period_ns = 0
        self._next_publish_ns = None
        # Input messages read but not yet checked and paired (joint states, points).
        self._pending, self._pending_since = ([], []), None
        # When (time.monotonic()) to check and pair them: half-way between poses at a rate.
        self._pair_at = float('inf')
        # The newest joint readings that passed their checks (the compensation's start).
        self.last_joints = None

    def attach(self, joint_subscription, point_subscription):
        """Take from these raw subscriptions what queued beside the message at hand."""
        self._joint_sub, self._point_sub = joint_subscription, point_subscription

    def set_publish_rate(self, rate_hz):
        """Publish the poses at ``rate_hz`` (this node's clock), or of every joint state (0)."""
        self._publish_period_ns = int(1e9 / rate_hz) if rate_hz > 0 else 0

    def reject(self, topic, err: MessageRejected):
        """Count a message dropped on ``topic`` and say why (throttled)."""
        self._session.reject(topic, err.reason)
        self._node.get_logger().warning(f'dropped a message on {topic}: {err}',
                                        throttle_duration_sec=5.0)

    def ingest(self, joint_data, point_data):
        """
        Take what has queued on both inputs: publish the poses if due, pair in batches.

        A pose is computed from the newest joint state alone, as soon as it is read. Checking
        and pairing cost about as much for a batch as for one message, so the messages wait,
        read, until half-way between two poses at ``publish_rate_hz`` (no pose waits for a
        batch, and no pose's subscriber for this process's CPU), until the oldest has waited
        MAX_DEFER_S or until MAX_BATCH have gathered: at kHz inputs and a pose rate of tens of
        hertz, one batch of some tens of messages where there would be as many batches of one.
        """
        with self._lock:
            joint_views = self._read('joint_states', joint_data, self._joint_sub,
                                     self._joint_reader.read, JointState)
            if joint_views:
                self._publish_newest(joint_views)
            point_views = self._read('tracker/points', point_data, self._point_sub,
                                     read_point_stamped, PointStamped)
            pending_joints, pending_points = self._pending
            pending_joints += joint_views
            pending_points += point_views
            if not pending_joints and not pending_points:
                return
            if self._pending_since is None:
                self._pending_since = time.monotonic()
            if self._pair_at <= time.monotonic() or self.pending_age() >= MAX_DEFER_S or \
                    len(pending_joints) + len(pending_points) >= MAX_BATCH:
                self.process_pending()

    def pending_age(self) -> float:
        """Return how long (s) the oldest message read but not yet paired has waited."""
        return 0.0 if self._pending_since is None else time.monotonic() - self._pending_since

    def _read(self, topic, data, subscription, read, message_type) -> list:
        """Return the views of ``data`` and of what queued on ``subscription``; count the bad."""
        views, undecodable = read_views(data + take_queued(subscription, MAX_BATCH), read,
                                        message_type)
        for _ in range(undecodable):
            self.reject(topic, UNDECODABLE)
        return views

    def _publish_newest(self, joint_views):
        """
        Publish the poses of the newest of ``joint_views`` if they are due (of each: rate 0).

        A joint state that fails its checks has none; what it failed is counted when its
        batch is checked.
        """
        now_ns, max_future_s = self.stamp_check()
        if self._publish_period_ns:
            if self._next_publish_ns is not None and now_ns < self._next_publish_ns:
                return
            joint_views = joint_views[-1:]
        robot = self._kinematics
        _, stamps, joints, _ = joint_states_to_arrays(
            joint_views, robot.joint_names, robot.joint_limits, robot.joint_types, now_ns,
            max_future_s)
        if not len(stamps):
            return
        self._next_publish_ns = now_ns + self._publish_period_ns
        self._publish_poses(stamps, joints)
        if self._publish_period_ns:
            # Half-way to the next pose: the one just sent reaches its subscribers, whose
            # processes may need this core, and the batch is done before the next is due.
            self._pair_at = time.monotonic() + self._publish_period_ns / 2e9

    def process_pending(self):
        """Check the messages read so far as one batch, count what fails, pair the rest."""
        joint_messages, point_messages = self._pending
        if not joint_messages and not point_messages:
            return
        self._pending, self._pending_since, self._pair_at = ([], []), None, float('inf')
        now_ns, max_future_s = self.stamp_check()
        robot = self._kinematics
        _, joint_stamps, joints, rejected = joint_states_to_arrays(
            joint_messages, robot.joint_names, robot.joint_limits, robot.joint_types, now_ns,
            max_future_s)
        for _, err in rejected:
            self.reject('joint_states', err)
        if len(joint_stamps):
            self.last_joints = joints[-1]
        _, point_stamps, points, rejected = points_to_arrays(
            point_messages, self._frame_id, now_ns, max_future_s)
        for _, err in rejected:
            self.reject('tracker/points', err)
        for stored in self._session.feed(joint_stamps, joints, point_stamps, points):
            self.log_sample(*stored)

    def stamp_check(self) -> tuple:
        """Return (now_ns, max_future_s) for the stamp check of the converters."""
        return (self._node.get_clock().now().nanoseconds,
                self._node.get_parameter('max_stamp_future_s').value)

    def log_sample(self, sample_id, sample):
        """Log a stored sample: its source, its messages and its points' spread."""
        self._node.get_logger().info(
            f'sample {sample_id} stored ({sample.source}): {sample.n_joint_states} joint '
            f'states, {sample.n_points} points, spread {sample.point_spread * 1e3:.2f} mm')

    def _publish_poses(self, stamps_ns, joints):
        """Publish the corrected, covariance and nominal poses of these joint states."""
        model = self._model()
        writer = self._pose_writer
        # One pass over the chain gives both the orientation and the nominal position.
        transforms = self._kinematics.transform(joints)
        rotations, nominal = transforms[:, :3, :3], transforms[:, :3, 3]
        if model is not None:
            # The model's frame is the points' (the tracker's, with a fitted base).
            chosen = resolved(model)
            base = chosen.base_ if isinstance(chosen, PlacesBase) else None
            if base is not None:
                rotations = base.rotation @ rotations
        quaternions = quaternions_xyzw(rotations)
        if model is not None:
            # The corrected pose first: it is the one a controller waits for.
            corrected = model.predict(joints)
            for stamp_ns, position, quaternion in zip(stamps_ns, corrected, quaternions):
                self._corrected_pub.publish(writer.pose(stamp_ns, position, quaternion))
            # A subscriber that the publish woke may be queued for this core: it goes first
            # (without, more corrected poses reached the load bench late: bench/README.md,
            # "Poses first, pairing in batches").
            _yield_cpu()
            covariances = np.zeros((len(joints), 6, 6))
            covariances[:, :3, :3] = self._position_covariances(model, joints)
            # Orientation is the nominal model's and is not estimated: the variance says so.
            covariances[:, 3:, 3:] = np.eye(3) * ORIENTATION_UNKNOWN
            for stamp_ns, position, quaternion, covariance in zip(
                    stamps_ns, corrected, quaternions, covariances):
                self._corrected_cov_pub.publish(
                    writer.pose_with_covariance(stamp_ns, position, quaternion, covariance))
            nominal = model.predict_nominal(joints)
        for stamp_ns, position, quaternion in zip(stamps_ns, nominal, quaternions):
            self._nominal_pub.publish(writer.pose(stamp_ns, position, quaternion))

    def _position_covariances(self, model, joints) -> np.ndarray:
        """
        Return the predicted position covariances (N, 3, 3) m^2 of corrected poses.

        Least-squares models carry their parameter covariance through the Jacobian; others
        give the per-axis RMSE of their report.
        """
        if isinstance(model, HasPositionCovariance):
            return model.position_covariance(joints)
        return np.broadcast_to(np.diag(self._position_variance()), (len(joints), 3, 3))
