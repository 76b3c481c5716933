# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The minimal CAN description: a byte map.

For every joint, the frame id and where its raw integer sits::

    joints:
      boom_swing: {id: 0x181, start_byte: 0, length: 2, signed: true, byte_order: little,
                   scale: 1.0e-4, offset: 0.0}     # value = raw * scale + offset, rad or m

Several joints may share one frame id.
"""

from dataclasses import dataclass

from calib_ros.can.frames import FrameRefused, JointDecoder
from calib_ros.errors import ConfigError

_FIELDS = {'id', 'start_byte', 'length', 'signed', 'byte_order', 'scale', 'offset'}


@dataclass(frozen=True)
class CanSignal:
    """Where one joint's reading sits in a CAN frame, and its scaling to SI."""

    joint: str
    can_id: int
    start_byte: int
    length: int
    signed: bool
    byte_order: str
    scale: float
    offset: float

    def decode(self, data: bytes) -> float:
        """Return the joint value (rad or m) in frame payload ``data``."""
        end = self.start_byte + self.length
        if len(data) < end:
            raise FrameRefused('dlc', f'{self.joint}: frame 0x{self.can_id:X} has {len(data)} '
                               f'bytes, the signal needs {end}')
        raw = int.from_bytes(data[self.start_byte:end], self.byte_order, signed=self.signed)
        return raw * self.scale + self.offset


def parse_can_map(mapping, joint_names) -> dict:
    """Return {can_id: [CanSignal, ...]} from a parsed map; ConfigError names what is wrong."""
    if not isinstance(mapping, dict) or not isinstance(mapping.get('joints'), dict):
        raise ConfigError("CAN map: expected a mapping with a 'joints' mapping")
    joints = mapping['joints']
    missing = [name for name in joint_names if name not in joints]
    unknown = [name for name in joints if name not in joint_names]
    if missing or unknown:
        raise ConfigError(f'CAN map: joints missing {missing}, unknown {unknown}; expected '
                          f'{list(joint_names)}')
    by_id = {}
    for name in joint_names:
        spec = joints[name]
        if not isinstance(spec, dict) or set(spec) - _FIELDS or not {'id', 'scale'} <= set(spec):
            raise ConfigError(f'CAN map: {name}: expected keys id, scale and optionally '
                              f'{sorted(_FIELDS - {"id", "scale"})}, got {spec!r}')
        signal = CanSignal(name, int(spec['id']), int(spec.get('start_byte', 0)),
                           int(spec.get('length', 2)), bool(spec.get('signed', True)),
                           str(spec.get('byte_order', 'little')), float(spec['scale']),
                           float(spec.get('offset', 0.0)))
        if signal.byte_order not in ('little', 'big') or not 1 <= signal.length <= 8 or \
                not 0 <= signal.start_byte <= 8 - signal.length or signal.scale == 0:
            raise ConfigError(f'CAN map: {name}: bytes {signal.start_byte}..'
                              f'{signal.start_byte + signal.length - 1} of 8, byte_order '
                              f'{signal.byte_order!r}, scale {signal.scale}: out of range')
        by_id.setdefault(signal.can_id, []).append(signal)
    return by_id


class ByteMap(JointDecoder):
    """A byte map's decoder: each frame id's signals, decoded from its bytes."""

    def __init__(self, mapping, joint_names):
        self.signals = parse_can_map(mapping, joint_names)
        self.summary = f'byte map, frames {", ".join(hex(i) for i in self.signals)}'

    def decode(self, message) -> dict:
        signals = self.signals.get(message.arbitration_id, ())
        data = bytes(message.data)
        return {signal.joint: signal.decode(data) for signal in signals}
