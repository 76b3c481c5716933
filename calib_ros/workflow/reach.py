# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
A campaign's reach: which parts of the joints' ranges it left out, and the error there.

A calibration is used over the whole workspace, but measured only where its campaign went.
:func:`campaign_reach` says, per joint, what of its limits the training poses covered, and
predicts the model's error beyond the trained ranges by the range-disjoint folds of
:func:`~calib_ros.methods.selection.range_folds`: as the method's own gates measured it
there, or the method fitted again on each fold's inner poses and scored on the poses at the
ends it left out. What the recalibration's
answer and ``diagnostics`` say of it comes from :func:`reach_warning`.
"""

from calib_ros.errors import CalibRosError
from calib_ros.methods.contract import PredictsBeyondRange
from calib_ros.methods.selection import range_folds
from calib_ros.metrics import MM
import numpy as np

#: A joint whose training poses span less than this share of its limits has ranges that the
#: campaign left out.
REACH_COVERED = 0.9


def campaign_reach(fit, joints, positions, joint_names, joint_types, joint_limits,
                   sessions=None, predicted_rmse=None) -> dict:
    """
    Return what the training ``joints`` leave out of ``joint_limits``, and the error there.

    ``fit(joints, positions, sessions)`` fits the method as the recalibration did and
    returns the model. ``joints`` (per joint: ``trained`` and ``limits``, rad or m, and the
    share ``covered``), ``left_out`` (the joints below :data:`REACH_COVERED`), and
    ``predicted_rmse_beyond_m``: the RMS distance (m) of the range-disjoint folds' held-out
    poses (None without folds, or where a fold cannot be fitted: ``note`` says why), and
    ``folds``. A ``predicted_rmse`` (m) given is taken instead of refitting on the folds:
    what the method's own gates measured on the same folds (:func:`measured_beyond`);
    ``measured_by`` says which (``gates`` or ``refits``).
    """
    joints = np.asarray(joints, dtype=float)
    limits = np.asarray(joint_limits, dtype=float)
    low, high = joints.min(axis=0), joints.max(axis=0)
    whole = np.maximum(limits[:, 1] - limits[:, 0], 1e-12)
    rows = [{'name': name, 'type': kind, 'trained': [float(a), float(b)],
             'limits': [float(c), float(d)], 'covered': float(min((b - a) / span, 1.0))}
            for name, kind, a, b, (c, d), span
            in zip(joint_names, joint_types, low, high, limits, whole)]
    folds = range_folds(joints)
    reach = {'joints': rows, 'left_out': [row['name'] for row in rows
                                          if row['covered'] < REACH_COVERED],
             'predicted_rmse_beyond_m': predicted_rmse, 'folds': len(folds),
             'measured_by': 'gates', 'note': None}
    if predicted_rmse is not None or not reach['left_out']:
        return reach
    reach['measured_by'] = 'refits'
    squared, tested = 0.0, 0
    for train, test in folds:
        try:
            model = fit(joints[train], positions[train],
                        None if sessions is None else np.asarray(sessions)[train])
        except CalibRosError as err:
            reach['note'] = f'a range-disjoint fold cannot be fitted: {err}'
            return reach
        squared += float(np.sum((model.predict(joints[test]) - positions[test]) ** 2))
        tested += len(test)
    if folds:
        reach['predicted_rmse_beyond_m'] = float(np.sqrt(squared / tested))
    return reach


def measured_beyond(model):
    """Return what ``model``'s fit measured of its error beyond the trained ranges (m), or None."""
    return model.beyond_range_rmse() if isinstance(model, PredictsBeyondRange) else None


def reach_warning(reach, held_out_rmse_mm=None):
    """Return the sentence on the ranges the campaign left out, or None where it left none."""
    if reach is None or not reach['left_out']:
        return None
    rows = {row['name']: row for row in reach['joints']}

    def part(name):
        row = rows[name]
        unit = 'mm' if row['type'] == 'prismatic' else 'mrad'
        (a, b), (c, d) = row['trained'], row['limits']
        return (f'{name} [{a * MM:.0f}, {b * MM:.0f}] {unit} of [{c * MM:.0f}, {d * MM:.0f}] '
                f'({100 * row["covered"]:.0f} %)')

    text = ('the campaign covered only part of the range of ' + ', '.join(
        part(name) for name in reach['left_out']))
    predicted = reach['predicted_rmse_beyond_m']
    if predicted is not None:
        text += (f'; beyond the trained ranges the model is predicted at {predicted * MM:.2f} '
                 'mm RMS (range-disjoint CV)')
        if held_out_rmse_mm is not None:
            text += f', against {held_out_rmse_mm:.2f} mm on the held-out poses within them'
    elif reach.get('note'):
        text += f'; its error beyond them is not predicted ({reach["note"]})'
    return text + ': add poses there to calibrate it where it will be used'
