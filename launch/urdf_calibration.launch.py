# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Launch the calibration graph for an arm described by a URDF (or xacro) file.

    ros2 launch calib_ros urdf_calibration.launch.py urdf:=/path/to/arm.urdf.xacro
        base_link:=base_link tip_link:=tool0 [method:=adjoint-ridge] [source:=twin]

The file goes through xacro, and its text reaches every node as the parameter
``robot_description``, as robot_state_publisher takes it, so the nodes know the arm's joint
names, types and limits. ``source:=twin`` (the default) runs the arm's digital twin in real
time; on the machine, set the sources and their parameters in a parameter file of your own.
The nodes come up through their managed lifecycle, the calibrator first
(:mod:`calib_ros.ros.tools.launch_actions`). Every process loads calib_ros's localhost discovery
profile unless ``localhost_only:=false``.
"""

from calib_ros.ros.tools.launch_actions import localhost_discovery, managed_nodes
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import Command, LaunchConfiguration
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    robot = {'robot_description': ParameterValue(
                 Command(['xacro ', LaunchConfiguration('urdf')]), value_type=str),
             'base_link': LaunchConfiguration('base_link'),
             'tip_link': LaunchConfiguration('tip_link')}
    source = LaunchConfiguration('source')
    return LaunchDescription([
        DeclareLaunchArgument('urdf', description='URDF or xacro file of the arm.'),
        DeclareLaunchArgument('base_link', default_value='',
                              description='First link of the chain (empty: the root).'),
        DeclareLaunchArgument('tip_link', default_value='',
                              description='Measured link (empty: the only leaf).'),
        DeclareLaunchArgument('method', default_value='adjoint-ridge',
                              description="The calibrator's method (one for a serial arm)."),
        DeclareLaunchArgument('source', default_value='twin',
                              description='Source of joint states and tracker points.'),
        DeclareLaunchArgument('data_dir', default_value='',
                              description="The calibrator's data_dir (empty: its default)."),
        *localhost_discovery(),
        *managed_nodes([
            ('calibrator', [robot, {'method': LaunchConfiguration('method'),
                                    'data_dir': LaunchConfiguration('data_dir')}]),
            ('tracker_bridge', [robot, {'source': source, 'wait_for_subscribers': 1}]),
            ('joint_state_node', [robot, {'source': source, 'wait_for_subscribers': 2,
                                          'after_plan': 'hold'}]),
        ], output='screen'),
    ])
