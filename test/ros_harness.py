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

"""Helpers of the ROS tests: an rclpy context, and spinning until a condition holds."""

import time

from calib_ros.ros.executable import companions
import rclpy
from rclpy.executors import SingleThreadedExecutor


#: How long a test waits for a node of another process to be discovered.
DISCOVERY_S = 60.0


class Graph:
    """Nodes under test and a helper node in one executor, spun until conditions hold."""

    def __init__(self):
        self.executor = SingleThreadedExecutor()
        self.helper = rclpy.create_node('test_helper')
        self.executor.add_node(self.helper)
        self.nodes = []

    def add(self, node):
        """Add ``node`` (and its companion nodes) to the executor; return it."""
        for each in (node, *companions(node)):
            self.executor.add_node(each)
        self.nodes.append(node)
        return node

    def remove(self, node):
        """Stop and destroy ``node`` (and its companion nodes), as a process exit would."""
        self.nodes.remove(node)
        for each in (node, *companions(node)):
            self.executor.remove_node(each)
        node.destroy_node()

    def spin_until(self, condition, timeout_s=30.0):
        """Spin until ``condition()`` is true; return whether it became true in time."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.02)
        return True

    def call(self, client, request, timeout_s=60.0):
        """
        Call a service and return its response (None on time-out).

        The waits are generous: they end as soon as the service answers, and a slow, busy
        machine only makes them longer.
        """
        assert client.wait_for_service(timeout_sec=DISCOVERY_S), \
            f'{client.srv_name} not available within {DISCOVERY_S:g} s'
        future = client.call_async(request)
        self.spin_until(future.done, timeout_s)
        return future.result()

    def close(self):
        """Destroy every node and the executor."""
        for node in self.nodes:
            node.destroy_node()
        self.helper.destroy_node()
        self.executor.shutdown()
