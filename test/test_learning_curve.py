# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""A campaign's learning curve: pose-disjoint CV points, their noise, and when it is flat."""

import math

from calib_ros.errors import CalibrationError, ConfigError
from calib_ros.kinematics.robot import load_robot
from calib_ros.sim.twin import RoofBolterTwin
from calib_ros.sim.twin_config import TwinConfig
from calib_ros.workflow.learning_curve import curve_point, CurvePoint, is_flat
from calib_ros.workflow.recalibration import curve_point_detached
import numpy as np
import pytest


class Truth:
    """A model that predicts the true points: what it leaves is the measurement noise."""

    def __init__(self, truth):
        self.truth = truth

    def predict(self, joints):
        return self.truth(joints)


class Memorizer:
    """A model that answers with the nearest training sample's point."""

    def __init__(self, joints, measured):
        self.joints, self.measured = joints, measured

    def predict(self, joints):
        nearest = np.argmin(np.linalg.norm(joints[:, None] - self.joints[None], axis=2), axis=1)
        return self.measured[nearest]


def truth(joints):
    return np.c_[np.sin(joints[:, 0]), np.cos(joints[:, 1]), joints[:, 2] * joints[:, 3]]


def campaign(rng, n_poses, repeats=3, noise=1e-3):
    """Return joints and noisy points: ``n_poses`` poses visited ``repeats`` times each."""
    poses = rng.uniform(-1, 1, (n_poses, 6))   # six joints: no two poses within 0.02
    joints = np.repeat(poses, repeats, axis=0) + rng.normal(0, 1e-4, (n_poses * repeats, 6))
    return joints, truth(joints) + rng.normal(0, noise, (len(joints), 3))


def test_the_standard_error_covers_the_true_error_as_a_standard_error_does():
    # With the true model the CV error estimates sqrt(3) * noise; +-2 standard errors cover
    # it about 95 % of the time (the delta method on 30 poses).
    rng = np.random.default_rng(0)
    covered, trials = 0, 400
    for _ in range(trials):
        joints, measured = campaign(rng, 30, repeats=1)
        point = curve_point(lambda j, m: Truth(truth), joints, measured, 30)
        covered += abs(point.rmse_m - math.sqrt(3) * 1e-3) < 2 * point.se_m
    assert 0.90 <= covered / trials <= 0.99


def test_a_model_that_memorizes_the_repeats_of_a_pose_is_not_rewarded():
    # Repeated visits of a pose in both parts of a fold would reward memorizing them; the
    # folds are of whole poses, so the memorizer's CV error is that of a pose it never saw.
    rng = np.random.default_rng(1)
    joints, measured = campaign(rng, 40, repeats=6)
    memorizer = curve_point(Memorizer, joints, measured, 40)
    true = curve_point(lambda j, m: Truth(truth), joints, measured, 40)
    assert memorizer.rmse_m > 10 * true.rmse_m


def test_a_point_uses_the_first_poses_stored_only():
    rng = np.random.default_rng(2)
    joints, measured = campaign(rng, 20)
    seen = []

    def fit(train_joints, train_measured):
        seen.append(len(train_joints))
        return Truth(truth)

    point = curve_point(fit, joints, measured, 10)
    # 10 poses x 3 visits in 5 folds: each fit trains on 8 poses.
    assert point.poses == 10 and seen == [24] * 5
    assert curve_point(lambda j, m: Truth(truth), joints[:30], measured[:30], 10) == point


def test_a_method_that_refuses_the_poses_makes_an_infinite_point():
    rng = np.random.default_rng(3)
    joints, measured = campaign(rng, 6)

    def refuse(train_joints, train_measured):
        raise CalibrationError('too few poses for the method')

    point = curve_point(refuse, joints, measured, 6)
    assert not point.finite
    assert point.to_dict() == {'poses': 6, 'cv_rmse_mm': None, 'cv_se_mm': None}
    with pytest.raises(ConfigError):
        curve_point(refuse, joints, measured, 7)   # more poses than stored
    with pytest.raises(ConfigError):
        curve_point(refuse, joints, measured, 1)


def point(poses, rmse, se=1e-4):
    return CurvePoint(poses, rmse, se)


def test_flat_is_a_fall_below_the_noise_over_the_window():
    falling = {n: point(n, 1e-2 / n, se=1e-6) for n in range(2, 41)}
    assert not any(is_flat(falling, n, 10) for n in range(2, 41))
    level = {n: point(n, 5e-3 + (1e-5 if n % 2 else 0)) for n in range(2, 41)}
    assert not is_flat(level, 11, 10)   # no point at 1 pose: not yet measured
    assert all(is_flat(level, n, 10) for n in range(12, 41))
    rising = {10: point(10, 4e-3), 20: point(20, 5e-3)}
    assert is_flat(rising, 20, 10)
    # A campaign faster than its points: judged at the most poses with both points measured.
    assert is_flat({**rising, 23: point(23, 1e-3)}, 25, 10)
    assert not is_flat({**falling, 45: point(45, 1e-9)}, 45, 10)
    # A point the method could not be validated on is never flat, nor a fall from one.
    refused = {10: point(10, math.inf, math.inf), 20: point(20, 5e-3)}
    assert not is_flat(refused, 20, 10)
    assert not is_flat({10: point(10, 5e-3), 20: point(20, math.inf, math.inf)}, 20, 10)
    assert not is_flat({}, 20, 10)


def test_the_roof_bolters_curve_falls_with_the_poses_and_its_noise_with_it():
    robot = load_robot('roof_bolter')
    twin = RoofBolterTwin(TwinConfig(seed=4))
    rng = np.random.default_rng(4)
    samples = twin.acquire(twin.plan_poses(50, rng), 1, rng)
    order = np.argsort(samples.pose_index, kind='stable')
    joints, measured = samples.readings[order], samples.measured[order]
    curve = {n: curve_point_detached(joints, measured, n, robot, 'elga-relm', seed=4)
             for n in (5, 40)}
    assert curve[5].rmse_m - curve[40].rmse_m > 2 * curve[40].se_m
    assert curve[40].se_m < curve[5].se_m
