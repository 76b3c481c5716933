# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The sources in-process: joint_state_node (twin, csv, can) and tracker_bridge (twin, tcp)."""

import json
from pathlib import Path
import re
import socket
import threading

from calib_ros.cli.common import method_settings_of
from calib_ros.cli.parser import build_parser
from calib_ros.kinematics.registration import RigidTransform
from calib_ros.kinematics.roof_bolter import JOINT_NAMES
from calib_ros.methods.registry import method_names
from calib_ros.methods.settings import settings_table
from calib_ros.ros.nodes.calibrator import CalibratorNode
from calib_ros.ros.nodes.joint_state_node import JointStateNode
from calib_ros.ros.nodes.tracker_bridge import parse_tracker_line, TrackerBridge
from calib_ros.ros.tools.graph_picture import campaign_graph, mermaid
from calib_ros.ros.wire import qos
from calib_ros.ros.wire.conversions import (
    array_to_joint_state, joint_state_to_array, MessageRejected, point_to_array, stamp_to_ns)
from calib_ros.sim.twin import RoofBolterTwin
import can
from geometry_msgs.msg import PointStamped
import numpy as np
from numpy.testing import assert_allclose
import pytest
from rclpy.parameter import Parameter
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from test_method_settings import applicable, cli_arguments, other_value
import yaml

ROOT = Path(__file__).resolve().parents[1]
NS = 10**9


def _params(**values):
    return [Parameter(name, value=value) for name, value in values.items()]


def _record(graph, msg_type, topic, profile=qos.SENSOR_INPUT):
    received = []
    graph.helper.create_subscription(msg_type, topic, received.append, profile)
    return received


def test_twin_source_runs_the_plan_at_its_rate(graph):
    joints = _record(graph, JointState, 'joint_states')
    progress = _record(graph, String, 'joint_state_node/progress', qos.LATCHED)
    node = graph.add(JointStateNode(parameter_overrides=_params(
        n_poses=3, repeats=2, rate_hz=10.0, real_time_factor=200.0, wait_for_subscribers=1)))
    assert graph.spin_until(lambda: progress and json.loads(progress[-1].data)['done'], 20.0)
    # 6 visits x 4 s of machine time at 10 Hz; the stamps advance in machine time. At 2 kHz
    # the twin publishes 20 readings a wake (MAX_READINGS_PER_WAKE); this executor takes
    # them one at a time, and may take the progress that says done before the last of them.
    assert graph.spin_until(lambda: len(joints) >= 240, 10.0), len(joints)
    graph.spin_until(lambda: False, 0.5)   # and no reading after the plan's end
    assert len(joints) == 240
    stamps = np.array([stamp_to_ns(m.header.stamp) for m in joints])
    assert_allclose(np.diff(stamps), 0.1 * NS, atol=1)
    assert list(joints[0].name) == list(JOINT_NAMES)
    assert json.loads(progress[-1].data) == {'visit': 6, 'n_visits': 6, 'phase': 'done',
                                             'done': True, 'after_plan': 'stop'}
    readings = np.array([joint_state_to_array(m, JOINT_NAMES)[1] for m in joints])
    twin = RoofBolterTwin()
    # Every dwell ends at the reading of its target.
    assert_allclose(readings[39], twin.read_sensors(node._runner.targets[0]), atol=1e-4)


def test_csv_source_publishes_every_row(graph, tmp_path):
    path = tmp_path / 'joints.csv'
    rows = ['stamp,' + ','.join(JOINT_NAMES) + ',x,y,z']
    rows += [f'{0.1 * i},{0.01 * i},0,0.5,0,0,0,3.7,0,1.5' for i in range(20)]
    path.write_text('\n'.join(rows) + '\n', encoding='utf-8')
    joints = _record(graph, JointState, 'joint_states')
    graph.add(JointStateNode(parameter_overrides=_params(
        source='csv', csv_path=str(path), real_time_factor=10.0)))
    assert graph.spin_until(lambda: len(joints) == 20, 10.0)
    values = np.array([joint_state_to_array(m, JOINT_NAMES)[1] for m in joints])
    assert_allclose(values[:, 0], 0.01 * np.arange(20))


def test_can_source_decodes_a_virtual_bus(graph, tmp_path):
    channel = f'calib_ros_test_{id(graph)}'
    spec = {'joints': {name: {'id': 0x180 + i, 'start_byte': 0, 'length': 2, 'signed': True,
                              'scale': 1e-4} for i, name in enumerate(JOINT_NAMES)}}
    spec['joints']['boom_extension'].update(signed=False, scale=1e-5, length=4)
    (tmp_path / 'map.yaml').write_text(yaml.safe_dump(spec), encoding='utf-8')
    joints = _record(graph, JointState, 'joint_states')
    graph.add(JointStateNode(parameter_overrides=_params(
        source='can', can_interface='virtual', can_channel=channel,
        can_map=str(tmp_path / 'map.yaml'), rate_hz=50.0)))
    expected = np.array([0.1234, -0.2, 0.75, 0.05, -0.3, 0.01])
    with can.Bus(interface='virtual', channel=channel) as bus:
        def send_all():
            for i, (name, value) in enumerate(zip(JOINT_NAMES, expected)):
                if name == 'boom_extension':
                    data = int(round(value / 1e-5)).to_bytes(4, 'little', signed=False)
                else:
                    data = int(round(value / 1e-4)).to_bytes(2, 'little', signed=True)
                bus.send(can.Message(arbitration_id=0x180 + i, data=data,
                                     is_extended_id=False))
        # Nothing is published until every joint has a fresh reading.
        graph.spin_until(lambda: False, 0.3)
        assert joints == []
        assert graph.spin_until(lambda: send_all() or len(joints) >= 3, 5.0)
    assert_allclose(joint_state_to_array(joints[-1], JOINT_NAMES)[1], expected, atol=1e-9)


def test_tracker_twin_source_measures_in_the_base_frame(graph):
    rotation = Rotation.from_euler('z', 0.4)
    transform = RigidTransform(rotation.as_matrix(), np.array([-5.0, 2.0, 0.1]))
    points = _record(graph, PointStamped, 'tracker/points')
    graph.add(TrackerBridge(parameter_overrides=_params(
        tracker_to_base_translation=list(transform.translation),
        tracker_to_base_rotation=list(rotation.as_quat()), rate_hz=20.0)))
    publisher = graph.helper.create_publisher(JointState, 'joint_states', qos.SENSOR_OUTPUT)
    assert graph.spin_until(lambda: publisher.get_subscription_count() > 0)
    twin = RoofBolterTwin()
    readings = twin.acquire().readings[:10]
    for i, reading in enumerate(readings):
        for k in range(3):   # 3 joint states 0.03 s apart: points at 0 and 0.06 s
            publisher.publish(array_to_joint_state((i + 1) * NS + k * NS * 3 // 100, reading,
                                                   JOINT_NAMES))
    assert graph.spin_until(lambda: len(points) == 20, 5.0), len(points)
    measured = np.array([point_to_array(m, 'base_link')[1] for m in points])
    truth = np.repeat(twin.expected_from_readings(readings), 2, axis=0)
    # Backlash and 0.05 mm tracker noise: within a few mm of the truth.
    assert np.max(np.linalg.norm(measured - truth, axis=1)) < 6e-3


class _LineServer:
    """A tracker application on loopback: streams lines to whoever connects."""

    def __init__(self, port=0):
        self.socket = socket.create_server(('127.0.0.1', port))
        self.port = self.socket.getsockname()[1]
        self.clients = []
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while True:
            try:
                client, _ = self.socket.accept()
            except OSError:
                return
            self.clients.append(client)

    def send(self, text):
        for client in self.clients:
            client.sendall(text.encode('utf-8'))

    def close(self):
        for client in self.clients:
            client.close()
        # shutdown() wakes the accept() blocked in the other thread, so the port is free.
        self.socket.shutdown(socket.SHUT_RDWR)
        self.socket.close()


def test_tcp_source_streams_and_survives_a_server_restart(graph):
    server = _LineServer()
    points = _record(graph, PointStamped, 'tracker/points')
    bridge = graph.add(TrackerBridge(parameter_overrides=_params(
        source='tcp', tcp_port=server.port, units='mm', line_format='txyz', reconnect_s=0.1,
        tracker_to_base_translation=[1.0, 0.0, 0.0])))
    assert graph.spin_until(lambda: server.clients, 5.0)
    assert graph.spin_until(lambda: graph.helper.count_publishers('tracker/points') > 0)
    server.send('10.5,3700.0,-100.0,1500.0\nnot a point\n\n10.6 3701 -100 1500\n')
    assert graph.spin_until(lambda: len(points) == 2, 5.0)
    stamp, first = point_to_array(points[0], 'base_link')
    assert stamp == int(10.5 * NS)
    assert_allclose(first, [4.7, -0.1, 1.5])
    assert bridge.counts['bad_line'] == 1
    port = server.port
    server.close()
    restarted = _LineServer(port)
    assert graph.spin_until(lambda: restarted.clients, 10.0)
    restarted.send('11.0,3702,-100,1500\n')
    assert graph.spin_until(lambda: len(points) == 3, 5.0)
    assert bridge.counts['tcp_connects'] == 2
    restarted.close()


def test_tracker_csv_source_replays_a_file_in_millimetres(graph, tmp_path):
    path = tmp_path / 'points.csv'
    rows = ['stamp,x,y,z'] + [f'{0.05 * i},{3700 + i},-100,1500' for i in range(10)]
    path.write_text('\n'.join(rows) + '\n', encoding='utf-8')
    points = _record(graph, PointStamped, 'tracker/points')
    graph.add(TrackerBridge(parameter_overrides=_params(
        source='csv', csv_path=str(path), units='mm', real_time_factor=5.0,
        tracker_to_base_translation=[0.0, 0.0, -1.0])))
    assert graph.spin_until(lambda: len(points) == 10, 10.0)
    xyz = np.array([point_to_array(m, 'base_link')[1] for m in points])
    assert_allclose(xyz[:, 0], 3.7 + 0.001 * np.arange(10))
    assert_allclose(xyz[:, 2], 0.5)
    stamps = np.array([stamp_to_ns(m.header.stamp) for m in points])
    assert_allclose(np.diff(stamps), 0.05 * NS, atol=1)


@pytest.mark.parametrize('line, fmt, expected', [
    ('1,2,3', 'xyz', (None, [1, 2, 3])),
    ('  4.5 1 2 3 ', 'txyz', (4.5, [1, 2, 3])),
])
def test_tracker_lines_parse(line, fmt, expected):
    stamp, point = parse_tracker_line(line, fmt, 1.0)
    assert stamp == expected[0]
    assert_allclose(point, expected[1])


@pytest.mark.parametrize('line, message', [('1,2', 'expected 3 fields'),
                                           ('1,nan,3', 'not finite'),
                                           ('a,b,c', 'could not convert')])
def test_bad_tracker_lines_are_refused(line, message):
    with pytest.raises(ValueError, match=message):
        parse_tracker_line(line, 'xyz', 1.0)


def _declared(node):
    return {name for name in node._parameters
            if name not in ('use_sim_time', 'start_type_description_service')}


def test_config_file_and_docs_name_only_real_parameters(graph, tmp_path):
    config = yaml.safe_load((ROOT / 'config' / 'calibration.yaml').read_text(encoding='utf-8'))
    docs = (ROOT / 'msg_docs' / 'nodes.md').read_text(encoding='utf-8')
    nodes = {'calibrator': CalibratorNode(parameter_overrides=_params(
                 data_dir=str(tmp_path))),
             'joint_state_node': JointStateNode(),
             'tracker_bridge': TrackerBridge()}
    for name, node in nodes.items():
        graph.add(node)
        declared = _declared(node)
        configured = set(config[name]['ros__parameters'])
        assert configured <= declared, (name, configured - declared)
        undocumented = [p for p in declared if f'`{p}`' not in docs]
        assert not undocumented, (name, undocumented)
        # And each documented value list holds every value the descriptor allows.
        section = docs.split(f'## `{name}`')[1].split('\n## ')[0]
        for parameter in declared:
            choices = re.search(r'One of: (.*)\.$', node.describe_parameter(parameter).description)
            if choices:
                row = next(line for line in section.splitlines()
                           if line.startswith(f'| `{parameter}` |'))
                missing = [c for c in choices.group(1).split(', ') if c not in row.split('|')[4]]
                assert not missing, (name, parameter, missing)


def test_the_rviz_config_shows_what_the_calibrator_publishes_as_it_publishes_it(
        graph, tmp_path):
    config = yaml.safe_load((ROOT / 'config' / 'calibration.rviz').read_text(encoding='utf-8'))
    node = graph.add(CalibratorNode(parameter_overrides=_params(data_dir=str(tmp_path))))
    manager = config['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == node.get_parameter('frame_id').value
    displays = [d for d in manager['Displays'] if 'Topic' in d]
    assert {d['Class'] for d in displays} == {'rviz_default_plugins/MarkerArray',
                                              'rviz_default_plugins/Pose'}
    durability = {'Transient Local': 'TRANSIENT_LOCAL', 'Volatile': 'VOLATILE'}
    for display in displays:
        topic = display['Topic']
        published = node.get_publishers_info_by_topic(topic['Value'])
        assert published, f'nothing publishes {topic["Value"]}'
        profile = published[0].qos_profile
        assert profile.durability.name == durability[topic['Durability Policy']], topic
        assert profile.reliability.name == topic['Reliability Policy'].upper(), topic
    markers = next(d for d in displays if d['Class'].endswith('MarkerArray'))
    assert set(markers['Namespaces']) == {'measured', 'predicted', 'residuals', 'checks'}


@pytest.mark.parametrize('joint, value, hint', [
    ('boom_extension', 800.0, 'looks like millimetres, expected metres'),
    ('boom_swing', 20.0, 'looks like degrees, expected radians'),
    ('boom_swing', 700.0, None),
])
def test_readings_outside_the_joint_limits_are_rejected_with_a_unit_hint(joint, value, hint):
    from calib_ros.kinematics.roof_bolter import JOINT_LIMITS, JOINT_TYPES
    positions = np.zeros(6)
    positions[JOINT_NAMES.index(joint)] = value
    msg = array_to_joint_state(NS, positions, JOINT_NAMES)
    with pytest.raises(MessageRejected, match=f'{joint} = {value:g} is outside') as caught:
        joint_state_to_array(msg, JOINT_NAMES, JOINT_LIMITS, JOINT_TYPES)
    assert caught.value.reason == 'out_of_limits'
    if hint is None:
        assert 'looks like' not in str(caught.value)
    else:
        assert str(caught.value).endswith(hint)
    # Within the limits' 2 % margin a reading passes: sensors overshoot a little.
    positions[JOINT_NAMES.index(joint)] = JOINT_LIMITS[JOINT_NAMES.index(joint)][1] * 1.01
    msg = array_to_joint_state(NS, positions, JOINT_NAMES)
    assert joint_state_to_array(msg, JOINT_NAMES, JOINT_LIMITS, JOINT_TYPES)[0] == NS


def test_stamps_zero_or_far_ahead_of_the_clock_are_rejected():
    from calib_ros.ros.wire.conversions import checked_stamp, ns_to_stamp
    now = 1_800_000_000 * NS
    with pytest.raises(MessageRejected, match='stamp_zero'):
        checked_stamp(ns_to_stamp(0), now)
    with pytest.raises(MessageRejected, match=r'3600.0 s ahead of this clock'):
        checked_stamp(ns_to_stamp(now + 3600 * NS), now)
    assert checked_stamp(ns_to_stamp(now + 30 * NS), now) == now + 30 * NS
    # Old stamps (a recorded bag) and a simulated clock before its first /clock pass.
    assert checked_stamp(ns_to_stamp(NS), now) == NS
    assert checked_stamp(ns_to_stamp(now + 3600 * NS), 0) == now + 3600 * NS


def _row(node, name) -> str:
    """Return the msg_docs/nodes.md row of parameter ``name``, as its descriptor says it."""
    descriptor = node.describe_parameter(name)
    value = node.get_parameter(name).value
    ranges = [f'{r.from_value} .. {r.to_value}' for r in descriptor.integer_range] + \
        [f'{r.from_value:g} .. {r.to_value:g}' for r in descriptor.floating_point_range]
    description, _, choices = descriptor.description.partition(' One of: ')
    allowed = ranges[0] if ranges else choices.rstrip('.')
    return (f'| `{name}` | {type(value).__name__} | `{value}` | {allowed} | '
            f'{"yes" if descriptor.read_only else "no"} | {description} |')


def test_the_method_settings_are_the_same_from_the_command_line_and_as_parameters(
        graph, tmp_path):
    """For every method: the same choices as CLI options and as node parameters."""
    node = CalibratorNode(parameter_overrides=_params(data_dir=str(tmp_path)))
    graph.add(node)
    docs = (ROOT / 'msg_docs' / 'nodes.md').read_text(encoding='utf-8').splitlines()
    for setting in settings_table():   # the parameter tables are the settings table's
        assert _row(node, setting.name) in docs, _row(node, setting.name)
    for method in method_names():
        for chosen in ({}, {s.name: other_value(s) for s in applicable(method)}):
            values = {s.name: chosen.get(s.name, s.default) for s in settings_table()}
            result = node.set_parameters(_params(method=method, **values))
            assert all(r.successful for r in result), [r.reason for r in result]
            args = build_parser().parse_args(cli_arguments(method, chosen))
            from_cli = method_settings_of(args)
            from_cli.pop('seed', None)
            if method == 'auto' and not chosen:   # the CLI's default: one per core
                from_cli['n_jobs'] = 1
            assert node._method_settings() == from_cli, (method, chosen)


def test_the_readmes_graph_picture_is_what_the_nodes_declare(graph):
    picture = '```mermaid\n' + mermaid(campaign_graph()) + '```'
    readme = (ROOT / 'README.md').read_text(encoding='utf-8')
    assert picture in readme, picture
    # And it shows the campaign's loop: the guidance goes back to the joint-state source.
    assert 'calibrator --> t' in picture and '--> joint_state_node' in picture
