# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
A campaign's learning curve: the pose-disjoint CV error of its method against the poses stored.

A point of the curve at n poses is the calibration method fitted and tested by pose-disjoint
cross-validation (:func:`calib_ros.workflow.dataset.pose_folds`) on the first n distinct poses
stored, all their samples. It measures what the information of :mod:`calib_ros.workflow.guidance`
can only predict for the geometric stage: the held-out error of the whole method, its residual
stages (RELM, regressions) included. Its noise is the standard error of that RMS over the
held-out poses. The curve is *flat within its noise* once it fell by less than that standard
error over the last ``window`` poses: more poses of the same kind then mostly re-measure the
noise.
"""

from dataclasses import dataclass
import math

from calib_ros.errors import CalibRosError, ConfigError
from calib_ros.methods.selection import group_poses, pose_folds, POSE_TOLERANCE
import numpy as np

#: Folds of a curve point: each fit then sees 4/5 of the poses, near the n it stands for,
#: while five fits per stored pose stay cheap next to moving the arm.
CURVE_FOLDS = 5


@dataclass(frozen=True)
class CurvePoint:
    """The pose-disjoint CV error at ``poses`` poses: RMS distance (m), its standard error."""

    poses: int
    rmse_m: float
    se_m: float

    @property
    def finite(self) -> bool:
        """Whether the method could be cross-validated on these poses."""
        return math.isfinite(self.rmse_m)

    def to_dict(self) -> dict:
        """Return the point as plain data (mm; None where the method could not be fitted)."""
        def mm(value):
            return float(value * 1e3) if math.isfinite(value) else None
        return {'poses': self.poses, 'cv_rmse_mm': mm(self.rmse_m), 'cv_se_mm': mm(self.se_m)}


def curve_point(fit, joints, measured, n_poses, seed=0, tolerance=POSE_TOLERANCE,
                n_folds=CURVE_FOLDS) -> CurvePoint:
    """
    Return the learning curve's point at the first ``n_poses`` distinct poses of ``joints``.

    ``fit(train_joints, train_measured)`` returns a fitted model (``predict(joints)``). A fold
    that the method refuses (too few poses for it: a :class:`CalibRosError`) makes the point
    infinite: the method cannot be validated on so few poses yet.
    """
    joints, measured = np.asarray(joints, dtype=float), np.asarray(measured, dtype=float)
    if n_poses < 2:
        raise ConfigError(f'learning curve: a point needs 2 or more poses, got {n_poses}')
    labels = group_poses(joints, tolerance)
    stored = labels.max(initial=-1) + 1
    if n_poses > stored:
        raise ConfigError(f'learning curve: {n_poses} poses asked for, {stored} stored')
    rows = labels < n_poses
    joints, measured, labels = joints[rows], measured[rows], labels[rows]
    squared = np.zeros(len(joints))
    for train, test in pose_folds(joints, n_folds, seed, tolerance, fewer=True):
        try:
            model = fit(joints[train], measured[train])
            squared[test] = np.sum((model.predict(joints[test]) - measured[test]) ** 2, axis=1)
        except CalibRosError:
            return CurvePoint(n_poses, math.inf, math.inf)
    # One figure per pose (the mean of its samples): the poses are what is drawn afresh.
    per_pose = np.bincount(labels, squared) / np.bincount(labels)
    mean = float(np.mean(per_pose))
    rmse = math.sqrt(mean)
    # The standard error of the RMS from that of the mean square (the delta method).
    se_mean = float(np.std(per_pose, ddof=1)) / math.sqrt(len(per_pose))
    return CurvePoint(n_poses, rmse, se_mean / (2 * rmse) if rmse > 0 else 0.0)


def is_flat(points, n_poses, window) -> bool:
    """
    Whether the curve ``points`` ({poses: CurvePoint}) is flat within its noise at ``n_poses``.

    It is judged at the most poses up to ``n_poses`` whose point and the point ``window``
    poses before it are both measured (a campaign faster than its points skips some). Flat:
    both are finite, and the later is below the earlier by less than its standard error (or
    above it).
    """
    judged = [n for n in points if n <= n_poses and n - window in points]
    if not judged:
        return False   # not yet measured
    now, before = points[max(judged)], points[max(judged) - window]
    if not (now.finite and before.finite):
        return False   # the method could not be validated on so few poses
    return before.rmse_m - now.rmse_m < now.se_m
