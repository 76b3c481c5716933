# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Conversion between ROS messages and the core's arrays, in one place.

The readers take any object with the message's fields (rclpy messages and the dataclasses of a
rosbags typestore alike), so the nodes, the bag replay and the headless path share them. Every
reader raises :class:`MessageRejected` with a short ``reason`` (counted in diagnostics) and a
message that says what was expected and what came.
"""

import functools
import math

from builtin_interfaces.msg import Time
from calib_ros.errors import CalibRosError
from calib_ros.kinematics.limits import accepted_bounds, limit_problem, outside_limits
from calib_ros.workflow.dataset import MAX_POSITION_M
from geometry_msgs.msg import PointStamped
import numpy as np
from sensor_msgs.msg import JointState

NS = 1_000_000_000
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
    if _stamp_is_bad(stamp_ns, now_ns, max_future_s):
        raise _stamp_rejection(stamp_ns, now_ns, max_future_s)
    return stamp_ns


@functools.lru_cache(maxsize=64)
def _joint_order(names: tuple, joint_names: tuple):
    """
    Return the index of each of ``joint_names`` in a message's ``names``, or why not.

    Kept per pair of name tuples: a machine sends the same names in every message. Why not is
    a (reason, detail) pair, not an error: a kept error raised for every message would keep
    the frames of every raise in its traceback.
    """
    if len(set(names)) != len(names):
        duplicates = sorted({name for name in names if names.count(name) > 1})
        return 'duplicate_joint', f'joint names {duplicates} appear twice'
    unknown = [name for name in names if name not in joint_names]
    if unknown:
        return 'unknown_joint', f'unknown joints {unknown}; expected {list(joint_names)}'
    missing = [name for name in joint_names if name not in names]
    if missing:
        return 'missing_joint', f'joints {missing} missing'
    order = np.array([names.index(name) for name in joint_names])
    order.flags.writeable = False   # shared by every message with these names
    return order


def joint_states_to_arrays(messages, joint_names, limits=None, kinds=None, now_ns=None,
                           max_future_s=MAX_FUTURE_S) -> tuple:
    """
    Convert ``sensor_msgs/JointState`` messages at once: (rows, stamps_ns, values, rejected).

    ``rows`` (M,) index the accepted messages, ``stamps_ns`` (M,) int and ``values`` (M, n) in
    ``joint_names`` order; ``rejected`` lists ``(index, MessageRejected)`` of the others.
    Names may come in any order; unknown, missing or duplicate names, a length mismatch,
    values that are not finite, values outside ``limits`` (n, 2) by the rule of
    :mod:`calib_ros.kinematics.limits` (``kinds`` name the joint types, for its units hint) and bad
    stamps (:func:`checked_stamp`) are rejected. The checks run on the whole batch, so a burst
    of messages costs little more than one.
    """
    joint_names = tuple(joint_names)
    if not messages:   # taken one message at a time, every other batch of a kind is empty
        return _empty_batch(len(joint_names))
    if len(messages) == 1:
        # The newest joint state of a pose: plain floats, a fifth of the batch's numpy calls;
        # a message that fails goes through the batch, which says why.
        accepted = _accepted_alone(messages[0], joint_names, limits, now_ns, max_future_s)
        if accepted is not None:
            return accepted
    rejected, rows, stamps, values = [], [], [], []
    for index, msg in enumerate(messages):
        names = tuple(msg.name)
        order = _joint_order(names, joint_names)
        if isinstance(order, tuple):
            rejected.append((index, MessageRejected(*order)))
            continue
        positions = np.asarray(msg.position, dtype=float)
        if len(positions) != len(names):
            rejected.append((index, MessageRejected(
                'length_mismatch', f'{len(names)} names but {len(positions)} positions')))
            continue
        rows.append(index)
        stamps.append(stamp_to_ns(msg.header.stamp))
        values.append(positions[order])
    values = np.array(values, dtype=float).reshape(-1, len(joint_names))
    stamps = np.array(stamps, dtype=np.int64)
    finite = np.isfinite(values)
    outside = None if limits is None else outside_limits(np.where(finite, values, 0.0), limits)
    bad_stamps = _bad_stamps(stamps, now_ns, max_future_s)
    if finite.all() and not bad_stamps.size and (outside is None or not outside.any()):
        return np.array(rows, dtype=int), stamps, values, rejected   # the usual batch
    problems = {}
    for row in np.flatnonzero(~np.all(finite, axis=1)):
        problems[row] = MessageRejected('not_finite', f'positions {values[row].tolist()} are '
                                                      'not all finite')
    if outside is not None:
        low, high = np.asarray(limits, dtype=float).T
        for row in np.flatnonzero(outside.any(axis=1)):
            i = int(np.flatnonzero(outside[row])[0])
            kind = kinds[i] if kinds else None
            problems.setdefault(row, MessageRejected('out_of_limits', limit_problem(
                joint_names[i], float(values[row, i]), kind, low[i], high[i])))
    return _kept(rows, stamps, values, problems, bad_stamps, rejected, now_ns, max_future_s)


def _accepted_alone(msg, joint_names, limits, now_ns, max_future_s) -> 'tuple | None':
    """Return the batch's answer for one message that passes every check; None if it fails."""
    order = _joint_order(tuple(msg.name), joint_names)
    if isinstance(order, tuple) or len(msg.position) != len(msg.name):
        return None
    stamp_ns = stamp_to_ns(msg.header.stamp)
    if _stamp_is_bad(stamp_ns, now_ns, max_future_s):
        return None
    values = np.asarray(msg.position, dtype=float)[order]
    if limits is None:
        accepted = all(map(math.isfinite, values.tolist()))
    else:
        bounds = _bounds_of(np.asarray(limits, dtype=float))
        # NaN compares false and infinities lie outside: no finite check apart. Limits of
        # another width go the batch's way, which refuses them.
        accepted = len(bounds) == len(values) and all(
            lowest <= value <= highest
            for value, (lowest, highest) in zip(values.tolist(), bounds))
    if not accepted:
        return None
    return np.zeros(1, dtype=int), np.array([stamp_ns], dtype=np.int64), values[np.newaxis], []


def _bounds_of(limits) -> tuple:
    """Return :func:`accepted_bounds` of ``limits`` as (lowest, highest) floats per joint."""
    return _bounds_cached(limits.tobytes(), limits.shape)


@functools.lru_cache(maxsize=16)
def _bounds_cached(limit_bytes: bytes, shape: tuple) -> tuple:
    lowest, highest = accepted_bounds(np.frombuffer(limit_bytes).reshape(shape))
    return tuple(zip(lowest.tolist(), highest.tolist()))


def _empty_batch(width) -> tuple:
    """Return what the batch converters return for no messages: no rows, stamps, values."""
    return np.zeros(0, dtype=int), np.zeros(0, dtype=np.int64), np.zeros((0, width)), []


def _stamp_is_bad(stamp_ns, now_ns, max_future_s) -> bool:
    """Return whether one stamp (ns) is unset or too far ahead: :func:`_bad_stamps` of one."""
    return stamp_ns == 0 or bool(now_ns and max_future_s and
                                 stamp_ns - now_ns > max_future_s * NS)


def _bad_stamps(stamps, now_ns, max_future_s) -> np.ndarray:
    """Return the rows of unset stamps and of stamps too far ahead of ``now_ns``."""
    bad = stamps == 0
    if now_ns and max_future_s:
        bad |= stamps - now_ns > max_future_s * NS
    return np.flatnonzero(bad)


def _stamp_rejection(stamp_ns, now_ns, max_future_s) -> MessageRejected:
    if stamp_ns == 0:
        return MessageRejected('stamp_zero', 'header.stamp is 0: the sender did not stamp it')
    return MessageRejected('stamp_in_future', f'stamp {stamp_ns / NS:.3f} s is '
                                              f'{(stamp_ns - now_ns) / NS:.1f} s ahead of '
                                              f'this clock (at most {max_future_s:g} s)')


def _kept(rows, stamps, values, problems, bad_stamps, rejected, now_ns, max_future_s) -> tuple:
    """
    Return (rows, stamps, values, rejected) of a batch without its rows that have problems.

    ``problems``: {row: MessageRejected} found so far; a bad stamp is a row's problem where
    it has no other. Each left out row joins ``rejected`` as (its row, why), in row order.
    """
    for row in bad_stamps:
        problems.setdefault(row, _stamp_rejection(int(stamps[row]), now_ns, max_future_s))
    keep = np.ones(len(rows), dtype=bool)
    for row, err in problems.items():
        keep[row] = False
        rejected.append((rows[row], err))
    rejected.sort(key=lambda item: item[0])
    return np.array(rows, dtype=int)[keep], stamps[keep], values[keep], rejected


def joint_state_to_array(msg, joint_names, limits=None, kinds=None, now_ns=None,
                         max_future_s=MAX_FUTURE_S) -> tuple:
    """Return (stamp_ns, positions in ``joint_names`` order) of one message, as above."""
    _, stamps, values, rejected = joint_states_to_arrays(
        [msg], joint_names, limits, kinds, now_ns, max_future_s)
    if rejected:
        raise rejected[0][1]
    return int(stamps[0]), values[0]


def array_to_joint_state(stamp_ns: int, positions, joint_names) -> JointState:
    """Build a ``sensor_msgs/JointState`` (positions in rad and m)."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.name = list(joint_names)
    msg.position = [float(v) for v in positions]
    return msg


def points_to_arrays(messages, frame_id: str, now_ns=None,
                     max_future_s=MAX_FUTURE_S) -> tuple:
    """
    Convert ``geometry_msgs/PointStamped`` messages at once: (rows, stamps_ns, points, rejected).

    As :func:`joint_states_to_arrays`. Rejected: another frame than ``frame_id``, values that
    are not finite or cannot be metres (beyond ``MAX_POSITION_M``: millimetres), bad stamps.
    """
    if not messages:
        return _empty_batch(3)
    rows, rejected, stamps, points = [], [], [], []
    for index, msg in enumerate(messages):
        if msg.header.frame_id != frame_id:
            rejected.append((index, MessageRejected(
                'wrong_frame', f'frame_id {msg.header.frame_id!r}, expected {frame_id!r}')))
            continue
        rows.append(index)
        stamps.append(stamp_to_ns(msg.header.stamp))
        points.append((msg.point.x, msg.point.y, msg.point.z))
    points = np.array(points, dtype=float).reshape(-1, 3)
    stamps = np.array(stamps, dtype=np.int64)
    finite = np.isfinite(points)
    too_far = np.max(np.abs(np.where(finite, points, 0.0)), axis=1, initial=0.0) > \
        MAX_POSITION_M
    bad_stamps = _bad_stamps(stamps, now_ns, max_future_s)
    if finite.all() and not too_far.any() and not bad_stamps.size:
        return np.array(rows, dtype=int), stamps, points, rejected   # the usual batch
    problems = {}
    for row in np.flatnonzero(~np.all(finite, axis=1)):
        problems[row] = MessageRejected('not_finite', f'point {points[row].tolist()} is not '
                                                      'finite')
    for row in np.flatnonzero(too_far):
        problems.setdefault(row, MessageRejected('not_metres', f'point {points[row].tolist()} '
                                                               f'is beyond {MAX_POSITION_M:g} '
                                                               'm: millimetres?'))
    return _kept(rows, stamps, points, problems, bad_stamps, rejected, now_ns, max_future_s)


def point_to_array(msg, frame_id: str, now_ns=None, max_future_s=MAX_FUTURE_S) -> tuple:
    """Return (stamp_ns, xyz in m) of one ``geometry_msgs/PointStamped``, as above."""
    _, stamps, points, rejected = points_to_arrays([msg], frame_id, now_ns, max_future_s)
    if rejected:
        raise rejected[0][1]
    return int(stamps[0]), points[0]


def array_to_point(stamp_ns: int, point, frame_id: str) -> PointStamped:
    """Build a ``geometry_msgs/PointStamped`` (m)."""
    msg = PointStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in point)
    return msg
