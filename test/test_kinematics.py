# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Kinematics of Appendix A, checked against an independent 4x4 product and finite differences."""

from calib_ros.errors import ShapeError
from calib_ros.kinematics.roof_bolter import (
    DESIGN_PARAMETERS, JOINT_LIMITS, JOINT_NAMES, PARAMETER_NAMES, RoofBolterKinematics)
from hypothesis import given, settings, strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest


def appendix_a(params, q):
    """T_T^B written out matrix by matrix from the paper's Appendix A."""
    a, b, c, d, e, f, g, h, x6, y6, z6 = params
    t1, t2, d3, t4, t5, t6 = q
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    c4, s4, c5, s5, c6, s6 = np.cos(t4), np.sin(t4), np.cos(t5), np.sin(t5), np.cos(t6), np.sin(t6)
    matrices = [
        [[c1, -s1, 0, 0], [s1, c1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
        [[c2, -s2, 0, a], [0, 0, 1, 0], [-s2, -c2, 0, b], [0, 0, 0, 1]],
        [[0, 0, 1, d3 + c], [0, 1, 0, d], [-1, 0, 0, 0], [0, 0, 0, 1]],
        [[0, 0, -1, 0], [s4, c4, 0, 0], [c4, -s4, 0, 0], [0, 0, 0, 1]],
        [[c5, -s5, 0, e], [0, 0, -1, f], [s5, c5, 0, 0], [0, 0, 0, 1]],
        [[0, 0, 1, g], [s6, c6, 0, 0], [-c6, s6, 0, h], [0, 0, 0, 1]],
        [[0, 0, -1, x6], [0, 1, 0, y6], [1, 0, 0, z6], [0, 0, 0, 1]],
    ]
    out = np.eye(4)
    for matrix in matrices:
        out = out @ np.array(matrix, dtype=float)
    return out


@pytest.fixture
def poses():
    rng = np.random.default_rng(7)
    return rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], size=(25, 6))


def test_names_and_design_values():
    assert JOINT_NAMES == ('boom_swing', 'boom_lift', 'boom_extension', 'mast_pitch',
                           'mast_swing', 'mast_roll')
    assert PARAMETER_NAMES == ('a', 'b', 'c', 'd', 'e', 'f', 'g', 'h', 'x6', 'y6', 'z6')
    assert_allclose(DESIGN_PARAMETERS * 1000,
                    [230, 139, 2180, 0, 220, -191, 643, -220, -1385, -131, 435])


def test_full_pose_matches_appendix_a(poses):
    kinematics = RoofBolterKinematics()
    rng = np.random.default_rng(1)
    params = DESIGN_PARAMETERS + rng.normal(0, 0.05, 11)
    transforms = kinematics.transform(poses, params)
    for q, transform in zip(poses, transforms):
        assert_allclose(transform, appendix_a(params, q), atol=1e-12)


def test_one_pose_at_a_time_matches_appendix_a(poses):
    # One pose takes a path of its own (plain floats): checked against the paper's product too.
    kinematics = RoofBolterKinematics()
    rng = np.random.default_rng(5)
    for q in np.vstack([poses, rng.uniform(-4.0, 4.0, (25, 6))]):
        params = DESIGN_PARAMETERS + rng.normal(0, 0.05, 11)
        expected = appendix_a(params, q)
        assert_allclose(kinematics.transform(q, params)[0], expected, atol=1e-12)
        assert_allclose(kinematics.position(q[np.newaxis], params)[0], expected[:3, 3],
                        atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(joints=st.lists(st.one_of(st.floats(-50.0, 50.0), st.sampled_from(
           [0.0, -0.0, np.pi, np.nan, np.inf, -np.inf])), min_size=6, max_size=6),
       shift=st.floats(-1.0, 1.0))
def test_one_pose_is_computed_as_in_a_batch(joints, shift):
    # Any joints, in the limits or far out, finite or not: the one-pose path gives the row
    # of the batch (NaN where the batch gives NaN, never an error of its own).
    kinematics = RoofBolterKinematics()
    params = DESIGN_PARAMETERS + shift * np.linspace(-0.1, 0.1, 11)
    q = np.array([joints])
    batch = np.vstack([q, np.zeros((1, 6))])
    with np.errstate(invalid='ignore'):
        expected_transform = kinematics.transform(batch, params)[:1]
        expected_position = kinematics.position(batch, params)[:1]
        transform, position = kinematics.transform(q, params), kinematics.position(q, params)
        # Asked again, the kept pose answers alike (the calibrator asks three times a pose).
        again, expected_again = kinematics.position(q), kinematics.position(batch)[:1]
    assert_allclose(transform, expected_transform, rtol=1e-12, atol=1e-12)
    assert_allclose(position, expected_position, rtol=1e-12, atol=1e-12)
    assert_allclose(again, expected_again, rtol=1e-12, atol=1e-12)


def test_zero_pose_geometry():
    # At zero joints the boom lies along x and the mast stands vertical (tool z up).
    transform = RoofBolterKinematics().transform(np.zeros(6))[0]
    assert_allclose(transform[:3, 2], [0, 0, 1], atol=1e-12)
    assert_allclose(transform[:3, 3], [3.708, -0.131, 1.495], atol=1e-12)


def test_vectorized_over_parameter_vectors(poses):
    kinematics = RoofBolterKinematics()
    params = DESIGN_PARAMETERS + np.random.default_rng(2).normal(0, 0.05, (4, 11))
    stacked = kinematics.position(poses, params)
    assert stacked.shape == (4, len(poses), 3)
    for m in range(4):
        assert_allclose(stacked[m], kinematics.position(poses, params[m]), atol=1e-13)


def test_position_is_affine_in_the_parameters(poses):
    kinematics = RoofBolterKinematics()
    design, offset = kinematics.position_model(poses)
    params = DESIGN_PARAMETERS + np.random.default_rng(3).normal(0, 0.1, 11)
    assert_allclose(design @ params + offset,
                    [appendix_a(params, q)[:3, 3] for q in poses], atol=1e-12)


def test_parameter_jacobian_matches_finite_differences(poses):
    kinematics = RoofBolterKinematics()
    jacobian = kinematics.parameter_jacobian(poses)
    step = 1e-6
    for j in range(11):
        delta = np.zeros(11)
        delta[j] = step
        numeric = (kinematics.position(poses, DESIGN_PARAMETERS + delta)
                   - kinematics.position(poses, DESIGN_PARAMETERS - delta)) / (2 * step)
        assert_allclose(jacobian[:, :, j], numeric, atol=1e-8)


def _rotation_vector(rotation):
    """Axis-angle vector of a small rotation matrix."""
    skew = 0.5 * (rotation - rotation.T)
    return np.array([skew[2, 1], skew[0, 2], skew[1, 0]])


def test_joint_jacobian_matches_finite_differences(poses):
    kinematics = RoofBolterKinematics()
    params = DESIGN_PARAMETERS + np.random.default_rng(4).normal(0, 0.05, 11)
    jacobian = kinematics.joint_jacobian(poses, params)
    step = 1e-6
    for j in range(6):
        delta = np.zeros(6)
        delta[j] = step
        plus, minus = kinematics.transform(poses + delta, params), kinematics.transform(
            poses - delta, params)
        linear = (plus[:, :3, 3] - minus[:, :3, 3]) / (2 * step)
        angular = np.array([_rotation_vector(p[:3, :3] @ m[:3, :3].T)
                            for p, m in zip(plus, minus)]) / (2 * step)
        assert_allclose(jacobian[:, :3, j], linear, atol=1e-7)
        assert_allclose(jacobian[:, 3:, j], angular, atol=1e-7)
    # The boom extension translates along the boom and does not rotate the mast end.
    assert_allclose(jacobian[:, 3:, 2], 0.0)
    assert_allclose(np.linalg.norm(jacobian[:, :3, 2], axis=1), 1.0)


def test_bad_shapes_raise_with_expected_and_got():
    kinematics = RoofBolterKinematics()
    with pytest.raises(ShapeError, match=r'expected shape \(N, 6\), got \(4, 5\)'):
        kinematics.position(np.zeros((4, 5)))
    with pytest.raises(ShapeError, match=r'expected shape \(11,\) or \(M, 11\)'):
        kinematics.position(np.zeros((1, 6)), np.zeros(8))
