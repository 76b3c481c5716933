# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The picture of the graph, drawn from what the nodes declare: nodes, topics, services.

``python -m calib_ros.ros.tools.graph_picture`` builds the three nodes of a campaign on the twin
(``joint_state_node`` following the guidance, ``tracker_bridge``, ``calibrator``) in this
process, reads their publishers, subscriptions and services from rclpy, and prints the
Mermaid flowchart that the README shows; ``test_ros_sources`` compares the two, so the
picture cannot drift from the code.
"""

import sys
import tempfile

import rclpy
from rclpy.parameter import Parameter

#: What every rclpy node (and every managed node) has, whatever it does: left out of the
#: picture.
ROUTINE_TOPICS = {'parameter_events', 'rosout'}
ROUTINE_SERVICES = ('describe_parameters', 'get_parameters', 'get_parameter_types',
                    'list_parameters', 'set_parameters', 'set_parameters_atomically',
                    'get_type_description', 'get_state', 'change_state',
                    'get_available_states', 'get_available_transitions',
                    'get_transition_graph')


def _type_name(message_type) -> str:
    package = message_type.__module__.split('.')[0]
    return f'{package}/{message_type.__name__}'


def interfaces(rclpy_nodes) -> dict:
    """
    Return what ``rclpy_nodes`` (one executable's nodes) publish, subscribe to and serve.

    {'publishes': {topic: type}, 'subscribes': {topic: type}, 'serves': {service: type}},
    names relative to the root namespace, without what every node has.
    """
    found = {'publishes': {}, 'subscribes': {}, 'serves': {}}
    for node in rclpy_nodes:
        for publisher in node.publishers:
            found['publishes'][publisher.topic_name.lstrip('/')] = _type_name(publisher.msg_type)
        for subscription in node.subscriptions:
            found['subscribes'][subscription.topic_name.lstrip('/')] = \
                _type_name(subscription.msg_type)
        for service in node.services:
            name = service.srv_name.lstrip('/')
            if not name.endswith(ROUTINE_SERVICES):
                found['serves'][name] = _type_name(service.srv_type)
    for kind in ('publishes', 'subscribes'):
        for topic in ROUTINE_TOPICS:
            found[kind].pop(topic, None)
    return found


def mermaid(executables: dict) -> str:
    """Return the Mermaid flowchart of ``executables`` ({name: :func:`interfaces`})."""
    lines = ['flowchart LR']
    ids = {}

    def topic_id(topic):
        return ids.setdefault(topic, f't{len(ids)}')

    topics = {}
    for name, found in executables.items():
        lines.append(f'  {name}(["{name}"])')
        for kind in ('publishes', 'subscribes'):
            for topic, message in found[kind].items():
                topics[topic] = message
    for topic in sorted(topics):
        lines.append(f'  {topic_id(topic)}[/"{topic}<br/><small>{topics[topic]}</small>"/]')
    for name, found in executables.items():
        for topic in sorted(found['publishes']):
            lines.append(f'  {name} --> {topic_id(topic)}')
        for topic in sorted(found['subscribes']):
            lines.append(f'  {topic_id(topic)} --> {name}')
        for service in sorted(found['serves']):
            service_id = f's{len(ids)}'
            ids[service] = service_id
            lines.append(f'  {service_id}{{{{"{service}<br/><small>'
                         f'{found["serves"][service]}</small>"}}}} -.- {name}')
    return '\n'.join(lines) + '\n'


def campaign_graph() -> dict:
    """Build the campaign's three nodes here (rclpy initialized); return their interfaces."""
    from calib_ros.ros.nodes.calibrator import CalibratorNode
    from calib_ros.ros.nodes.joint_state_node import JointStateNode
    from calib_ros.ros.nodes.tracker_bridge import TrackerBridge
    calibrator = CalibratorNode(parameter_overrides=[
        Parameter('data_dir', value=tempfile.mkdtemp(prefix='calib_ros_graph_'))])
    joint_state_node = JointStateNode(parameter_overrides=[Parameter('plan', value='guided')])
    tracker_bridge = TrackerBridge()
    try:
        return {
            'joint_state_node': interfaces([joint_state_node]),
            'tracker_bridge': interfaces([tracker_bridge]),
            'calibrator': interfaces([node for node in (calibrator, calibrator.inbox_node,
                                                        *calibrator.companion_nodes)
                                      if node is not None]),
        }
    finally:
        calibrator.interrupt_work()
        for node in (calibrator, joint_state_node, tracker_bridge):
            node.destroy_node()


def main() -> int:
    """Print the README's graph picture (a Mermaid block)."""
    rclpy.init()
    try:
        print('```mermaid\n' + mermaid(campaign_graph()) + '```')
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
