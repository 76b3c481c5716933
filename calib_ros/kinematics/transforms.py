# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
What every arm's kinematics shares: joint arrays checked, rotations, chains of transforms.

Units are SI throughout: metres and radians.
"""

from calib_ros.errors import ShapeError
import numpy as np


def check_joints(joints, n_joints: int) -> np.ndarray:
    """Return ``joints`` as a float (N, n_joints) array; raise :class:`ShapeError` if not."""
    array = np.asarray(joints, dtype=float)
    if array.ndim == 1:
        array = array[np.newaxis, :]
    if array.ndim != 2 or array.shape[1] != n_joints:
        raise ShapeError(f'joints: expected shape (N, {n_joints}), got {np.shape(joints)}')
    return array


def rot_x(theta) -> np.ndarray:
    """Rotations about x by ``theta`` (any shape), shape ``theta.shape + (3, 3)``."""
    theta = np.asarray(theta, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    out = np.zeros(theta.shape + (3, 3))
    out[..., 0, 0] = 1.0
    out[..., 1, 1] = c
    out[..., 1, 2] = -s
    out[..., 2, 1] = s
    out[..., 2, 2] = c
    return out


def rot_z(theta) -> np.ndarray:
    """Rotations about z by ``theta`` (any shape), shape ``theta.shape + (3, 3)``."""
    theta = np.asarray(theta, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    out = np.zeros(theta.shape + (3, 3))
    out[..., 0, 0] = c
    out[..., 0, 1] = -s
    out[..., 1, 0] = s
    out[..., 1, 1] = c
    out[..., 2, 2] = 1.0
    return out


def cumulative_transforms(links) -> np.ndarray:
    """Return the base-frame transform of every frame from the local ones, (K, N, 4, 4)."""
    frames = np.empty_like(links)
    frames[0] = links[0]
    for k in range(1, len(links)):
        frames[k] = frames[k - 1] @ links[k]
    return frames
