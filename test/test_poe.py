# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""POE kinematics and the Adjoint error model, against Appendix A and finite differences."""

from calib_ros.errors import ConfigError, ShapeError
from calib_ros.kinematics.poe import (
    _pose_deviation, adjoint, cross, hat, iiwa7_arm, minimum_norm_errors, roof_bolter_arm,
    SerialArm, twist_exp, twist_exps)
from calib_ros.kinematics.roof_bolter import JOINT_LIMITS, RoofBolterKinematics
import numpy as np
from numpy.testing import assert_allclose
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation


def test_roof_bolter_poe_equals_appendix_a():
    kinematics = RoofBolterKinematics()
    arm = roof_bolter_arm(kinematics)
    q = np.random.default_rng(0).uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], (200, 6))
    assert np.max(np.abs(arm.transform(q) - kinematics.transform(q))) < 1e-9
    assert arm.joint_types[2] == 'prismatic' and np.allclose(arm.twists[2, 3:], 0)


def test_cross_is_numpys_to_the_bit_and_broadcasts_as_it_does():
    rng = np.random.default_rng(5)
    for a_shape, b_shape in [((3,), (3,)), ((7, 3), (3,)), ((4, 1, 3), (5, 3)), ((2, 3), (2, 3))]:
        a, b = rng.normal(0, 10, a_shape), rng.normal(0, 1e-3, b_shape)
        assert np.array_equal(cross(a, b), np.cross(a, b))
    # Perpendicular to both: a x b . a = a x b . b = 0.
    assert_allclose(np.sum(cross(a, b) * a, axis=-1), 0, atol=1e-12)
    assert_allclose(np.sum(cross(a, b) * b, axis=-1), 0, atol=1e-15)
    assert np.array_equal(cross([1, 0, 0], [0, 1, 0]), [0.0, 0.0, 1.0])


def test_twist_exponential_is_rodrigues_and_conjugates():
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    point = np.array([0.3, -0.2, 1.0])
    twist = np.concatenate([-np.cross(axis, point), axis])
    angles = np.array([0.0, 0.4, -2.0])
    g = twist_exp(twist, angles)
    for angle, pose in zip(angles, g):
        rotation = Rotation.from_rotvec(axis * angle).as_matrix()
        assert_allclose(pose[:3, :3], rotation, atol=1e-12)
        # A point on the axis does not move.
        assert_allclose(pose[:3, :3] @ point + pose[:3, 3], point, atol=1e-12)
    prismatic = twist_exp([0, 0, 1, 0, 0, 0], [0.25])[0]
    assert_allclose(prismatic[:3, 3], [0, 0, 0.25])
    # exp(Ad_h xi t) = h exp(xi t) h^-1 : the identity behind the Adjoint error model.
    h = twist_exp([0.1, -0.3, 0.2, 0.05, 0.02, -0.04], [1.0])[0]
    assert_allclose(twist_exp(adjoint(h) @ twist, [0.7])[0],
                    h @ twist_exp(twist, [0.7])[0] @ np.linalg.inv(h), atol=1e-12)


def test_all_joints_exponentials_are_the_matrix_exponential():
    # Any twists at once (unit, long, tiny and zero w; v of any length), scipy's expm the oracle.
    rng = np.random.default_rng(11)
    twists = rng.normal(0.0, 1.0, (8, 6))
    twists[1, 3:] = 0.0
    twists[2, 3:] *= 1e-14
    twists[3, 3:] *= 5.0
    twists[4, 3:] /= np.linalg.norm(twists[4, 3:])
    angles = rng.uniform(-4.0, 4.0, (5, 8))
    exponentials = twist_exps(twists, angles)
    assert exponentials.shape == (8, 5, 4, 4)
    for i, twist in enumerate(twists):
        matrix = np.zeros((4, 4))
        matrix[:3, :3], matrix[:3, 3] = hat(twist[3:]), twist[:3]
        for n, angle in enumerate(angles[:, i]):
            assert_allclose(exponentials[i, n], expm(matrix * angle), atol=1e-11)


@pytest.mark.parametrize('make_arm', [roof_bolter_arm, iiwa7_arm])
def test_one_pose_is_computed_as_in_a_batch_and_follows_new_twists(make_arm):
    arm = make_arm()
    rng = np.random.default_rng(12)
    q = rng.uniform(arm.joint_limits[:, 0], arm.joint_limits[:, 1], (6, arm.n_joints))
    position, jacobian = arm.position_and_error_jacobian(q)
    for row in range(len(q)):
        one_position, one_jacobian = arm.position_and_error_jacobian(q[row:row + 1])
        assert_allclose(one_position[0], position[row], rtol=1e-12, atol=1e-14)
        assert_allclose(one_jacobian[0], jacobian[row], rtol=1e-12, atol=1e-14)
    # What the arm keeps of its twists must not outlive them.
    other = make_arm()
    other.twists = other.with_errors(rng.normal(0.0, 0.01, 6 * (arm.n_joints + 1)))[0]
    arm.twists = other.twists.copy()
    assert_allclose(arm.transform(q), other.transform(q), rtol=1e-12, atol=1e-14)


def test_iiwa_nominal_geometry():
    arm = iiwa7_arm()
    assert_allclose(arm.position(np.zeros(7)), [[0.0, 0.0, 1.266]])
    # Joint 2 turns about y at 0.34 m: folding it by 90 degrees swings the flange forward.
    q = np.zeros(7)
    q[1] = np.pi / 2
    assert_allclose(arm.position(q), [[1.266 - 0.34, 0.0, 0.34]], atol=1e-12)


def _finite_difference(arm, q, position_only):
    n_params = 6 * (arm.n_joints + 1)
    step = 1e-7
    columns = []
    nominal = arm.transform(q)
    for j in range(n_params):
        delta = np.zeros(n_params)
        delta[j] = step
        plus, minus = arm.transform(q, *arm.with_errors(delta)), arm.transform(
            q, *arm.with_errors(-delta))
        if position_only:
            columns.append((plus[:, :3, 3] - minus[:, :3, 3]) / (2 * step))
        else:
            columns.append((_pose_deviation(plus, nominal) - _pose_deviation(minus, nominal))
                           / (2 * step))
    return np.stack(columns, axis=2)


@pytest.mark.parametrize('make_arm', [iiwa7_arm, roof_bolter_arm])
def test_error_jacobians_match_finite_differences(make_arm):
    arm = make_arm()
    rng = np.random.default_rng(3)
    q = rng.uniform(arm.joint_limits[:, 0], arm.joint_limits[:, 1], (4, arm.n_joints))
    assert_allclose(arm.error_jacobian(q), _finite_difference(arm, q, False), atol=1e-7)
    assert_allclose(arm.position_error_jacobian(q), _finite_difference(arm, q, True),
                    atol=1e-7)


@pytest.mark.parametrize('position_only', [True, False])
def test_minimum_norm_errors_explain_each_pose(position_only):
    arm = iiwa7_arm()
    rng = np.random.default_rng(4)
    q = rng.uniform(-1.5, 1.5, (30, 7))
    true = rng.normal(0.0, 5e-4, 48)
    measured = arm.transform(q, *arm.with_errors(true))
    H = minimum_norm_errors(arm, q, measured[:, :3, 3] if position_only else measured,
                            position_only)
    if position_only:
        predicted = np.einsum('nij,nj->ni', arm.position_error_jacobian(q), H)
        assert_allclose(predicted, measured[:, :3, 3] - arm.position(q), atol=1e-15)
        assert np.all(H[:, -3:] == 0.0)      # tool rotation: not observable from positions
    else:
        predicted = np.einsum('nij,nj->ni', arm.error_jacobian(q), H)
        assert_allclose(predicted, _pose_deviation(measured, arm.transform(q)), atol=1e-15)
    # The minimum-norm solution is never longer than the true parameters it explains.
    assert np.all(np.linalg.norm(H, axis=1) <= np.linalg.norm(true) + 1e-12)
    # Applied per pose, the error parameters reproduce the measured positions up to the
    # second-order terms the linearization leaves out: under 1 % of the deviation.
    corrected = np.array([arm.transform(qi[None], *arm.with_errors(h))[0, :3, 3]
                          for qi, h in zip(q, H)])
    deviation = np.linalg.norm(measured[:, :3, 3] - arm.position(q), axis=1)
    residual = np.linalg.norm(corrected - measured[:, :3, 3], axis=1)
    assert np.max(residual) < 0.01 * np.max(deviation)


@pytest.mark.parametrize('arm', [roof_bolter_arm(), iiwa7_arm()], ids=lambda arm: arm.name)
def test_the_geometry_jacobian_is_the_derivative_of_with_geometry(arm):
    rng = np.random.default_rng(2)
    low, high = arm.joint_limits.T
    joints = rng.uniform(low, high, (5, arm.n_joints))
    n_errors = 6 * (arm.n_joints + 1) + len(arm.prismatic_joints)
    assert len(arm.prismatic_joints) == arm.joint_types.count('prismatic')
    at = arm.with_geometry(rng.normal(0.0, 1e-3, n_errors))
    position, jacobian = at.position_and_geometry_jacobian(joints)
    assert jacobian.shape == (5, 3, n_errors)
    assert_allclose(position, at.position(joints))
    # The Adjoint columns are position_error_jacobian's; a scale's is its own derivative.
    assert_allclose(jacobian[:, :, :6 * (arm.n_joints + 1)], at.position_error_jacobian(joints))
    step = 1e-7
    for column in range(6 * (arm.n_joints + 1), n_errors):
        errors = np.zeros(n_errors)
        errors[column] = step
        moved = (at.with_geometry(errors).position(joints) - position) / step
        assert_allclose(moved, jacobian[:, :, column], atol=1e-6)


def test_a_prismatic_joints_scale_is_its_twists_length_and_its_readings_gain():
    arm = roof_bolter_arm()
    joint = int(arm.prismatic_joints[0])
    errors = np.zeros(6 * (arm.n_joints + 1) + 1)
    errors[-1] = 0.004
    scaled = arm.with_geometry(errors)
    assert np.linalg.norm(scaled.twists[joint, :3]) == pytest.approx(1.004, abs=1e-12)
    assert_allclose(scaled.reading_scales, [1.004], atol=1e-12)
    assert_allclose(arm.reading_scales, [1.0], atol=1e-12)
    readings = np.tile(arm.joint_limits.mean(axis=1), (3, 1))
    readings[:, joint] = [0.2, 0.5, 0.9]
    longer = readings.copy()
    longer[:, joint] *= 1.004
    assert_allclose(scaled.position(readings), arm.position(longer), atol=1e-12)
    with pytest.raises(ShapeError, match='one per prismatic joint'):
        arm.with_geometry(errors[:-1])


def test_bad_arms_and_inputs_are_refused():
    arm = iiwa7_arm()
    with pytest.raises(ConfigError, match='needs a unit axis'):
        SerialArm('bad', ('j',), ('revolute',), [[0, 0, 0, 0, 0, 2.0]], np.eye(4), [[-1, 1]])
    with pytest.raises(ConfigError, match='prismatic joint j needs w = 0'):
        SerialArm('bad', ('j',), ('prismatic',), [[0, 0, 1, 0, 0, 1.0]], np.eye(4), [[0, 1]])
    with pytest.raises(ConfigError, match='prismatic joint j needs w = 0 and a direction'):
        SerialArm('bad', ('j',), ('prismatic',), np.zeros((1, 6)), np.eye(4), [[0, 1]])
    with pytest.raises(ShapeError, match='expected 1 twists'):
        SerialArm('bad', ('j',), ('revolute',), np.zeros((2, 6)), np.eye(4), [[-1, 1]])
    with pytest.raises(ShapeError, match=r'expected \(2, 3\) positions'):
        minimum_norm_errors(arm, np.zeros((2, 7)), np.zeros((2, 4)))
