# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
joint_state_node's CAN source as a process, on a bus across processes.

The bus is python-can's udp_multicast interface; the machine is described by its DBC file,
or it is a CANopen drive.

The test process is the machine's bus: it sends the frames cantools encodes from the DBC
file, or it runs the e35 drive as the canopen library plays a device (test/can_devices.py).
It counts what it sent and what the node published, and reads the node's diagnostics.
"""

import math
import random

from calib_ros.kinematics.roof_bolter import JOINT_NAMES
from calib_ros.ros.wire import qos
from calib_ros.ros.wire.conversions import joint_state_to_array
import can
from can_devices import DATA, Drive, e35_description, E35_RAW
import cantools
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from test_can_descriptions import VEHICLE
import yaml

STALE_S = 0.3
#: The frames of vehicle.dbc that carry the joints, and each joint's signal in them.
FRAMES = {'RT_SB_INS_Vpt_4_Vel_NED_2': {'Virtual_4_Heading': 'boom_swing'},
          'RT_SB_INS_Vpt_3_Vel_NED_2': {'Virtual_3_Heading': 'boom_lift',
                                        'Virtual_3_Slip': 'mast_roll'},
          'RT_SB_INS_Vpt_4_Offset': {'Virtual_4_Offset_X': 'boom_extension'},
          'RT_SB_INS_Vpt_2_Vel_NED_2': {'Virtual_2_Heading': 'mast_pitch',
                                        'Virtual_2_Slip': 'mast_swing'}}


def _group() -> str:
    """Return a multicast group of this test alone (the tests run side by side)."""
    return f'239.74.{random.randint(0, 255)}.{random.randint(1, 254)}'


class CanNode:
    """joint_state_node started on a CAN description, and what it publishes."""

    def __init__(self, graph, processes, tmp_path, group, description):
        path = tmp_path / 'machine.yaml'
        path.write_text(yaml.safe_dump(description), encoding='utf-8')
        self.graph, self.states, self.statuses = graph, [], []
        graph.helper.create_subscription(JointState, 'joint_states', self.states.append,
                                         qos.SENSOR_INPUT)
        graph.helper.create_subscription(DiagnosticArray, 'diagnostics', self._on_diagnostics,
                                         qos.DIAGNOSTICS)
        self.process = processes('joint_state_node', source='can',
                                 can_interface='udp_multicast', can_channel=group,
                                 can_map=path, rate_hz=50.0, stale_s=STALE_S)

    def _on_diagnostics(self, message):
        self.statuses += [s for s in message.status if s.name == 'joint_state_node: can']

    def values(self) -> dict:
        """Return the newest status's key-values."""
        return {item.key: item.value for item in self.statuses[-1].values} \
            if self.statuses else {}

    def readings(self) -> np.ndarray:
        return np.array([joint_state_to_array(m, JOINT_NAMES)[1] for m in self.states])

    def wait(self, condition, timeout_s=20.0):
        return self.graph.spin_until(condition, timeout_s)

    def waits_for_every_joint(self, why) -> bool:
        """Whether the newest status is ERROR naming every joint, each for ``why``."""
        if not self.statuses or self.statuses[-1].level != DiagnosticStatus.ERROR:
            return False
        waiting = {k[len('waiting/'):]: v for k, v in self.values().items()
                   if k.startswith('waiting/')}
        return set(waiting) == set(JOINT_NAMES) and all(why in v for v in waiting.values())

    def holds_publishing(self, seconds=1.0) -> bool:
        """Whether no joint state comes for ``seconds`` (after those under way)."""
        self.graph.spin_until(lambda: False, 0.2)
        count = len(self.states)
        self.graph.spin_until(lambda: False, seconds)
        return len(self.states) == count


def test_a_dbc_machine_s_frames_across_processes(graph, processes, tmp_path):
    group = _group()
    description = yaml.safe_load(yaml.safe_dump(VEHICLE))
    description['dbc'] = str(DATA / 'vehicle.dbc')
    node = CanNode(graph, processes, tmp_path, group, description)
    # Up, and waiting for every joint: nothing published before every joint has a reading.
    assert node.wait(lambda: node.waits_for_every_joint('no reading yet'), 60.0)
    assert node.states == []
    database = cantools.database.load_file(DATA / 'vehicle.dbc')
    sent, cycles = [], 150
    with can.Bus(interface='udp_multicast', channel=group) as bus:
        def send_cycle(k):
            values = {}
            for name, signals in FRAMES.items():
                message = database.get_message_by_name(name)
                encoded = {signal.name: 0 for signal in message.signals}
                for signal, joint in signals.items():
                    # Each joint moves by one resolution step of its signal a cycle.
                    step = message.get_signal_by_name(signal).scale
                    encoded[signal] = round((JOINT_NAMES.index(joint) + 1) * 2 + k * step, 3) \
                        if joint != 'boom_extension' else round(0.2 + k * step, 3)
                    values[joint] = encoded[signal]
                bus.send(can.Message(arbitration_id=message.frame_id,
                                     data=message.encode(encoded), is_extended_id=True))
                sent.append(name)
            return values
        expected = []
        for k in range(cycles):
            expected.append(send_cycle(k))
            graph.spin_until(lambda: False, 0.01)
        assert node.wait(lambda: node.values().get('frames') == str(len(sent)))
        # The node's readings: every one a value that was sent, in SI; the last the last.
        assert node.wait(lambda: len(node.states) >= 20 and np.allclose(
            node.readings()[-1], _si(expected[-1]), atol=1e-9))
        sent_values = np.array([_si(values) for values in expected])
        for column in range(len(JOINT_NAMES)):
            assert np.isin(np.round(node.readings()[:, column], 9),
                           np.round(sent_values[:, column], 9)).all()
        # Frames of the wrong length are refused and counted; the node goes on.
        offset = database.get_message_by_name('RT_SB_INS_Vpt_4_Offset')
        for length in (2, 5, 7):
            bus.send(can.Message(arbitration_id=offset.frame_id, data=bytes(length),
                                 is_extended_id=True))
        assert node.wait(lambda: node.values().get('refused:dlc') == '3')
        count = len(node.states)
        send_cycle(cycles)
        assert node.wait(lambda: len(node.states) > count)
        assert node.process.poll() is None
    # The bus falls silent: no stale reading is published, and diagnostics say which.
    silent = len(node.statuses)
    assert node.wait(lambda: len(node.statuses) > silent and
                     node.waits_for_every_joint('no reading for'))
    assert node.holds_publishing()


def _si(values) -> list:
    """Return the DBC values of each joint (degrees, m) in rad and m, in joint order."""
    return [values[j] if j == 'boom_extension' else math.radians(values[j])
            for j in JOINT_NAMES]


def test_a_canopen_drive_across_processes_and_when_it_stops(graph, processes, tmp_path):
    group = _group()
    drive = Drive('udp_multicast', group)
    try:
        node = CanNode(graph, processes, tmp_path, group,
                       e35_description(sync_period_s=0.02, heartbeat_timeout_s=STALE_S))
        # The node starts the drive (NMT) and sends SYNC; the drive's PDOs come back.
        assert node.wait(lambda: len(node.states) >= 20, 60.0), node.values()
        assert drive.node.nmt.state == 'OPERATIONAL' and drive.syncs >= 20
        last = node.readings()[-1]
        assert last[1:] == pytest.approx([E35_RAW['Velocity actual value'] * 1e-5,
                                          E35_RAW['DC link circuit voltage'] * 1e-5,
                                          E35_RAW['Torque actual value'] * 1e-5,
                                          E35_RAW['Current actual value'] * 1e-5, 0.0])
        assert drive.position() * 1e-5 <= last[0] <= E35_RAW['Position actual value'] * 1e-5
        # Stopped by its NMT: no more PDOs; the node received every one that was sent.
        drive.node.nmt.state = 'STOPPED'
        assert node.wait(lambda: node.waits_for_every_joint('CANopen node 32 is stopped'))
        assert node.holds_publishing()
        assert node.wait(lambda: node.values().get('frames') == str(drive.sent))
        # Operational again: the readings come back. Then its heartbeat stops while its
        # PDOs still come: the readings are not trusted, and nothing is published.
        drive.node.nmt.state = 'OPERATIONAL'
        count = len(node.states)
        assert node.wait(lambda: len(node.states) > count + 10)
        drive.node.nmt.stop_heartbeat()
        assert node.wait(lambda: node.waits_for_every_joint(
            'no heartbeat from CANopen node 32 for'))
        sent = drive.sent
        assert node.holds_publishing()
        assert drive.sent > sent   # the drive still sent its PDOs
    finally:
        drive.close()
