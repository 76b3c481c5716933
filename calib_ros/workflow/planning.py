# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Pose planning: which poses to measure so that the identified parameters are best determined.

Greedy D-optimal design over random candidate poses within the joint ranges: each pick adds
the pose that most increases ``log det`` of the information matrix ``sum J_i^T J_i`` of the
identifiable parameters (Jacobian columns scaled to unit norm over the candidates, so units
do not decide). Reported against random poses of the same count: ``log det``, the condition
number, and the parameters' mean standard deviation per unit of measurement noise.
"""

from calib_ros.errors import ConfigError
from calib_ros.kinematics.poe import SerialArm
from calib_ros.methods.identifiability import identifiability
from calib_ros.methods.lm import DEFAULT_IDENTIFIED, ExtendedModel
import numpy as np


def parameter_jacobians(robot, joints) -> tuple:
    """Return (Jacobians (N, 3, p) of the identifiable parameters, their names)."""
    jacobians, names, _ = identifiable_jacobians(robot, joints)
    return jacobians, names


def identifiable_jacobians(robot, joints, columns=None) -> tuple:
    """
    Return (Jacobians (N, 3, p), names, columns) of the parameters ``joints`` can identify.

    The parameters are a serial arm's geometry errors (the Adjoint errors, then each prismatic
    joint's scale), or the roof bolter's identified set of Appendix A; ``columns`` (as returned
    before) takes those parameters instead of judging them again at ``joints``.
    """
    if isinstance(robot, SerialArm):
        full = robot.geometry_jacobian(joints)
        names = [f'{kind}{axis}_{index + 1}' for index in range(robot.n_joints + 1)
                 for kind in ('v', 'w') for axis in 'xyz'] + \
            [f'scale_{index + 1}' for index in robot.prismatic_joints]
    else:
        model = ExtendedModel(robot)
        mask = [name in DEFAULT_IDENTIFIED for name in model.names]
        full = model.jacobian(joints, model.design)[:, :, mask]
        names = [name for name, keep in zip(model.names, mask) if keep]
    if columns is None:
        analysis = identifiability(full.reshape(-1, full.shape[2]), names)
        columns = [i for i, name in enumerate(names) if name not in analysis.unidentifiable]
    return full[:, :, columns], [names[i] for i in columns], list(columns)


def design_quality(jacobians) -> dict:
    """Return log det, condition number and mean parameter std (per unit noise) of a design."""
    stacked = jacobians.reshape(-1, jacobians.shape[2])
    information = stacked.T @ stacked
    sign, log_det = np.linalg.slogdet(information)
    singular = np.linalg.svd(stacked, compute_uv=False)
    covariance = np.linalg.pinv(information)
    return {'log_det': float(log_det) if sign > 0 else float('-inf'),
            'condition_number': float(singular[0] / singular[-1]) if singular[-1] > 0
            else float('inf'),
            'mean_std_per_noise': float(np.mean(np.sqrt(np.clip(np.diag(covariance), 0,
                                                                None))))}


def scaled_jacobians(jacobians) -> np.ndarray:
    """Return ``jacobians`` (N, 3, p) with each column of unit RMS norm over the N poses."""
    return jacobians / np.sqrt(np.sum(jacobians ** 2, axis=(0, 1)) / len(jacobians))


def greedy_d_optimal(scaled, n_poses) -> list:
    """Return the indices of ``n_poses`` of the poses of ``scaled``, greedy D-optimal order."""
    # Start from a tiny ridge so the first picks (fewer rows than parameters) have a det.
    information = 1e-6 * np.eye(scaled.shape[2])
    chosen = []
    available = np.ones(len(scaled), dtype=bool)
    for _ in range(n_poses):
        inverse = np.linalg.inv(information)
        # log det(M + J^T J) - log det M = log det(I + J M^-1 J^T), for every candidate.
        gain = np.linalg.slogdet(np.eye(3) + np.einsum('nij,jk,nlk->nil', scaled, inverse,
                                                       scaled))[1]
        gain[~available] = -np.inf
        best = int(np.argmax(gain))
        chosen.append(best)
        available[best] = False
        information += scaled[best].T @ scaled[best]
    return chosen


def plan_poses(robot, n_poses, ranges, n_candidates=3000, seed=0) -> dict:
    """
    Choose ``n_poses`` joint vectors within ``ranges`` (n, 2); compare with random ones.

    Returns {'joints': (n_poses, n), 'names', 'planned': quality, 'random': quality (the
    mean over 10 random draws of the same count)}.
    """
    ranges = np.asarray(ranges, dtype=float)
    if n_poses < 2 or n_candidates < n_poses:
        raise ConfigError(f'n_poses >= 2 and n_candidates >= n_poses required; got {n_poses}, '
                          f'{n_candidates}')
    rng = np.random.default_rng(seed)
    candidates = rng.uniform(ranges[:, 0], ranges[:, 1], (n_candidates, len(ranges)))
    jacobians, names = parameter_jacobians(robot, candidates)
    scaled = scaled_jacobians(jacobians)
    chosen = greedy_d_optimal(scaled, n_poses)
    randoms = [design_quality(scaled[rng.choice(n_candidates, n_poses, replace=False)])
               for _ in range(10)]
    random_quality = {key: float(np.mean([r[key] for r in randoms])) for key in randoms[0]}
    return {'joints': candidates[chosen], 'names': names,
            'planned': design_quality(scaled[chosen]), 'random': random_quality}
