# Copyright 2026 The calib_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Command-line interface: ``python -m calib_ros <command>``.

Commands: ``simulate`` (twin -> train.csv, test.csv), ``calibrate`` (CSV -> model file),
``evaluate`` (model + CSV -> errors before and after), ``experiment`` (the paper's tables on
the twin). Interfaces are SI; printed reports are in millimetres. Errors of the user's making
(bad files, bad settings) print one line naming the problem and exit with status 2.
"""

import argparse
import json
from pathlib import Path
import sys

from calib_ros.errors import CalibRosError
from calib_ros.kinematics.registration import fit_rigid_transform
from calib_ros.kinematics.robot import BUILT_IN, load_robot
from calib_ros.kinematics.roof_bolter import RoofBolterKinematics
from calib_ros.methods.registry import check_method, evaluate_model, make_method, METHODS
from calib_ros.methods.settings import method_settings, SETTINGS
from calib_ros.metrics import AXES, error_metrics, MM
from calib_ros.reporting.summary import fade_notes, model_summary, outlier_rows
from calib_ros.reporting.tables import format_table
from calib_ros.sim.arm_twin import ArmTwinConfig
from calib_ros.sim.paper import adjoint as adjoint_paper, elga_relm as elga_relm_paper
from calib_ros.sim.twin import error_floor, NONGEOMETRIC_CONFIG, RoofBolterTwin, TwinConfig
from calib_ros.workflow.compensation import solve_trajectory
from calib_ros.workflow.dataset import (
    atomic_write_text, coverage_warnings, read_csv, read_joint_columns, read_point_columns)
from calib_ros.workflow.model_io import load_model, model_document, save_model
from calib_ros.workflow.planning import plan_poses
import numpy as np
from threadpoolctl import threadpool_limits

TABLES = ('4', '5', '3', '7', '2', 'fig5', '6', 'residual')
ADJOINT_TABLES = ('2', '3')


def _twin_config(args) -> TwinConfig:
    config = TwinConfig.from_yaml(args.config) if args.config else TwinConfig()
    overrides = {}
    if args.seed is not None:
        overrides['seed'] = args.seed
    if getattr(args, 'split', None):
        overrides['split'] = args.split
    return TwinConfig.from_mapping({**vars(config), **overrides}) if overrides else config


def _metric_headers():
    return ['', *(f'{m} {a}' for m in ('RMSE', 'MAE', 'MAXE') for a in AXES), 'RMSE total']


def _metric_row(label, metrics):
    return [label, *metrics['rmse'], *metrics['mae'], *metrics['maxe'], metrics['rmse_total']]


def cmd_simulate(args) -> int:
    config = _twin_config(args)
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
    print(format_table(_metric_headers(), [
        _metric_row('test, design model (mm)', summary['test']['before']),
        _metric_row('test, irreducible floor (mm)', summary['test']['floor'])]))
    return 0


def _method_settings(args) -> dict:
    """Return the method's keyword arguments for the options given (:mod:`method_settings`)."""
    values = {setting.name: setting.from_cli(getattr(args, setting.name))
              for setting in SETTINGS}
    settings = method_settings(args.method, values)
    if args.method != 'rigid':   # the rigid fit draws nothing: no seed to record
        settings['seed'] = args.seed
    return settings


def add_setting_options(command) -> None:
    """Add an option for each method setting (:data:`SETTINGS`), in the command line's units."""
    for setting in SETTINGS:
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
    rows = ['| option | parameter (calibrator) | methods | default | meaning |',
            '|---|---|---|---|---|']
    for setting in SETTINGS:
        if setting.value_type is bool:
            default = '(flag)'
        elif setting.cli_default:
            default = 'one per core'
        else:
            default = f'`{setting.to_cli(setting.default):g}`' if setting.cli_units else \
                f'`{setting.default}`'
        units = f' ({setting.cli_units})' if setting.cli_units else ''
        choices = f' One of: {", ".join(setting.choices)}.' if setting.choices else ''
        rows.append(f'| `{setting.cli}`{units} | `{setting.name}` | {setting.applies_to} | '
                    f'{default} | {setting.meaning}{choices} |')
    return '\n'.join(rows) + '\n'


def _robot(args):
    """Return the robot of ``--robot`` (and ``--base-link``/``--tip-link`` for a URDF)."""
    return load_robot(args.robot, args.base_link, args.tip_link)


def cmd_calibrate(args) -> int:
    robot = _robot(args)
    check_method(args.method, robot)
    model = make_method(args.method, robot, **_method_settings(args))
    dataset = read_csv(args.data, robot)
    model.fit(dataset.joints, dataset.positions)
    outliers = outlier_rows(model)
    if outliers.size:
        print(f'{outliers.size} training samples beyond the robust threshold, at stamps '
              + ', '.join(f'{stamp:.3f}' for stamp in dataset.stamps[outliers]) + ' s')
        if args.exclude_outliers:
            dataset = dataset.subset(np.setdiff1d(np.arange(len(dataset)), outliers))
            model = make_method(args.method, robot, **_method_settings(args))
            model.fit(dataset.joints, dataset.positions)
            print(f'refitted on the other {len(dataset)} samples')
    training = evaluate_model(model, dataset)
    save_model(model_document(model, dataset, training), args.out)
    # The rigid fit draws nothing: a seed it did not use is not printed.
    seed = '' if model.seed is None else f', seed {model.seed}'
    print(f'{args.method} for {robot.name}: {len(dataset)} training samples{seed} '
          f'-> {args.out}')
    for text in coverage_warnings(dataset.joints, robot.joint_names, robot.joint_types,
                                  robot.joint_limits):
        print(f'warning: {text}')
    print('\n'.join(model_summary(model)))
    print(format_table(_metric_headers(), [
        _metric_row('training, before (mm)', training['before']),
        _metric_row('training, after (mm)', training['after'])]))
    return 0


def cmd_evaluate(args) -> int:
    robot = _robot(args)
    model = load_model(args.model, robot)
    dataset = read_csv(args.data, robot)
    report = evaluate_model(model, dataset)
    if args.json:
        print(json.dumps(report))
        return 0
    print(f'{model.method} model {args.model} on {args.data} ({report["n"]} samples)')
    print(format_table(_metric_headers(), [
        _metric_row('before (nominal model, mm)', report['before']),
        _metric_row('after (calibrated, mm)', report['after']),
        ['reduction (%)', *report['reduction_pct']['rmse'], *report['reduction_pct']['mae'],
         *report['reduction_pct']['maxe'], '']]))
    for note in fade_notes(model, dataset.joints):
        print(note)
    distance = report['before']['distance'], report['after']['distance']
    print('distance error (mm): mean {:.3f} -> {:.3f}, std {:.3f} -> {:.3f}, max {:.3f} -> '
          '{:.3f}'.format(*(d[key] for key in ('mean', 'std', 'max') for d in distance)))
    return 0


def _print_table4(result):
    rows = result['rows']
    print(f'Table 4 - test-set errors, split by {result["split"]} '
          f'({result["n_train"]} train / {result["n_test"]} test samples, seed {result["seed"]})')
    print(format_table(_metric_headers(), [
        _metric_row('Before calibration (mm)', rows['before']),
        _metric_row('After ELGA (mm)', rows['elga']),
        _metric_row('After ELGA-RELM (mm)', rows['elga-relm']),
        ['After ELGA-RELM (%)', *result['reduction_pct']['rmse'], *result['reduction_pct']['mae'],
         *result['reduction_pct']['maxe'], ''],
        *(_metric_row(f'{"Method B, " if name.startswith("adjoint-") else ""}{name} (mm)',
                      rows[name])
          for name in rows if name.startswith(('adjoint-', 'lm', 'auto'))),
        _metric_row('Twin floor (mm)', rows['floor'])]))
    ratio = np.asarray(rows['elga-relm']['rmse']) / np.asarray(rows['floor']['rmse'])
    print('ELGA-RELM test RMSE / irreducible floor per axis: '
          + ', '.join(f'{a} {r:.2f}x' for a, r in zip(AXES, ratio)))
    for label, key in (('identified corrections', 'identified_mm'),
                       ("the twin's true offsets", 'true_mm')):
        print(f'{label + " (mm):":30s}' + ', '.join(
            f'Δ{n} {v:+4.0f}' for n, v in zip('abcdefgh', result[key])))
    print('(f and h act along one axis: only Δf - Δh is identifiable; ELGA also absorbs part '
          'of the gravity sag and sensor offsets into the geometry)')


def _print_table5(result):
    print(f'Table 5 - BP (MLPRegressor) vs ELM vs RELM on the ELGA residuals '
          f'(mean of {result["repeats"]} runs; times in ms, RMSE total in mm)')
    headers = ['nodes', *(f'{k} {n}' for k in ('fit ms', 'predict ms', 'train RMSE', 'test RMSE')
                          for n in ('BP', 'ELM', 'RELM'))]
    rows = []
    for row in result['rows']:
        rows.append([row['nodes'],
                     *(row[n]['fit_s'] * 1e3 for n in ('BP', 'ELM', 'RELM')),
                     *(row[n]['predict_s'] * 1e3 for n in ('BP', 'ELM', 'RELM')),
                     *(row[n]['train_rmse'] for n in ('BP', 'ELM', 'RELM')),
                     *(row[n]['test_rmse'] for n in ('BP', 'ELM', 'RELM'))])
    print(format_table(headers, rows))


def _print_table3(result):
    print(f'Table 3 - overfitting counts out of {result["repeats"]} runs (a run overfits when '
          f'its test RMSE exceeds the ELGA model alone, {result["baseline_test_rmse"]:.2f} mm)')
    rows = [['No regularization', *(f'{r["no_regularization"]}/{result["repeats"]}'
                                    for r in result['rows'])],
            ['Regularization', *(f'{r["regularization"]}/{result["repeats"]}'
                                 for r in result['rows'])]]
    print(format_table(['hidden nodes', *(r['nodes'] for r in result['rows'])], rows))


def _print_figure7(result):
    print(f'Fig. 7 - hidden nodes vs RMS_MAXE (Eq. 13, test set) and fit time '
          f'(mean of {result["repeats"]} runs)')
    print(format_table(['nodes', 'RMS_MAXE mm', 'fit ms'],
                       [[r['nodes'], r['rms_maxe'], r['fit_s'] * 1e3] for r in result['rows']]))


def _print_table2(result):
    print(f'Table 2 - activation functions, 140 nodes (mean of {result["repeats"]} runs)')
    print(format_table(['activation', 'fit ms', 'train RMSE', 'RMSE x', 'RMSE y', 'RMSE z',
                        'test RMSE'],
                       [[r['activation'], r['fit_s'] * 1e3, r['train_rmse'],
                         *r['train_rmse_axes'], r['test_rmse']] for r in result['rows']]))


def _print_figure5(result):
    print(f'Fig. 5 - GA variants, 50 generations ({result["repeats"]} runs each; fitness '
          f'J = 100 mm - RMSE)')
    rows = []
    for r in result['rows']:
        curve = r['median_run']['optimal']
        marks = [curve[i] for i in (0, 9, 24, len(curve) - 1)]
        rows.append([r['variant'], r['pop_size'], r['final_fitness_mean'],
                     r['final_fitness_best'], r['final_fitness_worst'], r['time_s'] * 1e3,
                     *marks])
    print(format_table(['variant', 'pop', 'final J mean', 'best', 'worst', 'ms/run',
                        'J gen 1', 'J gen 10', 'J gen 25', 'J gen 50'], rows))


def _print_adjoint_table2(result):
    print(f'Table 2 (Adjoint paper) - distance error (mm) on {result["n_test"]} test poses, '
          f'{result["n_train"]} training poses, iiwa twin seed {result["seed"]}')
    names = list(result['rows'])
    print(format_table(['', *names], [
        [statistic, *(f'{result["rows"][name][statistic]:.3f}' for name in names)]
        for statistic in ('mean', 'std', 'max')] + [
        ['mean reduction (%)', '', *(f'{result["reduction_pct_mean"][name]:.1f}'
                                     for name in names[1:])]]))
    print("('constant': the identified constant Adjoint errors alone; 'paper stages': per-pose "
          'parameters of Eq. 12 regressed without that stage)')


def _print_adjoint_table3(result):
    print(f'Table 3 (Adjoint paper) - distance error (mm) against the training-set size; '
          f'{result["folds"]}-fold CV repeated {result["repeats"]} times')
    names = [key for key in result['rows'][0] if key != 'size']
    statistics = ('mean', 'std', 'max')
    print(format_table(['size', *(f'{n} {s}' for n in names for s in statistics)],
                       [[row['size'], *(f'{row[n][s]:.3f}' for n in names for s in statistics)]
                        for row in result['rows']]))


def _print_table6(result):
    print(f'Table 6 - the "III" trajectory ({result["n_targets"]} targets), true mast-end '
          f'errors on the twin, commanded without and with pre-compensation (pose split, '
          f'seed {result["seed"]})')
    print(format_table(_metric_headers(), [
        _metric_row(f'{"uncompensated" if name == "nominal" else name} (mm)', row)
        for name, row in result['rows'].items()]))


def _residual_value(config, **kwargs):
    return elga_relm_paper.residual_value(
        {'default': config, 'non-geometric': TwinConfig.from_yaml(NONGEOMETRIC_CONFIG)},
        **kwargs)


def _print_residual_value(result):
    methods = result['methods']
    print('Residual stage - test RMSE total (mm), whole poses held out; the non-geometric twin '
          'adds a periodic extension-sensor error and boom torsion')
    print(format_table(['twin', 'seed', 'floor', *methods],
                       [[row['twin'], row['seed'], row['floor'], *(row[m] for m in methods)]
                        for row in result['rows']]))


def _adjoint_experiment(args, wanted) -> dict:
    config = ArmTwinConfig(seed=args.seed or 0, tracker_rotation=(0.02, -0.03, 1.2),
                           tracker_translation=(2.5, -1.0, 0.3), tool_offset=(0.0, 0.0, 0.035))
    results = {}
    if '2' in wanted:
        results['2'] = adjoint_paper.table2(config)
    if '3' in wanted:
        results['3'] = adjoint_paper.table3(config, repeats=args.repeats or 1)
    if not args.json:
        if '2' in results:
            _print_adjoint_table2(results['2'])
            print()
        if '3' in results:
            _print_adjoint_table3(results['3'])
            print()
    if args.plots and '2' in results:
        from calib_ros.reporting.plots import distance_histograms
        for path in distance_histograms(results['2']['distances'], args.plots):
            print(f'wrote {path}', file=sys.stderr if args.json else sys.stdout)
    if '2' in results:
        del results['2']['distances']
    return results


def cmd_experiment(args) -> int:
    known = ADJOINT_TABLES if args.paper == 'adjoint' else TABLES
    requested = args.tables or ('2' if args.paper == 'adjoint' else '4')
    wanted = known if requested == 'all' else tuple(t.strip() for t in requested.split(','))
    unknown = [t for t in wanted if t not in known]
    if unknown:
        raise CalibRosError(f'--tables: unknown {unknown} for --paper {args.paper}; choose from '
                            f'{",".join(known)} or all')
    if args.paper == 'adjoint':
        results = _adjoint_experiment(args, wanted)
        if args.json:
            print(json.dumps(results))
        return 0
    config = _twin_config(args)
    runners = {
        '4': (elga_relm_paper.table4, _print_table4, {'auto': not args.no_auto}),
        '5': (elga_relm_paper.table5, _print_table5, {'repeats': args.repeats or 5}),
        '3': (elga_relm_paper.table3, _print_table3, {'repeats': args.repeats or 30}),
        '7': (elga_relm_paper.figure7, _print_figure7, {'repeats': args.repeats or 20}),
        '2': (elga_relm_paper.table2, _print_table2, {'repeats': args.repeats or 20}),
        'fig5': (elga_relm_paper.figure5, _print_figure5, {'repeats': args.repeats or 30}),
        '6': (elga_relm_paper.table6, _print_table6, {}),
        'residual': (_residual_value, _print_residual_value, {}),
    }
    results = {}
    for table in wanted:
        run, show, kwargs = runners[table]
        results[table] = run(config, **kwargs)
        if not args.json:
            show(results[table])
            print()
    if args.json:
        print(json.dumps(results))
    return 0


def cmd_compensate(args) -> int:
    robot = _robot(args)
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
    robot = _robot(args)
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
    robot = _robot(args)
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


def cmd_record_twin(args) -> int:
    from calib_ros.ros.recording import FAULTS, Faults, record_twin
    counts = record_twin(args.out, seed=args.seed, n_poses=args.poses, repeats=args.repeats,
                         joint_rate_hz=args.joint_rate, tracker_rate_hz=args.tracker_rate,
                         faults=FAULTS if args.faulty else Faults(), robot=_robot(args),
                         twin_config=args.config, namespace=args.namespace)
    print(f'wrote {args.out}: {counts["visits"]} visits, {counts["joint_states"]} joint states '
          f'on {counts["topics"][0]}, {counts["tracker/points"]} tracker points on '
          f'{counts["topics"][1]}' + (' (with faults)' if args.faulty else ''))
    return 0


def cmd_record(args) -> int:
    from calib_ros.ros.recorder import record
    counts = record(args.out, args.topics, args.duration, stream=sys.stdout)
    print(f'wrote {args.out}: ' + ', '.join(f'{topic} {n}' for topic, n in counts.items()))
    return 0


def cmd_replay(args) -> int:
    if not args.headless:
        raise CalibRosError('replay without --headless is the live player: '
                            'ros2 run calib_ros bag_replay --ros-args -p bag:=BAG')
    from calib_ros.ros.headless_replay import replay_headless
    settings = _method_settings(args)
    settings.pop('seed', None)
    report = replay_headless(args.bag, args.method, settings, args.data_dir,
                             frame_id=args.frame_id, seed=args.seed or 0, robot=_robot(args),
                             joint_topic=args.joint_topic, point_topic=args.point_topic)
    if args.json:
        print(json.dumps(report))
        return 0 if 'error' not in report else 1
    print(f'replayed {report["messages"]} messages of {report["bag"]} in '
          f'{report["replay_s"]:.2f} s: {report["samples_stored"]} samples; rejected '
          f'{report["rejected"] or "none"}; pairing events {report["pairing"] or "none"}')
    if 'error' in report:
        print(f'no calibration: {report["error"]}')
        return 1
    print(f'{report["method"]}: {report["n_train"]} training samples, {report["n_test"]} '
          f'held-out samples at {report["n_test_poses"]} poses (split by pose)')
    print(format_table(_metric_headers(), [
        _metric_row('before (design model, mm)', report['before']),
        _metric_row('after (calibrated, mm)', report['after'])]))
    return 0


def cmd_demo(args) -> int:
    # Imported here: every other command runs without ROS installed.
    from calib_ros.ros.demo import run_demo
    return run_demo(args.real_time_factor, args.poses, args.repeats, args.fresh, args.out,
                    robot=args.robot, method=args.method, guided=args.guided)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='python -m calib_ros',
        description='Calibrate heavy-duty arms from laser-tracker measurements (SI units in, '
                    'millimetres in reports).')
    commands = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    def method_options(command):
        command.add_argument('--method', default='elga-relm', choices=sorted(METHODS))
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
    demo.add_argument('--method', default=None, choices=sorted(METHODS),
                      help="the calibrator's method (default: elga-relm for the roof bolter, "
                           'adjoint-ridge for another arm)')
    robot_option(demo)
    demo.set_defaults(run=cmd_demo)
    return parser


def main(argv=None) -> int:
    """Run the CLI; return the exit status."""
    args = build_parser().parse_args(argv)
    try:
        # The matrices here are small (a 140 x 140 solve): on a few cores BLAS threads cost
        # more than they give (a RELM fit takes 8 ms with two threads, 1 ms with one).
        with threadpool_limits(limits=1, user_api='blas'):
            return args.run(args)
    except CalibRosError as err:
        print(f'calib_ros {args.command}: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130   # Ctrl-C: the command stopped, as the user asked
