# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
CAN descriptions made elsewhere: DBC files of cantools' own tests, a CANopen drive's EDS/DCF.

The files in test/data/can are as their projects ship them (test/data/can/README.md names
each one's source). The frames are encoded by cantools from the DBC file, and the CANopen
device is the canopen library's own LocalNode, on python-can's virtual bus: it answers NMT,
sends its heartbeat and, on each SYNC, its transmit PDOs by its file's mapping.
"""

import logging
import math
import time
import uuid

from calib_ros.can.byte_map import ByteMap
from calib_ros.can.canopen_devices import CanopenDecoder
from calib_ros.can.dbc import DbcDecoder
from calib_ros.can.description import can_decoder, load_can_description
from calib_ros.can.frames import FrameRefused
from calib_ros.errors import ConfigError
from calib_ros.kinematics.robot import load_robot
import can
from can_devices import DATA, Drive, e35_description
import cantools
import pytest
import yaml

ROBOT = load_robot('roof_bolter')
#: The roof bolter's joints on signals of vehicle.dbc (an OxTS RT's DBC, in degrees and m).
VEHICLE = {'dbc': 'vehicle.dbc', 'joints': {
    'boom_swing': {'signal': 'Virtual_4_Heading'},
    'boom_lift': {'signal': 'Virtual_3_Heading'},
    'boom_extension': {'signal': 'Virtual_4_Offset_X'},
    'mast_pitch': {'message': 'RT_SB_INS_Vpt_2_Vel_NED_2', 'signal': 'Virtual_2_Heading'},
    'mast_swing': {'signal': 'Virtual_2_Slip'},
    'mast_roll': {'signal': 'Virtual_3_Slip'}}}


def _vehicle(**changes):
    description = yaml.safe_load(yaml.safe_dump(VEHICLE))
    for joint, spec in changes.items():
        description['joints'][joint] = spec
    return description


def _frame(database, name, **signals):
    """Return the python-can frame of message ``name``, encoded by cantools from the file."""
    message = database.get_message_by_name(name)
    values = {signal.name: 0 for signal in message.signals}
    values.update(signals)
    return can.Message(arbitration_id=message.frame_id, data=message.encode(values),
                       is_extended_id=message.is_extended_frame)


def test_a_dbc_file_s_signals_are_decoded_and_converted_to_si_by_their_units():
    decoder = can_decoder(VEHICLE, ROBOT.joint_names, ROBOT.joint_types, DATA)
    assert isinstance(decoder, DbcDecoder)
    database = cantools.database.load_file(DATA / 'vehicle.dbc')
    readings = {}
    for frame in (_frame(database, 'RT_SB_INS_Vpt_4_Vel_NED_2', Virtual_4_Heading=-12.34,
                         Virtual_4_Slip=3.0),
                  _frame(database, 'RT_SB_INS_Vpt_3_Vel_NED_2', Virtual_3_Heading=20.5,
                         Virtual_3_Slip=-7.25),
                  _frame(database, 'RT_SB_INS_Vpt_4_Offset', Virtual_4_Offset_X=0.875),
                  _frame(database, 'RT_SB_INS_Vpt_2_Vel_NED_2', Virtual_2_Heading=40.0,
                         Virtual_2_Slip=-1.5)):
        readings.update(decoder.decode(frame))
    assert readings == pytest.approx({
        'boom_swing': math.radians(-12.34), 'boom_lift': math.radians(20.5),
        'boom_extension': 0.875, 'mast_pitch': math.radians(40.0),
        'mast_swing': math.radians(-1.5), 'mast_roll': math.radians(-7.25)}, abs=1e-9)
    # Frames of the file's other messages, and of nothing in it, carry no joint.
    assert decoder.decode(_frame(database, 'RT_SB_INS_Vpt_4_Vel_NED_1')) == {}
    assert decoder.decode(can.Message(arbitration_id=0x123, data=bytes(8),
                                      is_extended_id=False)) == {}
    # The file's frames are extended: the same id as a standard frame is another frame.
    frame = _frame(database, 'RT_SB_INS_Vpt_4_Offset', Virtual_4_Offset_X=0.5)
    frame.is_extended_id = False
    assert decoder.decode(frame) == {}


def test_a_j1939_message_is_matched_by_its_pgn_whatever_its_priority_and_source():
    from cantools.j1939 import frame_id_pack, frame_id_unpack
    database = cantools.database.load_file(DATA / 'j1939.dbc')
    decoder = can_decoder({'dbc': 'j1939.dbc', 'joints': {
        'a': {'signal': 'Signal1', 'unit': 'deg'}, 'b': {'signal': 'Signal2', 'unit': 'mm'}}},
        ['a', 'b'], ['revolute', 'prismatic'], DATA)
    for name, signal, joint, factor in (('Message1', 'Signal1', 'a', math.pi / 180),
                                        ('Message2', 'Signal2', 'b', 1e-3)):
        message = database.get_message_by_name(name)
        parts = frame_id_unpack(message.frame_id)
        for priority, source in ((parts.priority, parts.source_address), (3, 0x17), (7, 0xFE)):
            frame_id = frame_id_pack(priority, parts.reserved, parts.data_page,
                                     parts.pdu_format, parts.pdu_specific, source)
            frame = can.Message(arbitration_id=frame_id, is_extended_id=True,
                                data=message.encode({signal: -42}))
            assert decoder.decode(frame) == {joint: pytest.approx(-42 * factor)}
        # Another parameter group is another message.
        other = frame_id_pack(parts.priority, parts.reserved, parts.data_page,
                              (parts.pdu_format + 1) % 256, parts.pdu_specific,
                              parts.source_address)
        assert decoder.decode(can.Message(arbitration_id=other, data=bytes(8))) == {}


def test_multiplexed_signals_come_with_their_multiplexer_value_and_others_are_refused():
    database = cantools.database.load_file(DATA / 'multiplex_2.dbc')
    message = database.get_message_by_name('Normal')
    decoder = can_decoder({'dbc': 'multiplex_2.dbc', 'joints': {
        'a': {'message': 'Normal', 'signal': 'S1', 'unit': 'deg'},
        'b': {'message': 'Normal', 'signal': 'S2', 'unit': 'deg'}}},
        ['a', 'b'], ['revolute', 'revolute'], DATA)

    def frame(data):
        return can.Message(arbitration_id=message.frame_id, data=data, is_extended_id=True)
    assert decoder.decode(frame(message.encode({'S0': 0, 'S1': -3}))) == {
        'a': pytest.approx(math.radians(-3))}
    assert decoder.decode(frame(message.encode({'S0': 1, 'S2': 100}))) == {
        'b': pytest.approx(math.radians(100))}
    with pytest.raises(FrameRefused, match='multiplexer') as refused:
        decoder.decode(frame(bytes([0x05]) + bytes(7)))   # S0 = 5: not in the file
    assert refused.value.reason == 'multiplexer'


@pytest.mark.parametrize('length', [0, 5, 9])
def test_a_frame_of_the_wrong_length_is_refused(length):
    decoder = can_decoder(VEHICLE, ROBOT.joint_names, ROBOT.joint_types, DATA)
    database = cantools.database.load_file(DATA / 'vehicle.dbc')
    frame = _frame(database, 'RT_SB_INS_Vpt_4_Offset', Virtual_4_Offset_X=0.5)
    frame.data = (bytes(frame.data) + bytes(8))[:length]
    with pytest.raises(FrameRefused, match=f'{length} bytes, the DBC file says 8') as refused:
        decoder.decode(frame)
    assert refused.value.reason == 'dlc'


@pytest.mark.parametrize('joints, message', [
    ({'boom_swing': {'signal': 'Virtual_4_Headin'}},
     r"boom_swing: vehicle.dbc has no signal 'Virtual_4_Headin' \(close: Virtual_4_Heading"),
    ({'boom_swing': {'message': 'RT_Nothing', 'signal': 'Virtual_4_Heading'}},
     "boom_swing: vehicle.dbc has no message 'RT_Nothing'"),
    ({'boom_swing': {'signal': 'Speed'}},
     "signal 'Speed' is in messages .*: name one as message:"),
    ({'boom_swing': {'signal': 'Virtual_4_Vel_NED_D'}},
     r"unit 'm/s' cannot be converted to rad for a revolute joint"),
    ({'boom_extension': {'signal': 'Virtual_4_Heading'}},
     r"unit 'degrees' cannot be converted to m for a prismatic joint"),
    ({'boom_swing': {'signal': 'Virtual_4_Heading', 'unit': 'rad'}},
     r"unit 'rad' given, but vehicle.dbc says .*Virtual_4_Heading is in 'degrees'"),
    ({'boom_swing': {'signal': 'Virtual_4_Heading', 'bits': 3}}, 'expected keys signal'),
])
def test_a_dbc_description_that_does_not_fit_its_file_is_refused_saying_why(joints, message):
    with pytest.raises(ConfigError, match=message):
        can_decoder(_vehicle(**joints), ROBOT.joint_names, ROBOT.joint_types, DATA)


def test_a_signal_without_a_unit_needs_one_in_the_description(tmp_path):
    joints = {'a': {'signal': 'Signal1'}, 'b': {'signal': 'Signal2', 'unit': 'mm'}}
    with pytest.raises(ConfigError, match="Signal1\\): unit '' cannot be converted"):
        can_decoder({'dbc': 'j1939.dbc', 'joints': joints}, ['a', 'b'],
                    ['revolute', 'prismatic'], DATA)


def test_a_description_file_names_itself_in_every_refusal(tmp_path):
    path = tmp_path / 'machine.yaml'
    path.write_text(yaml.safe_dump(_vehicle(mast_roll={'signal': 'Nope'})), encoding='utf-8')
    with pytest.raises(ConfigError, match=f'{path}: .*DBC file .*vehicle.dbc: cannot read'):
        load_can_description(path, ROBOT.joint_names, ROBOT.joint_types)
    (tmp_path / 'vehicle.dbc').write_bytes((DATA / 'vehicle.dbc').read_bytes())
    with pytest.raises(ConfigError, match=f'{path}: .*mast_roll: vehicle.dbc has no signal'):
        load_can_description(path, ROBOT.joint_names, ROBOT.joint_types)
    (tmp_path / 'vehicle.dbc').write_text('this is not a DBC file\n', encoding='utf-8')
    with pytest.raises(ConfigError, match='vehicle.dbc: cannot read it'):
        load_can_description(path, ROBOT.joint_names, ROBOT.joint_types)
    (tmp_path / 'vehicle.dbc').write_bytes((DATA / 'vehicle.dbc').read_bytes())
    description = _vehicle()
    del description['joints']['mast_roll']
    path.write_text(yaml.safe_dump(description), encoding='utf-8')
    with pytest.raises(ConfigError, match='expected .*mast_roll'):
        load_can_description(path, ROBOT.joint_names, ROBOT.joint_types)
    path.write_text(yaml.safe_dump({'dbc': 'vehicle.dbc', 'joints': VEHICLE['joints'],
                                    'canopen': {}}), encoding='utf-8')
    with pytest.raises(ConfigError, match='canopen: takes no other keys'):
        load_can_description(path, ROBOT.joint_names, ROBOT.joint_types)
    path.write_text('joints: [1, 2\n', encoding='utf-8')
    with pytest.raises(ConfigError, match='cannot read the CAN description'):
        load_can_description(path, ROBOT.joint_names, ROBOT.joint_types)


def test_the_byte_map_stays_the_minimal_form():
    spec = {'joints': {name: {'id': 0x180 + i, 'scale': 1e-4}
                       for i, name in enumerate(ROBOT.joint_names)}}
    decoder = can_decoder(spec, ROBOT.joint_names, ROBOT.joint_types)
    assert isinstance(decoder, ByteMap)
    frame = can.Message(arbitration_id=0x181, data=(-1234).to_bytes(2, 'little', signed=True),
                        is_extended_id=False)
    assert decoder.decode(frame) == {'boom_lift': pytest.approx(-0.1234)}
    with pytest.raises(FrameRefused, match='has 1 bytes, the signal needs 2'):
        decoder.decode(can.Message(arbitration_id=0x181, data=b'\x01', is_extended_id=False))


# -- CANopen ------------------------------------------------------------------------------------

def _wait(condition, timeout_s=5.0):
    end = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < end:
        time.sleep(0.01)
    return condition()


@pytest.fixture
def bus_and_drive():
    logging.getLogger('canopen').setLevel(logging.ERROR)   # e35's complex types, as shipped
    channel = f'calib_ros_canopen_{uuid.uuid4().hex}'
    drive = Drive('virtual', channel)
    bus = can.Bus(interface='virtual', channel=channel)
    yield bus, drive
    bus.shutdown()
    drive.close()


def test_a_canopen_drive_s_pdos_are_decoded_by_its_file_s_mapping_on_sync(bus_and_drive):
    bus, drive = bus_and_drive
    decoder = can_decoder(e35_description(sync_period_s=0.01, heartbeat_timeout_s=0.3),
                          ROBOT.joint_names, ROBOT.joint_types, DATA)
    assert isinstance(decoder, CanopenDecoder)
    assert 'TPDO COB-IDs 0x1a0, 0x2a0, 0x3a0' in decoder.summary   # from the DCF's values
    readings, frames = {}, []

    def on_frame(message):
        decoded = decoder.decode(message)
        if decoded:
            frames.append(message.arbitration_id)
            readings.update(decoded)
    notifier = can.Notifier(bus, [on_frame])
    try:
        # Before the drive is started it sends nothing but its heartbeat.
        assert _wait(lambda: decoder.problems(time.monotonic()) != {} and drive.syncs == 0)
        assert set(decoder.problems(time.monotonic()).values()) <= {
            'no heartbeat from CANopen node 32 yet', 'CANopen node 32 is boot-up',
            'CANopen node 32 is pre-operational'}
        decoder.start(bus)   # NMT start, then SYNC every 10 ms
        assert _wait(lambda: drive.syncs >= 20 and len(readings) == 6)
        assert decoder.problems(time.monotonic()) == {}
        assert drive.node.nmt.state == 'OPERATIONAL'
        decoder.stop()
        # A SYNC sent before stop() may reach the drive after it (the virtual bus's threads,
        # on a loaded machine): counted after a settle, none may come in 20 periods more.
        time.sleep(0.1)
        syncs = drive.syncs
        time.sleep(0.2)
        assert drive.syncs == syncs   # stop() stopped the SYNC
    finally:
        notifier.stop()
    # Every TPDO the drive sent was decoded, and each reading is raw x scale, in SI.
    assert len(frames) == drive.sent and sorted(set(frames)) == [0x1A0, 0x2A0, 0x3A0]
    assert readings['boom_swing'] == pytest.approx(drive.position() * 1e-5)
    assert readings['boom_lift'] == pytest.approx(0.1)
    assert readings['boom_extension'] == pytest.approx(0.5)
    assert readings['mast_pitch'] == pytest.approx(-0.003)
    assert readings['mast_swing'] == pytest.approx(0.004)


def test_a_canopen_device_that_stops_or_leaves_operational_disowns_its_readings(bus_and_drive):
    bus, drive = bus_and_drive
    decoder = can_decoder(e35_description(sync_period_s=0.01, heartbeat_timeout_s=0.2),
                          ROBOT.joint_names, ROBOT.joint_types, DATA)
    notifier = can.Notifier(bus, [decoder.decode])
    try:
        decoder.start(bus)
        assert _wait(lambda: decoder.problems(time.monotonic()) == {})
        drive.node.nmt.state = 'PRE-OPERATIONAL'   # its heartbeat says so from now on
        assert _wait(lambda: decoder.problems(time.monotonic()) == dict.fromkeys(
            ROBOT.joint_names, 'CANopen node 32 is pre-operational'))
        drive.node.nmt.state = 'OPERATIONAL'
        assert _wait(lambda: decoder.problems(time.monotonic()) == {})
        drive.node.nmt.stop_heartbeat()
        assert _wait(lambda: set(decoder.problems(time.monotonic())) == set(ROBOT.joint_names))
        assert all(why.startswith('no heartbeat from CANopen node 32 for ')
                   for why in decoder.problems(time.monotonic()).values())
    finally:
        notifier.stop()
        decoder.stop()


def test_a_short_pdo_is_refused():
    decoder = can_decoder(e35_description(), ROBOT.joint_names, ROBOT.joint_types, DATA)
    with pytest.raises(FrameRefused, match='TPDO 0x3A0: 5 bytes, its mapping needs 8') as refused:
        decoder.decode(can.Message(arbitration_id=0x3A0, data=bytes(5), is_extended_id=False))
    assert refused.value.reason == 'dlc'


@pytest.mark.parametrize('change, message', [
    ({'object': 'Position actual internal value'},
     r'maps 0x6063sub0 \(Position actual internal value\) in no transmit PDO; it maps '
     r'TPDO1: Velocity actual value \(0x606Csub0\)'),
    ({'object': 'Position actual value', 'eds': 'sample.eds', 'node_id': 5},
     "node 5's object dictionary has no object 'Position actual value'"),
    ({'object': 'Producer heartbeat time', 'eds': 'sample.eds', 'node_id': 5},
     r'0x1017sub0 \(Producer heartbeat time\) in no transmit PDO; it maps nothing'),
    ({'object': 'Nothing of the kind'}, "has no object 'Nothing of the kind'"),
    ({'eds': 'missing.eds', 'node_id': 7}, r'node 7: cannot read its object dictionary'),
    ({'node_id': 0}, r'node_id 0: expected 1..127'),
    ({'unit': 'm'}, "unit 'm' cannot be converted to rad"),
    ({'scale': None, 'bits': 1}, 'expected keys node_id, eds, object, scale'),
])
def test_a_canopen_description_that_does_not_fit_its_device_is_refused(change, message):
    description = e35_description()
    spec = description['canopen']['joints']['boom_swing']
    spec.update(change)
    if spec.get('scale', 0) is None:
        del spec['scale']
    with pytest.raises(ConfigError, match=message):
        can_decoder(description, ROBOT.joint_names, ROBOT.joint_types, DATA)
