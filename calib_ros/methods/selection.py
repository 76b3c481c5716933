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
Poses, their folds, and choosing between fitted candidates on poses they did not see.

Every cross-validation of calib_ros folds whole poses (:func:`pose_folds`), with one
tolerance for what is one pose (:data:`POSE_TOLERANCE`).
"""

from calib_ros.errors import CalibrationError
import numpy as np
from sklearn.model_selection import GroupKFold


#: A candidate is clearly better than a reference when the paired t statistic of their
#: per-pose (or per-fold) squared errors is below minus this: about a 2.5 % chance that a
#: candidate no better on average is taken, and one pose alone (t of about -1) never is.
CLEARLY_BETTER_T = 2.0


def clearly_better(candidate, reference, threshold=CLEARLY_BETTER_T) -> bool:
    """Return whether paired errors ``candidate`` (k,) are lower than ``reference``'s."""
    difference = np.asarray(candidate, dtype=float) - np.asarray(reference, dtype=float)
    if difference.size < 3:
        return False
    spread = float(np.std(difference, ddof=1))
    if spread == 0.0:
        return bool(np.mean(difference) < 0.0)
    return bool(float(np.mean(difference)) / (spread / np.sqrt(difference.size)) < -threshold)


#: Readings within this (rad or m, every joint) are one pose: the arm's repeatability is
#: mrad, and distinct poses of a campaign lie far further apart.
POSE_TOLERANCE = 0.02


def group_poses(joints, tolerance: float = POSE_TOLERANCE) -> np.ndarray:
    """
    Label samples by pose: readings within ``tolerance`` (rad or m, every joint) of a pose.

    Repeated visits of one commanded pose differ by the arm's positioning repeatability
    (mrad); distinct poses differ by far more. Labels are in order of first appearance.
    """
    joints = np.asarray(joints, dtype=float)
    labels = np.full(len(joints), -1)
    representatives = np.zeros((0, joints.shape[1] if joints.ndim == 2 else 0))
    for row, reading in enumerate(joints):
        close = np.flatnonzero(np.max(np.abs(representatives - reading), axis=1) <= tolerance)
        if close.size:
            labels[row] = close[0]
        else:
            labels[row] = len(representatives)
            representatives = np.vstack([representatives, reading])
    return labels


def pose_folds(joints, n_folds, seed=None, tolerance=POSE_TOLERANCE, fewer=False) -> list:
    """
    Return ``n_folds`` (train, test) index folds of whole poses (:func:`group_poses`).

    Every cross-validation of the package folds so: a pose measured in several passes in both
    parts would reward a model for learning that pose's errors. ``seed`` shuffles the poses
    among the folds (None: in order of first appearance). With fewer distinct poses than
    ``n_folds``, ``fewer`` makes one fold per pose, and an empty list below 2 poses; without
    it that raises :class:`CalibrationError`.
    """
    groups = group_poses(joints, tolerance)
    n_poses = len(np.unique(groups))
    if fewer:
        n_folds = min(n_folds, n_poses)
        if n_folds < 2:
            return []
    elif n_poses < n_folds:
        raise CalibrationError(f'{n_folds}-fold cross-validation needs at least {n_folds} '
                               f'distinct poses, got {n_poses}')
    if seed is None:
        return list(GroupKFold(n_folds).split(joints, groups=groups))
    return list(GroupKFold(n_folds, shuffle=True, random_state=seed % 2 ** 32)
                .split(joints, groups=groups))
