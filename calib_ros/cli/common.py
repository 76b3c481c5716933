# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
What the commands share.

The twin's configuration, the robot and the method's settings of the options, and the
tables' metric columns.
"""

from calib_ros.kinematics.robot import load_robot
from calib_ros.methods.settings import method_settings, settings_table
from calib_ros.metrics import AXES
from calib_ros.sim.twin_config import TwinConfig


def twin_config(args) -> TwinConfig:
    config = TwinConfig.from_yaml(args.config) if args.config else TwinConfig()
    overrides = {}
    if args.seed is not None:
        overrides['seed'] = args.seed
    if getattr(args, 'split', None):
        overrides['split'] = args.split
    return TwinConfig.from_mapping({**vars(config), **overrides}) if overrides else config


def metric_headers():
    return ['', *(f'{m} {a}' for m in ('RMSE', 'MAE', 'MAXE') for a in AXES), 'RMSE total']


def metric_row(label, metrics):
    return [label, *metrics['rmse'], *metrics['mae'], *metrics['maxe'], metrics['rmse_total']]


def method_settings_of(args) -> dict:
    """Return the method's keyword arguments for the options given (:mod:`method_settings`)."""
    values = {setting.name: setting.from_cli(getattr(args, setting.name))
              for setting in settings_table()}
    settings = method_settings(args.method, values)
    if args.method != 'rigid':   # the rigid fit draws nothing: no seed to record
        settings['seed'] = args.seed
    return settings


def robot_of(args):
    """Return the robot of ``--robot`` (and ``--base-link``/``--tip-link`` for a URDF)."""
    return load_robot(args.robot, args.base_link, args.tip_link)
