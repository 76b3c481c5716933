# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
``python -m calib_ros record``: records live topics to a rosbag2 MCAP bag, without rosbag2.

For machines without ``ros2 bag``: subscribes to each topic as raw bytes (its type from the
graph), writes every message as received with its receive time under the topic's fully
qualified name (as ``ros2 bag record`` does: ``joint_states`` is recorded as
``/joint_states``), and stops on Ctrl-C or after ``--duration`` seconds. The bag reads back in
``ros2 bag`` and in ``bag_replay``.
"""

import time

from calib_ros.bags.rosbag2 import BagWriter, message_class
from calib_ros.errors import CalibRosError
from calib_ros.ros.framework.executable import stop_taking_signals
from calib_ros.ros.wire import qos
import rclpy


def record(out, topics, duration_s=None, discovery_timeout_s=10.0, stream=None) -> dict:
    """Record ``topics`` to ``out`` until Ctrl-C or ``duration_s``; return the counts."""
    rclpy.init()
    node = rclpy.create_node('calib_ros_recorder')
    counts = dict.fromkeys(topics, 0)
    try:
        types = {}
        deadline = time.monotonic() + discovery_timeout_s
        while len(types) < len(topics):
            found = dict(node.get_topic_names_and_types())
            for topic in topics:
                resolved = node.resolve_topic_name(topic)
                if resolved in found:
                    types[topic] = found[resolved][0]
            if time.monotonic() > deadline:
                missing = sorted(set(topics) - set(types))
                raise CalibRosError(f'record: no publisher of {missing} within '
                                    f'{discovery_timeout_s:g} s')
            rclpy.spin_once(node, timeout_sec=0.1)
        bag = BagWriter(out)
        for topic, msgtype in types.items():
            resolved = node.resolve_topic_name(topic)
            bag.add_topic(resolved, msgtype)

            def write(data, topic=topic, resolved=resolved):
                bag.write(resolved, node.get_clock().now().nanoseconds, data)
                counts[topic] += 1
            node.create_subscription(message_class(msgtype), resolved, write, qos.SENSOR_INPUT,
                                     raw=True)
        if stream:
            print(f'recording {sorted(types)} to {out}' + (
                f' for {duration_s:g} s' if duration_s else ' until Ctrl-C'), file=stream)
        end = None if duration_s is None else time.monotonic() + duration_s
        try:
            while end is None or time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
        except KeyboardInterrupt:
            pass
        finally:
            bag.close()
    finally:
        stop_taking_signals()
        node.destroy_node()
        rclpy.try_shutdown()
    return counts
