# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Small real campaigns: held-out accuracy of every method trained on 37 poses.

* The ABB IRB120 + FARO data of ``../shared/data/abb-irb120-faro`` (SMR 1, 982 poses):
  ``--sets`` random 37-pose training sets, each tested on the other 945 poses. The baseline
  of each set is the best method on it: ``lm / best`` and ``lm / rigid`` are printed.
* The 8-joint twin (``examples/torso_arm``: a prismatic torso lift and 7 revolute joints,
  mm and mrad of geometric error, 0.1 mm tracker noise): ``--seeds`` twins, 37 training
  poses, 600 fresh test poses; each method against the twin's noise floor.

``--ranking`` also prints auto's ranking on the first IRB120 set and the first twin.
``--json FILE`` writes the figures with the commit, the date and the machine.
"""

import argparse
import json
from pathlib import Path
import sys
import time

from calib_ros.kinematics.robot import load_robot
from calib_ros.methods.registry import make_method
from calib_ros.sim.arm_twin import ArmTwin, ArmTwinConfig
from common import IRB120_DATA as DATA, irb120_dataset, markdown_table, ROOT, run_record
import numpy as np

TORSO_ARM = ROOT / 'examples' / 'torso_arm' / 'torso_arm.urdf'
METHODS = ('rigid', 'lm', 'lm-relm', 'adjoint-ridge', 'adjoint-lasso', 'adjoint-elasticnet',
           'auto')
TWIN = {'error_translation': 1e-3, 'error_rotation': 2e-3, 'tracker_noise': 1e-4,
        'tracker_rotation': (0.01, -0.02, 0.5), 'tracker_translation': (1.5, -0.3, 0.2),
        'tool_offset': (0.02, 0.01, -0.01)}
N_TRAIN = 37


def held_out(method, robot, seed, train, measured, test, truth):
    """Fit ``method`` and return (held-out RMS distance mm, fit seconds, the model)."""
    settings = {'n_jobs': 2} if method == 'auto' else {}
    start = time.perf_counter()
    model = make_method(method, robot, seed=seed, estimate_base=True, estimate_tool=True,
                        **settings).fit(train, measured)
    seconds = time.perf_counter() - start
    rms = float(np.sqrt(np.mean(np.sum((model.predict(test) - truth) ** 2, axis=1)))) * 1e3
    return rms, seconds, model


def irb120_sets(n_sets, methods, ranking):
    """Return one row per 37-pose IRB120 training set: each method's held-out RMS (mm)."""
    robot, dataset = irb120_dataset()
    rng = np.random.default_rng(2026)
    rows = []
    for index in range(n_sets):
        chosen = rng.choice(len(dataset), N_TRAIN, replace=False)
        train = dataset.subset(chosen)
        test = dataset.subset(np.setdiff1d(np.arange(len(dataset)), chosen))
        row = {'set': index}
        for method in methods:
            row[method], row[f'{method} s'], model = held_out(
                method, robot, index, train.joints, train.positions, test.joints,
                test.positions)
            if method == 'auto':
                row['auto chose'] = model.chosen_label_
                if ranking and index == 0:
                    print('auto on IRB120 set 0:\n' + '\n'.join(model.summary_lines(False)))
        rows.append(row)
        print(' '.join(f'{key} {value:.3f}' if isinstance(value, float) else f'{key} {value}'
                       for key, value in row.items() if not key.endswith(' s')), flush=True)
    return rows


def torso_arm_twins(n_seeds, methods, ranking):
    """Return one row per 8-joint twin: each method's held-out RMS (mm) and the floor."""
    robot = load_robot(TORSO_ARM)
    rows = []
    for seed in range(n_seeds):
        twin = ArmTwin(ArmTwinConfig.for_arm(robot, seed=seed, **TWIN))
        rng = np.random.default_rng(100 + seed)
        train, test = twin.plan_poses(N_TRAIN, rng), twin.plan_poses(600, rng)
        measured, truth = twin.measure(train, rng), twin.measure(test, rng)
        row = {'seed': seed, 'floor': float(np.sqrt(3) * twin.config.tracker_noise * 1e3)}
        for method in methods:
            row[method], row[f'{method} s'], model = held_out(method, robot, seed, train,
                                                              measured, test, truth)
            if method == 'auto':
                row['auto chose'] = model.chosen_label_
                if ranking and seed == 0:
                    print('auto on the 8-joint twin, seed 0:\n'
                          + '\n'.join(model.summary_lines(False)))
        rows.append(row)
        print(' '.join(f'{key} {value:.3f}' if isinstance(value, float) else f'{key} {value}'
                       for key, value in row.items() if not key.endswith(' s')), flush=True)
    return rows


def _mean(rows, key):
    return float(np.mean([row[key] for row in rows]))


def render(results) -> str:
    """Return the results file's table in Markdown (bench/render_results.py)."""
    irb120, torso = results.get('irb120', []), results.get('torso_arm', [])
    methods = [method for method in METHODS if any(method in row for row in irb120 + torso)]
    rows = []
    for method in methods:
        row = [f'`{method}`']
        if irb120:
            row += [f'{_mean(irb120, method):.3f}',
                    f'{max(r[method] / min(r[m] for m in methods) for r in irb120):.3f}']
        if torso:
            row.append(f'{np.mean([r[method] / r["floor"] for r in torso]):.3f}')
        rows.append(row)
    headers = ['method']
    if irb120:
        headers += [f'IRB120, {len(irb120)} sets: mean held-out RMS (mm)',
                    'at most x the best of its set']
    if torso:
        headers.append(f'8-joint twin, {len(torso)} seeds: mean held-out RMS / noise floor')
    return (f'Every method trained on {results["n_train"]} poses:\n\n'
            + markdown_table(headers, rows))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sets', type=int, default=10, help='IRB120 37-pose training sets')
    parser.add_argument('--seeds', type=int, default=5, help='8-joint twins')
    parser.add_argument('--methods', default=','.join(METHODS))
    parser.add_argument('--ranking', action='store_true', help="print auto's ranking")
    parser.add_argument('--json', type=Path, help='write the figures to this file')
    args = parser.parse_args(argv)
    methods = tuple(args.methods.split(','))
    results = run_record(n_train=N_TRAIN)
    if args.sets and DATA.exists():
        rows = irb120_sets(args.sets, methods, args.ranking)
        results['irb120'] = rows
        print('IRB120, 37 poses, mean held-out RMS (mm): ' + ', '.join(
            f'{method} {_mean(rows, method):.3f}' for method in methods))
        if 'lm' in methods:
            worst = max(row['lm'] / min(row[m] for m in methods) for row in rows)
            above = max(row['lm'] / row['rigid'] for row in rows) if 'rigid' in methods \
                else float('nan')
            print(f'lm / best method: at most {worst:.3f}; lm / rigid: at most {above:.3f}')
    elif args.sets:
        print(f'{DATA} absent: the IRB120 sets are skipped')
    if args.seeds:
        rows = torso_arm_twins(args.seeds, methods, args.ranking)
        results['torso_arm'] = rows
        print('8-joint twin, 37 poses, mean held-out RMS / noise floor: ' + ', '.join(
            f'{method} {np.mean([row[method] / row["floor"] for row in rows]):.3f}x'
            for method in methods))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + '\n', encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
