# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The ``experiment`` command: the two papers' tables and figures on the twins, printed."""

import json
import sys

from calib_ros.cli.common import metric_headers, metric_row, twin_config
from calib_ros.errors import CalibRosError
from calib_ros.metrics import AXES
from calib_ros.reporting.tables import format_table
from calib_ros.sim.paper import adjoint as adjoint_paper, elga_relm as elga_relm_paper
from calib_ros.sim.twin_config import NONGEOMETRIC_CONFIG, TwinConfig
import numpy as np

#: The tables and figures of each paper that ``experiment --tables`` prints, in order.
TABLES = ('4', '5', '3', '7', '2', 'fig5', '6', 'residual')
ADJOINT_TABLES = ('2', '3')


def _print_table4(result):
    rows = result['rows']
    print(f'Table 4 - test-set errors, split by {result["split"]} '
          f'({result["n_train"]} train / {result["n_test"]} test samples, seed {result["seed"]})')
    print(format_table(metric_headers(), [
        metric_row('Before calibration (mm)', rows['before']),
        metric_row('After ELGA (mm)', rows['elga']),
        metric_row('After ELGA-RELM (mm)', rows['elga-relm']),
        ['After ELGA-RELM (%)', *result['reduction_pct']['rmse'], *result['reduction_pct']['mae'],
         *result['reduction_pct']['maxe'], ''],
        *(metric_row(f'{"Method B, " if name.startswith("adjoint-") else ""}{name} (mm)',
                     rows[name])
          for name in rows if name.startswith(('adjoint-', 'lm', 'auto'))),
        metric_row('Twin floor (mm)', rows['floor'])]))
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
    print(format_table(metric_headers(), [
        metric_row(f'{"uncompensated" if name == "nominal" else name} (mm)', row)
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
    config = adjoint_paper.paper_twin_config(args.seed or 0)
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
    config = twin_config(args)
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
