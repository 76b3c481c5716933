# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibrator's campaign guidance: the next pose, the campaign's status, the learning curve.

After each stored sample the guidance (:mod:`calib_ros.workflow.guidance`) plans the pose that
would tell most now; its status and the pose are published transient local on
``calibrator/campaign`` and ``calibrator/next_pose``. The stopping rule's learning curve
(:mod:`calib_ros.workflow.learning_curve`) is measured by a worker process of its own at the
lowest priority, one point at a time, the one the rule needs now.
"""

from dataclasses import dataclass
import json
import threading

from calib_ros.errors import ConfigError
from calib_ros.methods.selection import group_poses
from calib_ros.ros.wire import qos
from calib_ros.ros.wire.conversions import array_to_joint_state
from calib_ros.ros.wire.markers import next_pose_markers
from calib_ros.worker import OnDemandWorker
from calib_ros.workflow.guidance import CampaignGuide
from calib_ros.workflow.recalibration import curve_point_detached
import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String
from visualization_msgs.msg import MarkerArray

#: What the learning curve's worker imports first: the recalibration's methods, no report.
CURVE_PRELOAD = ('calib_ros.workflow.recalibration',)
#: The learning curve's worker runs at this niceness: background work that must never delay a
#: recalibration or the sensor path.
CURVE_NICE = 19


@dataclass(frozen=True)
class CurveMethod:
    """What the learning curve measures: the recalibration's method, settings and seed."""

    method: str
    settings: dict
    seed: int


class CampaignGuidance:
    """
    Plan the next pose on the stored samples and publish it and the campaign's status.

    ``node`` owns the publishers and the clock; ``store`` is the sample store; failures of the
    curve's worker go to ``outcomes`` as (level, text), logged on the node's executor.
    """

    def __init__(self, node, kinematics, store, outcomes, config):
        self._node = node
        self._kinematics = kinematics
        self._store = store
        self._outcomes = outcomes
        self._next_pose_pub = node.create_publisher(JointState, 'calibrator/next_pose',
                                                    qos.LATCHED)
        self._campaign_pub = node.create_publisher(String, 'calibrator/campaign', qos.LATCHED)
        self._steer_pub = node.create_publisher(MarkerArray, 'calibrator/next_pose_marker',
                                                qos.LATCHED)
        # The readings last steered by, and each joint's distance from them to the next pose.
        self._steered, self._distance = None, None
        self._guide = CampaignGuide(kinematics, config)
        # The latest status (calibrator/campaign's JSON as a dict); None before the first plan.
        self.campaign, self._planned_at, self._next_pose = None, None, None
        # The learning curve, {poses: CurvePoint}, of the method and settings it was measured
        # with; points come from the curve worker's answer thread, one at a time.
        self._curve_lock = threading.Lock()
        self._curve, self._curve_of, self._curve_asked = {}, None, None
        self._curve_worker = OnDemandWorker(CURVE_PRELOAD, name='calibrator-curve',
                                            nice=CURVE_NICE)

    def plan_if_stored(self, config, pose_tolerance, curve_method):
        """Plan the next pose if a sample was stored (or the guidance or its curve changed)."""
        with self._curve_lock:
            measured = len(self._curve)
        key = (len(self._store), config, measured)
        if key != self._planned_at:
            self.plan(config, pose_tolerance, curve_method)
            self._planned_at = key

    def plan(self, config, pose_tolerance, curve_method) -> dict:
        """
        Plan the next pose on the stored samples; publish it and the campaign's status.

        ``curve_method()`` returns the :class:`CurveMethod` of the recalibration, None if no
        curve is measured, or raises ConfigError (none is measured until that is resolved).
        """
        self._guide.config = config
        dataset = self._store.dataset()
        poses = len(np.unique(group_poses(dataset.joints, pose_tolerance))) if len(dataset) \
            else 0
        curve = self._learning_curve(dataset, poses, config.curve_window, pose_tolerance,
                                     curve_method)
        guidance = self._guide.guide(dataset.joints, poses, curve)
        campaign = {'samples': len(dataset), **guidance.to_dict(self._kinematics.joint_names),
                    'noise_mm': config.noise_std * 1e3,
                    'enough_fraction': config.enough_fraction,
                    'curve_window': config.curve_window,
                    'learning_curve': [curve[n].to_dict() for n in sorted(curve)]}
        if self._steered is not None:
            self._distance = self._distance_to(guidance.joints, self._steered)
            campaign['distance_to_next_pose'] = self._distance
        self.campaign = campaign
        # The status first: a guided source that hears "enough" takes no further pose.
        self._campaign_pub.publish(String(data=json.dumps(campaign)))
        # A new stamp asks for a new visit: a replan to the same pose (a curve point came in)
        # is not published again.
        if self._next_pose is None or not np.array_equal(guidance.joints, self._next_pose):
            self._next_pose = guidance.joints
            self._next_pose_pub.publish(array_to_joint_state(
                self._node.get_clock().now().nanoseconds, guidance.joints,
                self._kinematics.joint_names))
        return campaign

    def steer(self, joints, positions, frame_id, tolerance):
        """
        Show an operator steering by hand the way to the next pose, from the readings now.

        ``joints``: the newest readings (None: none yet); ``positions(joints)`` (n, 3) m: where
        the active model (or the nominal kinematics) puts the measured point. Publishes
        calibrator/next_pose_marker, and calibrator/campaign again with each joint's
        ``distance_to_next_pose`` once a joint has moved by more than ``tolerance``.
        """
        if joints is None or self._next_pose is None or self.campaign is None:
            return
        distance = self._distance_to(self._next_pose, joints)
        now, there = positions(np.vstack([joints, self._next_pose]))
        stamp = self._node.get_clock().now().to_msg()
        self._steer_pub.publish(next_pose_markers(Header(stamp=stamp, frame_id=frame_id),
                                                  now, there))
        last = self._distance
        if last is None or max(abs(distance[j] - last[j]) for j in distance) > tolerance:
            self._steered, self._distance = np.array(joints, dtype=float), distance
            self.campaign = {**self.campaign, 'distance_to_next_pose': distance}
            self._campaign_pub.publish(String(data=json.dumps(self.campaign)))

    def _distance_to(self, pose, joints) -> dict:
        """Return {joint: pose - readings} (rad or m)."""
        return dict(zip(self._kinematics.joint_names,
                        (np.asarray(pose, dtype=float) - np.asarray(joints)).tolist()))

    def _learning_curve(self, dataset, poses, window, tolerance, curve_method) -> dict:
        """
        Return the learning curve measured so far; have the curve worker measure what it needs.

        The stopping rule reads a point and its partner ``window`` poses before; a point, once
        measured, holds for as long as the method, its settings and the seed do (the store
        only grows), so none is measured twice.
        """
        try:
            of = curve_method()
        except ConfigError as err:   # a recalibration says so too: no curve until resolved
            self._node.get_logger().error(f'learning curve: {err}', throttle_duration_sec=10.0)
            return {}
        if of is None:
            return {}
        key = (of.method, json.dumps(of.settings, sort_keys=True), of.seed, tolerance)
        with self._curve_lock:
            if key != self._curve_of:
                self._curve, self._curve_of = {}, key
            # One point at a time, the one the rule needs now: the partner a window before the
            # newest point, else the poses stored; poses that came in meanwhile are skipped
            # rather than queued (a point of auto on a long campaign takes minutes).
            newest = max(self._curve, default=0)
            partner = newest - window
            wanted = partner if partner >= 2 and partner not in self._curve else \
                poses if poses >= 2 and poses not in self._curve else None
            ask = wanted is not None and self._curve_asked is None
            if ask:
                self._curve_asked = wanted
            curve = dict(self._curve)
        if ask:
            future = self._curve_worker.submit(
                curve_point_detached, dataset.joints, dataset.positions, wanted,
                self._kinematics, of.method, of.settings, of.seed, tolerance)
            future.add_done_callback(lambda done: self._curve_measured(key, wanted, done))
        return curve

    def _curve_measured(self, key, n_poses, future):
        """Keep a learning-curve point (on the worker's answer thread); the timer replans."""
        try:
            point = future.result()
        except Exception as err:  # noqa: B902 - the worker hands back any failure of the job
            # Logged on the executor; asked again at the next plan (WorkerDied too).
            self._outcomes.append(
                ('error', f'learning curve at {n_poses} poses not measured: {err}'))
            point = None
        with self._curve_lock:
            self._curve_asked = None
            if point is not None and key == self._curve_of:   # not for settings changed since
                self._curve[n_poses] = point

    def close(self):
        """Stop the curve's worker: its point is background work, not waited for."""
        self._curve_worker.close(timeout=0.0)
