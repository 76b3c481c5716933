# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Launch the calibration graph: joint_state_node, tracker_bridge and calibrator.

    ros2 launch calib_ros calibration.launch.py [params_file:=/path/to/calibration.yaml]

Every node reads its parameters from ``params_file`` (default: the package's
``config/calibration.yaml``: the digital twin in real time). The nodes come up through their
managed lifecycle, one after the other: the calibrator is configured and activated first,
then tracker_bridge, then joint_state_node (:mod:`calib_ros.ros.tools.launch_actions`);
``ros2 lifecycle`` takes them through their transitions from there. Every process loads calib_ros's
localhost discovery profile (``config/fastdds_localhost.xml``) unless ``localhost_only:=false``
(a graph that spans hosts).
"""

from calib_ros.ros.tools.launch_actions import localhost_discovery, managed_nodes
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    params_file = LaunchConfiguration('params_file')
    default_params = PathJoinSubstitution(
        [FindPackageShare('calib_ros'), 'config', 'calibration.yaml'])
    nodes = managed_nodes([(name, [params_file])
                           for name in ('calibrator', 'tracker_bridge', 'joint_state_node')],
                          output='screen')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='Parameter file of the three nodes.'),
        *localhost_discovery(),
        *nodes,
    ])
