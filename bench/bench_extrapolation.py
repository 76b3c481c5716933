# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Beyond the campaign: held-out accuracy on poses outside the trained ranges and on other days.

A calibration is made from one campaign and used for months over the whole workspace. Each
case trains every method on a campaign that covers part of the arm's ranges and tests it on
poses inside and outside them, against two baselines fitted in the same run by
``plain_fit.py`` (numpy and scipy alone, none of calib_ros's code): the rigid fit and a plain
least-squares fit of the arm's identifiable geometry; on the roof bolter also the plain fit
of the ELGA-RELM paper's 8 geometric parameters alone, the floor of what Method A's
geometric stage can carry beyond the campaign.

* ``irb120``: the ABB IRB120 + FARO data (``../shared/data/abb-irb120-faro``, SMR 1, 982
  poses), range split: ``--sets`` training sets of 37 poses drawn inside the inner 70 % of
  every joint's range of the data; tested on every pose outside (out of range) and on the
  other poses inside (in range).
* ``torso``: the 8-joint arm of ``examples/torso_arm`` (a prismatic torso and 7 revolute
  joints), its links under gravity on elastic joints, a once-per-turn error of two joints'
  encoders (learnable), backlash and a fine-pitch encoder error (not learnable). A training
  session of 37 poses, three test sessions of 60 poses (10 outside the training session's
  ranges) on other days: between sessions the joint zeros move by 0.2 mrad RMS and the
  target by 0.1 mm.
* ``roof_bolter``: a roof-bolter twin unlike the project's own (random geometry, other masses,
  stiffnesses and sensor errors), a campaign of 120 poses over the inner 70 % of each joint's
  range of its workspace, tested on 200 poses of the whole workspace with a joint outside the
  campaign's range and on 200 inside it.

``--fade-study W,W,...`` runs ``--fade-cases`` again with each width of the learned
corrections' fade beyond their trained range (``calib_ros.methods.extrapolation.
FADE_FRACTION``, a share of the range; 0: a step, a large one: no fade), for its choice.
``--json FILE`` writes the figures with the commit, the date and the machine.
"""

import argparse
from dataclasses import replace
import json
from pathlib import Path
import sys
import time

from calib_ros.kinematics.robot import load_robot
from calib_ros.methods import extrapolation
from calib_ros.methods.contract import resolved
from calib_ros.methods.registry import make_method
from calib_ros.sim.arm_twin import ArmTwin, ArmTwinConfig
from calib_ros.sim.twin import error_floor, RoofBolterTwin
from calib_ros.sim.twin_config import TwinConfig
from common import IRB120_DATA as DATA, irb120_dataset, markdown_table, ROOT, run_record
import numpy as np
from plain_fit import AppendixA, PlainFit, UrdfChain

TORSO_ARM = ROOT / 'examples' / 'torso_arm' / 'torso_arm.urdf'
SERIAL_METHODS = ('rigid', 'lm', 'lm-relm', 'adjoint-ridge', 'auto')
ROOF_BOLTER_METHODS = ('elga', 'elga-relm', 'lm', 'lm-relm', 'elga-lm-relm', 'adjoint-ridge',
                       'auto')
#: The parameters Method A's ELGA identifies (the paper's Appendix A), by plain_fit's names.
PAPER_EIGHT = ('a', 'b', 'c', 'd', 'e', 'f', 'g', 'h')
#: The share of each joint's range that a campaign leaves out, half at each end.
LEFT_OUT = 0.30
N_TRAIN = 37


def rms_mm(predicted, measured) -> float:
    """Return the RMS distance (mm) between two point sets (N, 3) m."""
    return float(np.sqrt(np.mean(np.sum((predicted - measured) ** 2, axis=1)))) * 1e3


def inner_box(low, high, share=LEFT_OUT):
    """Return the inner part of [low, high] that leaves out ``share``, half at each end."""
    width = np.asarray(high) - np.asarray(low)
    return low + 0.5 * share * width, high - 0.5 * share * width


def inside(joints, low, high) -> np.ndarray:
    """Return whether each row of ``joints`` lies within [low, high] on every joint."""
    return np.all((joints >= low) & (joints <= high), axis=1)


class Case:
    """
    One training set and its held-out poses, in range and out of range.

    ``floors`` (twins only) holds, per test set, what no model of the readings can predict
    at each test pose (N, 3) m: the measured points less what the readings determine.
    """

    def __init__(self, label, robot, train, test_sets, plain_model, place, methods,
                 floors=None):
        self.label, self.robot, self.train = label, robot, train
        self.test_sets = test_sets      # {name: (joints, measured, in_range mask)}
        self.plain_model, self.place, self.methods = plain_model, place, methods
        self.floors = floors or {}


def evaluate(case, methods, seed, ranking=False) -> dict:
    """
    Fit every method and both baselines on ``case``; return their held-out RMS (mm).

    The row also says what each serial arm's constant-error gate chose (``gate``) and what
    ``auto`` chose; ``ranking`` prints auto's ranking and its gates' lines.
    """
    joints, measured = case.train
    models = {'plain rigid': PlainFit(case.plain_model, rigid=True).fit(joints, measured)
              if isinstance(case.plain_model, UrdfChain) else None,
              'plain fit': PlainFit(case.plain_model).fit(joints, measured),
              # Method A's floor: the least squares of the paper's 8 parameters alone.
              'plain paper 8': PlainFit(case.plain_model, only=PAPER_EIGHT).fit(
                  joints, measured) if isinstance(case.plain_model, AppendixA) else None}
    row = {'case': case.label, 'seed': seed, 'n_train': len(joints), 'seconds': {},
           'chose': {}, 'gate': {}}
    for method in methods:
        settings = {'n_jobs': 2} if method == 'auto' else {}
        if case.place:
            settings.update(estimate_base=True, estimate_tool=True)
        start = time.perf_counter()
        models[method] = make_method(method, case.robot, seed=seed, **settings).fit(
            joints, measured)
        row['seconds'][method] = time.perf_counter() - start
        gate = getattr(resolved(models[method]), 'stage_cv_', None) or {}
        if 'chosen' in gate:
            row['gate'][method] = gate['chosen']
        if method == 'auto':
            row['chose'][method] = models[method].chosen_label_
            if ranking:
                print(f'auto on {case.label}, set {seed}:\n'
                      + '\n'.join(models[method].summary_lines(False)))
    for name, (test_joints, test_measured, in_range) in case.test_sets.items():
        if name in case.floors:
            floor = case.floors[name]
            row['floor'] = {**row.get('floor', {}),
                            f'{name} in': rms_mm(floor[in_range], 0.0),
                            f'{name} out': rms_mm(floor[~in_range], 0.0),
                            f'{name} all': rms_mm(floor, 0.0)}
        for label, model in models.items():
            if model is None:
                continue
            predicted = model.predict(test_joints)
            figures = row.setdefault(label, {})
            figures[f'{name} in'] = rms_mm(predicted[in_range], test_measured[in_range])
            figures[f'{name} out'] = rms_mm(predicted[~in_range], test_measured[~in_range])
            figures[f'{name} all'] = rms_mm(predicted, test_measured)
    return row


def irb120_cases(n_sets):
    """Yield the IRB120 range-split cases: 37 poses inside the inner 70 % of every range."""
    robot, dataset = irb120_dataset()
    low, high = inner_box(dataset.joints.min(axis=0), dataset.joints.max(axis=0))
    within = inside(dataset.joints, low, high)
    chain = UrdfChain(DATA / 'irb120_model.urdf')
    rng = np.random.default_rng(2026)
    for index in range(n_sets):
        chosen = rng.choice(np.flatnonzero(within), N_TRAIN, replace=False)
        rest = np.setdiff1d(np.arange(len(dataset)), chosen)
        yield index, Case('irb120', robot, (dataset.joints[chosen], dataset.positions[chosen]),
                          {'held-out': (dataset.joints[rest], dataset.positions[rest],
                                        within[rest])}, chain, True, SERIAL_METHODS)


#: The torso arm's links as point masses [kg, x, y, z] (m, base frame at zero joints).
TORSO_MASSES = ((12.0, -0.05, 0.0, 0.55), (2.5, 0.05, 0.0, 0.74), (2.5, 0.26, 0.0, 0.79),
                (2.3, 0.40, 0.0, 0.79), (2.1, 0.60, 0.0, 0.79), (1.7, 0.76, 0.0, 0.79),
                (1.6, 0.89, 0.0, 0.79), (1.2, 1.05, 0.0, 0.79))
TORSO_STIFFNESS = (5e5, 5e4, 1.5e4, 3e4, 1.5e4, 3e4, 1.5e4, 1.5e4)


class TorsoDays:
    """
    The 8-joint torso arm on several days: one true arm, sessions that differ a little.

    The arm (calib_ros's ArmTwin: mm and mrad of constant errors, gravity on elastic joints)
    is read through encoders with a once-per-turn error on the shoulder lift and the elbow
    (0.5 mrad: learnable from the readings) and a fine-pitch error (0.03 mrad at 40 cycles
    per radian: not), and backlash of 0.1 mrad half clearance in the direction of approach.
    Each session moves every joint's zero by N(0, 0.2 mrad) (the torso 0.2 mm) and the
    target by 0.1 mm RMS.
    """

    def __init__(self, seed):
        self.robot = load_robot(TORSO_ARM)
        config = ArmTwinConfig.for_arm(
            self.robot, seed=seed, error_translation=1e-3, error_rotation=2e-3,
            tracker_noise=2e-4, masses=TORSO_MASSES, stiffness=TORSO_STIFFNESS,
            tracker_rotation=(0.01, -0.02, 0.5), tracker_translation=(1.5, -0.3, 0.2),
            tool_offset=(0.02, 0.01, -0.01))
        self.twin = ArmTwin(config)
        self.rng = np.random.default_rng(1000 + seed)
        n = self.robot.n_joints
        self.cyclic = np.zeros((n, 2))
        self.cyclic[[2, 4]] = self.rng.normal(0.0, 2e-3 / np.sqrt(2), (2, 2))

    def session(self, joints, day_rng) -> tuple:
        """
        Return the points measured at commanded ``joints`` (N, n) in one session, and floor.

        The floor (N, 3) is what no model of the readings can predict: the day's zeros and
        target, backlash, the fine-pitch error and the noise.
        """
        n = self.robot.n_joints
        zero = day_rng.normal(0.0, 2e-4, n)
        target = day_rng.normal(0.0, 1e-4 / np.sqrt(3), 3)
        revolute = np.array([kind == 'revolute' for kind in self.robot.joint_types])
        approach = np.sign(np.diff(np.vstack([self.robot.joint_limits.mean(axis=1), joints]),
                                   axis=0))
        learnable = joints + self.cyclic[:, 0] * np.sin(joints) + \
            self.cyclic[:, 1] * np.cos(joints)
        actual = learnable + zero + 1e-4 * approach * revolute + \
            3e-5 * np.sin(40.0 * joints) * revolute
        twin = self.twin
        arm = twin.true_arm
        shifted = replace(arm, g_st0=arm.g_st0.copy())
        shifted.g_st0[:3, 3] += arm.g_st0[:3, :3] @ target
        points = twin.tracker_from_base.apply(
            shifted.position(actual + twin.joint_deflection(actual))) + day_rng.normal(
            0.0, twin.config.tracker_noise, (len(joints), 3))
        expected = twin.tracker_from_base.apply(
            arm.position(learnable + twin.joint_deflection(learnable)))
        return points, points - expected


def torso_cases(n_seeds):
    """Yield the torso twins: a 37-pose session, three other days of 60 poses each."""
    chain = UrdfChain(TORSO_ARM)
    for seed in range(n_seeds):
        days = TorsoDays(seed)
        limits = days.robot.joint_limits
        margin = np.minimum(0.1, 0.25 * (limits[:, 1] - limits[:, 0]))
        full_low, full_high = limits[:, 0] + margin, limits[:, 1] - margin
        low, high = inner_box(full_low, full_high)
        rng = days.rng
        train = rng.uniform(low, high, (N_TRAIN, len(low)))
        trained_low, trained_high = train.min(axis=0), train.max(axis=0)
        test_sets, floors = {}, {}
        for session in range(3):
            within = rng.uniform(trained_low, trained_high, (50, len(low)))
            beyond = []
            while len(beyond) < 10:
                candidate = rng.uniform(full_low, full_high, len(low))
                if not inside(candidate[None], trained_low, trained_high)[0]:
                    beyond.append(candidate)
            joints = rng.permutation(np.vstack([within, beyond]))
            measured, floors[f'day {session + 1}'] = days.session(joints, rng)
            test_sets[f'day {session + 1}'] = (joints, measured,
                                               inside(joints, trained_low, trained_high))
        yield seed, Case('torso', days.robot, (train, days.session(train, rng)[0]), test_sets,
                         chain, True, SERIAL_METHODS, floors)


def roof_bolter_twin(seed) -> RoofBolterTwin:
    """Return a roof bolter unlike the project's default twin: its geometry, masses, sensors."""
    rng = np.random.default_rng(500 + seed)
    config = TwinConfig(
        seed=seed, geometry='random', geometry_std=0.03, mast_mass=1500.0, boom_mass=700.0,
        lift_stiffness=3.0e7, pitch_stiffness=4.0e6, roll_stiffness=6.0e6,
        boom_bending_stiffness=3.0e7,
        sensor_offset=tuple(rng.normal(0.0, 0.005, 6)),
        sensor_scale=(1.0, 1.0, 1.0 + rng.normal(0.0, 0.008), 1.0, 1.0, 1.0),
        backlash=(0.0005, 0.0004, 0.0, 0.0005, 0.0005, 0.0004), tracker_noise_std=5e-5)
    return RoofBolterTwin(config)


def roof_bolter_cases(n_seeds):
    """Yield the roof-bolter twins: 120 poses over the inner 70 %, 400 test poses."""
    chain = AppendixA()
    for seed in range(n_seeds):
        twin = roof_bolter_twin(seed)
        workspace = np.asarray(twin.config.workspace, dtype=float)
        low, high = inner_box(workspace[:, 0], workspace[:, 1])
        rng = np.random.default_rng(seed)
        train = twin.acquire(low + rng.uniform(size=(120, 6)) * (high - low), repeats=1,
                             rng=rng)
        within = low + rng.uniform(size=(200, 6)) * (high - low)
        beyond = []
        while len(beyond) < 200:
            candidate = workspace[:, 0] + rng.uniform(size=6) * (workspace[:, 1]
                                                                 - workspace[:, 0])
            if not inside(candidate[None], low, high)[0]:
                beyond.append(candidate)
        test = twin.acquire(np.vstack([within, beyond]), repeats=1, rng=rng)
        in_range = test.pose_index < 200
        yield seed, Case('roof_bolter', twin.kinematics, (train.readings, train.measured),
                         {'held-out': (test.readings, test.measured, in_range)}, chain, False,
                         ROOF_BOLTER_METHODS, {'held-out': error_floor(test)})


CASES = {'irb120': irb120_cases, 'torso': torso_cases, 'roof_bolter': roof_bolter_cases}


def summary(rows) -> dict:
    """Return per case and model the mean in-range and out-of-range RMS (mm) over its rows."""
    table = {}
    for row in rows:
        case = table.setdefault(row['case'], {})
        for label, figures in row.items():
            if not isinstance(figures, dict) or label in ('seconds', 'chose', 'gate'):
                continue
            for key, value in figures.items():
                part = key.rsplit(' ', 1)[1]
                case.setdefault(label, {}).setdefault(part, []).append(value)
    return {case: {label: {part: float(np.mean(values)) for part, values in parts.items()}
                   for label, parts in models.items()} for case, models in table.items()}


def run_cases(names, n_sets, methods, ranking=False) -> list:
    """Return a row of :func:`evaluate` per case and set, printing each."""
    rows = []
    for name in names:
        if name == 'irb120' and not DATA.exists():
            print(f'{DATA} absent: the IRB120 case is skipped')
            continue
        for seed, case in CASES[name](n_sets):
            chosen = case.methods if not methods else tuple(
                method for method in methods if method in case.methods)
            row = evaluate(case, chosen, seed, ranking and seed == 0)
            rows.append(row)
            print(f'{name} {seed}: ' + '; '.join(
                f'{label} ' + ' '.join(f'{key} {value:.2f}' for key, value in figures.items())
                for label, figures in row.items() if isinstance(figures, dict)
                and label not in ('seconds', 'chose', 'gate'))
                + (f'; auto chose {row["chose"]["auto"]}' if row['chose'] else '')
                + (f'; the gates chose {row["gate"]}' if row['gate'] else ''), flush=True)
    return rows


def render(results) -> str:
    """Return the results file's table in Markdown (bench/render_results.py)."""
    lines = []
    parts = ('in', 'out', 'all')
    for case, models in results['summary'].items():
        plain = models['plain fit']
        rows = [[label if label.startswith('plain') or label == 'floor' else f'`{label}`',
                 *(f'{figures[part]:.3f}' for part in parts),
                 *(f'{figures[part] / plain[part]:.3f}' for part in parts)]
                for label, figures in models.items()]
        lines.append(f'**{case}**\n\n' + markdown_table(
            ['model', 'in range (mm)', 'out of range (mm)', 'all held-out (mm)',
             'in / plain fit', 'out / plain fit', 'all / plain fit'], rows))
    study = results.get('fade_study')
    if study:
        widths = list(study)
        cases = sorted({case for summary in study.values() for case in summary})
        rows = []
        for case in cases:
            for label in study[widths[0]][case]:
                if label.startswith('plain') or label in ('floor', 'rigid', 'elga', 'lm'):
                    continue   # no learned correction: nothing of theirs fades
                ratios = [study[width][case][label]['out']
                          / study[width][case]['plain fit']['out'] for width in widths]
                rows.append([case, f'`{label}`', *(f'{ratio:.3f}' for ratio in ratios)])
        lines.append("Out of range / plain fit, by the fade's width (a share of the trained "
                     'range):\n\n' + markdown_table(['case', 'model', *widths], rows))
    return '\n'.join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--cases', default=','.join(CASES))
    parser.add_argument('--sets', type=int, default=5,
                        help='training sets (IRB120) or twins (torso, roof bolter) per case')
    parser.add_argument('--methods', help='the methods to run (default: each case its own)')
    parser.add_argument('--fade', type=float, default=extrapolation.FADE_FRACTION,
                        help="the learned corrections' fade beyond their trained range, as a "
                        'share of it (the study of the choice of FADE_FRACTION)')
    parser.add_argument('--fade-study', help='fade widths to run --fade-cases with again')
    parser.add_argument('--fade-cases', default='roof_bolter,torso',
                        help='the cases of the fade study (those with learned corrections)')
    parser.add_argument('--ranking', action='store_true',
                        help="print auto's ranking on the first set of each case")
    parser.add_argument('--json', type=Path, help='write the figures to this file')
    args = parser.parse_args(argv)
    extrapolation.FADE_FRACTION = args.fade
    results = run_record(left_out=LEFT_OUT, fade=args.fade)
    methods = args.methods.split(',') if args.methods else None
    results['rows'] = run_cases(args.cases.split(','), args.sets, methods, args.ranking)
    results['summary'] = summary(results['rows'])
    if args.fade_study:
        results['fade_study'] = {}
        for width in args.fade_study.split(','):
            extrapolation.FADE_FRACTION = float(width)
            print(f'fade {width}:')
            results['fade_study'][width] = summary(run_cases(args.fade_cases.split(','),
                                                             args.sets, methods))
        extrapolation.FADE_FRACTION = args.fade
    print(render(results))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + '\n', encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
