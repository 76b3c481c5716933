# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The launch files' actions: calib_ros's managed nodes brought up through their lifecycle.

Each node starts with ``autostart`` false and is configured, then activated, by launch_ros's
``ChangeState`` events; the next node is configured once the one before it is active. The
calibrator comes first, so it listens before the sources publish: nothing they send is
missed, whichever process starts fastest. A node whose configure fails stays unconfigured,
the reason in its log, and the nodes after it wait for it (``ros2 lifecycle set`` retries).
:func:`localhost_discovery` gives the processes calib_ros's localhost discovery profile.
"""

from launch.actions import (
    DeclareLaunchArgument, EmitEvent, RegisterEventHandler, SetEnvironmentVariable)
from launch.conditions import IfCondition
from launch.events import matches_action
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import LifecycleNode
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from launch_ros.substitutions import FindPackageShare
from lifecycle_msgs.msg import Transition


def managed_nodes(nodes, **node_options) -> list:
    """
    Return the launch entities that run ``nodes`` and bring them up, one after the other.

    ``nodes`` are (executable, parameters) pairs, in the order of the bring-up; each node is
    named as its executable. ``node_options`` go to every ``LifecycleNode`` (``output`` ...).
    """
    actions = [LifecycleNode(package='calib_ros', executable=name, name=name, namespace='',
                             parameters=[*parameters, {'autostart': False}], **node_options)
               for name, parameters in nodes]
    entities = list(actions)
    # Once each: the bring-up is the launch's, and what ros2 lifecycle does later is not
    # followed (a reactivated calibrator must not configure the next node again).
    for action, following in zip(actions, [*actions[1:], None]):
        entities.append(RegisterEventHandler(OnStateTransition(
            target_lifecycle_node=action, start_state='configuring', goal_state='inactive',
            entities=[_transition(action, Transition.TRANSITION_ACTIVATE)], handle_once=True)))
        if following is not None:
            entities.append(RegisterEventHandler(OnStateTransition(
                target_lifecycle_node=action, start_state='activating', goal_state='active',
                entities=[_transition(following, Transition.TRANSITION_CONFIGURE)],
                handle_once=True)))
    entities.append(_transition(actions[0], Transition.TRANSITION_CONFIGURE))
    return entities


def _transition(action, transition_id):
    return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(action),
                                       transition_id=transition_id))


def localhost_discovery() -> list:
    """
    Return the argument ``localhost_only`` (default true) and the profile it loads.

    With it, every process of the launch loads ``config/fastdds_localhost.xml``; false is for
    a graph that spans hosts.
    """
    return [
        DeclareLaunchArgument('localhost_only', default_value='true',
                              description="Load calib_ros's localhost discovery profile."),
        SetEnvironmentVariable(
            'FASTRTPS_DEFAULT_PROFILES_FILE',
            PathJoinSubstitution([FindPackageShare('calib_ros'), 'config',
                                  'fastdds_localhost.xml']),
            condition=IfCondition(LaunchConfiguration('localhost_only')))]
