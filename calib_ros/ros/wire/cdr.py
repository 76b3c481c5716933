# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Reading the two input messages from, and writing the poses to, serialized (CDR) bytes.

Turning a ``sensor_msgs/JointState`` into an rclpy message object costs more than the rest of
the message's work, and at 1 kHz a noticeable share of a core (bench/README.md, Figures behind
design choices). The calibrator subscribes raw and reads
the fields it needs here in a few microseconds: the header stamp and frame, the joint names
(decoded once per distinct name block) and the positions, or a point. The views it returns
have the messages' field names, so :mod:`calib_ros.ros.wire.conversions` reads them as it reads
rclpy messages.

The layout is plain CDR (XCDR1, what rmw_fastrtps writes), either byte order, as the 4-byte
encapsulation header says; alignment counts from after that header. Anything else, or bytes
that end too soon, raises :class:`CdrError`, and the caller falls back to rclpy's own
deserializer for that message.

The calibrator's outputs go the other way, for the same reason: building a ``PoseStamped``
and having rclpy convert it costs 70 us, a :class:`PoseWriter`'s bytes 5 us, and a publisher
takes them as they are. It writes little-endian plain CDR, as rmw_fastrtps does.
"""

import struct

import numpy as np

#: Encapsulation kinds: plain CDR big- and little-endian (and their parameter-list forms).
_BYTE_ORDER = {0x00: '>', 0x01: '<', 0x02: '>', 0x03: '<'}


class CdrError(ValueError):
    """Bytes this reader does not take: another encapsulation, or a message cut short."""


class _Stamp:
    __slots__ = ('sec', 'nanosec')

    def __init__(self, sec, nanosec):
        self.sec, self.nanosec = sec, nanosec


class _Header:
    __slots__ = ('stamp', 'frame_id')

    def __init__(self, stamp, frame_id):
        self.stamp, self.frame_id = stamp, frame_id


class JointStateView:
    """The fields of a JointState that calib_ros reads: ``header``, ``name``, ``position``."""

    __slots__ = ('header', 'name', 'position')

    def __init__(self, header, name, position):
        self.header, self.name, self.position = header, name, position


class _Point:
    __slots__ = ('x', 'y', 'z')

    def __init__(self, x, y, z):
        self.x, self.y, self.z = x, y, z


class PointStampedView:
    """The fields of a PointStamped: ``header`` and ``point``."""

    __slots__ = ('header', 'point')

    def __init__(self, header, point):
        self.header, self.point = header, point


class _Reader:
    """A cursor over CDR bytes: aligned reads relative to the end of the encapsulation."""

    __slots__ = ('data', 'order', 'offset')

    def __init__(self, data):
        if len(data) < 4 or data[0] != 0 or data[1] not in _BYTE_ORDER:
            raise CdrError(f'not a plain CDR encapsulation: {bytes(data[:4]).hex()}')
        self.data, self.order, self.offset = data, _BYTE_ORDER[data[1]], 4

    def _align(self, size):
        self.offset += -(self.offset - 4) % size

    def unpack(self, code, size, count=1):
        self._align(size)
        end = self.offset + size * count
        if end > len(self.data):
            raise CdrError(f'message cut short: {len(self.data)} bytes, {end} needed')
        values = struct.unpack_from(f'{self.order}{count}{code}', self.data, self.offset)
        self.offset = end
        return values

    def string(self) -> str:
        (length,) = self.unpack('I', 4)
        end = self.offset + length
        if length < 1 or end > len(self.data):
            raise CdrError(f'bad string of length {length} at byte {self.offset}')
        text = bytes(self.data[self.offset:end - 1]).decode('utf-8', errors='replace')
        self.offset = end
        return text

    def header(self) -> _Header:
        sec, nanosec = self.unpack('i', 4), self.unpack('I', 4)
        return _Header(_Stamp(sec[0], nanosec[0]), self.string())

    def doubles(self) -> np.ndarray:
        (count,) = self.unpack('I', 4)
        if count == 0:
            return np.zeros(0)
        self._align(8)
        end = self.offset + 8 * count
        if end > len(self.data):
            raise CdrError(f'message cut short: {len(self.data)} bytes, {end} needed')
        values = np.frombuffer(self.data, dtype=f'{self.order}f8', count=count,
                               offset=self.offset)
        self.offset = end
        return values


class JointStateReader:
    """
    Reads serialized ``sensor_msgs/JointState`` messages into :class:`JointStateView`.

    A machine sends the same joint names in every message: the bytes of the last name block
    are kept, and a message that repeats them is not decoded again.
    """

    def __init__(self):
        self._names_at = None      # (offset, bytes of the name block, names)

    def read(self, data) -> JointStateView:
        """Return the view of one message's bytes; CdrError if they are not plain CDR."""
        reader = _Reader(data)
        header = reader.header()
        cached = self._names_at
        if cached is not None and cached[0] == reader.offset and \
                data[reader.offset:reader.offset + len(cached[1])] == cached[1]:
            reader.offset += len(cached[1])
            names = cached[2]
        else:
            start = reader.offset
            (count,) = reader.unpack('I', 4)
            names = tuple(reader.string() for _ in range(count))
            self._names_at = (start, bytes(data[start:reader.offset]), names)
        return JointStateView(header, names, reader.doubles())


def header_stamp_ns(data) -> int:
    """Return the header stamp (ns) of any serialized message whose first field is a Header."""
    reader = _Reader(data)
    sec, nanosec = reader.unpack('i', 4)[0], reader.unpack('I', 4)[0]
    return sec * 1_000_000_000 + nanosec


def stamp_into(data: bytearray, stamp_ns: int) -> None:
    """Write ``stamp_ns`` into the header stamp of serialized message ``data``, in place."""
    order = _Reader(data).order
    struct.pack_into(f'{order}iI', data, 4, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)


def read_point_stamped(data) -> PointStampedView:
    """Return the view of one serialized ``geometry_msgs/PointStamped``; CdrError if bad."""
    reader = _Reader(data)
    header = reader.header()
    return PointStampedView(header, _Point(*reader.unpack('d', 8, 3)))


#: The encapsulation header of little-endian plain CDR.
_LITTLE_ENDIAN = b'\x00\x01\x00\x00'


class PoseWriter:
    """
    Writes ``geometry_msgs/PoseStamped`` and ``PoseWithCovarianceStamped`` as CDR bytes.

    The frame is fixed per writer: its string and the padding after it, which puts the pose's
    doubles on 8 bytes, are encoded once.
    """

    def __init__(self, frame_id: str):
        text = frame_id.encode('utf-8') + b'\x00'
        frame = struct.pack('<I', len(text)) + text
        # After the 8 bytes of the stamp; alignment counts from the end of the encapsulation.
        self._frame = frame + bytes(-(8 + len(frame)) % 8)

    def _header(self, stamp_ns: int) -> bytes:
        stamp_ns = int(stamp_ns)
        return _LITTLE_ENDIAN + struct.pack('<iI', stamp_ns // 1_000_000_000,
                                            stamp_ns % 1_000_000_000) + self._frame

    def pose(self, stamp_ns: int, position, quaternion) -> bytes:
        """Return a PoseStamped: ``position`` (3,) m, ``quaternion`` (4,) x, y, z, w."""
        return self._header(stamp_ns) + np.concatenate(
            [position, quaternion]).astype('<f8', copy=False).tobytes()

    def pose_with_covariance(self, stamp_ns: int, position, quaternion, covariance) -> bytes:
        """Return a PoseWithCovarianceStamped; ``covariance`` (6, 6), row-major on the wire."""
        return self._header(stamp_ns) + np.concatenate(
            [position, quaternion, np.ravel(covariance)]).astype('<f8', copy=False).tobytes()
