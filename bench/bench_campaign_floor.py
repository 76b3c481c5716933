# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Campaign floor: can a plan of half the paper plan's poses reach the campaign bench's target.

For each twin, method and seed of ``bench/results/campaign.json``, the paper plan needed n
poses to come within 10 % of its 80-pose held-out error. This draws ``--plans`` plans of n/2
poses where the twin works (the paper's own design, fresh draws), fits each, tests it on 300
fresh poses, and prints the best of them against the target (the paper plan's 80-pose error
on the same test poses, plus 10 %) and how many of the plans reached it. The best of many
plans, chosen by their errors on the test poses themselves, is more than any plan chosen
before measuring can hope for: where even it misses the target, half the poses is out of
reach of the choice of poses alone. ``--json`` writes the figures with the commit, the date
and the machine.
"""

import argparse
import json
from pathlib import Path
import sys

from bench_campaign import CASES, held_out_mm, N_POSES, N_TEST, Twin, WITHIN
from calib_ros.kinematics.robot import load_robot
from calib_ros.methods.registry import make_method
from common import CASE_LABELS, listed, markdown_table, run_record

ROOT = Path(__file__).resolve().parents[1]


def run_case(name, source, method, seed, paper_needed, n_plans) -> dict:
    robot = load_robot(source)
    twin = Twin(robot, seed)
    test = twin.measure(twin.paper_plan(N_TEST))

    def fit(readings, measured):
        return make_method(method, robot, seed=seed).fit(readings, measured)

    target = (1.0 + WITHIN) * held_out_mm(fit, *twin.measure(twin.paper_plan(N_POSES)), test)
    half = paper_needed // 2
    errors = [held_out_mm(fit, *twin.measure(twin.paper_plan(half)), test)
              for _ in range(n_plans)]
    best = min(errors)
    reached = sum(error <= target for error in errors)
    print(f"{name} seed {seed}: {half} poses (half the paper plan's {paper_needed}): best of "
          f'{n_plans} plans {best:.3f} mm against the target {target:.3f} mm ({best / target:.2f}'
          f'x); {reached} of {n_plans} plans reached it', flush=True)
    return {'seed': seed, 'half': half, 'target_mm': target, 'errors_mm': errors,
            'best_over_target': best / target, 'reached': reached}


def render(results) -> str:
    """Return the results file's table in Markdown (bench/render_results.py)."""
    plans = results['plans']
    headers = ['twin / method', "half the paper plan's poses", 'plans that reached the target',
               f'best of {plans} / target', 'seeds where the best reached it']
    rows = []
    for name in (name for name in CASE_LABELS if name in results):
        runs = results[name]['runs']
        rows.append([CASE_LABELS[name], listed(run['half'] for run in runs),
                     f'{sum(run["reached"] for run in runs)} of {plans * len(runs)}',
                     listed((run['best_over_target'] for run in runs), '{:.2f}'),
                     f'{sum(run["best_over_target"] <= 1.0 for run in runs)} of {len(runs)}'])
    return (f'{plans} fresh plans of half the poses the paper plan needed, per seed, against '
            "the campaign bench's target; the best chosen by its error on the test poses "
            'themselves:\n\n' + markdown_table(headers, rows))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--plans', type=int, default=30)
    parser.add_argument('--cases', default=','.join(CASES))
    parser.add_argument('--campaign', type=Path,
                        default=ROOT / 'bench' / 'results' / 'campaign.json',
                        help="the campaign bench's figures")
    parser.add_argument('--json', type=Path, help='write the figures to this file')
    args = parser.parse_args(argv)
    campaign = json.loads(args.campaign.read_text(encoding='utf-8'))
    results = run_record(plans=args.plans, campaign_commit=campaign['commit'])
    for name in args.cases.split(','):
        source, method = CASES[name]
        rows = [run_case(name, source, method, run['seed'], run['poses_needed']['paper'],
                         args.plans)
                for run in campaign[name]['runs'] if run['poses_needed']['paper']]
        ratios = ', '.join(f'{row["best_over_target"]:.2f}' for row in rows)
        print(f'{name}: the best of {args.plans} half-size plans reached the target in '
              f'{sum(row["reached"] > 0 for row in rows)} of {len(rows)} seeds (best / target '
              f'{ratios})', flush=True)
        results[name] = {'method': method, 'runs': rows}
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + '\n', encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
