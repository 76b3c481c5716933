# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Least squares for any serial arm: step control, identifiable combinations, the rigid bar.

The arms are drawn here, not taken from the project: random standard and modified DH tables
(revolute and prismatic joints), random tracker frames, target offsets up to 0.5 m, noise,
and pose sets chosen to be degenerate (a joint that never moves, one within 2.5 % of its
range, a handful of poses).
"""

from dataclasses import replace
import pickle

from calib_ros.kinematics.poe import twist_exp, with_tool_offset
from calib_ros.kinematics.robot import arm_from_description
from calib_ros.methods.constant_errors import fit_constant_errors
from calib_ros.methods.identifiability import error_names, rigid_directions
from calib_ros.methods.registry import make_method
from calib_ros.methods.rigid import fit_base_and_tool
from calib_ros.methods.selection import clearly_better
from calib_ros.methods.settings import method_settings
from calib_ros.methods.stage_cv import held_out_errors, PRIOR_STDS, StageMemory
from calib_ros.sim.arm_twin import ArmTwin, ArmTwinConfig
from calib_ros.workflow.dataset import Dataset
from calib_ros.workflow.model_io import model_document, model_from_document
from calib_ros.workflow.recalibration import recalibrate
import numpy as np
import pytest
from scipy.spatial.transform import Rotation


def random_dh_arm(rng, n_joints=None):
    """Return a random DH arm (3 to 7 joints, a prismatic one now and then)."""
    n_joints = n_joints or int(rng.integers(3, 8))
    joints = []
    for index in range(n_joints):
        kind = 'prismatic' if rng.random() < 0.15 else 'revolute'
        limits = [-0.3, 0.3] if kind == 'prismatic' else [-2.5, 2.5]
        joints.append({'name': f'j{index + 1}', 'type': kind,
                       'a': float(rng.uniform(-0.4, 0.4)),
                       'alpha': float(rng.choice([0.0, np.pi / 2, -np.pi / 2])
                                      + rng.normal(0, 0.05)),
                       'd': float(rng.uniform(-0.3, 0.4)),
                       'theta_offset': float(rng.uniform(-np.pi, np.pi)),
                       'limits': limits})
    return arm_from_description({
        'name': 'random_dh', 'convention': str(rng.choice(['standard_dh', 'modified_dh'])),
        'joints': joints, 'tool': [0.0, 0.0, 0.0]})


def random_poses(rng, arm, n_poses, degenerate):
    """Return joint values within the limits; ``degenerate`` narrows or freezes one joint."""
    low, high = arm.joint_limits.T
    joints = rng.uniform(low, high, size=(n_poses, arm.n_joints))
    frozen = int(rng.integers(arm.n_joints))
    if degenerate == 'frozen':
        joints[:, frozen] = rng.uniform(low[frozen], high[frozen])
    elif degenerate == 'narrow':
        centre = rng.uniform(low[frozen], high[frozen])
        joints[:, frozen] = centre + rng.uniform(-0.0125, 0.0125, n_poses) * (
            high[frozen] - low[frozen])
    return joints


def measure(rng, arm, joints, noise, error_scale=3e-3):
    """Return points of a perturbed ``arm`` in a random tracker frame, with a target offset."""
    errors = rng.normal(0.0, error_scale, 6 * (arm.n_joints + 1))
    twists, g_st0 = arm.with_errors(errors)
    poses = arm.transform(joints, twists, g_st0)
    tool = rng.uniform(-0.5, 0.5, 3) * rng.random()
    points = poses[:, :3, 3] + poses[:, :3, :3] @ tool
    rotation = Rotation.random(random_state=rng)
    translation = rng.uniform(-3.0, 3.0, 3)
    return rotation.apply(points) + translation + rng.normal(0.0, noise, points.shape)


def rms(residual):
    return float(np.sqrt(np.mean(np.sum(residual ** 2, axis=1))))


CASES = 200


@pytest.mark.parametrize('chunk', range(4))
def test_the_training_error_never_rises_above_the_rigid_fit(chunk):
    """
    Property of item 1 on 200 random cases: step control from the rigid fit.

    It holds under any prior too (each case draws one, or none), with the base and the
    tool free of it.
    """
    for case in range(chunk * CASES // 4, (chunk + 1) * CASES // 4):
        rng = np.random.default_rng(1000 + case)
        arm = random_dh_arm(rng)
        degenerate = rng.choice(['none', 'frozen', 'narrow', 'few'])
        n_poses = int(rng.integers(6, 12)) if degenerate == 'few' else int(rng.integers(20, 80))
        joints = random_poses(rng, arm, n_poses, degenerate)
        measured = measure(rng, arm, joints, noise=float(rng.choice([0.0, 1e-4, 5e-4])))
        base, tool, rigid_rms = fit_base_and_tool(arm, joints, measured)
        prior_std = PRIOR_STDS[int(rng.integers(len(PRIOR_STDS)))]
        fit = fit_constant_errors(with_tool_offset(arm, tool), joints,
                                  base.inverse().apply(measured), prior_std=prior_std,
                                  flat_prior=('base', 'tool'))
        assert fit.rmse_start == pytest.approx(rigid_rms, rel=1e-9, abs=1e-12), case
        assert fit.rmse <= rigid_rms * (1 + 1e-9) + 1e-12, (case, degenerate)
        assert np.all(np.isfinite(fit.x)) and np.all(np.isfinite(fit.std)), case


@pytest.mark.parametrize('seed', range(8))
def test_the_lm_method_on_random_arms_never_trains_worse_than_the_rigid_fit(seed):
    rng = np.random.default_rng(seed)
    arm = random_dh_arm(rng)
    joints = random_poses(rng, arm, 40, rng.choice(['none', 'frozen', 'narrow']))
    measured = measure(rng, arm, joints, noise=3e-4)
    model = make_method('lm', arm, seed=seed, estimate_base=True, estimate_tool=True)
    model.fit(joints, measured)
    rigid = make_method('rigid', arm, estimate_base=True, estimate_tool=True)
    rigid.fit(joints, measured)
    assert rms(model.predict(joints) - measured) <= rms(rigid.predict(joints) - measured) + 1e-12


def test_errors_are_recovered_exactly_without_noise():
    rng = np.random.default_rng(7)
    arm = random_dh_arm(rng, n_joints=6)
    joints = random_poses(rng, arm, 60, 'none')
    measured = measure(rng, arm, joints, noise=0.0)
    model = make_method('lm', arm, seed=0, estimate_base=True, estimate_tool=True)
    model.fit(joints, measured)
    assert rms(model.predict(joints) - measured) < 1e-9
    # Unseen poses (the CV's): the identified arm is the true one.
    assert model.stage_cv_['kept'] == ['rigid', 'constant_errors']
    assert model.stage_cv_['constant_errors'] < 1e-4 * model.stage_cv_['rigid']


def test_a_joint_that_never_moves_is_named_with_what_cannot_be_identified():
    rng = np.random.default_rng(3)
    arm = random_dh_arm(rng, n_joints=6)
    moving = random_poses(rng, arm, 60, 'none')
    frozen = moving.copy()
    frozen[:, 2] = 0.4
    measured_moving = measure(np.random.default_rng(4), arm, moving, noise=1e-4)
    measured_frozen = measure(np.random.default_rng(4), arm, frozen, noise=1e-4)
    full = make_method('lm', arm, seed=0, estimate_base=True, estimate_tool=True).fit(
        moving, measured_moving).constant_fit_.subspace.identifiability
    held = make_method('lm', arm, seed=0, estimate_base=True, estimate_tool=True).fit(
        frozen, measured_frozen).constant_fit_.subspace.identifiability
    assert held.rank < full.rank
    assert len(held.unidentifiable) == held.n_parameters - held.rank
    assert all(any(name in text for name in error_names(arm)) for text in held.unidentifiable)
    assert held.condition_number >= 1.0


def test_the_covariance_predicts_the_identified_arms_error_at_unseen_poses():
    """Mahalanobis distances of the geometric error at fresh poses average about 3."""
    distances = []
    for seed in range(6):
        rng = np.random.default_rng(50 + seed)
        arm = random_dh_arm(rng, n_joints=6)
        joints = random_poses(rng, arm, 80, 'none')
        errors = rng.normal(0.0, 3e-3, 6 * (arm.n_joints + 1))
        twists, g_st0 = arm.with_errors(errors)
        true_arm = replace(arm, twists=twists, g_st0=g_st0)
        measured = true_arm.position(joints) + rng.normal(0.0, 2e-4, (len(joints), 3))
        fit = fit_constant_errors(arm, joints, measured)
        fresh = random_poses(rng, arm, 30, 'none')
        error = fit.arm.position(fresh) - true_arm.position(fresh)
        covariance = fit.position_covariance(fresh)
        distances.extend(np.einsum('ni,nij,nj->n', error, np.linalg.inv(covariance), error))
    assert 1.5 < np.mean(distances) < 6.0


def test_a_model_file_round_trips_with_its_identifiability():
    rng = np.random.default_rng(11)
    arm = random_dh_arm(rng, n_joints=5)
    joints = random_poses(rng, arm, 50, 'narrow')
    measured = measure(rng, arm, joints, noise=2e-4)
    dataset = Dataset(np.arange(len(joints)) * 1e9, joints, measured, arm.joint_names,
                      arm.joint_types)
    for method in ('lm', 'lm-relm', 'rigid'):
        model = make_method(method, arm, seed=0, estimate_base=True, estimate_tool=True)
        model.fit(joints, measured)
        document = model_document(model, dataset, {})
        again = model_from_document(document, arm)
        assert np.allclose(again.predict(joints), model.predict(joints), atol=1e-12)
        if method != 'rigid':
            assert document['model']['identifiability']['unidentifiable'] == list(
                model.constant_fit_.subspace.identifiability.unidentifiable)


@pytest.mark.heavy
def test_auto_returns_the_rigid_fit_when_nothing_beats_it_and_says_so():
    rng = np.random.default_rng(21)
    arm = random_dh_arm(rng, n_joints=6)
    joints = random_poses(rng, arm, 60, 'none')
    # The nominal arm exactly, placed in a tracker frame, and noise: nothing to calibrate.
    measured = measure(rng, arm, joints, noise=5e-4, error_scale=0.0)
    model = make_method('auto', arm, seed=0, estimate_base=True, estimate_tool=True,
                        candidates=('rigid', 'lm', 'adjoint-ridge'))
    model.fit(joints, measured)
    assert model.chosen_label_ == 'rigid'
    assert 'no candidate beat the rigid fit' in model.note_
    assert model.to_dict()['auto_note'] == model.note_


def test_the_calibrator_never_activates_a_model_worse_than_the_nominal():
    """
    Refuse what the data cannot support: with no geometric error, only noise.

    The paper's ELGA-RELM (no stage gate) fits the noise with its RELM and loses on unseen
    poses; the recalibration says the model validates worse than the rigid fit.
    """
    from calib_ros.kinematics.roof_bolter import RoofBolterKinematics
    robot = RoofBolterKinematics()
    rng = np.random.default_rng(5)
    low, high = robot.joint_limits.T
    joints = rng.uniform(low, high, size=(40, robot.n_joints))
    points = robot.position(joints) + rng.normal(0.0, 2e-3, (40, 3))
    dataset = Dataset(np.arange(40) * 1e9, joints, points, robot.joint_names,
                      robot.joint_types)
    result = recalibrate(dataset, 'elga-relm', {'n_hidden': 140, 'alpha': 1e-6,
                                                'stage_gate': False, 'relm_inputs': 'position'},
                         seed=0, robot=robot)
    report = result.report
    assert report['after']['rmse_total'] > report['rigid_after']['rmse_total']
    assert report['better_than_rigid'] is False


def _held_out_by_refits(columns, penalty, target, groups, folds):
    """Refit without each fold's poses and predict them: the definition, pose by pose."""
    squared = np.zeros(groups.max() + 1)
    rows = np.repeat(groups, 3)
    for fold in folds:
        kept = ~np.isin(rows, fold)
        weights = np.linalg.lstsq(np.vstack([columns[kept], np.linalg.cholesky(
            penalty + 1e-300 * np.eye(len(penalty))).T]), np.concatenate(
            [target[kept], np.zeros(len(penalty))]), rcond=None)[0]
        squared += np.bincount(rows[~kept], (target[~kept] - columns[~kept] @ weights) ** 2,
                               minlength=squared.size)
    return squared[np.unique(np.concatenate(folds))]


@pytest.mark.parametrize('seed', range(12))
def test_held_out_errors_are_those_of_refitting_without_each_fold(seed):
    """One pose a fold (3-9 rows, fewer than the columns), or folds of many poses (more)."""
    rng = np.random.default_rng(seed)
    n_poses, k = int(rng.integers(6, 40)), int(rng.integers(2, 9))
    # The samples of a pose interleaved with the others', as a campaign's revisits are.
    groups = rng.permutation(np.repeat(np.arange(n_poses), rng.integers(1, 4, n_poses)))
    columns = rng.normal(size=(3 * len(groups), k))
    target = columns @ rng.normal(size=k) + rng.normal(0, 0.3, 3 * len(groups))
    # Some columns free, the others under a random positive definite penalty.
    factor = rng.normal(size=(k, k)) * (rng.random(k) < 0.6)
    penalty = factor @ factor.T + np.diag(rng.random(k) < 0.6) * 0.5
    penalty += 1e-9 * np.eye(k)
    weights = np.linalg.solve(columns.T @ columns + penalty, columns.T @ target)
    folds = [[pose] for pose in range(n_poses)] if seed % 2 else \
        np.array_split(rng.permutation(n_poses), 3)[:2]
    fitted = held_out_errors(columns, penalty, target - columns @ weights, groups, folds)
    expected = _held_out_by_refits(columns, penalty, target, groups, folds)
    assert np.allclose(fitted, expected, rtol=1e-6, atol=1e-12)


def test_one_pose_alone_never_makes_a_candidate_clearly_better():
    reference = np.ones(37)
    candidate = reference.copy()
    candidate[5] = -100.0       # one pose far better, the rest the same
    assert not clearly_better(candidate, reference)
    rng = np.random.default_rng(0)
    better = reference - 0.1 + rng.normal(0, 0.05, 37)    # every pose a little better
    assert clearly_better(better, reference) and not clearly_better(reference, better)
    assert not clearly_better(reference[:2] - 1.0, reference[:2])    # two are too few


@pytest.mark.parametrize('seed', range(4))
def test_the_rigid_directions_move_the_base_and_the_target_and_nothing_else(seed):
    rng = np.random.default_rng(seed)
    arm = with_tool_offset(random_dh_arm(rng), rng.uniform(-0.2, 0.2, 3))
    joints = random_poses(rng, arm, 30, 'none')
    base, tool = rigid_directions(arm, ('base',)), rigid_directions(arm, ('tool',))
    xi = rng.normal(0.0, 1e-3, 6)
    moved = np.einsum('ij,njk->nik', twist_exp(xi, 1.0)[0], arm.transform(joints))
    assert np.allclose(arm.with_geometry(base @ xi).transform(joints), moved, atol=1e-12)
    offset = rng.normal(0.0, 1e-3, 3)
    poses = arm.transform(joints)
    shifted = poses[:, :3, 3] + poses[:, :3, :3] @ offset
    assert np.allclose(arm.with_geometry(tool @ offset).position(joints), shifted, atol=1e-8)


@pytest.mark.parametrize('seed', range(3))
def test_a_prismatic_joints_scale_is_identified_within_its_sigma(seed):
    # A linear sensor's gain: no Adjoint error stretches a twist, so it is an error of its own.
    rng = np.random.default_rng(seed)
    arm = random_dh_arm(rng, n_joints=5)
    arm = arm_from_description({
        'name': 'with_a_slide', 'convention': 'poe', 'g_st0': arm.g_st0.tolist(),
        'joints': [{'name': name, 'type': 'prismatic' if index == 1 else kind,
                    'twist': [0.0, 0.6, 0.8, 0.0, 0.0, 0.0] if index == 1 else twist.tolist(),
                    'limits': [0.0, 0.8] if index == 1 else limits.tolist()}
                   for index, (name, kind, twist, limits) in enumerate(zip(
                       arm.joint_names, arm.joint_types, arm.twists, arm.joint_limits))]})
    names, slides = error_names(arm), arm.prismatic_joints
    n_adjoint = 6 * (arm.n_joints + 1)
    assert names[n_adjoint:] == tuple(f'{arm.joint_names[j]}.scale' for j in slides)
    assert 1 in slides
    truth = np.concatenate([rng.normal(0.0, 1e-3, n_adjoint),
                            rng.normal(0.0, 5e-3, len(slides))])
    joints = random_poses(rng, arm, 60, 'none')
    points = arm.with_geometry(truth).position(joints) + rng.normal(0.0, 2e-5, (60, 3))
    fit = fit_constant_errors(arm, joints, points, full=True)
    found = np.linalg.norm(fit.arm.twists[slides, :3], axis=1) - 1.0
    sigma = fit.std[n_adjoint:]
    assert np.all(sigma > 0) and np.all(np.abs(found - truth[n_adjoint:]) < 4 * sigma + 1e-5)
    assert fit.rmse < 3 * 2e-5 * np.sqrt(3)


def test_a_weak_prior_is_what_the_poses_cannot_tell_and_nothing_else():
    """Well-posed data: a weak prior changes nothing measurable; a strong one shrinks."""
    rng = np.random.default_rng(11)
    arm = random_dh_arm(rng, n_joints=6)
    joints = random_poses(rng, arm, 80, 'none')
    measured = measure(rng, arm, joints, noise=1e-5)
    base, tool, _ = fit_base_and_tool(arm, joints, measured)
    nominal, local = with_tool_offset(arm, tool), base.inverse().apply(measured)
    free = fit_constant_errors(nominal, joints, local)
    weak = fit_constant_errors(nominal, joints, local, prior_std=1e-1,
                               flat_prior=('base', 'tool'))
    strong = fit_constant_errors(nominal, joints, local, prior_std=1e-5,
                                 flat_prior=('base', 'tool'))
    assert weak.rmse == pytest.approx(free.rmse, rel=0.05)
    assert strong.rmse > 3 * free.rmse


def test_the_stage_gate_chooses_the_prior_by_poses_it_left_out():
    rng = np.random.default_rng(2)
    arm = random_dh_arm(rng, n_joints=6)
    joints = random_poses(rng, arm, 40, 'none')
    measured = measure(rng, arm, joints, noise=2e-4)
    model = make_method('lm', arm, seed=0, estimate_base=True, estimate_tool=True,
                        compliance=False).fit(joints, measured)
    gate = model.stage_cv_
    assert [row['prior_std'] for row in gate['prior_cv']] == list(PRIOR_STDS)
    chosen = [row['cv_rmse'] for row in gate['prior_cv']
              if row['prior_std'] == gate['prior_std']]
    assert chosen == [gate['constant_errors']] and gate['kept'] == ['rigid', 'constant_errors']
    assert gate['constant_errors'] < gate['rigid']


def test_a_stage_memory_remembers_by_value_keeps_the_newest_and_pickles_empty():
    calls = []

    def compute():
        calls.append(1)
        return len(calls)

    memory = StageMemory(maxsize=2)
    key = ('a fit', np.arange(3.0))
    assert memory(compute, *key) == 1
    assert memory(compute, 'a fit', np.arange(3.0)) == 1     # an equal array: the same key
    assert memory(compute, 'a fit', np.arange(3.0) + 1) == 2
    assert memory(compute, 'another fit', np.arange(3.0)) == 3
    assert len(memory) == 2
    assert memory(compute, *key) == 4                         # the oldest went first
    copied = pickle.loads(pickle.dumps(memory))
    assert len(copied) == 0 and copied.maxsize == 2
    assert StageMemory()(compute, *key) == 5                  # each memory its own


def test_lm_and_lm_relm_given_one_memory_fit_the_stages_once():
    rng = np.random.default_rng(3)
    arm = random_dh_arm(rng, 5)
    joints = random_poses(rng, arm, 30, 'none')
    measured = measure(rng, arm, joints, noise=1e-4)
    memory = StageMemory()
    lm = make_method('lm', arm, seed=0, memory=memory).fit(joints, measured)
    held = len(memory)
    relm = make_method('lm-relm', arm, seed=0, memory=memory).fit(joints, measured)
    assert len(memory) == held and relm.constant_fit_ is lm.constant_fit_
    alone = make_method('lm', arm, seed=0).fit(joints, measured)
    assert alone.constant_fit_ is not lm.constant_fit_
    np.testing.assert_allclose(alone.predict(joints), lm.predict(joints), atol=1e-12)


def test_the_same_seed_gives_the_same_gate_twice_in_one_process():
    # The full geometry's unbounded MINPACK solve on 40 poses stopped where the last bits of
    # the arithmetic took it (0.156 to 0.166 mm, 26 or 27 degrees of freedom, run to run):
    # with the trust region, the default, it converges to one answer.
    twin = ArmTwin(ArmTwinConfig(n_poses=40, seed=7))
    joints, measured = twin.experiment()
    gates = [make_method('lm', twin.nominal, seed=1, **method_settings('lm')).fit(
        joints, measured).stage_cv_ for _ in range(2)]
    assert gates[0] == gates[1]
