# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The commands on files.

simulate, calibrate, evaluate, compensate, report, export-urdf, plan-poses and register: CSV
files, model files, robot descriptions and reports in, the same out.
"""

import json
from pathlib import Path

from calib_ros.cli.common import (
    method_settings_of, metric_headers, metric_row, robot_of, twin_config)
from calib_ros.errors import CalibRosError
from calib_ros.kinematics.registration import fit_rigid_transform
from calib_ros.kinematics.robot import load_robot
from calib_ros.kinematics.roof_bolter import RoofBolterKinematics
from calib_ros.methods.registry import check_method, evaluate_model, make_method
from calib_ros.methods.selection import session_labels
from calib_ros.metrics import error_metrics, MM
from calib_ros.reporting.summary import fade_notes, outlier_rows
from calib_ros.reporting.tables import format_table
from calib_ros.sim.twin import error_floor, RoofBolterTwin
from calib_ros.sim.twin_config import TwinConfig
from calib_ros.workflow.compensation import solve_trajectory
from calib_ros.workflow.dataset import (
    atomic_write_text, coverage_warnings, read_csv, read_joint_columns, read_point_columns)
from calib_ros.workflow.model_io import load_model, model_document, save_model
from calib_ros.workflow.planning import plan_poses
from calib_ros.workflow.reach import campaign_reach, measured_beyond, reach_warning
import numpy as np


def cmd_simulate(args) -> int:
    config = twin_config(args)
    twin = RoofBolterTwin(config)
    experiment = twin.experiment()
    out = Path(args.out)
    experiment.train.to_dataset().to_csv(out / 'train.csv')
    experiment.test.to_dataset().to_csv(out / 'test.csv')
    summary = {'split': experiment.split, 'seed': config.seed, 'units': 'mm',
               'n_train': len(experiment.train.stamps), 'n_test': len(experiment.test.stamps)}
    for name, part in (('train', experiment.train), ('test', experiment.test)):
        nominal = twin.kinematics.position(part.readings)
        summary[name] = {'before': error_metrics((part.measured - nominal) * MM),
                         'floor': error_metrics(error_floor(part) * MM)}
    (out / 'simulation.json').write_text(json.dumps(summary, indent=1) + '\n', encoding='utf-8')
    print(f'wrote {out / "train.csv"} ({summary["n_train"]} samples) and {out / "test.csv"} '
          f'({summary["n_test"]} samples), split by {experiment.split}; seed {config.seed}')
    print(format_table(metric_headers(), [
        metric_row('test, design model (mm)', summary['test']['before']),
        metric_row('test, irreducible floor (mm)', summary['test']['floor'])]))
    return 0


def cmd_calibrate(args) -> int:
    robot = robot_of(args)
    check_method(args.method, robot)
    settings = method_settings_of(args)
    make_method(args.method, robot, **settings)   # a refused setting, before the data
    dataset = read_csv(args.data, robot)

    def fit(joints, positions, sessions):
        return make_method(args.method, robot, **settings).fit(joints, positions, sessions)

    sessions = session_labels(dataset.stamps)
    model = fit(dataset.joints, dataset.positions, sessions)
    outliers = outlier_rows(model)
    if outliers.size:
        print(f'{outliers.size} training samples beyond the robust threshold, at stamps '
              + ', '.join(f'{stamp:.3f}' for stamp in dataset.stamps[outliers]) + ' s')
        if args.exclude_outliers:
            keep = np.setdiff1d(np.arange(len(dataset)), outliers)
            dataset, sessions = dataset.subset(keep), sessions[keep]
            model = fit(dataset.joints, dataset.positions, sessions)
            print(f'refitted on the other {len(dataset)} samples')
    training = evaluate_model(model, dataset)
    document = model_document(model, dataset, training)
    document['beyond_campaign'] = campaign_reach(
        fit, dataset.joints, dataset.positions, robot.joint_names, robot.joint_types,
        robot.joint_limits, sessions, predicted_rmse=measured_beyond(model))
    save_model(document, args.out)
    # The rigid fit draws nothing: a seed it did not use is not printed.
    seed = '' if model.seed_ is None else f', seed {model.seed_}'
    print(f'{args.method} for {robot.name}: {len(dataset)} training samples{seed} '
          f'-> {args.out}')
    for text in coverage_warnings(dataset.joints, robot.joint_names, robot.joint_types,
                                  robot.joint_limits):
        print(f'warning: {text}')
    reach = reach_warning(document['beyond_campaign'])
    if reach:
        print(f'warning: {reach}')
    print('\n'.join(model.summary_lines()))
    print(format_table(metric_headers(), [
        metric_row('training, before (mm)', training['before']),
        metric_row('training, after (mm)', training['after'])]))
    return 0


def cmd_evaluate(args) -> int:
    robot = robot_of(args)
    model = load_model(args.model, robot)
    dataset = read_csv(args.data, robot)
    report = evaluate_model(model, dataset)
    if args.json:
        print(json.dumps(report))
        return 0
    print(f'{model.method} model {args.model} on {args.data} ({report["n"]} samples)')
    print(format_table(metric_headers(), [
        metric_row('before (nominal model, mm)', report['before']),
        metric_row('after (calibrated, mm)', report['after']),
        ['reduction (%)', *report['reduction_pct']['rmse'], *report['reduction_pct']['mae'],
         *report['reduction_pct']['maxe'], '']]))
    for note in fade_notes(model, dataset.joints):
        print(note)
    distance = report['before']['distance'], report['after']['distance']
    print('distance error (mm): mean {:.3f} -> {:.3f}, std {:.3f} -> {:.3f}, max {:.3f} -> '
          '{:.3f}'.format(*(d[key] for key in ('mean', 'std', 'max') for d in distance)))
    return 0


def cmd_compensate(args) -> int:
    robot = robot_of(args)
    model = load_model(args.model, robot)
    if args.target:
        try:
            targets = np.array([[float(v) for v in args.target.split(',')]])
        except ValueError:
            targets = np.zeros((0, 3))
        if targets.shape != (1, 3):
            raise CalibRosError(f'--target: expected x,y,z in metres, got {args.target!r}')
    else:
        _, targets = read_point_columns(args.targets, stamped=False)
    start = robot.joint_limits.mean(axis=1)
    if args.start:
        _, rows = read_joint_columns(args.start, robot, stamped=False)
        start = rows[0]
    commands = solve_trajectory(model.predict, targets, start, robot.joint_limits)
    reached = model.predict(commands)
    lines = [','.join([*robot.joint_names, 'x', 'y', 'z'])]
    lines += [','.join(repr(float(v)) for v in (*command, *target))
              for command, target in zip(commands, targets)]
    text = '\n'.join(lines) + '\n'
    if args.out:
        atomic_write_text(args.out, text)
        print(f'{len(commands)} commands written to {args.out} (joints in rad and m); model '
              f'error at the targets at most '
              f'{np.max(np.linalg.norm(reached - targets, axis=1)) * MM:.3f} mm')
    else:
        print(text, end='')
    return 0


def cmd_report(args) -> int:
    from calib_ros.reporting.report import write_report
    robot = robot_of(args)
    model = load_model(args.model, robot)
    dataset = read_csv(args.data, robot)
    path = write_report(model, dataset, args.out,
                        title=f'Calibration report: {Path(args.model).name} on '
                              f'{Path(args.data).name}')
    print(f'wrote {path} (open it in a browser)')
    return 0


def cmd_export_urdf(args) -> int:
    from calib_ros.workflow.urdf_export import export_urdf
    urdf = Path(args.urdf)
    robot = load_robot(args.robot or urdf, args.base_link, args.tip_link)
    model = load_model(args.model, robot)
    try:
        text = urdf.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        raise CalibRosError(f'{urdf}: cannot read the URDF: {err}') from err
    calibrated, notes = export_urdf(text, model, args.base_link, args.tip_link, str(urdf))
    atomic_write_text(Path(args.out), calibrated)
    print(f'wrote {args.out}: the geometry of {Path(args.model).name} in {urdf.name}')
    for note in notes:
        print(f'note: {note}')
    return 0


def cmd_plan_poses(args) -> int:
    robot = robot_of(args)
    if isinstance(robot, RoofBolterKinematics):
        # The twin's workspace, the roof bolter's usual one, within this machine's limits.
        limits = robot.joint_limits
        ranges = np.clip(TwinConfig().workspace, limits[:, :1], limits[:, 1:])
    else:
        ranges = robot.joint_limits * 0.9
    plan = plan_poses(robot, args.n, ranges, args.candidates, args.seed)
    lines = [','.join(robot.joint_names)] + [','.join(repr(float(v)) for v in row)
                                             for row in plan['joints']]
    atomic_write_text(args.out, '\n'.join(lines) + '\n')
    planned, random = plan['planned'], plan['random']
    print(f'{args.n} poses for {robot.name} ({len(plan["names"])} identifiable parameters) '
          f'-> {args.out}')
    print(format_table(['design', 'log det', 'condition number', 'mean std per unit noise'], [
        ['D-optimal (planned)', planned['log_det'], planned['condition_number'],
         planned['mean_std_per_noise']],
        ['random, same count (mean of 10)', random['log_det'], random['condition_number'],
         random['mean_std_per_noise']]]))
    ratio = random['mean_std_per_noise'] / planned['mean_std_per_noise']
    print(f'parameter standard deviations: {ratio:.2f}x smaller than with random poses; '
          f'drive them with joint_state_node -p plan_file:={args.out}')
    return 0


def cmd_register(args) -> int:
    scale = {'m': 1.0, 'mm': 1e-3}[args.units]
    _, tracker = read_point_columns(args.tracker, stamped=False, scale=scale)
    _, base = read_point_columns(args.base, stamped=False, scale=scale)
    transform, rms = fit_rigid_transform(tracker, base)
    translation = [float(v) for v in transform.translation]
    rotation = [float(v) for v in transform.quaternion()]
    text = (f'# python -m calib_ros register: {len(tracker)} reference points, RMS residual '
            f'{rms * MM:.3f} mm\n'
            f'# p_base = R(tracker_to_base_rotation) p_tracker + tracker_to_base_translation (m)\n'
            'tracker_bridge:\n  ros__parameters:\n'
            f'    tracker_to_base_translation: {translation!r}\n'
            f'    tracker_to_base_rotation: {rotation!r}\n')
    atomic_write_text(args.out, text)
    print(f'registered {len(tracker)} reference points: RMS residual {rms * MM:.3f} mm; '
          f'parameters written to {args.out}')
    return 0
