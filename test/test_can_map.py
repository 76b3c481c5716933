# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0


"""CAN maps: frame bytes to joints, and the maps that are refused."""

from calib_ros.can.byte_map import parse_can_map
from calib_ros.errors import ConfigError
from calib_ros.kinematics.roof_bolter import JOINT_NAMES
import pytest


CAN_MAP = {'joints': {
    'boom_swing': {'id': 0x181, 'start_byte': 0, 'length': 2, 'scale': 1e-4},
    'boom_lift': {'id': 0x181, 'start_byte': 2, 'length': 2, 'scale': 1e-4, 'offset': 0.1},
    'boom_extension': {'id': 0x182, 'start_byte': 0, 'length': 4, 'signed': False,
                       'scale': 1e-5, 'byte_order': 'big'},
    'mast_pitch': {'id': 0x183, 'scale': 1e-4},
    'mast_swing': {'id': 0x183, 'start_byte': 2, 'scale': 1e-4},
    'mast_roll': {'id': 0x183, 'start_byte': 4, 'scale': 1e-4},
}}


def test_can_map_decodes_signed_unsigned_and_both_byte_orders():
    by_id = parse_can_map(CAN_MAP, JOINT_NAMES)
    assert sorted(by_id) == [0x181, 0x182, 0x183]
    frame = (-1234).to_bytes(2, 'little', signed=True) + (500).to_bytes(2, 'little', signed=True)
    values = {s.joint: s.decode(frame) for s in by_id[0x181]}
    assert values['boom_swing'] == pytest.approx(-0.1234)
    assert values['boom_lift'] == pytest.approx(0.15)
    assert by_id[0x182][0].decode((80000).to_bytes(4, 'big')) == pytest.approx(0.8)
    with pytest.raises(ValueError, match='has 1 bytes, the signal needs 2'):
        by_id[0x181][0].decode(b'\x01')


@pytest.mark.parametrize('change, message', [
    (lambda m: m['joints'].pop('mast_roll'), r"joints missing \['mast_roll'\]"),
    (lambda m: m['joints']['boom_swing'].update(start_byte=7), 'out of range'),
    (lambda m: m['joints']['boom_swing'].pop('scale'), 'expected keys id, scale'),
    (lambda m: m['joints']['boom_swing'].update(bits=3), 'expected keys id, scale'),
])
def test_bad_can_maps_are_refused(change, message):
    import copy
    mapping = copy.deepcopy(CAN_MAP)
    change(mapping)
    with pytest.raises(ConfigError, match=message):
        parse_can_map(mapping, JOINT_NAMES)
