# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Beyond the campaign: the extrapolation folds, the choice among candidates, and the gates.

The folds and the choice are checked as properties over random inputs; the gates over the
random arms and degenerate pose sets of test_no_fit_dies, on what they were given to choose
from (recorded as they choose).
"""

from calib_ros.kinematics.robot import load_robot
from calib_ros.methods import stage_cv
from calib_ros.methods.registry import make_method
from calib_ros.methods.selection import (
    choose, clearly_better, extrapolation_folds, group_poses, held_out_by_pose,
    RANGE_FOLD_SHARE, range_folds, session_folds, session_labels, VETO_MARGIN, vetoes)
from calib_ros.methods.stage_cv import effective_dof, held_out_errors
from calib_ros.workflow.reach import campaign_reach, reach_warning
import numpy as np
import pytest
from test_no_fit_dies import measure, random_arm, random_poses


@pytest.mark.parametrize('seed', range(10))
def test_a_range_fold_holds_out_the_ends_of_one_joint_and_whole_poses(seed):
    rng = np.random.default_rng(seed)
    n_poses, n_joints = int(rng.integers(5, 60)), int(rng.integers(1, 8))
    poses = rng.uniform(-1.0, 1.0, (n_poses, n_joints))
    poses[:, rng.integers(n_joints)] = 0.3            # a joint that never moves: no fold
    visits = int(rng.integers(1, 4))
    joints = np.repeat(poses, visits, axis=0) + rng.normal(0, 1e-4, (n_poses * visits,
                                                                     n_joints))
    folds = range_folds(joints)
    groups = group_poses(joints)
    assert len(folds) <= n_joints - 1
    for train, test in folds:
        assert np.intersect1d(train, test).size == 0
        assert np.union1d(train, test).size == len(joints)
        # Whole poses: no pose on both sides.
        assert not set(groups[train]) & set(groups[test])
        assert len(set(groups[train])) >= 2
        # Some joint whose ends are held out: every test pose at one of its ends.
        low, high = joints.min(axis=0), joints.max(axis=0)
        span = high - low
        ends = np.array([np.all((joints[test, j] <= low[j] + RANGE_FOLD_SHARE * span[j] + 1e-3)
                                | (joints[test, j] >= high[j] - RANGE_FOLD_SHARE * span[j]
                                   - 1e-3)) and np.all(
            (joints[train, j] > low[j] + RANGE_FOLD_SHARE * span[j] - 1e-3)
            & (joints[train, j] < high[j] - RANGE_FOLD_SHARE * span[j] + 1e-3))
            for j in range(n_joints)])
        assert ends.any()


def test_sessions_are_split_where_the_stamps_pause_for_more_than_an_hour():
    stamps = np.array([0.0, 12.0, 24.0, 86400.0, 86412.0, 36.0, 90000.0 + 3601.0])
    labels = session_labels(stamps)
    assert labels.tolist() == [0, 0, 0, 1, 1, 0, 2]
    folds = session_folds(labels)
    assert [test.tolist() for _, test in folds] == [[0, 1, 2, 5], [3, 4], [6]]
    assert session_folds(np.zeros(5)) == [] and session_folds(None) == []
    joints = np.random.default_rng(0).uniform(size=(7, 2))
    assert len(extrapolation_folds(joints, labels)) == len(range_folds(joints)) + 3


def _held_out_by_refits(columns, penalty, target, groups, fold):
    """Return the squared errors at the poses of ``fold`` of a refit without them, by pose."""
    rows = np.isin(np.repeat(groups, 3), fold)
    weights = np.linalg.lstsq(np.vstack([columns[~rows], np.linalg.cholesky(
        penalty + 1e-300 * np.eye(len(penalty))).T]), np.concatenate(
        [target[~rows], np.zeros(len(penalty))]), rcond=None)[0]
    squared = (target[rows] - columns[rows] @ weights) ** 2
    labels = np.repeat(groups, 3)[rows]
    return {pose: float(np.sum(squared[labels == pose])) for pose in fold}


@pytest.mark.parametrize('seed', range(6))
def test_the_errors_of_poses_held_out_together_are_those_of_refitting_without_them(seed):
    rng = np.random.default_rng(seed)
    n_poses, k = int(rng.integers(8, 24)), int(rng.integers(2, 7))
    groups = np.repeat(np.arange(n_poses), rng.integers(1, 4, n_poses))
    columns = rng.normal(size=(3 * len(groups), k))
    target = columns @ rng.normal(size=k) + rng.normal(0, 0.3, 3 * len(groups))
    factor = rng.normal(size=(k, k)) * (rng.random(k) < 0.5)
    penalty = factor @ factor.T + 1e-9 * np.eye(k)
    weights = np.linalg.solve(columns.T @ columns + penalty, columns.T @ target)
    # Overlapping folds of several poses each: a pose in two folds sums its two errors.
    folds = [rng.choice(n_poses, int(rng.integers(1, 4)), replace=False) for _ in range(4)]
    fitted = held_out_errors(columns, penalty, target - columns @ weights, groups, folds)
    expected = np.zeros(n_poses)
    for fold in folds:
        for pose, value in _held_out_by_refits(columns, penalty, target, groups,
                                               fold).items():
            expected[pose] += value
    tested = np.unique(np.concatenate(folds))
    assert np.allclose(fitted, expected[tested], rtol=1e-6, atol=1e-12)
    # The effective degrees of freedom: k unpenalized, fewer under a penalty.
    assert effective_dof(columns, np.zeros((k, k))) == pytest.approx(k)
    assert effective_dof(columns, penalty + np.eye(k)) < k


def test_held_out_errors_count_each_pose_once_however_many_folds_test_it():
    joints = np.repeat(np.arange(4.0)[:, None], 2, axis=0)    # four poses, two visits each
    folds = [(np.array([0, 1, 2, 3]), np.array([4, 5, 6, 7])),
             (np.array([4, 5, 6, 7]), np.array([2, 3, 4, 5]))]
    squared = [np.array([1.0, 1.0, 2.0, 2.0]), np.array([3.0, 3.0, 4.0, 4.0])]
    # Pose 2 (rows 4, 5) is tested by both folds.
    assert held_out_by_pose(squared, joints, folds).tolist() == [6.0, 10.0, 4.0]


@pytest.mark.parametrize('seed', range(40))
def test_the_choice_is_never_a_candidate_that_another_beats_clearly(seed):
    rng = np.random.default_rng(seed)
    n_candidates, n_poses = int(rng.integers(2, 7)), int(rng.integers(3, 40))
    base = rng.gamma(1.0, 1.0, n_poses)
    pose_cv = {}
    for index in range(n_candidates):
        errors = base * rng.uniform(0.5, 1.5) + rng.gamma(0.5, 0.3, n_poses)
        pose_cv[f'c{index}'] = (float(np.sqrt(errors.mean())), errors)
    beyond = {label: (float(np.sqrt(errors.mean())), errors) for label, (_, errors) in
              ((label, (None, rng.gamma(1.0, 1.0, 12) * rng.uniform(0.5, 2)))
               for label in pose_cv)}
    geometric = [label for label in pose_cv if rng.random() < 0.5] or None
    chosen, vetoed = choose(pose_cv, beyond, geometric)
    assert vetoed == vetoes(beyond, geometric)
    allowed = [label for label in pose_cv if label not in vetoed]
    if not allowed:
        assert chosen is None
        return
    assert chosen in allowed
    assert not any(clearly_better(pose_cv[other][1], pose_cv[chosen][1]) for other in allowed)
    # Every candidate before it in the order was beaten clearly by some candidate.
    for label in allowed[:allowed.index(chosen)]:
        assert any(clearly_better(pose_cv[other][1], pose_cv[label][1]) for other in allowed)
    # A candidate is vetoed only when clearly worse than the best reference beyond the range,
    # and by more than the margin; every such one is.
    references = [label for label in beyond if geometric is None or label in geometric]
    best = min(references, key=lambda label: beyond[label][0])
    for label in beyond:
        worse = label != best and beyond[label][0] > VETO_MARGIN * beyond[best][0] and \
            clearly_better(beyond[best][1], beyond[label][1])
        assert (label in vetoed) == worse


@pytest.fixture
def recorded_choices(record_choices):
    """Record what the serial arms' stage gate chooses from and what it chose."""
    return record_choices(stage_cv)


@pytest.mark.parametrize('chunk', range(4))
def test_the_constant_errors_are_kept_whenever_a_candidate_clearly_beats_the_rigid_fit(
        chunk, recorded_choices):
    """
    Check a property over the random arms of test_no_fit_dies.

    The stage gate keeps the rigid fit only where no candidate that is not vetoed beyond the
    trained ranges beats it clearly in the gate's own leave-one-pose-out CV, and it keeps a
    candidate that none beats clearly.
    """
    for case in range(chunk, 40, 4):
        rng = np.random.default_rng(7000 + case)
        arm = random_arm(rng)
        kind = str(rng.choice(['none', 'frozen', 'narrow', 'clustered']))
        joints = random_poses(rng, arm, int(rng.integers(12, 50)), kind)
        measured = measure(rng, arm, joints, True)
        model = make_method('lm', arm, seed=case, estimate_base=True, estimate_tool=True,
                            compliance=False).fit(joints, measured)
        pose_cv, chosen, vetoed = recorded_choices[-1]
        assert model.stage_cv_['chosen'] == chosen, case
        allowed = [label for label in pose_cv if label not in vetoed]
        beats_rigid = [label for label in allowed if label != 'rigid' and
                       clearly_better(pose_cv[label][1], pose_cv['rigid'][1])]
        if beats_rigid:
            assert model.stage_cv_['kept'] == ['rigid', 'constant_errors'], (case, beats_rigid)
        assert not any(clearly_better(pose_cv[other][1], pose_cv[chosen][1])
                       for other in allowed), case
        rows = {row['candidate']: row for row in model.stage_cv_['candidates']}
        assert set(rows) == set(pose_cv) and all(
            rows[label]['cv_rmse'] == pose_cv[label][0] for label in pose_cv)


def test_the_gate_fits_the_full_identifiable_geometry_as_a_candidate():
    robot = load_robot('examples/torso_arm/torso_arm.urdf')
    rng = np.random.default_rng(3)
    joints = rng.uniform(*robot.joint_limits.T, (37, robot.n_joints))
    errors = rng.normal(0.0, 2e-3, 6 * (robot.n_joints + 1))
    twists, g_st0 = robot.with_errors(errors)
    measured = robot.transform(joints, twists, g_st0)[:, :3, 3] + rng.normal(0, 1e-4, (37, 3))
    model = make_method('lm', robot, seed=0, compliance=False).fit(joints, measured)
    rows = {row['candidate']: row for row in model.stage_cv_['candidates']}
    assert {'rigid', 'full', 'combinations', 'prior 1 mm'} <= set(rows)
    # Without noise to speak of, every identifiable parameter is told: full is fitted and
    # far better than the rigid fit on poses left out.
    assert rows['full']['cv_rmse'] < 0.05 * rows['rigid']['cv_rmse']
    assert rows['full']['dof'] > rows['prior 0.1 mm']['dof']
    assert model.stage_cv_['kept'] == ['rigid', 'constant_errors']
    assert model.stage_cv_['extrapolation_folds'] > 0


class _Plane:
    """A model of points linear in the joints, fitted by least squares (for the reach)."""

    def fit(self, joints, positions, sessions=None):
        design = np.hstack([joints, np.ones((len(joints), 1))])
        self.coef_ = np.linalg.lstsq(design, positions, rcond=None)[0]
        return self

    def predict(self, joints):
        return np.hstack([joints, np.ones((len(joints), 1))]) @ self.coef_


def test_the_reach_names_the_ranges_left_out_and_predicts_the_error_beyond():
    rng = np.random.default_rng(5)
    limits = np.array([[-1.0, 1.0], [0.0, 0.5]])
    joints = np.column_stack([rng.uniform(-0.3, 0.3, 40), rng.uniform(0.0, 0.5, 40)])
    # A bend in joint 1 that a plane learnt on its middle cannot follow at its ends.
    positions = np.column_stack([joints[:, 0] ** 2, joints[:, 1], np.zeros(40)])
    fits = []

    def fit(train_joints, train_positions, sessions):
        fits.append(len(train_joints))
        return _Plane().fit(train_joints, train_positions)

    reach = campaign_reach(fit, joints, positions, ('j1', 'j2'), ('revolute', 'prismatic'),
                           limits)
    assert reach['left_out'] == ['j1'] and reach['folds'] == len(fits) == 2
    assert reach['joints'][0]['covered'] == pytest.approx(0.3, abs=0.01)
    # The folds' error is that of the plane beyond the middle, not the noise-free zero.
    expected = []
    for train, test in range_folds(joints):
        model = _Plane().fit(joints[train], positions[train])
        expected.append(np.sum((model.predict(joints[test]) - positions[test]) ** 2))
    assert reach['predicted_rmse_beyond_m'] == pytest.approx(
        np.sqrt(np.sum(expected) / sum(len(test) for _, test in range_folds(joints))))
    text = reach_warning(reach, 0.5)
    assert text.startswith('the campaign covered only part of the range of j1 [')
    assert '(30 %)' in text and 'against 0.50 mm on the held-out poses within them' in text
    # A campaign over every limit leaves nothing out, and fits nothing again.
    whole = np.column_stack([rng.uniform(-1, 1, 40), rng.uniform(0.0, 0.5, 40)])
    fits.clear()
    covered = campaign_reach(fit, whole, positions, ('j1', 'j2'), ('revolute', 'prismatic'),
                             limits)
    assert covered['left_out'] == [] and not fits and reach_warning(covered) is None
