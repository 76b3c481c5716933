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
Taking messages in batches: what has queued on a subscription, read from its raw bytes.

rclpy's executor wakes up, builds its wait set and calls back once per message; at 1 kHz that
alone costs as much as the rest of a message's work, and building each message as a Python
object (85 us for a JointState) more. A node that must keep up subscribes raw, and each
callback takes whatever else has queued (:func:`take_queued`) and reads the lot
(:func:`read_views`) with :mod:`calib_ros.ros.cdr`.
"""

from calib_ros.ros.cdr import CdrError
from rclpy.serialization import deserialize_message

#: Most messages taken from one subscription per callback: a burst is drained, but the other
#: callbacks (services, timers) still get their turn within a few milliseconds.
MAX_BATCH = 500


def read_views(raw_messages, read, message_type) -> tuple:
    """
    Return (views, undecodable) of serialized messages: read by ``read``, else by rclpy.

    ``undecodable`` counts the messages neither could read (bytes corrupted on the way, or
    another message type under the topic's name): they are left out.
    """
    views, undecodable = [], 0
    for data in raw_messages:
        try:
            views.append(read(data))
        except CdrError:
            try:
                views.append(deserialize_message(data, message_type))
            except RuntimeError:   # rclpy's RMWError: Fast CDR could not read it either
                undecodable += 1
    return views, undecodable


def take_queued(subscription, limit) -> list:
    """
    Return up to ``limit`` messages already queued on ``subscription``, without waiting.

    The same take the executor makes for one message (rclpy's Subscription handle), repeated:
    when the executor later finds the queue empty it skips the callback.
    """
    taken = []
    with subscription.handle:
        while len(taken) < limit:
            info = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            if info is None:
                break
            taken.append(info[0])
    return taken
