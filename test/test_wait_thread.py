# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The input thread: it takes every message of its subscriptions, once, and stops when told."""

import time

from calib_ros.ros.wire import qos
from calib_ros.ros.wire.batching import MAX_BATCH, take_queued, WaitThread
from geometry_msgs.msg import PointStamped
import rclpy
from sensor_msgs.msg import JointState


def _inbox():
    """Return a node that no executor spins, with raw subscriptions to both inputs."""
    node = rclpy.create_node('wait_thread_inbox')
    subscriptions = [node.create_subscription(kind, topic, lambda data: None,
                                              qos.SENSOR_INPUT, raw=True)
                     for kind, topic in ((JointState, 'joint_states'),
                                         (PointStamped, 'tracker/points'))]
    return node, subscriptions


def test_every_message_sent_is_taken_once_and_stop_ends_the_thread(graph):
    node, subscriptions = _inbox()
    taken = {'joint_states': 0, 'tracker/points': 0}

    def on_wake():
        for name, subscription in zip(taken, subscriptions):
            taken[name] += len(take_queued(subscription, MAX_BATCH))
    thread = WaitThread(node, subscriptions, on_wake, 'test-inputs')
    try:
        joints = graph.helper.create_publisher(JointState, 'joint_states', qos.SENSOR_OUTPUT)
        points = graph.helper.create_publisher(PointStamped, 'tracker/points',
                                               qos.SENSOR_OUTPUT)
        assert graph.spin_until(lambda: joints.get_subscription_count() > 0 and
                                points.get_subscription_count() > 0, 20.0)
        sent = {'joint_states': 0, 'tracker/points': 0}
        for burst in range(20):
            for _ in range(burst):   # bursts of 0..19, and single messages
                joints.publish(JointState())
                sent['joint_states'] += 1
            points.publish(PointStamped())
            sent['tracker/points'] += 1
            graph.spin_until(lambda: False, 0.005)
        assert graph.spin_until(lambda: taken == sent, 30.0), (taken, sent)
        graph.spin_until(lambda: False, 0.2)
        assert taken == sent   # none taken twice
    finally:
        assert thread.stop()
        node.destroy_node()
    assert thread.error is None


def test_without_messages_the_callback_still_comes_every_wait_period(graph):
    """What the calibrator keeps back it checks at these calls when the inputs go quiet."""
    node, subscriptions = _inbox()
    calls = []
    thread = WaitThread(node, subscriptions, lambda: calls.append(time.monotonic()),
                        'test-inputs')
    try:
        assert graph.spin_until(lambda: len(calls) >= 6, 30.0)
    finally:
        assert thread.stop()
        node.destroy_node()
    assert min(b - a for a, b in zip(calls, calls[1:])) >= 0.9 * WaitThread.WAIT_NS / 1e9
    assert thread.error is None


def test_an_error_of_the_callback_ends_the_thread_and_is_kept_for_the_node(graph):
    node, subscriptions = _inbox()
    calls = []

    def on_wake():
        calls.append(take_queued(subscriptions[0], MAX_BATCH))
        if calls[-1]:
            raise ValueError('a bug in the callback')
    thread = WaitThread(node, subscriptions, on_wake, 'test-inputs')
    try:
        joints = graph.helper.create_publisher(JointState, 'joint_states', qos.SENSOR_OUTPUT)
        assert graph.spin_until(lambda: joints.get_subscription_count() > 0, 20.0)
        joints.publish(JointState())
        assert graph.spin_until(lambda: thread.error is not None, 30.0)
        assert isinstance(thread.error, ValueError)
        ended_after = len(calls)
        joints.publish(JointState())
        graph.spin_until(lambda: False, 0.3)
        assert len(calls) == ended_after   # the thread has ended
    finally:
        assert thread.stop()
        node.destroy_node()
