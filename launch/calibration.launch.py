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
Launch the calibration graph: joint_state_node, tracker_bridge and calibrator.

    ros2 launch calib_ros calibration.launch.py [params_file:=/path/to/calibration.yaml]

Every node reads its parameters from ``params_file`` (default: the package's
``config/calibration.yaml``: the digital twin in real time).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory('calib_ros'), 'config',
                                  'calibration.yaml')
    params_file = LaunchConfiguration('params_file')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='Parameter file of the three nodes.'),
        Node(package='calib_ros', executable='joint_state_node', name='joint_state_node',
             parameters=[params_file], output='screen'),
        Node(package='calib_ros', executable='tracker_bridge', name='tracker_bridge',
             parameters=[params_file], output='screen'),
        Node(package='calib_ros', executable='calibrator', name='calibrator',
             parameters=[params_file], output='screen'),
    ])
