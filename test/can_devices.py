# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""A CANopen device for the tests: the canopen library's own LocalNode, from a shipped EDS."""

from pathlib import Path

import canopen

DATA = Path(__file__).parent / 'data' / 'can'
#: The e35 drive's objects (test/data/can/e35.eds) that its three TPDOs carry, per joint of
#: the roof bolter, and the raw values the drive sends (the mast roll is on Driver
#: temperature's actual temperature, sub-index 1, sent as 0).
E35_OBJECTS = {'boom_swing': 'Position actual value', 'boom_lift': 'Velocity actual value',
               'boom_extension': 'DC link circuit voltage', 'mast_pitch': 'Torque actual value',
               'mast_swing': 'Current actual value', 'mast_roll': 'Driver temperature'}
E35_RAW = {'Position actual value': -20000, 'Velocity actual value': 10000,
           'DC link circuit voltage': 50000, 'Torque actual value': -300,
           'Current actual value': 400}


def e35_description(scale=1e-5, **section):
    """Return a CANopen description of the roof bolter's joints on the e35 drive, node 32."""
    joints = {joint: {'node_id': 32, 'eds': str(DATA / 'e35.eds'), 'object': name,
                      'scale': scale} for joint, name in E35_OBJECTS.items()}
    joints['mast_roll']['subindex'] = 1
    return {'canopen': {'joints': joints, **section}}


class Drive:
    """
    The e35 drive as the canopen library plays a device on a python-can bus.

    It answers NMT commands, sends its heartbeat every ``heartbeat_ms`` and, on each SYNC
    while operational, its TPDO1-3 by its file's mapping: the position falls by one count a
    SYNC (``syncs`` and ``sent`` count them).
    """

    def __init__(self, interface, channel, heartbeat_ms=50):
        self.network = canopen.Network()
        self.network.connect(interface=interface, channel=channel)
        self.node = self.network.create_node(32, str(DATA / 'e35.eds'))
        self.node.tpdo.read(from_od=True)
        self.syncs, self.sent = 0, 0
        self.network.subscribe(0x80, self._on_sync)
        self.node.nmt.start_heartbeat(heartbeat_ms)

    def position(self) -> int:
        """Return the position the drive sends at its newest SYNC."""
        return E35_RAW['Position actual value'] - self.syncs

    def _on_sync(self, can_id, data, timestamp):
        self.syncs += 1
        if self.node.nmt.state != 'OPERATIONAL':
            return
        values = dict(E35_RAW, **{'Position actual value': self.position()})
        for number in (1, 2, 3):
            pdo = self.node.tpdo[number]
            for variable in pdo.map:
                if variable.name in values:
                    variable.raw = values[variable.name]
            pdo.transmit()
            self.sent += 1

    def close(self):
        """Stop the heartbeat and leave the bus."""
        self.node.nmt.stop_heartbeat()
        self.network.disconnect()
