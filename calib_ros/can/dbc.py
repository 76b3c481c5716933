# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
A CAN description by the machine's DBC file, decoded by cantools.

::

    dbc: machine.dbc            # relative to the description's own file
    joints:
      boom_swing: {signal: BoomSwingAngle}                  # its message found by the name
      boom_lift: {message: BoomStatus, signal: LiftAngle}   # where several messages have it
      mast_roll: {signal: RollRaw, unit: deg}               # where the file gives no unit

Names, scale, offset, multiplexing and J1939 parameter groups come from the file: a J1939
message's frames are matched by their PGN, whatever their priority and source address; the
reading is converted to rad or m by the signal's unit (:data:`~calib_ros.can.frames.
UNIT_FACTORS`), and a unit that cannot be converted is refused.
"""

import difflib
from pathlib import Path

from calib_ros.can.frames import FrameRefused, JointDecoder, si_factor
from calib_ros.errors import ConfigError

_FIELDS = {'signal', 'message', 'unit'}


def _key(frame_id: int, is_extended: bool, j1939: bool):
    """Return the lookup key of a frame: its PGN for J1939, else its id and format."""
    if j1939:
        from cantools.j1939 import pgn_from_frame_id
        return 'pgn', pgn_from_frame_id(frame_id)
    return 'id', frame_id, is_extended


class DbcDecoder(JointDecoder):
    """The joints' signals of a DBC file, by message; cantools decodes each frame."""

    def __init__(self, description, joint_names, joint_types, base_dir='.'):
        import cantools
        path = Path(base_dir) / str(description['dbc'])
        try:
            database = cantools.database.load_file(path, database_format='dbc', strict=True)
        except (OSError, cantools.database.UnsupportedDatabaseFormatError,
                cantools.database.Error) as err:
            raise ConfigError(f'DBC file {path}: cannot read it: {err}') from err
        joints = description.get('joints')
        if not isinstance(joints, dict) or set(joints) != set(joint_names):
            raise ConfigError(f'DBC description: joints {sorted(joints or {})}; expected '
                              f'{list(joint_names)}')
        self._messages = {}
        for name, kind in zip(joint_names, joint_types):
            spec = joints[name]
            if not isinstance(spec, dict) or 'signal' not in spec or set(spec) - _FIELDS:
                raise ConfigError(f'DBC description: {name}: expected keys signal and '
                                  f'optionally message, unit; got {spec!r}')
            message, signal = self._find(database, path, name, spec)
            unit = signal.unit or ''
            if spec.get('unit') is not None and unit and spec['unit'] != unit:
                raise ConfigError(f'DBC description: {name}: unit {spec["unit"]!r} given, but '
                                  f'{path.name} says {message.name}.{signal.name} is in '
                                  f'{unit!r}')
            factor = si_factor(unit or str(spec.get('unit', '')), kind,
                               f'DBC description: {name} ({message.name}.{signal.name})')
            key = _key(message.frame_id, message.is_extended_frame, message.protocol == 'j1939')
            self._messages.setdefault(key, (message, []))[1].append((name, signal.name, factor))
        self.summary = (f'DBC file {path.name}, messages '
                        + ', '.join(sorted(m.name for m, _ in self._messages.values())))

    @staticmethod
    def _find(database, path, joint, spec):
        """Return the (message, signal) that ``spec`` names; ConfigError if none or several."""
        wanted, in_message = spec['signal'], spec.get('message')
        messages = database.messages
        if in_message is not None:
            messages = [m for m in messages if m.name == in_message]
            if not messages:
                close = difflib.get_close_matches(str(in_message),
                                                  [m.name for m in database.messages])
                raise ConfigError(f'DBC description: {joint}: {path.name} has no message '
                                  f'{in_message!r}' + (f' (close: {", ".join(close)})'
                                                       if close else ''))
        found = [(m, s) for m in messages for s in m.signals if s.name == wanted]
        if not found:
            close = difflib.get_close_matches(str(wanted),
                                              [s.name for m in messages for s in m.signals])
            raise ConfigError(f'DBC description: {joint}: {path.name} has no signal '
                              f'{wanted!r}' + (f' in {in_message}' if in_message else '')
                              + (f' (close: {", ".join(close)})' if close else ''))
        if len(found) > 1:
            raise ConfigError(f'DBC description: {joint}: signal {wanted!r} is in messages '
                              f'{", ".join(m.name for m, _ in found)} of {path.name}: name '
                              'one as message:')
        return found[0]

    def decode(self, message) -> dict:
        import cantools
        entry = None
        if message.is_extended_id:
            entry = self._messages.get(_key(message.arbitration_id, True, True))
        entry = entry or self._messages.get(_key(message.arbitration_id,
                                                 message.is_extended_id, False))
        if entry is None:
            return {}
        described, signals = entry
        data = bytes(message.data)
        if len(data) != described.length:
            raise FrameRefused('dlc', f'{described.name}: {len(data)} bytes, the DBC file '
                                      f'says {described.length}')
        try:
            decoded = described.decode(data, decode_choices=False)
        except cantools.database.DecodeError as err:
            reason = 'multiplexer' if 'multiplexer' in str(err) else 'undecodable'
            raise FrameRefused(reason, f'{described.name}: {err}') from err
        return {joint: float(decoded[signal]) * factor for joint, signal, factor in signals
                if signal in decoded}
