# Copyright 2026 The calib_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Registration of the laser tracker to the machine's base frame (Eq. 12 of the ELGA-RELM paper).

Three or more reference points measured in both frames give the rigid transform
``p_base = R @ p_tracker + t`` by the SVD (Kabsch) fit.
"""

from dataclasses import dataclass

from calib_ros.core.errors import CalibrationError, ShapeError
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
