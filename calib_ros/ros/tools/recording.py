# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Recording calibration sessions of the digital twin to rosbag2 MCAP, as the nodes publish them.

:func:`record_twin` samples the same plan runner and twin tracker as ``joint_state_node`` and
``tracker_bridge``, builds the same messages with the same conversions and writes them with
their stamps: joint states at 50 Hz, tracker points at 20 Hz while the arm dwells, on the
fully qualified topics that ``ros2 bag record`` writes (``/joint_states`` and
``/tracker/points``, or under a namespace).
The bytes are the exact CDR the middleware would send (rclpy's own ``serialize_message``
leaves trailing bytes). ``faults`` injects what real sessions contain (:data:`FAULTS`).
"""

from dataclasses import dataclass

from calib_ros.bags.rosbag2 import BagWriter, serialize
from calib_ros.kinematics.robot import load_robot
from calib_ros.ros.wire.conversions import array_to_joint_state, array_to_point
from calib_ros.sim.protocol import make_twin, MotionConfig, PlanRunner
import numpy as np

NS = 1_000_000_000
#: Stamps of recorded sessions start here (2026-01-01T00:00:00Z), so a bag is reproducible.
SESSION_START_NS = 1_767_225_600 * NS


@dataclass(frozen=True)
class Faults:
    """Faults injected into a recorded session, each at one visit (None: not injected)."""

    tracker_dropout_visit: int = None    # no tracker point during this dwell
    nan_burst_visit: int = None          # 10 joint states with a NaN, mid-dwell
    outlier_visit: int = None            # one tracker point 50 mm off, early in the dwell
    restart_visit: int = None            # the controller restarts: 3 s silence, +1 h stamps
    unknown_joint_visit: int = None      # 5 joint states with an extra joint, mid-move


#: Visit timing of recorded sessions: 1 s moves keep the bags small (50% of a visit dwells).
BAG_MOTION = MotionConfig(move_s=1.0, settle_s=0.5, dwell_s=1.5)

#: The faults of ``bags/faulty``.
FAULTS = Faults(tracker_dropout_visit=3, nan_burst_visit=5, outlier_visit=7, restart_visit=9,
                unknown_joint_visit=11)


def _offered_qos():
    """Return what calib_ros's sources offer (SENSOR_OUTPUT: reliable, volatile, keep last 100)."""
    from rosbags.interfaces import (
        Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)
    infinite = QosTime(9223372036, 854775807)
    return [Qos(QosHistory.KEEP_LAST, 100, QosReliability.RELIABLE, QosDurability.VOLATILE,
                infinite, infinite, QosLiveliness.AUTOMATIC, infinite, False)]


def record_twin(out, seed=0, n_poses=80, repeats=6, joint_rate_hz=50.0, tracker_rate_hz=20.0,
                motion=None, faults=Faults(), twin_config='', robot='roof_bolter',
                namespace='/') -> dict:
    """
    Write a session of ``robot``'s twin to the rosbag2 directory ``out``; return its counts.

    ``twin_config`` is the twin's YAML file (empty: the robot's default twin); the topics are
    ``<namespace>/joint_states`` and ``<namespace>/tracker/points``.
    """
    robot = load_robot(robot)
    twin = make_twin(robot, seed, twin_config)
    rng = np.random.default_rng(seed)
    runner = PlanRunner(twin, twin.plan_poses(n_poses, rng), repeats, motion or BAG_MOTION, rng)
    tracker = twin.tracker()
    prefix = '/' + namespace.strip('/') + '/' if namespace.strip('/') else '/'
    joint_topic, point_topic = prefix + 'joint_states', prefix + 'tracker/points'
    counts = {'joint_states': 0, 'tracker/points': 0, 'visits': runner.n_visits,
              'topics': [joint_topic, point_topic]}
    joint_step = 1.0 / joint_rate_hz
    point_every = int(round(joint_rate_hz / tracker_rate_hz))
    shift_ns = 0
    with BagWriter(out) as bag:
        bag.add_topic(joint_topic, 'sensor_msgs/msg/JointState', _offered_qos())
        bag.add_topic(point_topic, 'geometry_msgs/msg/PointStamped', _offered_qos())
        steps = int(np.ceil(runner.duration_s / joint_step)) + 1
        since_dwell = {}
        for step in range(steps):
            t = step * joint_step
            actual, phase, visit = runner.state_at(t)
            readings = twin.read_sensors(actual)
            measured = tracker.measure(readings)
            local = since_dwell.setdefault((visit, phase), step)
            offset = step - local          # steps since this phase of this visit began
            if faults.restart_visit == visit and phase == 'move' and offset < 3 * joint_rate_hz:
                if offset == 0:
                    shift_ns += 3600 * NS
                continue                   # the controller is down: nothing is published
            stamp = SESSION_START_NS + int(round(t * NS)) + shift_ns
            names, positions = list(robot.joint_names), list(readings)
            if faults.nan_burst_visit == visit and phase == 'dwell' and 5 <= offset < 15:
                positions[1] = float('nan')
            if faults.unknown_joint_visit == visit and phase == 'move' and 20 <= offset < 25:
                names.append('drill_feed')
                positions.append(0.0)
            bag.write(joint_topic, stamp, serialize(
                array_to_joint_state(stamp, positions, names), 'sensor_msgs/msg/JointState'))
            counts['joint_states'] += 1
            if phase != 'dwell' or offset % point_every:
                continue
            if faults.tracker_dropout_visit == visit:
                continue
            if faults.outlier_visit == visit and offset == 2 * point_every:
                measured = measured + np.array([0.0, 0.0, 0.05])
            bag.write(point_topic, stamp, serialize(
                array_to_point(stamp, measured, 'base_link'), 'geometry_msgs/msg/PointStamped'))
            counts['tracker/points'] += 1
    return counts
