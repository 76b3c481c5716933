# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The contract of a CAN description's decoder, and the units its readings are converted from.

A decoder takes python-can messages (``arbitration_id``, ``data``, ``is_extended_id``,
``timestamp``) and returns the joint readings they carry, rad or m (REP 103). A frame it
cannot read is refused with :class:`FrameRefused` and a short ``reason`` (``dlc``,
``multiplexer``, ...) that the node counts; frames of other devices are not its concern and
give nothing.
"""

import math

from calib_ros.errors import ConfigError

#: Units a reading may come in, and the factor to SI, by the joint's kind (REP 103).
UNIT_FACTORS = {
    'revolute': {'rad': 1.0, 'mrad': 1e-3, 'deg': math.pi / 180, 'degree': math.pi / 180,
                 'degrees': math.pi / 180, '°': math.pi / 180},
    'prismatic': {'m': 1.0, 'cm': 1e-2, 'mm': 1e-3, 'um': 1e-6, 'µm': 1e-6},
}


class FrameRefused(ValueError):
    """A frame of the description that cannot be read; ``reason`` is its counter's name."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


def si_factor(unit: str, kind: str, where: str) -> float:
    """Return the factor from ``unit`` to rad or m for a joint of ``kind``, or refuse it."""
    factors = UNIT_FACTORS[kind]
    factor = factors.get(unit.strip())
    if factor is None:
        raise ConfigError(f'{where}: unit {unit!r} cannot be converted to '
                          f'{"rad" if kind == "revolute" else "m"} for a {kind} joint '
                          f'(known: {", ".join(factors)}); give the reading\'s unit in the '
                          'description as unit: if the file has none')
    return factor


class JointDecoder:
    """
    A CAN description's decoder: frames in, joint readings (rad or m) out.

    ``decode`` is called from the bus's reader thread for every frame. ``start`` and
    ``stop`` attach it to the bus (a CANopen master sends SYNC and NMT commands);
    ``problems`` names the joints whose readings cannot be used now, and why, beyond their
    age (a CANopen device whose heartbeat stopped).
    """

    #: What the description is, for the log: 'byte map', 'DBC file ...', 'CANopen ...'.
    summary = ''

    def decode(self, message) -> dict:
        """Return {joint: value} carried by python-can ``message``; raise FrameRefused."""
        raise NotImplementedError

    def start(self, bus) -> None:
        """Attach to the python-can ``bus`` (nothing to send by default)."""

    def stop(self) -> None:
        """Stop whatever :meth:`start` began."""

    def problems(self, now_s: float) -> dict:
        """Return {joint: why its readings cannot be used} at monotonic time ``now_s``."""
        return {}
