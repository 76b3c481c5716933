# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
What the reports say of a fitted model beyond its own lines: where it fades, what it flagged.

A model's own lines are its ``summary_lines`` (:mod:`calib_ros.methods.contract`).
"""

from calib_ros.methods.contract import FlagsOutliers, HasResidualStage, resolved
import numpy as np


def faded_count(model, joints) -> int:
    """
    Return how many of ``joints`` get less than the full residual correction.

    Zero for a model without a residual stage, and for ELGA-RELM, whose RELM (as the
    paper's) does not fade.
    """
    chosen = resolved(model)
    if not isinstance(chosen, HasResidualStage) or not chosen.has_residual():
        return 0
    return int(np.count_nonzero(chosen.residual_weight(joints) < 1.0))


def fade_notes(model, joints) -> list:
    """Return the sentence on how many of ``joints`` the residual correction fades at, if any."""
    faded = faded_count(model, joints)
    if not faded:
        return []
    return [f'{faded} of {len(joints)} samples lie outside the range the training poses '
            'covered: there the residual correction fades out (geometric model only)']


def outlier_rows(model) -> np.ndarray:
    """Return the training rows a least-squares fit flagged (none for other methods)."""
    chosen = resolved(model)
    return np.asarray(chosen.outliers_ if isinstance(chosen, FlagsOutliers) else (), dtype=int)
