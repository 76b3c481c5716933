# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Read a CAN description file: a byte map, a DBC file's signals or CANopen devices."""

from pathlib import Path

from calib_ros.can.byte_map import ByteMap
from calib_ros.errors import ConfigError


def can_decoder(description, joint_names, joint_types, base_dir='.'):
    """Return the :class:`~calib_ros.can.frames.JointDecoder` of a parsed description."""
    if not isinstance(description, dict):
        raise ConfigError('CAN description: expected a mapping with joints:, dbc: and '
                          'joints:, or canopen:')
    if 'canopen' in description:
        from calib_ros.can.canopen_devices import CanopenDecoder
        if set(description) != {'canopen'}:
            raise ConfigError('CAN description: canopen: takes no other keys beside it, got '
                              f'{sorted(set(description) - {"canopen"})}')
        return CanopenDecoder(description, joint_names, joint_types, base_dir)
    if 'dbc' in description:
        from calib_ros.can.dbc import DbcDecoder
        if set(description) != {'dbc', 'joints'}:
            raise ConfigError('CAN description: dbc: takes joints: and no other key, got '
                              f'{sorted(description)}')
        return DbcDecoder(description, joint_names, joint_types, base_dir)
    return ByteMap(description, joint_names)


def load_can_description(path, joint_names, joint_types):
    """Read a CAN description YAML file (safe loader); ConfigError names the file and why."""
    import yaml
    path = Path(path)
    try:
        description = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as err:
        raise ConfigError(f'{path}: cannot read the CAN description: {err}') from err
    try:
        return can_decoder(description, joint_names, joint_types, path.parent)
    except ConfigError as err:
        raise ConfigError(f'{path}: {err}') from err
