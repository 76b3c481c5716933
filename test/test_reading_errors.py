# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The once-per-turn reading errors of lm: encoders read ``q`` for ``q + a sin q + b cos q``."""

from dataclasses import replace
from pathlib import Path

from calib_ros.errors import ModelFileError
from calib_ros.kinematics.joint_readings import OncePerTurn
from calib_ros.kinematics.robot import load_robot
from calib_ros.methods.joint_space import joint_jacobian
from calib_ros.methods.registry import make_method
from calib_ros.workflow.dataset import Dataset
from calib_ros.workflow.model_io import model_document, model_from_document
from calib_ros.workflow.urdf_export import export_urdf
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
IRB120 = ROOT / 'examples' / 'abb_irb120' / 'irb120.yaml'
#: The joints that read off once per turn, and each one's (a, b), rad.
ERRING = {1: (1.5e-3, -1.0e-3), 2: (-0.8e-3, 1.6e-3)}
#: The joint compliance left out: a joint's sag under gravity is once per turn of it too,
#: and would take part of the error (the compliance's own tests show that stage).
SETTINGS = {'estimate_base': True, 'estimate_tool': True, 'seed': 0, 'compliance': False}


class EccentricArm:
    """An IRB120 with mm and mrad geometric errors whose ``ERRING`` joints read off."""

    def __init__(self, erring, seed=3):
        self.arm = load_robot(IRB120)
        rng = np.random.default_rng(seed)
        twists, g_st0 = self.arm.with_errors(rng.normal(0.0, 1e-3, 6 * (self.arm.n_joints + 1)))
        self.truth = replace(self.arm, twists=twists, g_st0=g_st0)
        self.erring = erring
        low, high = self.arm.joint_limits.T
        self.low, self.high = np.maximum(low, -2.0), np.minimum(high, 2.0)

    def angles(self, readings):
        """Return the true angles of the readings: each erring joint off by its sines."""
        actual = np.array(readings, dtype=float)
        for joint, (a, b) in self.erring.items():
            angle = readings[:, joint]
            actual[:, joint] = angle + a * np.sin(angle) + b * np.cos(angle)
        return actual

    def measure(self, readings, rng):
        """Return the target in the tracker's frame (N, 3) m, with 20 um of noise."""
        poses = self.truth.transform(self.angles(readings))
        points = poses[:, :3, 3] + poses[:, :3, :3] @ np.array([0.05, 0.0, 0.1])
        return Rotation.from_rotvec([0.2, -0.1, 1.0]).apply(points) + [1.5, 0.5, -0.2] + \
            rng.normal(0.0, 2e-5, points.shape)

    def campaign(self, n_train=40, n_test=80, seed=0):
        """Return (train joints, points), (test joints, points, beyond the trained ranges)."""
        rng = np.random.default_rng(seed)
        span = self.high - self.low
        inner_low, inner_high = self.low + 0.15 * span, self.high - 0.15 * span
        train = rng.uniform(inner_low, inner_high, (n_train, self.arm.n_joints))
        test = rng.uniform(self.low, self.high, (n_test, self.arm.n_joints))
        beyond = np.any((test < train.min(axis=0)) | (test > train.max(axis=0)), axis=1)
        return (train, self.measure(train, rng)), (test, self.measure(test, rng), beyond)


def rms_mm(residual):
    return float(np.sqrt(np.mean(np.sum(residual ** 2, axis=1))) * 1e3)


@pytest.fixture(scope='module')
def eccentric():
    """Return the arm, its campaign, and lm fitted with and without the reading errors."""
    arm = EccentricArm(ERRING)
    (joints, points), test = arm.campaign()
    with_terms = make_method('lm', arm.arm, **SETTINGS).fit(joints, points)
    without = make_method('lm', arm.arm, reading_errors=False, **SETTINGS).fit(joints, points)
    return arm, (joints, points), test, with_terms, without


def test_the_terms_found_are_the_encoders_and_hold_beyond_the_trained_ranges(eccentric):
    arm, _, (test, measured, beyond), model, without = eccentric
    gate = model.stage_cv_['readings']
    assert gate['kept'] and model.readings_ is not None, gate
    found = dict(zip(model.readings_.joints, model.readings_.amplitudes()))
    for joint, (a, b) in ERRING.items():
        assert found[joint] == pytest.approx(np.hypot(a, b), rel=0.3), (joint, found)
    assert beyond.sum() >= 20
    error = rms_mm(model.predict(test[beyond]) - measured[beyond])
    geometry_alone = rms_mm(without.predict(test[beyond]) - measured[beyond])
    assert error < 0.5 * geometry_alone, (error, geometry_alone)
    assert without.readings_ is None and without.stage_cv_['readings'] is None
    assert any(line.startswith('once-per-turn reading errors kept')
               for line in model.summary_lines())


def test_an_arm_whose_readings_are_true_is_not_made_worse():
    arm = EccentricArm({})
    for seed in range(3):
        (joints, points), (test, measured, _) = arm.campaign(seed=seed)
        model = make_method('lm', arm.arm, **SETTINGS).fit(joints, points)
        without = make_method('lm', arm.arm, reading_errors=False, **SETTINGS).fit(
            joints, points)
        assert model.stage_cv_['readings']['chosen'] is not None
        assert rms_mm(model.predict(test) - measured) <= \
            1.05 * rms_mm(without.predict(test) - measured), seed


def test_the_design_is_the_derivative_of_the_position():
    arm = load_robot(IRB120)
    rng = np.random.default_rng(1)
    readings = rng.uniform(-2.0, 2.0, (5, arm.n_joints))
    terms = OncePerTurn(arm, [0, 2, 4])
    terms.coef_ = rng.normal(0.0, 1e-3, (3, 2))
    design = terms.design(readings, joint_jacobian(arm.position, readings))
    step = 1e-7
    for column in range(design.shape[1]):
        moved = OncePerTurn(arm, terms.joints)
        moved.coef_ = np.zeros((3, 2))
        moved.coef_.flat[column] = step
        change = (arm.position(moved.corrected(readings)) - arm.position(readings)) / step
        np.testing.assert_allclose(change.reshape(-1), design[:, column], atol=1e-6)


def test_a_prismatic_joint_carries_no_term():
    torso = load_robot(ROOT / 'examples' / 'torso_arm' / 'torso_arm.urdf')
    with pytest.raises(ValueError, match='not revolute'):
        OncePerTurn(torso, [0])


def test_the_model_file_keeps_the_terms_and_refuses_bad_ones(eccentric):
    arm, (joints, points), (test, _, _), model, _ = eccentric
    dataset = Dataset(np.arange(len(joints)) * 1e9, joints, points, arm.arm.joint_names,
                      arm.arm.joint_types)
    document = model_document(model, dataset, {})
    read = model_from_document(document, arm.arm)
    np.testing.assert_allclose(read.predict(test), model.predict(test), rtol=0, atol=1e-12)
    assert read.summary_lines() == model.summary_lines()
    document['model']['readings']['coef'] = document['model']['readings']['coef'][:-1]
    with pytest.raises(ModelFileError, match='once-per-turn'):
        model_from_document(document, arm.arm)


def test_export_urdf_says_the_terms_cannot_go_into_it():
    urdf = ROOT / 'examples' / 'torso_arm' / 'torso_arm.urdf'
    torso = load_robot(urdf)
    rng = np.random.default_rng(2)
    low, high = torso.joint_limits.T
    readings = rng.uniform(low, high, (60, torso.n_joints))
    angles = readings.copy()
    angles[:, 2] += 2e-3 * np.sin(readings[:, 2])
    angles[:, 4] -= 2e-3 * np.cos(readings[:, 4])
    points = torso.position(angles) + rng.normal(0.0, 2e-5, (60, 3))
    model = make_method('lm', torso, compliance=False, seed=0).fit(readings, points)
    assert model.readings_ is not None
    _, notes = export_urdf(urdf.read_text(encoding='utf-8'), model)
    note = next(text for text in notes if 'once-per-turn reading errors' in text)
    assert torso.joint_names[2] in note and torso.joint_names[4] in note


@pytest.mark.parametrize('chunk', range(2))
def test_the_terms_are_chosen_whenever_a_prior_clearly_beats_none(chunk, record_choices):
    """
    Check a property over the random arms of test_no_fit_dies, half of them eccentric.

    The reading stage chooses 'none' only where no prior that is not vetoed beyond the
    trained ranges beats it clearly in the stage's own leave-one-pose-out CV, and chooses a
    candidate that none beats clearly; the report's figures are the CV's.
    """
    from calib_ros.methods import reading_errors
    from calib_ros.methods.selection import clearly_better
    from test_no_fit_dies import random_arm, random_poses
    calls = record_choices(reading_errors)
    judged = 0
    for case in range(chunk, 16, 2):
        rng = np.random.default_rng(9000 + case)
        arm = random_arm(rng)
        joints = random_poses(rng, arm, int(rng.integers(20, 50)),
                              str(rng.choice(['none', 'narrow', 'clustered'])))
        twists, g_st0 = arm.with_errors(rng.normal(0.0, 1e-3, 6 * (arm.n_joints + 1)))
        truth = replace(arm, twists=twists, g_st0=g_st0)
        angles = joints.copy()
        if case % 4 < 2:
            revolute = [j for j, kind in enumerate(arm.joint_types) if kind == 'revolute']
            for joint in rng.choice(revolute, min(2, len(revolute)), replace=False):
                a, b = rng.normal(0.0, 2e-3, 2)
                angles[:, joint] += a * np.sin(joints[:, joint]) + b * np.cos(joints[:, joint])
        measured = truth.position(angles) + rng.normal(0.0, 5e-5, (len(joints), 3))
        calls.clear()
        model = make_method('lm', arm, seed=case, compliance=False).fit(joints, measured)
        gate = model.stage_cv_['readings']
        if gate is None:
            assert not calls, case   # no constant errors, or no joint that moved enough
            continue
        judged += 1
        pose_cv, chosen, vetoed = calls[-1]
        assert gate['chosen'] == chosen, case
        allowed = [label for label in pose_cv if label not in vetoed]
        if any(label != 'none' and clearly_better(pose_cv[label][1], pose_cv['none'][1])
               for label in allowed):
            assert chosen != 'none', case
        assert not any(clearly_better(pose_cv[other][1], pose_cv[chosen][1])
                       for other in allowed), case
        assert (model.readings_ is not None) == gate['kept'], case
        assert {row['candidate']: row['cv_rmse'] for row in gate['candidates']} == \
            {label: value[0] for label, value in pose_cv.items()}, case
    assert judged >= 4
