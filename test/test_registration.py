# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0


"""Registration: the tracker-to-base transform from reference points."""

from calib_ros.errors import CalibrationError, ShapeError
from calib_ros.kinematics.registration import fit_rigid_transform, RigidTransform
import numpy as np
from numpy.testing import assert_allclose
import pytest
from scipy.spatial.transform import Rotation


def test_registration_recovers_a_known_transform():
    rng = np.random.default_rng(0)
    rotation = Rotation.from_euler('zyx', [0.7, -0.1, 0.2]).as_matrix()
    truth = RigidTransform(rotation, np.array([-4.0, 1.5, 0.3]))
    tracker = rng.uniform(-3, 3, (6, 3))
    base = truth.apply(tracker) + rng.normal(0, 2e-5, (6, 3))
    fitted, rms = fit_rigid_transform(tracker, base)
    assert_allclose(fitted.rotation, rotation, atol=1e-4)
    assert_allclose(fitted.translation, truth.translation, atol=1e-4)
    assert rms < 1e-4
    again = RigidTransform.from_quaternion(fitted.translation, fitted.quaternion())
    assert_allclose(again.apply(tracker), fitted.apply(tracker), atol=1e-12)
    assert_allclose(fitted.inverse().apply(fitted.apply(tracker)), tracker, atol=1e-12)


def test_registration_refuses_degenerate_points():
    with pytest.raises(CalibrationError, match='at least 3 reference points, got 2'):
        fit_rigid_transform(np.zeros((2, 3)), np.zeros((2, 3)))
    line = np.outer(np.arange(4.0), [1.0, 2.0, 3.0])
    with pytest.raises(CalibrationError, match='on one line'):
        fit_rigid_transform(line, line)
    with pytest.raises(ShapeError, match='unit norm'):
        RigidTransform.from_quaternion([0, 0, 0], [0, 0, 0, 2])
