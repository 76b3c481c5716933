# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""calib_ros's own CDR bytes against the serializers of others: rclpy's and rosbags'."""

from calib_ros.ros.wire.cdr import JointStateReader, PoseWriter, read_point_stamped
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import get_typestore, Stores

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
#: Frame ids of every length modulo 8 (the padding before the pose differs), and not ASCII.
FRAMES = ['', 'a', 'ab', 'abc', 'base', 'base_', 'tracker', 'base_link', 'fårö_mast_end',
          'world/roof_bolter/boom']


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _pose_of(msg) -> tuple:
    pose = msg.pose
    return ([pose.position.x, pose.position.y, pose.position.z],
            [pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w])


@pytest.mark.parametrize('frame_id', FRAMES)
def test_written_poses_read_back_with_rclpy_and_rosbags(frame_id):
    rng = np.random.default_rng(len(frame_id))
    writer = PoseWriter(frame_id)
    for _ in range(20):
        stamp_ns = int(rng.integers(0, 2 ** 31 * 1_000_000_000))
        position, quaternion = rng.normal(size=3) * 10.0, rng.normal(size=4)
        covariance = rng.normal(size=(6, 6))
        data = writer.pose(stamp_ns, position, quaternion)
        covariance_data = writer.pose_with_covariance(stamp_ns, position, quaternion,
                                                      covariance)
        for kind, msg in (('rclpy', deserialize_message(data, PoseStamped)),
                          ('rosbags', TYPESTORE.deserialize_cdr(
                              data, 'geometry_msgs/msg/PoseStamped'))):
            assert msg.header.frame_id == frame_id, kind
            assert _stamp_ns(msg) == stamp_ns, kind
            assert _pose_of(msg) == (position.tolist(), quaternion.tolist()), kind
        msg = deserialize_message(covariance_data, PoseWithCovarianceStamped)
        assert (msg.header.frame_id, _stamp_ns(msg)) == (frame_id, stamp_ns)
        assert _pose_of(msg.pose) == (position.tolist(), quaternion.tolist())
        assert np.array_equal(np.reshape(msg.pose.covariance, (6, 6)), covariance)
        # As long as rclpy's own bytes: no field left out or padded otherwise.
        assert len(data) == len(serialize_message(deserialize_message(data, PoseStamped)))
        assert len(covariance_data) == len(serialize_message(msg))


@pytest.mark.parametrize('little_endian', [True, False])
def test_inputs_serialized_by_rosbags_read_as_rosbags_wrote_them(little_endian):
    """Either byte order, the joint names cached or changing between messages."""
    JointState = TYPESTORE.types['sensor_msgs/msg/JointState']
    PointStamped = TYPESTORE.types['geometry_msgs/msg/PointStamped']
    Header, Time = TYPESTORE.types['std_msgs/msg/Header'], TYPESTORE.types[
        'builtin_interfaces/msg/Time']
    Point = TYPESTORE.types['geometry_msgs/msg/Point']
    rng = np.random.default_rng(3)
    reader = JointStateReader()
    for i in range(30):
        names = ['swing', 'lift', 'boom'][:1 + i % 3] if i % 7 else ['a' * (i % 5 + 1)]
        header = Header(stamp=Time(sec=i, nanosec=1000 * i), frame_id=FRAMES[i % len(FRAMES)])
        positions = rng.normal(size=len(names))
        data = TYPESTORE.serialize_cdr(
            JointState(header=header, name=names, position=positions,
                       velocity=np.zeros(0), effort=np.zeros(len(names))),
            'sensor_msgs/msg/JointState', little_endian=little_endian)
        view = reader.read(data)
        assert (view.header.stamp.sec, view.header.stamp.nanosec) == (i, 1000 * i)
        assert view.header.frame_id == header.frame_id
        assert list(view.name) == names and np.array_equal(view.position, positions)
        point = rng.normal(size=3)
        view = read_point_stamped(TYPESTORE.serialize_cdr(
            PointStamped(header=header, point=Point(x=point[0], y=point[1], z=point[2])),
            'geometry_msgs/msg/PointStamped', little_endian=little_endian))
        assert view.header.frame_id == header.frame_id
        assert [view.point.x, view.point.y, view.point.z] == point.tolist()
