# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Registration of the laser tracker to the machine's base frame (Eq. 12 of the ELGA-RELM paper).

Three or more reference points measured in both frames give the rigid transform
``p_base = R @ p_tracker + t`` by the SVD (Kabsch) fit.
"""

from dataclasses import dataclass
import math

from calib_ros.errors import CalibrationError, ShapeError
import numpy as np
from scipy.spatial.transform import Rotation


@dataclass(frozen=True)
class RigidTransform:
    """``p_out = rotation @ p_in + translation``; metres."""

    rotation: np.ndarray
    translation: np.ndarray

    @classmethod
    def from_quaternion(cls, translation, quaternion_xyzw) -> 'RigidTransform':
        """Build from a translation and a unit quaternion (x, y, z, w), as ROS writes them."""
        quaternion = np.asarray(quaternion_xyzw, dtype=float)
        norm = np.linalg.norm(quaternion)
        if quaternion.shape != (4,) or not np.isfinite(norm) or abs(norm - 1.0) > 1e-6:
            raise ShapeError(f'quaternion: expected 4 values (x, y, z, w) of unit norm, '
                             f'got {quaternion_xyzw!r}')
        translation = np.asarray(translation, dtype=float)
        if translation.shape != (3,) or not np.all(np.isfinite(translation)):
            raise ShapeError(f'translation: expected 3 finite values, got {translation!r}')
        return cls(Rotation.from_quat(quaternion).as_matrix(), translation)

    def quaternion(self) -> np.ndarray:
        """Return the rotation as a unit quaternion, in the order x, y, z, w."""
        return Rotation.from_matrix(self.rotation).as_quat()

    def apply(self, points) -> np.ndarray:
        """Transform points (N, 3) or (3,)."""
        return np.asarray(points, dtype=float) @ self.rotation.T + self.translation

    def inverse(self) -> 'RigidTransform':
        """Return the inverse transform."""
        return RigidTransform(self.rotation.T, -self.rotation.T @ self.translation)


def fit_rigid_transform(points_from, points_to):
    """
    Fit ``points_to ~ R @ points_from + t``; return (transform, rms residual in m).

    Needs at least three points that are not on one line.
    """
    source = np.asarray(points_from, dtype=float)
    target = np.asarray(points_to, dtype=float)
    if source.ndim != 2 or source.shape[1] != 3 or source.shape != target.shape:
        raise ShapeError(f'points: expected two (N, 3) arrays of equal shape, got '
                         f'{source.shape} and {target.shape}')
    if len(source) < 3:
        raise CalibrationError(f'registration needs at least 3 reference points, got '
                               f'{len(source)}')
    source_mean, target_mean = source.mean(axis=0), target.mean(axis=0)
    centred_source, centred_target = source - source_mean, target - target_mean
    singular = np.linalg.svd(centred_source, compute_uv=False)
    if singular[1] < 1e-6 * max(singular[0], 1e-12):
        raise CalibrationError('registration: the reference points are (nearly) on one line')
    u, _, vt = np.linalg.svd(centred_source.T @ centred_target)
    correction = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])
    rotation = vt.T @ correction @ u.T
    transform = RigidTransform(rotation, target_mean - rotation @ source_mean)
    residual = target - transform.apply(source)
    return transform, float(np.sqrt(np.mean(np.sum(residual ** 2, axis=1))))


def quaternions_xyzw(rotations) -> np.ndarray:
    """
    Return unit quaternions (N, 4) x, y, z, w (w >= 0) of rotation matrices (N, 3, 3).

    Shepperd's method, each row from its largest diagonal term, so it is exact near 180
    degrees too. SciPy's ``Rotation.from_matrix`` gives the same quaternions up to sign; this
    costs a tenth of it per call on one matrix, which a corrected pose at 1 kHz notices.
    """
    m = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
    if len(m) == 1:
        # One pose (a rate-limited publisher): plain floats, an order faster than arrays.
        return np.array([_quaternion_of(m[0].tolist())])
    m00, m11, m22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    # 4 q_i^2 for i = w, x, y, z, less one.
    squares = np.stack([m00 + m11 + m22, m00 - m11 - m22, m11 - m00 - m22, m22 - m00 - m11],
                       axis=1)
    best = np.argmax(squares, axis=1)
    s = 2.0 * np.sqrt(np.maximum(1.0 + squares[np.arange(len(m)), best], 1e-300))
    a = m[:, 2, 1] - m[:, 1, 2]
    b = m[:, 0, 2] - m[:, 2, 0]
    c = m[:, 1, 0] - m[:, 0, 1]
    xy, xz, yz = m[:, 0, 1] + m[:, 1, 0], m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1]
    candidates = np.stack([
        np.stack([a, b, c, s * s / 4.0], axis=1),      # w largest
        np.stack([s * s / 4.0, xy, xz, a], axis=1),    # x largest
        np.stack([xy, s * s / 4.0, yz, b], axis=1),    # y largest
        np.stack([xz, yz, s * s / 4.0, c], axis=1),    # z largest
    ])
    quaternions = candidates[best, np.arange(len(m))] / s[:, None]
    quaternions /= np.linalg.norm(quaternions, axis=1, keepdims=True)
    return np.where(quaternions[:, 3:] < 0, -quaternions, quaternions)


def _quaternion_of(r) -> list:
    """Return x, y, z, w (w >= 0) of one rotation as nested lists: Shepperd, as above."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = r
    squares = (m00 + m11 + m22, m00 - m11 - m22, m11 - m00 - m22, m22 - m00 - m11)
    best = max(range(4), key=squares.__getitem__)
    s = 2.0 * math.sqrt(max(1.0 + squares[best], 1e-300))
    a, b, c = m21 - m12, m02 - m20, m10 - m01
    xy, xz, yz = m01 + m10, m02 + m20, m12 + m21
    q = ((a, b, c, s * s / 4.0), (s * s / 4.0, xy, xz, a), (xy, s * s / 4.0, yz, b),
         (xz, yz, s * s / 4.0, c))[best]
    norm = math.sqrt(sum(v * v for v in q)) * (-1.0 if q[3] < 0 else 1.0)
    return [v / norm for v in q]
