# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
A CAN description by CANopen devices, decoded by the canopen library.

::

    canopen:
      sync_period_s: 0.02        # send SYNC at this period (0 or absent: another master does)
      start_nodes: true          # NMT "start remote node" to each device at start
      heartbeat_timeout_s: 0.5   # absent: 1.5x each device's producer heartbeat time (0x1017)
      joints:
        boom_swing: {node_id: 32, eds: boom_encoder.eds, object: Position actual value,
                     scale: 1.0e-4, unit: deg}     # reading = (raw * scale + offset) unit

Each device's object dictionary is read from its EDS or DCF file (relative to the
description's file): the transmit PDO that maps the joint's object (by name or index, and
``subindex``), and its COB-ID, come from there, and the canopen library decodes the PDO by
that mapping and the object's data type. A device whose heartbeat stops, or that leaves the
operational state, makes its joints' readings unusable, with the reason
(:meth:`CanopenDecoder.problems`).
"""

from dataclasses import dataclass, field
from pathlib import Path
import threading
import time

from calib_ros.can.frames import FrameRefused, JointDecoder, si_factor
from calib_ros.errors import ConfigError

_FIELDS = {'node_id', 'eds', 'object', 'subindex', 'scale', 'offset', 'unit'}
#: NMT states of a heartbeat (CiA 301, 7.2.8.3.2.1).
NMT_STATES = {0x00: 'boot-up', 0x04: 'stopped', 0x05: 'operational', 0x7F: 'pre-operational'}
OPERATIONAL = 0x05
HEARTBEAT_COB = 0x700
#: Without a heartbeat timeout in the description: this many of the device's own periods.
HEARTBEAT_PERIODS = 1.5


@dataclass
class _Device:
    """One CANopen device: its canopen node, its joints' PDO variables, its heartbeat."""

    node: object
    heartbeat_timeout_s: float
    joints: list = field(default_factory=list)   # (joint, pdo_map, variable, scale, offset)
    heard: tuple = None                          # (monotonic time, NMT state) of the last one


class CanopenDecoder(JointDecoder):
    """CANopen devices' transmit PDOs, mapped from their EDS/DCF files, and their heartbeats."""

    def __init__(self, description, joint_names, joint_types, base_dir='.'):
        import canopen
        section = description['canopen']
        joints = section.get('joints') if isinstance(section, dict) else None
        if not isinstance(joints, dict) or set(joints) != set(joint_names):
            raise ConfigError(f'CANopen description: joints {sorted(joints or {})}; expected '
                              f'{list(joint_names)}')
        self._sync_period_s = float(section.get('sync_period_s', 0.0))
        self._start_nodes = bool(section.get('start_nodes', True))
        timeout = section.get('heartbeat_timeout_s')
        self._network = canopen.Network()
        self._devices, self._by_cob, self._lock = {}, {}, threading.Lock()
        for name, kind in zip(joint_names, joint_types):
            spec = joints[name]
            if not isinstance(spec, dict) or set(spec) - _FIELDS or \
                    not {'node_id', 'eds', 'object', 'scale'} <= set(spec):
                raise ConfigError(f'CANopen description: {name}: expected keys node_id, eds, '
                                  f'object, scale and optionally subindex, offset, unit; got '
                                  f'{spec!r}')
            device = self._device(int(spec['node_id']), Path(base_dir) / str(spec['eds']),
                                  timeout)
            pdo_map, variable = self._mapped(device.node, spec, name)
            factor = si_factor(str(spec.get('unit', 'rad' if kind == 'revolute' else 'm')),
                               kind, f'CANopen description: {name}')
            device.joints.append((name, pdo_map, variable, float(spec['scale']) * factor,
                                  float(spec.get('offset', 0.0)) * factor))
            self._by_cob.setdefault(pdo_map.cob_id, (device, pdo_map))
        self.summary = 'CANopen nodes ' + ', '.join(
            f'{node_id} ({", ".join(j[0] for j in device.joints)}: TPDO COB-IDs '
            f'{", ".join(sorted({hex(j[1].cob_id) for j in device.joints}))})'
            for node_id, device in self._devices.items())

    def _device(self, node_id, path, timeout):
        """Return the device of ``node_id``, its object dictionary read from ``path``."""
        device = self._devices.get(node_id)
        if device is not None:
            return device
        if not 1 <= node_id <= 127:
            raise ConfigError(f'CANopen description: node_id {node_id}: expected 1..127')
        try:
            node = self._network.add_node(node_id, str(path))
            node.tpdo.read(from_od=True)
        except (OSError, ValueError, KeyError) as err:
            raise ConfigError(f'CANopen description: node {node_id}: cannot read its object '
                              f'dictionary {path}: {err}') from err
        if timeout is None:
            producer_ms = 0
            if 0x1017 in node.object_dictionary:
                producer_ms = node.object_dictionary[0x1017].default or 0
            timeout = HEARTBEAT_PERIODS * producer_ms / 1000.0
        self._devices[node_id] = device = _Device(node, float(timeout))
        return device

    @staticmethod
    def _mapped(node, spec, joint):
        """Return the (transmit PDO, its variable) that carry the joint's object."""
        wanted, subindex = spec['object'], int(spec.get('subindex', 0))
        try:
            entry = node.object_dictionary[wanted]
        except KeyError:
            raise ConfigError(f"CANopen description: {joint}: node {node.id}'s object "
                              f'dictionary has no object {wanted!r}') from None
        index = entry.index
        mapped = []
        for number, pdo_map in sorted(node.tpdo.map.items()):
            for variable in pdo_map.map:
                mapped.append(f'TPDO{number}: {variable.name} (0x{variable.index:04X}'
                              f'sub{variable.subindex})')
                if variable.index == index and variable.subindex == subindex:
                    if not pdo_map.enabled or pdo_map.cob_id is None:
                        raise ConfigError(f'CANopen description: {joint}: node {node.id} maps '
                                          f'0x{index:04X}sub{subindex} in TPDO{number}, '
                                          'which its file disables')
                    return pdo_map, variable
        raise ConfigError(f"CANopen description: {joint}: node {node.id}'s file maps "
                          f'0x{index:04X}sub{subindex} ({entry.name}) in no transmit PDO; '
                          f'it maps {"; ".join(mapped) or "nothing"}')

    def decode(self, message) -> dict:
        can_id, data = message.arbitration_id, bytes(message.data)
        node_id = can_id - HEARTBEAT_COB
        if node_id in self._devices and len(data) == 1:
            with self._lock:
                self._devices[node_id].heard = (time.monotonic(), data[0] & 0x7F)
            return {}
        entry = self._by_cob.get(can_id)
        if entry is None:
            return {}
        device, pdo_map = entry
        needed = sum(variable.length for variable in pdo_map.map) // 8
        if len(data) < needed:
            raise FrameRefused('dlc', f'CANopen node {device.node.id} TPDO 0x{can_id:X}: '
                                      f'{len(data)} bytes, its mapping needs {needed}')
        pdo_map.on_message(can_id, bytearray(data), message.timestamp)
        return {joint: variable.raw * scale + offset
                for joint, source, variable, scale, offset in device.joints
                if source is pdo_map}

    def start(self, bus) -> None:
        """Start the devices (NMT) and send SYNC, as the description asks."""
        self._network.bus = bus
        if self._start_nodes:
            for device in self._devices.values():
                device.node.nmt.send_command(0x01)
        if self._sync_period_s > 0:
            self._network.sync.start(self._sync_period_s)

    def stop(self) -> None:
        if self._sync_period_s > 0 and self._network.bus is not None:
            self._network.sync.stop()
        self._network.bus = None

    def problems(self, now_s: float) -> dict:
        found = {}
        with self._lock:
            for node_id, device in self._devices.items():
                problem = None
                if device.heard is None:
                    if device.heartbeat_timeout_s > 0:
                        problem = f'no heartbeat from CANopen node {node_id} yet'
                elif device.heard[1] != OPERATIONAL:
                    problem = (f'CANopen node {node_id} is '
                               f'{NMT_STATES.get(device.heard[1], hex(device.heard[1]))}')
                elif 0 < device.heartbeat_timeout_s < now_s - device.heard[0]:
                    problem = (f'no heartbeat from CANopen node {node_id} for '
                               f'{now_s - device.heard[0]:.1f} s')
                if problem:
                    found.update({joint[0]: problem for joint in device.joints})
        return found
