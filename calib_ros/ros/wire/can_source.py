# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
``joint_state_node``'s CAN source: a python-can bus read through a CAN description.

The bus's reader thread decodes each frame (:mod:`calib_ros.can`) and keeps each joint's
newest reading with its arrival time; the node's timer publishes the joints once every one
has a reading younger than ``stale_s`` that its device does not disown (a CANopen device
whose heartbeat stopped). Refused frames are counted by their reason, and the source's
``diagnostics`` status names the joints that hold publishing back, and why.
"""

from collections import Counter
import threading
import time

from calib_ros.can.description import load_can_description
from calib_ros.can.frames import FrameRefused
from calib_ros.kinematics.limits import first_limit_problem
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue


class CanSource:
    """The newest reading of every joint from a CAN bus, and why publishing waits."""

    def __init__(self, description_path, robot, interface, channel, stale_s, logger):
        import can
        self._robot, self._stale_s, self._logger = robot, stale_s, logger
        self.decoder = load_can_description(description_path, robot.joint_names,
                                            robot.joint_types)
        self.hardware_id = f'{interface}:{channel}'
        self.counts = Counter()
        self._values, self._lock = {}, threading.Lock()
        self._bus = can.Bus(interface=interface, channel=channel)
        started = False
        try:
            self.decoder.start(self._bus)
            started = True
        finally:
            if not started:
                self._bus.shutdown()
        self._notifier = can.Notifier(self._bus, [self._on_frame])
        logger.info(f'can source: {self.hardware_id}, {self.decoder.summary}')

    def _on_frame(self, message):
        try:
            decoded = self.decoder.decode(message)
        except FrameRefused as err:
            with self._lock:
                self.counts[f'refused:{err.reason}'] += 1
            self._logger.warning(f'CAN frame refused: {err}', throttle_duration_sec=5.0)
            return
        if decoded:
            now = time.monotonic()
            with self._lock:
                self.counts['frames'] += 1
                self._values.update({joint: (value, now) for joint, value in decoded.items()})

    def waiting_for(self, now_s) -> dict:
        """Return {joint: why its reading cannot be published now}: empty when all can."""
        with self._lock:
            values = dict(self._values)
        waiting = self.decoder.problems(now_s)
        for name in self._robot.joint_names:
            if name in waiting:
                continue
            if name not in values:
                waiting[name] = 'no reading yet'
            elif now_s - values[name][1] > self._stale_s:
                waiting[name] = f'no reading for {now_s - values[name][1]:.1f} s'
        return waiting

    def reading(self):
        """Return the joints' readings (rad, m) to publish, or None (logged, counted)."""
        robot = self._robot
        now = time.monotonic()
        waiting = self.waiting_for(now)
        if waiting:
            self._logger.warning('CAN readings not published: ' + '; '.join(
                f'{joint}: {why}' for joint, why in waiting.items()), throttle_duration_sec=5.0)
            return None
        with self._lock:
            positions = [self._values[name][0] for name in robot.joint_names]
        problem = first_limit_problem(positions, robot.joint_names, robot.joint_types,
                                      robot.joint_limits)
        if problem is not None:
            with self._lock:
                self.counts['out_of_limits'] += 1
            self._logger.warning(f'CAN reading not published: {problem[2]} (check the scale '
                                 'or the unit of the CAN description)',
                                 throttle_duration_sec=5.0)
            return None
        return positions

    def status(self) -> DiagnosticStatus:
        """Return the source's DiagnosticStatus: ERROR naming the joints it waits for."""
        waiting = self.waiting_for(time.monotonic())
        status = DiagnosticStatus(name='joint_state_node: can', hardware_id=self.hardware_id)
        if waiting:
            status.level = DiagnosticStatus.ERROR
            status.message = 'no usable reading of ' + ', '.join(
                f'{joint} ({why})' for joint, why in waiting.items())
        else:
            status.level, status.message = DiagnosticStatus.OK, 'every joint read'
        with self._lock:
            counts = dict(self.counts)
        status.values = [KeyValue(key=f'waiting/{joint}', value=why)
                         for joint, why in waiting.items()]
        status.values += [KeyValue(key=key, value=str(n)) for key, n in sorted(counts.items())]
        return status

    def close(self):
        """Stop the reader, the decoder's SYNC, and the bus."""
        self._notifier.stop()
        self.decoder.stop()
        self._bus.shutdown()
