# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Campaign bench: how many poses each plan needs, guided against the fixed plans, over seeds.

For each twin and method, with the core alone (no DDS), five plans of 80 poses, each measured
once on the same twin: ``guided`` (calib_ros.workflow.guidance, each pose conditioned on those
before, as the calibrator plans them: I-optimal), ``guided-d`` (the same, D-optimal),
``d-optimal`` (``plan-poses``: greedy D-optimal
offline, in its order of choice), ``paper`` (the roof bolter's Latin hypercube over the twin's
workspace; for a serial arm its twin's random poses, the Adjoint paper's protocol) and
``random`` (uniform), all within the ranges of the twin's own plans (where the machine works).
Each plan's first n poses are fitted (n in ``--sizes``) and tested on 300 fresh poses of the
twin's own plan distribution. It prints per twin and method, seed
by seed, the poses each plan needs to come within 10 % of the paper plan's 80-pose held-out
error, the guided campaign's joint travel to there (each joint's moves in shares of its
range, summed) against the paper plan's, and where the stopping rule said "enough" on the
guided campaign: the calibrator's rule (the geometric gain and the learning curve, each pose's
point measured on the poses before it, as the calibrator measures it) with no minimum, the
same with the calibrator's default ``min_samples``, and the geometric half alone, each with
the held-out error of the campaign stopped there against the paper plan's 80-pose error;
``--json`` writes the figures with the commit, the date and the machine, and the guided campaign's
predicted held-out error beside the error measured at each size.
"""

import argparse
from dataclasses import replace
import json
from pathlib import Path
import sys

from calib_ros.errors import CalibRosError
from calib_ros.kinematics.robot import load_robot
from calib_ros.methods.registry import make_method
from calib_ros.sim.arm_twin import ArmTwin, ArmTwinConfig
from calib_ros.sim.twin import RoofBolterTwin
from calib_ros.sim.twin_config import TwinConfig
from calib_ros.workflow.guidance import CampaignGuide, GuidanceConfig, guided_plan
from calib_ros.workflow.learning_curve import curve_point
from calib_ros.workflow.planning import greedy_d_optimal, scaled_jacobians
from common import CASE_LABELS, listed, markdown_table, run_record
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CASES = {
    'roof_bolter/elga-relm': ('roof_bolter', 'elga-relm'),
    'roof_bolter/lm-relm': ('roof_bolter', 'lm-relm'),
    'iiwa/adjoint-ridge': ('kuka_lbr_iiwa_7_r800', 'adjoint-ridge'),
    'irb120/lm': (str(ROOT / 'examples' / 'abb_irb120' / 'irb120.yaml'), 'lm'),
}
PLANS = ('guided', 'guided-d', 'd-optimal', 'paper', 'random')
N_POSES = 80
N_TEST = 300
CANDIDATES = 2000
#: Within this share above the paper plan's 80-pose error counts as there.
WITHIN = 0.10


class Twin:
    """The twin of a robot as a bench needs it: plan poses, measure them once in order."""

    def __init__(self, robot, seed):
        self.robot = robot
        if robot.name == 'roof_bolter':
            self.twin = RoofBolterTwin(TwinConfig(seed=seed))
        else:
            self.twin = ArmTwin(ArmTwinConfig.for_arm(robot, seed=seed))
        self.rng = np.random.default_rng(1000 + seed)

    def paper_plan(self, n):
        return self.twin.plan_poses(n, self.rng)

    def measure(self, poses):
        """Return (readings, measured points) of ``poses`` visited once in this order."""
        if isinstance(self.twin, RoofBolterTwin):
            samples = self.twin.acquire(poses, 1, self.rng)
            order = np.argsort(samples.pose_index, kind='stable')
            return samples.readings[order], samples.measured[order]
        return poses, self.twin.measure(poses, self.rng)


def random_plan(twin, robot, n):
    """Return ``n`` poses drawn at random where the twin works (not the paper's design)."""
    if isinstance(twin.twin, RoofBolterTwin):   # its paper plan is a Latin hypercube
        box = np.asarray(twin.twin.config.workspace, dtype=float)
        return twin.rng.uniform(box[:, 0], box[:, 1], (n, robot.n_joints))
    return twin.paper_plan(n)   # the Adjoint paper's plan is random poses in the box


def d_optimal(guide, n):
    """Return ``plan-poses``' greedy D-optimal order of ``n`` of the guide's candidates."""
    scaled = scaled_jacobians(guide.jacobians(guide.candidates))
    return guide.candidates[greedy_d_optimal(scaled, n)]


def travel(poses, ranges) -> float:
    """Return the joint travel of visiting ``poses`` in order: moves in shares of each range."""
    span = ranges[:, 1] - ranges[:, 0]
    return float(np.sum(np.abs(np.diff(poses, axis=0)) / span))


def held_out_mm(fit, readings, measured, test) -> float:
    """Return the held-out RMS distance (mm) on ``test`` of ``fit``'s model (inf: none)."""
    try:
        model = fit(readings, measured)
    except CalibRosError:   # too few poses for the method: no result at this size
        return float('inf')
    residual = model.predict(test[0]) - test[1]
    return float(np.sqrt(np.mean(np.sum(residual ** 2, axis=1))) * 1e3)


def stopping(guide, plan, readings, measured, fit, seed) -> dict:
    """
    Return where the stopping rule said enough along the guided ``plan``, and its curve.

    ``rule``: with no minimum of samples; ``calibrator``: with the calibrator's default
    ``min_samples``; ``geometric``: the geometric half alone. The curve is measured only as
    far as the rule needs it.
    """
    configs = {'rule': replace(guide.config, min_samples=0), 'calibrator': guide.config}
    said = dict.fromkeys((*configs, 'geometric'))
    curve = {}
    for n in range(1, N_POSES + 1):
        if n >= 2:
            curve[n] = curve_point(fit, readings, measured, n, seed)
        for label, config in configs.items():
            guide.config = config
            guidance = guide.guide(plan[:n], n, curve)
            if said[label] is None and guidance.enough:
                said[label] = n
            if said['geometric'] is None and guidance.geometric_enough:
                said['geometric'] = n
        if all(value is not None for value in said.values()):
            break
    guide.config = configs['calibrator']
    return {'enough_at': said, 'curve': [curve[n].to_dict() for n in sorted(curve)]}


def run_case(name, source, method, seed, sizes) -> dict:
    robot = load_robot(source)
    twin = Twin(robot, seed)
    # Every plan where the machine works: the poses the twin's own plans are drawn from, so
    # the roof bolter's workspace box and a serial arm's target box (and its held-out poses).
    guide = CampaignGuide(robot, GuidanceConfig(seed=seed), twin.paper_plan(CANDIDATES))
    ranges = np.c_[guide.low, guide.high]
    plans = {'paper': twin.paper_plan(N_POSES), 'random': random_plan(twin, robot, N_POSES),
             'd-optimal': d_optimal(guide, N_POSES)}
    candidates = guide.candidates
    guides = {}
    for plan, criterion in (('guided', 'i-optimal'), ('guided-d', 'd-optimal')):
        guides[plan] = CampaignGuide(robot, GuidanceConfig(criterion=criterion, seed=seed),
                                     candidates)
        plans[plan] = guided_plan(guides[plan], N_POSES)
    predicted_mm = {n: guides['guided'].guide(plans['guided'][:n]).predicted_error_m * 1e3
                    for n in sizes}
    test = twin.measure(twin.paper_plan(N_TEST))

    def fit(readings, measured):
        return make_method(method, robot, seed=seed).fit(readings, measured)

    def first_poses_mm(plan, n):
        """Return the held-out error of the fit on the first ``n`` poses of ``plan``."""
        readings, measured = measurements[plan]
        return held_out_mm(fit, readings[:n], measured[:n], test)

    measurements = {plan: twin.measure(poses) for plan, poses in plans.items()}
    errors = {plan: {n: first_poses_mm(plan, n) for n in sizes} for plan in plans}
    target = (1.0 + WITHIN) * errors['paper'][N_POSES]
    needed = {plan: next((n for n in sizes if errors[plan][n] <= target), None)
              for plan in plans}
    stop = stopping(guides['guided'], plans['guided'], *measurements['guided'], fit, seed)
    said = stop['enough_at']
    # What stopping there gives: the held-out error against the paper plan's 80-pose error.
    at_enough = {label: None if n is None else
                 first_poses_mm('guided', n) / errors['paper'][N_POSES]
                 for label, n in said.items()}
    row = {'seed': seed, 'target_mm': target, 'errors_mm': errors, 'poses_needed': needed,
           'guided_predicted_mm': predicted_mm, **stop, 'error_at_enough_ratio': at_enough,
           'travel': {plan: travel(plans[plan][:needed[plan] or N_POSES], ranges)
                      for plan in plans}}
    print(f'{name} seed {seed}: within 10 % of {target:.2f} mm: ' + ', '.join(
        f'{plan} {needed[plan] or ">80"}' for plan in PLANS) +
        f'; guided travel {row["travel"]["guided"]:.1f} ranges, paper '
        f'{row["travel"]["paper"]:.1f}; enough at {said["rule"]} (min_samples: '
        f'{said["calibrator"]}; geometric half alone: {said["geometric"]}); held-out error '
        "there / the paper plan's 80-pose error: " + ', '.join(
            f'{label} {"-" if ratio is None else f"{ratio:.2f}"}'
            for label, ratio in at_enough.items()), flush=True)
    return row


def render(results) -> str:
    """Return the results file's tables in Markdown (bench/render_results.py)."""
    cases = [name for name in CASE_LABELS if name in results]
    last = results['sizes'][-1]

    def needed(runs, plan):
        cells = [str(run['poses_needed'][plan] or f'>{last}') for run in runs]
        median = np.median([run['poses_needed'][plan] or np.inf for run in runs])
        return ', '.join(cells) + (f' ({median:g})' if np.isfinite(median) else '')

    headers = ['twin / method', 'guided (I-optimal)', 'guided D-optimal', 'offline D-optimal',
               "paper's plan", 'random', 'travel guided / paper']
    rows = []
    for name in cases:
        runs = results[name]['runs']
        rows.append([CASE_LABELS[name], *(needed(runs, plan) for plan in PLANS),
                     f'{np.median([run["travel"]["guided"] for run in runs]):.0f} / '
                     f'{np.median([run["travel"]["paper"] for run in runs]):.0f}'])
    within = f'{results["within"] * 100:g} %'
    text = (f"Poses each plan needed to come within {within} of the paper plan's {last}-pose "
            'held-out error, by seed (median), and the median joint travel to there (shares '
            "of each joint's range, summed):\n\n" + markdown_table(headers, rows))
    headers = ['twin / method', f'within {within} at', 'the rule', 'with `min_samples` 30',
               f'error there / {last}-pose', 'geometric half alone', f'error there / {last}-pose']
    rows = []
    for name in cases:
        runs = results[name]['runs']
        rows.append([CASE_LABELS[name],
                     listed(run['poses_needed']['guided'] or f'>{last}' for run in runs),
                     listed(run['enough_at']['rule'] for run in runs),
                     listed(run['enough_at']['calibrator'] for run in runs),
                     listed((run['error_at_enough_ratio']['calibrator'] for run in runs),
                            '{:.2f}'),
                     listed(run['enough_at']['geometric'] for run in runs),
                     listed((run['error_at_enough_ratio']['geometric'] for run in runs),
                            '{:.2f}')])
    return text + ('\nWhere the stopping rule said "enough" on the guided campaign, and the '
                   'held-out error of the campaign stopped there:\n\n'
                   + markdown_table(headers, rows))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', type=int, default=5)
    parser.add_argument('--cases', default=','.join(CASES))
    parser.add_argument('--sizes', default='10,15,20,25,30,40,50,60,80')
    parser.add_argument('--json', type=Path, help='write the figures to this file')
    args = parser.parse_args(argv)
    sizes = [int(n) for n in args.sizes.split(',')]
    if sizes[-1] != N_POSES:
        parser.error(f'--sizes must end with {N_POSES}: the target is the 80-pose result')
    results = run_record(sizes=sizes, within=WITHIN)
    for name in args.cases.split(','):
        source, method = CASES[name]
        rows = [run_case(name, source, method, seed, sizes) for seed in range(args.seeds)]
        medians = {plan: float(np.median([r['poses_needed'][plan] or np.inf for r in rows]))
                   for plan in PLANS}
        said = [r['enough_at']['rule'] or np.inf for r in rows]
        print(f'{name}: median poses to within 10 %: ' + ', '.join(
            f'{plan} {medians[plan]:g}' for plan in PLANS) + '; guided / paper '
            f'{medians["guided"] / medians["paper"]:.2f}; the rule said enough at '
            f'{", ".join(f"{n:g}" for n in said)} where the guided campaign was within 10 % '
            f'at {", ".join(str(r["poses_needed"]["guided"] or ">80") for r in rows)}',
            flush=True)
        results[name] = {'method': method, 'runs': rows, 'median_poses_needed': medians}
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + '\n', encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
