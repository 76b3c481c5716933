# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Heal bench: knocked twins healed from their check dwells, against a new campaign.

For each knock and seed, with the core alone (as the calibrator's worker runs it): the twin's
campaign (``--poses`` x ``--repeats``) is recalibrated (the method of the knock's twin), the
arm is knocked, and fresh check dwells come one by one; after each, from the fourth,
``calibrator/heal``'s :func:`~calib_ros.workflow.heal.heal` is tried on the dwells so far,
until a heal is accepted (at most ``--max-dwells``). It prints, per knock and seed: the check
dwells it took, the change it found, and the held-out error (200 fresh poses of the knocked
arm) after the heal over the error before the knock (200 fresh poses of the arm as
calibrated); the baseline in the same run is a full new campaign on the knocked arm,
recalibrated, on the same poses. The floor, per knock and seed: the knock itself applied as
the heal's change (a perfect heal, which a fit on a few dwells beats only by chance), and the
fewest first check dwells on which it is clearly better than the active model by the paired
test that a heal must pass (as a recalibration must): what that test's power allows.
``--false-twins`` unchanged twins get ``--max-dwells`` check dwells each, and the heal is
tried after each from the fourth, as ``heal: auto`` tries it after each new dwell: a false
heal is one accepted at any of them.

Knocks: the twins and knocks of bench_health.py (the roof bolter with ELGA-RELM and with
LM-RELM, its mast pitch zero +5 mrad; the iiwa with adjoint-ridge, A2 +2 mrad), and on the
roof bolter with each of its two methods the boom extension sensor's offset +5 mm and the
tool point moved by 3 mm. Targets (issue 40): back within
1.1x the pre-knock error after at most 15 check dwells on every knock and seed; no false
heal; never a healed model worse than the active one on the newest dwells.
``--json FILE`` writes the figures with the commit, the date and the machine.
"""

import argparse
import json
import math
from pathlib import Path
import sys

from calib_ros.kinematics.robot import load_robot
from calib_ros.methods.healed import Change, HealedModel
from calib_ros.methods.selection import clearly_better
from calib_ros.sim.protocol import make_twin
from calib_ros.workflow.dataset import Dataset
from calib_ros.workflow.heal import heal, MIN_DWELLS, trained_ranges
from calib_ros.workflow.recalibration import recalibrate
from common import markdown_table, run_record
import numpy as np

#: name -> (robot, method, knock): a joint reading's shift (rad, m), or the tool point's (m).
KNOCKS = {
    'roof_bolter/elga-relm/mast_pitch': ('roof_bolter', 'elga-relm', ('joint', 3, 0.005)),
    'roof_bolter/lm-relm/mast_pitch': ('roof_bolter', 'lm-relm', ('joint', 3, 0.005)),
    'iiwa/adjoint-ridge/A2': ('kuka_lbr_iiwa_7_r800', 'adjoint-ridge', ('joint', 1, 0.002)),
    'roof_bolter/elga-relm/extension_offset': ('roof_bolter', 'elga-relm',
                                               ('joint', 2, 0.005)),
    'roof_bolter/lm-relm/extension_offset': ('roof_bolter', 'lm-relm', ('joint', 2, 0.005)),
    'roof_bolter/elga-relm/tool_point': ('roof_bolter', 'elga-relm',
                                         ('tool', None, (0.0021, -0.0015, 0.0015))),
    'roof_bolter/lm-relm/tool_point': ('roof_bolter', 'lm-relm',
                                       ('tool', None, (0.0021, -0.0015, 0.0015))),
}


class KnockedTwin:
    """A twin measured as calibrated or after a knock: a joint's reading or the tool point."""

    def __init__(self, robot, seed, knock=None):
        self.robot = load_robot(robot)
        self.twin = make_twin(self.robot, seed)
        self.knock = knock
        self.rng = np.random.default_rng(1000 + seed)

    def measure(self, readings, knocked) -> np.ndarray:
        """Return the measured points (N, 3) at ``readings``, of the knocked arm or not."""
        readings = np.asarray(readings, dtype=float)
        tracker = self.twin.tracker(self.rng)
        if not knocked or self.knock is None:
            return tracker.measure_sequence(readings)
        kind, joint, size = self.knock
        if kind == 'joint':
            shifted = readings.copy()
            shifted[:, joint] += size
            return tracker.measure_sequence(shifted)
        rotation = self.robot.transform(readings)[:, :3, :3]
        return tracker.measure_sequence(readings) + rotation @ np.asarray(size)

    def poses(self, count) -> np.ndarray:
        """Return the readings (count, n) of fresh poses of the twin's plan."""
        return self.twin.read_sensors(self.twin.plan_poses(count, self.rng))

    def campaign(self, poses, repeats, knocked) -> Dataset:
        """Return a campaign of ``poses`` x ``repeats`` dwells, 12 s apart."""
        readings = np.repeat(self.poses(poses), repeats, axis=0)
        measured = self.measure(readings, knocked)
        stamps = 12.0 * (1 + np.arange(len(readings)))
        return Dataset(stamps, readings, measured, self.robot.joint_names,
                       self.robot.joint_types)


def _rms_mm(model, readings, measured) -> float:
    return float(np.sqrt(np.mean(np.sum((model.predict(readings) - measured) ** 2, axis=1))))\
        * 1e3


#: The heal is tried from this many check dwells on (fewer tell nothing of a change).
FIRST_TRY = 4
#: The target: back within 1.1x the error before the knock after at most this many dwells.
TARGET_DWELLS = 15


def heal_attempts(result, checks, measured):
    """
    Yield (count, heal result) on the first ``count`` check dwells, for each count in turn.

    As ``heal: auto`` tries it after each new dwell, from :data:`FIRST_TRY` dwells on; the
    caller stops at the first heal.
    """
    model, workspace = result.model, trained_ranges(result.document)
    reference = np.array(result.document['validation']['pose_errors_m'])
    for count in range(FIRST_TRY, len(checks) + 1):
        yield count, heal(model, checks[:count], measured[:count], reference,
                          workspace=workspace)


def perfect_heal(model, knock) -> HealedModel:
    """Return ``model`` healed by the knock itself, exactly: the floor of every heal."""
    kind, joint, size = knock
    if kind == 'joint':
        change, delta = Change('joint_zero', joint), np.array([size])
    else:
        change, delta = Change('tool_point'), np.asarray(size, dtype=float)
    return HealedModel(model, change, delta, np.zeros(change.size))


def first_clearly_better(healed, active, checks, measured):
    """
    Return the fewest first check dwells on which ``healed`` is clearly better, or None.

    Clearly better than ``active`` on the same dwells, paired, as a heal must be; counted
    from :data:`~calib_ros.workflow.heal.MIN_DWELLS`, the fewest a heal is tried on.
    """
    ours, theirs = (np.sum((model.predict(checks) - measured) ** 2, axis=1)
                    for model in (healed, active))
    for count in range(MIN_DWELLS, len(checks) + 1):
        if clearly_better(ours[:count], theirs[:count]):
            return count
    return None


def knocked_run(name, seed, args) -> dict:
    """Calibrate, knock and heal one twin; return its figures."""
    robot, method, knock = KNOCKS[name]
    twin = KnockedTwin(robot, seed, knock)
    result = recalibrate(twin.campaign(args.poses, args.repeats, False), method, seed=seed,
                         robot=twin.robot)
    model = result.model
    test = twin.poses(200)
    before = _rms_mm(model, test, twin.measure(test, False))
    knocked_test = twin.measure(test, True)
    knocked_active = _rms_mm(model, test, knocked_test)
    checks = twin.poses(args.max_dwells)
    measured = twin.measure(checks, True)
    perfect = perfect_heal(model, knock)
    row = {'knock': name, 'seed': seed, 'before_mm': before, 'knocked_mm': knocked_active,
           'perfect_heal_mm': _rms_mm(perfect, test, knocked_test),
           'perfect_clear_at': first_clearly_better(perfect, model, checks, measured),
           'dwells_to_heal': None}
    for count, healed in heal_attempts(result, checks, measured):
        if healed.success:
            newest = slice(max(0, count - 5), count)
            row.update(dwells_to_heal=count, change=healed.text,
                       after_mm=_rms_mm(healed.model, test, knocked_test),
                       newest_healed_mm=_rms_mm(healed.model, checks[newest], measured[newest]),
                       newest_active_mm=_rms_mm(model, checks[newest], measured[newest]))
            break
        row['last_refusal'] = healed.message
    fresh = recalibrate(twin.campaign(args.poses, args.repeats, True), method, seed=seed,
                        robot=twin.robot)
    row['new_campaign_mm'] = _rms_mm(fresh.model, test, knocked_test)
    return row


def false_heals(args) -> dict:
    """Try to heal unchanged roof bolters (ELGA-RELM) after each of their check dwells."""
    refusals, heals = [], 0
    for seed in range(args.false_twins):
        twin = KnockedTwin('roof_bolter', 100 + seed)
        result = recalibrate(twin.campaign(args.poses, args.repeats, False), 'elga-relm',
                             seed=seed, robot=twin.robot)
        checks = twin.poses(args.max_dwells)
        for _, healed in heal_attempts(result, checks, twin.measure(checks, False)):
            if healed.success:
                break
        heals += healed.success
        refusals.append(healed.message)
    return {'twins': args.false_twins, 'dwells': args.max_dwells, 'false_heals': heals,
            'refusals': refusals}


def render(results) -> str:
    """Return the results file's tables in Markdown (bench/render_results.py)."""
    rows = [[row['knock'], row['seed'], row['dwells_to_heal'] or 'never',
             row.get('change', row.get('last_refusal', ''))[:60],
             f'{row["before_mm"]:.2f}', f'{row["knocked_mm"]:.2f}',
             f'{row["after_mm"]:.2f}' if row['dwells_to_heal'] else '',
             f'{row["after_mm"] / row["before_mm"]:.3f}' if row['dwells_to_heal'] else '',
             f'{row["new_campaign_mm"] / row["before_mm"]:.3f}',
             row.get('perfect_clear_at') or 'never']
            for row in results['runs']]
    text = markdown_table(['knock', 'seed', 'dwells to heal', 'change found',
                           'before the knock (mm)', 'knocked, active (mm)', 'healed (mm)',
                           'healed / before', 'new campaign / before',
                           'a perfect heal clearly better from'], rows)
    false = results.get('false')
    if false:
        text += (f'\nFalse heals on {false["twins"]} unchanged roof bolters ({false["dwells"]} '
                 f'check dwells each, the heal tried after each): {false["false_heals"]}.\n')
    return text


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--knocks', default=','.join(KNOCKS))
    parser.add_argument('--seeds', type=int, default=5)
    parser.add_argument('--poses', type=int, default=80)
    parser.add_argument('--repeats', type=int, default=1)
    parser.add_argument('--max-dwells', type=int, default=30)
    parser.add_argument('--false-twins', type=int, default=20)
    parser.add_argument('--json', type=Path, help='write the figures to this file')
    args = parser.parse_args(argv)
    results = run_record(poses=args.poses, repeats=args.repeats, max_dwells=args.max_dwells,
                         runs=[])
    for name in filter(None, args.knocks.split(',')):
        for seed in range(args.seeds):
            row = knocked_run(name, seed, args)
            results['runs'].append(row)
            ratio = row['after_mm'] / row['before_mm'] if row['dwells_to_heal'] else float('nan')
            print(f'{name} seed {seed}: healed after {row["dwells_to_heal"]} dwells '
                  f'({row.get("change", row.get("last_refusal"))}); before the knock '
                  f'{row["before_mm"]:.2f} mm, knocked {row["knocked_mm"]:.2f} mm, healed / '
                  f'before {ratio:.3f}, new campaign / before '
                  f'{row["new_campaign_mm"] / row["before_mm"]:.3f}; a perfect heal '
                  f'{row["perfect_heal_mm"] / row["before_mm"]:.3f}, clearly better from '
                  f'{row["perfect_clear_at"]} dwells', flush=True)
    if args.false_twins:
        results['false'] = false_heals(args)
        print(f'false heals: {results["false"]["false_heals"]} of {args.false_twins} unchanged '
              'twins')
    healed = [row for row in results['runs'] if row['dwells_to_heal']]
    if results['runs']:
        on_target = sum(row['dwells_to_heal'] <= TARGET_DWELLS
                        and row['after_mm'] <= 1.1 * row['before_mm'] for row in healed)
        worse = sum(row['newest_healed_mm'] > row['newest_active_mm'] for row in healed)
        floor = sum((row['perfect_clear_at'] or math.inf) <= TARGET_DWELLS
                    for row in results['runs'])
        print(f'healed {len(healed)} of {len(results["runs"])}; within 1.1x after at most '
              f'{TARGET_DWELLS} dwells: {on_target}; a healed model worse than the active one '
              f'on the newest dwells: {worse}')
        print('the floor: a perfect heal clearly better than the active model within '
              f'{TARGET_DWELLS} dwells: {floor} of {len(results["runs"])}')
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + '\n', encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
