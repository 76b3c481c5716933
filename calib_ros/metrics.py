# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Positioning-error metrics of the ELGA-RELM paper.

Per-axis RMSE, MAE, MAXE (Table 4), the total RMSE of Eq. 2, RMS_MAXE of Eq. 13 and the
percentage reduction.

The functions are unit-agnostic: they report in the unit of the errors they are given.
Reports convert to millimetres first (:data:`MM`).
"""

from calib_ros.errors import ShapeError
import numpy as np

MM = 1000.0  # millimetres per metre: reports are in mm, interfaces in m
AXES = ('x', 'y', 'z')


def check_errors(errors) -> np.ndarray:
    """Return errors as an (N, 3) float array, N >= 1."""
    errors = np.asarray(errors, dtype=float)
    if errors.ndim != 2 or errors.shape[1] != 3 or errors.shape[0] == 0:
        raise ShapeError(f'errors: expected shape (N, 3) with N >= 1, got {errors.shape}')
    return errors


def rmse_total(errors) -> float:
    """Eq. 2: ``sqrt(sum over samples and axes of e**2 / n)``."""
    errors = check_errors(errors)
    return float(np.sqrt(np.sum(errors ** 2) / errors.shape[0]))


def error_metrics(errors) -> dict:
    """
    Per-axis RMSE, MAE and MAXE (lists of 3), the total RMSE of Eq. 2, and the distance.

    ``distance`` holds the mean, standard deviation and maximum of the Euclidean error (the
    Adjoint paper's Table 2).
    """
    errors = check_errors(errors)
    distance = np.linalg.norm(errors, axis=1)
    return {
        'rmse': np.sqrt(np.mean(errors ** 2, axis=0)).tolist(),
        'mae': np.mean(np.abs(errors), axis=0).tolist(),
        'maxe': np.max(np.abs(errors), axis=0).tolist(),
        'rmse_total': rmse_total(errors),
        'distance': {'mean': float(distance.mean()), 'std': float(distance.std()),
                     'max': float(distance.max())},
    }


def rms_maxe(maxe) -> float:
    """Eq. 13: the root mean square of the three per-axis MAXEs."""
    maxe = np.asarray(maxe, dtype=float)
    return float(np.sqrt(np.mean(maxe ** 2)))


def reduction_pct(before: dict, after: dict) -> dict:
    """Percentage reduction of each per-axis metric from ``before`` to ``after``."""
    return {key: (100.0 * (1.0 - np.asarray(after[key]) / np.asarray(before[key]))).tolist()
            for key in ('rmse', 'mae', 'maxe')}


def evaluation(before_errors, after_errors) -> dict:
    """
    Build the ``evaluate --json`` object: errors in metres in, millimetres out.

    ``{"n", "units": "mm", "before": M, "after": M, "reduction_pct": {...}}`` with
    ``M = {"rmse": [x, y, z], "mae": [...], "maxe": [...], "rmse_total": float}``.
    """
    before = error_metrics(check_errors(before_errors) * MM)
    after = error_metrics(check_errors(after_errors) * MM)
    return {'n': int(np.shape(before_errors)[0]), 'units': 'mm', 'before': before,
            'after': after, 'reduction_pct': reduction_pct(before, after)}


def flag_outliers(residuals, threshold=3.5) -> np.ndarray:
    """Return the rows whose residual distance is beyond ``threshold`` robust deviations."""
    distance = np.linalg.norm(residuals, axis=1)
    median = np.median(distance)
    mad = 1.4826 * np.median(np.abs(distance - median))
    if mad == 0:
        return np.zeros(0, dtype=int)
    return np.flatnonzero(distance > median + threshold * mad)
