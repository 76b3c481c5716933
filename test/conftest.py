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

"""Test configuration shared by the whole suite."""

import os
import random

from calib_ros.ros.discovery import localhost_environment
import pytest

# scikit-learn's estimator checks include an array-API check that needs SciPy's array API
# mode, which must be switched on before SciPy is first imported.
os.environ.setdefault('SCIPY_ARRAY_API', '1')

# ROS tests talk over Fast DDS on this machine only, in a domain of their own, so that two
# suites (or a demo) running at once do not hear each other. Child processes inherit both.
# Every process of a test (and the nodes it starts) loads calib_ros's localhost discovery
# profile: fast, reliable discovery on one busy host.
localhost_environment()
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))


@pytest.fixture
def graph():
    """Return an rclpy context's :class:`ros_harness.Graph`, shut down after the test."""
    import rclpy
    from ros_harness import Graph
    rclpy.init()
    graph = Graph()
    yield graph
    graph.close()
    rclpy.shutdown()
