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
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient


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

    def set_parameters(self, node_name, **values):
        """Set parameters of another process's node, as ``ros2 param set`` does; assert each."""
        client = AsyncParameterClient(self.helper, node_name)
        assert client.wait_for_services(timeout_sec=DISCOVERY_S), f'{node_name}: no services'
        future = client.set_parameters([Parameter(name, value=value)
                                        for name, value in values.items()])
        assert self.spin_until(future.done, 30.0), f'{node_name}: set_parameters unanswered'
        for name, result in zip(values, future.result().results):
            assert result.successful, (name, result.reason)

    def close(self):
        """Destroy every node and the executor."""
        for node in self.nodes:
            node.destroy_node()
        self.helper.destroy_node()
        self.executor.shutdown()


class CalibratorWatch:
    """The calibrator's diagnostics and the plan's progress, as a test's helper node sees them."""

    def __init__(self, graph):
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import String
        from calib_ros.ros import qos
        self.diagnostics, self.progress = [], []
        graph.helper.create_subscription(DiagnosticArray, 'diagnostics',
                                         self.diagnostics.append, qos.DIAGNOSTICS)
        graph.helper.create_subscription(String, 'joint_state_node/progress',
                                         self.progress.append, qos.LATCHED)

    def values(self) -> dict:
        """Return the newest diagnostics' key-value pairs (empty before any)."""
        if not self.diagnostics:
            return {}
        return {kv.key: kv.value for kv in self.diagnostics[-1].status[0].values}

    def stored(self) -> int:
        """Return the samples stored, as the newest diagnostics say."""
        return int(self.values().get('samples_stored', 0))

    def plan_done(self) -> bool:
        """Return whether joint_state_node has said its plan is done."""
        import json
        return bool(self.progress) and json.loads(self.progress[-1].data)['done']
