# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The command line's parser: every command and its options.

The method settings' options are made from their one table
(:func:`calib_ros.methods.settings.settings_table`), which docs/cli.md tabulates
(:func:`settings_reference`).
"""

import argparse

from calib_ros.cli.experiment import ADJOINT_TABLES, cmd_experiment, TABLES
from calib_ros.cli.files import (
    cmd_calibrate, cmd_compensate, cmd_evaluate, cmd_export_urdf, cmd_plan_poses, cmd_register,
    cmd_report, cmd_simulate)
from calib_ros.cli.graph import cmd_demo, cmd_record, cmd_record_twin, cmd_replay
from calib_ros.kinematics.robot import BUILT_IN
from calib_ros.methods.registry import method_names
from calib_ros.methods.settings import settings_table


def add_setting_options(command) -> None:
    """Add an option for each method setting (``settings_table``), in the command line's units."""
    for setting in settings_table():
        units = f' ({setting.cli_units})' if setting.cli_units else \
            f' ({setting.units})' if setting.units else ''
        text = f'{setting.applies_to}: {setting.meaning}{units}'
        if setting.value_type is bool:
            command.add_argument(setting.cli, dest=setting.name,
                                 action='store_false' if setting.default else 'store_true',
                                 help=text)
            continue
        default = setting.cli_default() if setting.cli_default else \
            setting.to_cli(setting.default)
        command.add_argument(setting.cli, dest=setting.name, type=setting.value_type,
                             default=default, choices=setting.choices or None,
                             help=f'{text} (default: {default})')


def settings_reference() -> str:
    """Return the method settings as docs/cli.md tabulates them (test_docs checks it)."""
    rows = ['| option | parameter (calibrator) | argument (methods) | methods | default | '
            'meaning |', '|---|---|---|---|---|---|']
    for setting in settings_table():
        if setting.value_type is bool:
            default = '(flag)'
        elif setting.cli_default:
            default = 'one per core'
        else:
            default = f'`{setting.to_cli(setting.default):g}`' if setting.cli_units else \
                f'`{setting.default}`'
        units = f' ({setting.cli_units})' if setting.cli_units else ''
        choices = f' One of: {", ".join(setting.choices)}.' if setting.choices else ''
        argument = f'`{setting.argument}`' if setting.argument else '(see meaning)'
        rows.append(f'| `{setting.cli}`{units} | `{setting.name}` | {argument} | '
                    f'{setting.applies_to} | {default} | {setting.meaning}{choices} |')
    return '\n'.join(rows) + '\n'


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='python -m calib_ros',
        description='Calibrate heavy-duty arms from laser-tracker measurements (SI units in, '
                    'millimetres in reports).')
    commands = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    def method_options(command):
        command.add_argument('--method', default='elga-relm', choices=method_names())
        command.add_argument('--seed', type=int, default=None,
                             help='seed of every random stage (default: drawn and recorded)')
        add_setting_options(command)
        command.add_argument('--exclude-outliers', action='store_true',
                             help='lm*, auto: refit without the samples a first fit flags')

    def robot_option(command):
        command.add_argument('--robot', default='roof_bolter',
                             help=f'robot description (YAML or URDF) or a built-in robot: '
                                  f'{", ".join(BUILT_IN)} (default roof_bolter; its '
                                  'description is config/roof_bolter.yaml)')
        command.add_argument('--base-link', default=None,
                             help='URDF: the first link of the chain (default: the root)')
        command.add_argument('--tip-link', default=None,
                             help='URDF: the measured link (default: the only leaf)')

    def twin_options(command):
        command.add_argument('--seed', type=int, default=None, help='twin seed (default 0)')
        command.add_argument('--config',
                             help='twin YAML file (see calib_ros/data/twin_default.yaml)')
        command.add_argument('--split', choices=('sample', 'pose'),
                             help='test samples drawn at random, or whole poses held out')

    simulate = commands.add_parser('simulate', help='run the protocol on the digital twin')
    simulate.add_argument('--out', required=True, help='directory for train.csv and test.csv')
    twin_options(simulate)
    simulate.set_defaults(run=cmd_simulate)

    calibrate = commands.add_parser('calibrate', help='fit a calibration model')
    calibrate.add_argument('--data', required=True, help='training CSV')
    calibrate.add_argument('--out', required=True, help='model file to write (JSON)')
    method_options(calibrate)
    robot_option(calibrate)
    calibrate.set_defaults(run=cmd_calibrate)

    evaluate = commands.add_parser('evaluate', help='errors of a model on a dataset')
    evaluate.add_argument('--model', required=True)
    evaluate.add_argument('--data', required=True)
    evaluate.add_argument('--json', action='store_true', help='print one JSON object')
    robot_option(evaluate)
    evaluate.set_defaults(run=cmd_evaluate)

    experiment = commands.add_parser('experiment', help="the paper's experiments on the twin")
    twin_options(experiment)
    experiment.add_argument('--paper', choices=('elga-relm', 'adjoint'), default='elga-relm',
                            help='elga-relm: the roof-bolter twin; adjoint: the iiwa twin')
    experiment.add_argument('--tables', default=None,
                            help=f'comma-separated from {",".join(TABLES)} (elga-relm, default '
                                 f'4) or {",".join(ADJOINT_TABLES)} (adjoint, default 2); or all')
    experiment.add_argument('--plots', help='adjoint: directory for the PNGs of Fig. 2-4')
    experiment.add_argument('--repeats', type=int, default=None,
                            help='runs per configuration (default: as the paper, 5 for Table 5)')
    experiment.add_argument('--no-auto', action='store_true',
                            help='Table 4 without the auto row (its CV of every method takes '
                                 'about a minute)')
    experiment.add_argument('--json', action='store_true', help='print one JSON object')
    experiment.set_defaults(run=cmd_experiment)
    report = commands.add_parser('report', help='an HTML report with plots of a model on data')
    report.add_argument('--model', required=True)
    report.add_argument('--data', required=True, help='CSV of held-out samples')
    report.add_argument('--out', required=True, help='directory for index.html and the PNGs')
    robot_option(report)
    report.set_defaults(run=cmd_report)

    export = commands.add_parser('export-urdf',
                                 help="write a model's identified geometry into a URDF")
    export.add_argument('--model', required=True)
    export.add_argument('--urdf', required=True, help="the robot's URDF (the nominal one)")
    export.add_argument('--out', required=True, help='the calibrated URDF to write')
    export.add_argument('--robot', default=None,
                        help='the description the model was fitted with (default: the URDF)')
    export.add_argument('--base-link', default=None, help='the first link of the chain')
    export.add_argument('--tip-link', default=None, help='the measured link')
    export.set_defaults(run=cmd_export_urdf)

    plan = commands.add_parser('plan-poses', help='D-optimal poses to measure')
    plan.add_argument('--n', type=int, default=80, help='poses to plan (default 80)')
    plan.add_argument('--out', required=True, help='CSV of poses (header: the joint names)')
    plan.add_argument('--candidates', type=int, default=3000, help='random candidates')
    plan.add_argument('--seed', type=int, default=0)
    robot_option(plan)
    plan.set_defaults(run=cmd_plan_poses)

    compensate = commands.add_parser(
        'compensate', help='joint commands whose calibrated position reaches the targets')
    compensate.add_argument('--model', required=True)
    target = compensate.add_mutually_exclusive_group(required=True)
    target.add_argument('--target', help='one target x,y,z in m (base frame)')
    target.add_argument('--targets', help='CSV x,y,z in m: a trajectory, solved in order')
    compensate.add_argument('--start', help='CSV with the joint columns: the start command '
                                            '(default: the middle of the joint limits)')
    compensate.add_argument('--out', help='CSV of commands (joint columns and the target)')
    robot_option(compensate)
    compensate.set_defaults(run=cmd_compensate)
    register = commands.add_parser(
        'register', help='fit the tracker-to-base transform (Eq. 12) from reference points')
    register.add_argument('--tracker', required=True,
                          help='CSV x,y,z: the reference points measured by the tracker')
    register.add_argument('--base', required=True,
                          help='CSV x,y,z: the same points, same order, in the base frame')
    register.add_argument('--units', choices=('m', 'mm'), default='m')
    register.add_argument('--out', required=True, help='ROS parameter file to write (YAML)')
    register.set_defaults(run=cmd_register)

    record_twin = commands.add_parser('record-twin', help='record a twin session to a bag')
    record_twin.add_argument('--out', required=True, help='rosbag2 directory to create')
    record_twin.add_argument('--seed', type=int, default=0)
    record_twin.add_argument('--poses', type=int, default=80)
    record_twin.add_argument('--repeats', type=int, default=6)
    record_twin.add_argument('--joint-rate', type=float, default=50.0, help='Hz')
    record_twin.add_argument('--tracker-rate', type=float, default=20.0, help='Hz, in dwells')
    record_twin.add_argument('--faulty', action='store_true',
                             help='inject the faults of bags/faulty (see bags/README.md)')
    record_twin.add_argument('--config', default='',
                             help="the twin's YAML settings (default: the robot's default twin)")
    record_twin.add_argument('--namespace', default='/',
                             help='the namespace of the recorded topics, as a node there '
                                  'publishes them (default /: /joint_states, /tracker/points)')
    robot_option(record_twin)
    record_twin.set_defaults(run=cmd_record_twin)

    record = commands.add_parser('record', help='record live topics to a bag (no rosbag2)')
    record.add_argument('--out', required=True, help='rosbag2 directory to create')
    record.add_argument('--topics', nargs='+', required=True)
    record.add_argument('--duration', type=float, help='seconds (default: until Ctrl-C)')
    record.set_defaults(run=cmd_record)

    replay = commands.add_parser('replay', help='replay a bag through the calibration')
    replay.add_argument('bag', help='rosbag2 directory, .mcap or .db3 file')
    replay.add_argument('--headless', action='store_true',
                        help='in-process, without DDS, faster than real time')
    replay.add_argument('--data-dir', help='keep the sample store here (default: temporary)')
    replay.add_argument('--json', action='store_true', help='print one JSON object')
    replay.add_argument('--joint-topic', default='/joint_states',
                        help='the joint states in the bag (a relative name is in the root '
                             'namespace; default /joint_states)')
    replay.add_argument('--point-topic', default='/tracker/points',
                        help='the tracker points in the bag (default /tracker/points)')
    replay.add_argument('--frame-id', default='base_link',
                        help='frame_id of the tracker points (as the calibrator parameter)')
    method_options(replay)
    robot_option(replay)
    replay.set_defaults(run=cmd_replay)

    demo = commands.add_parser('demo', help='the three ROS 2 nodes live on the twin')
    demo.add_argument('--real-time-factor', type=float, default=30.0,
                      help='how much faster than real time the twin runs (default 30)')
    demo.add_argument('--poses', type=int, default=80, help='poses of the campaign')
    demo.add_argument('--repeats', type=int, default=6, help='passes over the poses')
    demo.add_argument('--fresh', type=int, default=5, help='fresh poses shown at the end')
    demo.add_argument('--guided', action='store_true', help='the campaign follows the '
                      "calibrator's next poses (at most --poses) until it says enough")
    demo.add_argument('--out', help='directory for the node logs and data (default: temp)')
    demo.add_argument('--method', default=None, choices=method_names(),
                      help="the calibrator's method (default: elga-relm for the roof bolter, "
                           'adjoint-ridge for another arm)')
    robot_option(demo)
    demo.set_defaults(run=cmd_demo)
    return parser
