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
Conversion between ROS messages and the core's arrays, in one place.

The readers take any object with the message's fields (rclpy messages and the dataclasses of a
rosbags typestore alike), so the nodes, the bag replay and the headless path share them. Every
reader raises :class:`MessageRejected` with a short ``reason`` (counted in diagnostics) and a
message that says what was expected and what came.
"""

from builtin_interfaces.msg import Time
from calib_ros.core.dataset import MAX_POSITION_M
from calib_ros.core.errors import CalibRosError
from geometry_msgs.msg import PointStamped, PoseStamped
import numpy as np
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState

NS = 1_000_000_000
#: A joint reading may pass its limits by this share of the range (sensor offsets, overshoot).
LIMIT_MARGIN = 0.02
#: How far (s) a stamp may be ahead of the receiver's clock by default (unsynchronized PCs).
MAX_FUTURE_S = 60.0


class MessageRejected(CalibRosError, ValueError):
    """A message that cannot be used; ``reason`` names the kind, for counting."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f'{reason}: {detail}')
        self.reason = reason


def stamp_to_ns(stamp) -> int:
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return int(stamp.sec) * NS + int(stamp.nanosec)


def ns_to_stamp(stamp_ns: int) -> Time:
    """Return integer nanoseconds as a ``builtin_interfaces/Time``."""
    stamp_ns = int(stamp_ns)
    return Time(sec=stamp_ns // NS, nanosec=stamp_ns % NS)


def checked_stamp(stamp, now_ns=None, max_future_s=MAX_FUTURE_S) -> int:
    """
    Return a header stamp in ns; reject an unset (zero) stamp or one far ahead of ``now_ns``.

    ``now_ns`` None or 0 (a simulated clock before its first /clock) or ``max_future_s`` 0
    skips the future check.
    Old stamps are fine: recorded bags replay them. Stamps that go backwards are the pairer's
    to count, since only the stream's order tells.
    """
    stamp_ns = stamp_to_ns(stamp)
    if stamp_ns == 0:
        raise MessageRejected('stamp_zero', 'header.stamp is 0: the sender did not stamp it')
    if now_ns and max_future_s and stamp_ns - now_ns > max_future_s * NS:
        raise MessageRejected('stamp_in_future', f'stamp {stamp_ns / NS:.3f} s is '
                                                 f'{(stamp_ns - now_ns) / NS:.1f} s ahead of '
                                                 f'this clock (at most {max_future_s:g} s)')
    return stamp_ns


def _unit_hint(value, kind, low, high) -> str:
    if kind == 'prismatic' and low <= value / 1000.0 <= high:
        return ': looks like millimetres, expected metres'
    if kind == 'revolute' and low <= np.radians(value) <= high:
        return ': looks like degrees, expected radians'
    return ''


def joint_state_to_array(msg, joint_names, limits=None, kinds=None, now_ns=None,
                         max_future_s=MAX_FUTURE_S) -> tuple:
    """
    Return (stamp_ns, positions in ``joint_names`` order) of a ``sensor_msgs/JointState``.

    Names may come in any order; unknown, missing or duplicate names, a length mismatch,
    values that are not finite, values outside ``limits`` (n, 2) by more than
    :data:`LIMIT_MARGIN` of the range (``kinds`` name the joint types, for a millimetres or
    degrees hint) and bad stamps (:func:`checked_stamp`) are rejected.
    """
    names = list(msg.name)
    positions = np.asarray(msg.position, dtype=float)
    if len(names) != len(positions):
        raise MessageRejected('length_mismatch', f'{len(names)} names but {len(positions)} '
                                                 'positions')
    if len(set(names)) != len(names):
        duplicates = sorted({name for name in names if names.count(name) > 1})
        raise MessageRejected('duplicate_joint', f'joint names {duplicates} appear twice')
    unknown = [name for name in names if name not in joint_names]
    if unknown:
        raise MessageRejected('unknown_joint', f'unknown joints {unknown}; expected '
                                               f'{list(joint_names)}')
    missing = [name for name in joint_names if name not in names]
    if missing:
        raise MessageRejected('missing_joint', f'joints {missing} missing')
    values = positions[[names.index(name) for name in joint_names]]
    if not np.all(np.isfinite(values)):
        raise MessageRejected('not_finite', f'positions {values.tolist()} are not all finite')
    if limits is not None:
        low, high = np.asarray(limits, dtype=float).T
        margin = LIMIT_MARGIN * (high - low)
        outside = np.flatnonzero((values < low - margin) | (values > high + margin))
        if outside.size:
            i = int(outside[0])
            hint = _unit_hint(values[i], kinds[i], low[i], high[i]) if kinds else ''
            raise MessageRejected('out_of_limits', f'{joint_names[i]} = {values[i]:g} is '
                                                   f'outside [{low[i]:g}, {high[i]:g}]{hint}')
    return checked_stamp(msg.header.stamp, now_ns, max_future_s), values


def array_to_joint_state(stamp_ns: int, positions, joint_names) -> JointState:
    """Build a ``sensor_msgs/JointState`` (positions in rad and m)."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.name = list(joint_names)
    msg.position = [float(v) for v in positions]
    return msg


def point_to_array(msg, frame_id: str, now_ns=None, max_future_s=MAX_FUTURE_S) -> tuple:
    """
    Return (stamp_ns, xyz in m) of a ``geometry_msgs/PointStamped`` in ``frame_id``.

    Rejected: another frame, values that are not finite or cannot be metres (beyond
    ``MAX_POSITION_M``: millimetres), and bad stamps (:func:`checked_stamp`).
    """
    if msg.header.frame_id != frame_id:
        raise MessageRejected('wrong_frame', f'frame_id {msg.header.frame_id!r}, expected '
                                             f'{frame_id!r}')
    point = np.array([msg.point.x, msg.point.y, msg.point.z], dtype=float)
    if not np.all(np.isfinite(point)):
        raise MessageRejected('not_finite', f'point {point.tolist()} is not finite')
    if np.max(np.abs(point)) > MAX_POSITION_M:
        raise MessageRejected('not_metres', f'point {point.tolist()} is beyond '
                                            f'{MAX_POSITION_M:g} m: millimetres?')
    return checked_stamp(msg.header.stamp, now_ns, max_future_s), point


def array_to_point(stamp_ns: int, point, frame_id: str) -> PointStamped:
    """Build a ``geometry_msgs/PointStamped`` (m)."""
    msg = PointStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in point)
    return msg


def pose_stamped(stamp_ns: int, position, rotation, frame_id: str) -> PoseStamped:
    """Build a ``geometry_msgs/PoseStamped`` from a position (m) and a 3x3 rotation."""
    msg = PoseStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in position)
    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    msg.pose.orientation.x, msg.pose.orientation.y = float(x), float(y)
    msg.pose.orientation.z, msg.pose.orientation.w = float(z), float(w)
    return msg
