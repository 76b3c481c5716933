# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Model health bench: knocked twins, live over DDS, over seeds.

For each twin and seed, the three executables run as processes (test/ros_harness.KnockedRun,
as test_ros_health.py): the calibrator stores the twin's plan and recalibrates; then the arm
visits fresh poses, ``--checks`` checks of the model as calibrated, a knock of the twin's true
arm that no node is told of (a joint sensor's zero shifted), and ``--checks`` checks after it.
It prints, per twin, seed by seed: the dwells after the knock to the first WARN ("drifting")
and to the first ERROR ("no longer holds"), and the false alarms (WARN or ERROR) among the
checks before it, on the twin as calibrated; ``--json FILE`` writes them with the commit, the
date and the machine.

Twins: the roof bolter with ELGA-RELM (the mast pitch zero shifted by ``--bolter-knock``
rad) and the iiwa with Method B, adjoint-ridge (joint A2 by ``--iiwa-knock`` rad).

``--offline-seeds N`` adds the false alarms on many more unchanged roof bolters, without DDS:
the core alone (the twin's campaign of ``--poses`` x ``--offline-repeats``, the
recalibration, 60 fresh dwells checked) over N seeds, and the ratio of the checks' RMS to the
reference's; ``--offline-pose-means`` takes the mean of each held-out pose's repeats as the
reference instead of one dwell, to show why it is not.
"""

import argparse
import json
import os
from pathlib import Path
import sys
import tempfile

from calib_ros.methods.selection import group_poses, POSE_TOLERANCE
from calib_ros.ros.framework.discovery import localhost_environment
from calib_ros.sim.twin import RoofBolterTwin
from calib_ros.sim.twin_config import TwinConfig
from calib_ros.workflow.dataset import Dataset
from calib_ros.workflow.health import DRIFTING, NO_LONGER_HOLDS, UNCHECKED, verdicts_along
from calib_ros.workflow.recalibration import recalibrate
from common import markdown_table, Processes, run_record
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))
from ros_harness import Graph, KnockedRun  # noqa: E402, I100 (test/ is on the path above)

ALARMS = {DRIFTING, NO_LONGER_HOLDS}


def knocked_run(robot, method, knock, seed, checks, poses, repeats) -> dict:
    """Run one knocked twin; return its figures."""
    import rclpy
    with tempfile.TemporaryDirectory() as directory:
        rclpy.init()
        graph, processes = Graph(), Processes(directory)
        try:
            run = KnockedRun(graph, processes, Path(directory) / 'data', robot, method, seed,
                             knock, poses=poses, repeats=repeats, checks=checks)
            answer = run.calibrate()
            if not answer.success:
                raise RuntimeError(f'{robot} seed {seed}: {answer.message}')
            report = json.loads(answer.message)
            result = run.check_and_knock(report['model_id'])
        finally:
            processes.stop()
            graph.close()
            rclpy.shutdown()
    before = result.before()
    return {'seed': seed, 'held_out_rmse_mm': report['after']['rmse_total'],
            'n_test_poses': report['n_test_poses'], 'checks_before': len(before),
            'checks_after': len(result.since()),
            'false_alarms': sum(v in ALARMS for v in before),
            'dwells_to_warn': result.dwells_to(ALARMS),
            'dwells_to_error': result.dwells_to({NO_LONGER_HOLDS}),
            'verdicts': result.verdicts, 'knocked': result.after.tolist()}


def offline_false_alarms(seeds, poses, repeats, pose_means=False, fresh=60) -> dict:
    """Return the false alarms of ``seeds`` unchanged roof bolters, checked by the core alone."""
    rows = []
    for seed in range(seeds):
        twin = RoofBolterTwin(TwinConfig(seed=seed))
        rng = np.random.default_rng(seed)
        campaign = twin.acquire(twin.plan_poses(poses, rng), repeats, rng)
        robot = twin.kinematics
        result = recalibrate(Dataset(campaign.stamps, campaign.readings, campaign.measured,
                                     robot.joint_names, robot.joint_types),
                             'elga-relm', seed=seed, robot=robot)
        # Fresh poses as joint_state_node's after_plan fresh visits them: plans of 10.
        checks = twin.acquire(np.vstack([twin.plan_poses(10, rng) for _ in range(fresh // 10)]),
                              1, rng)
        errors = checks.measured - result.model.predict(checks.readings)
        reference = np.array(result.document['validation']['pose_errors_m'])
        if pose_means:
            test = result.test
            labels = group_poses(test.joints, POSE_TOLERANCE)
            held_out = test.positions - result.model.predict(test.joints)
            reference = np.array([held_out[labels == pose].mean(axis=0)
                                  for pose in np.unique(labels)])
        verdicts = verdicts_along(reference, errors)
        tested = [v for v in verdicts if v != UNCHECKED]
        rows.append({'seed': seed, 'tests': len(tested),
                     'alarms': sum(v in ALARMS for v in tested),
                     'rms_ratio': float(np.sqrt(np.mean(np.sum(errors ** 2, axis=1)) /
                                                np.mean(np.sum(reference ** 2, axis=1))))})
    tests, alarms = sum(r['tests'] for r in rows), sum(r['alarms'] for r in rows)
    runs = sum(r['alarms'] > 0 for r in rows)
    ratio = float(np.median([r['rms_ratio'] for r in rows]))
    reference = 'the mean of each held-out pose' if pose_means else 'one dwell per held-out pose'
    print(f'offline, {seeds} unchanged roof bolters ({poses} poses x {repeats}, {fresh} fresh '
          f'dwells each): WARN or ERROR in {alarms} of {tests} tests '
          f'({alarms / max(tests, 1):.2%}), in {runs} of {seeds} runs; the reference '
          f'({reference}): checks RMS / reference RMS median {ratio:.2f}')
    return {'poses': poses, 'repeats': repeats, 'fresh': fresh, 'pose_means': pose_means,
            'tests': tests, 'alarms': alarms, 'runs_with_alarm': runs,
            'median_rms_ratio': ratio, 'runs': rows}


def render(results) -> str:
    """Return the results file's tables in Markdown (bench/render_results.py)."""
    twins = [name for name in ('roof_bolter', 'iiwa') if name in results]
    headers = ['seed']
    for name in twins:
        headers += [f'{name}, {results[name]["method"]}: dwells to WARN / ERROR',
                    'false alarms']
    seeds = sorted({run['seed'] for name in twins for run in results[name]['runs']})
    rows = []
    for seed in seeds:
        row = [seed]
        for name in twins:
            run = next((run for run in results[name]['runs'] if run['seed'] == seed), None)
            row += ['', ''] if run is None else [
                f'{run["dwells_to_warn"]} / {run["dwells_to_error"]}',
                f'{run["false_alarms"]} of {run["checks_before"]}']
        rows.append(row)
    text = ('Dwells after the knock to the first WARN "drifting" / the first ERROR "no longer '
            'holds", and the WARN or ERROR verdicts among the checks before it:\n\n'
            + markdown_table(headers, rows))
    offline = [results[key] for key in ('offline', 'offline_pose_means') if key in results]
    if offline:
        text += '\nUnchanged twins checked by the core alone (`--offline-seeds`):\n\n' + \
            markdown_table(['reference', 'runs', 'tests', 'WARN or ERROR', 'runs with one',
                            "checks' RMS / reference's (median)"],
                           [["mean of each pose's repeats" if part['pose_means'] else
                             'one dwell per held-out pose', len(part['runs']), part['tests'],
                             part['alarms'], part['runs_with_alarm'],
                             f'{part["median_rms_ratio"]:.2f}'] for part in offline])
    return text


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', type=int, default=5)
    parser.add_argument('--checks', type=int, default=30, help='checks before and after')
    parser.add_argument('--poses', type=int, default=80, help="the plan's poses")
    parser.add_argument('--repeats', type=int, default=1, help="the plan's passes")
    parser.add_argument('--bolter-knock', type=float, default=0.005)
    parser.add_argument('--iiwa-knock', type=float, default=0.002)
    parser.add_argument('--twins', default='roof_bolter,iiwa')
    parser.add_argument('--offline-seeds', type=int, default=0)
    parser.add_argument('--offline-repeats', type=int, default=6)
    parser.add_argument('--offline-pose-means', action='store_true')
    parser.add_argument('--json', type=Path, help='write the figures to this file')
    args = parser.parse_args(argv)
    localhost_environment()
    os.environ.setdefault('ROS_DOMAIN_ID', '77')
    os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
    twins = {'roof_bolter': ('roof_bolter', 'elga-relm', [0, 0, 0, args.bolter_knock, 0, 0]),
             'iiwa': ('kuka_lbr_iiwa_7_r800', 'adjoint-ridge',
                      [0, args.iiwa_knock, 0, 0, 0, 0, 0])}
    results = run_record(checks=args.checks, poses=args.poses, repeats=args.repeats)
    for name in filter(None, args.twins.split(',')):
        robot, method, knock = twins[name]
        rows = []
        print(f'{name}, {method}, knock {knock} (rad or m): {args.poses} poses x '
              f'{args.repeats}, {args.checks} checks before and after')
        print('seed  held-out RMSE mm  test poses  false alarms / checks before  '
              'dwells to WARN  to ERROR')
        for seed in range(args.seeds):
            row = knocked_run(robot, method, knock, seed, args.checks, args.poses,
                              args.repeats)
            rows.append(row)
            warn, error = row['dwells_to_warn'] or 'never', row['dwells_to_error'] or 'never'
            print(f'{seed:4d}  {row["held_out_rmse_mm"]:16.2f}  {row["n_test_poses"]:10d}  '
                  f'{row["false_alarms"]:12d} / {row["checks_before"]:<14d}  {warn:>14}  '
                  f'{error:>8}', flush=True)
        results[name] = {'method': method, 'knock': knock, 'runs': rows}
    if args.offline_seeds:
        results['offline'] = offline_false_alarms(args.offline_seeds, args.poses,
                                                  args.offline_repeats, args.offline_pose_means)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + '\n', encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
