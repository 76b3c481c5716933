# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Poses, their folds, and choosing between fitted candidates on poses they did not see.

Every cross-validation of calib_ros folds whole poses (:func:`pose_folds`), with one
tolerance for what is one pose (:data:`POSE_TOLERANCE`). Pose-disjoint folds measure how a
model interpolates between the campaign's poses; the extrapolation folds
(:func:`extrapolation_folds`) measure what a calibration meets once it is used: poses beyond
the range a joint was trained over (:func:`range_folds`), and other sessions
(:func:`session_folds`). :func:`choose` ranks candidates by the first and never takes one
that is clearly worse on the second than the best there.
"""

from calib_ros.errors import CalibrationError
import numpy as np
from scipy.spatial import cKDTree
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


#: group_poses compares readings in blocks, with the poses opened before them and with each
#: other: at most READINGS_PER_BLOCK readings a block, and at most COMPARISONS_PER_BLOCK pairs
#: (reading, pose), which bounds the memory on the thousands of readings of a long soak.
READINGS_PER_BLOCK = 512
COMPARISONS_PER_BLOCK = 2 ** 18


def _within(readings, firsts, tolerance) -> np.ndarray:
    """Return whether each reading (A, n) is within ``tolerance`` of each of ``firsts`` (B, n)."""
    within = np.ones((len(readings), len(firsts)), dtype=bool)
    for joint in range(readings.shape[1]):
        within &= np.abs(readings[:, joint, np.newaxis] - firsts[np.newaxis, :, joint]) \
            <= tolerance
    return within


def group_poses(joints, tolerance: float = POSE_TOLERANCE) -> np.ndarray:
    """
    Label samples by pose: readings within ``tolerance`` (rad or m, every joint) of a pose.

    Repeated visits of one commanded pose differ by the arm's positioning repeatability
    (mrad); distinct poses differ by far more. A reading joins the first pose (in order of
    their first readings) whose first reading it is within ``tolerance`` of, else opens the
    next pose: labels are in order of first appearance.
    """
    joints = np.asarray(joints, dtype=float)
    # Cross-validation labels its training poses hundreds of times per fit, so the readings
    # are compared in blocks, not one at a time. A reading with no other within the tolerance
    # opens a pose that no other joins: those are found at once, by a k-d tree, and only the
    # others are compared.
    alone = np.zeros(len(joints), dtype=bool)
    if len(joints) > 1 and np.all(np.isfinite(joints)):
        # The distance to the nearest other reading (the nearest of all is the reading
        # itself).
        nearest, _ = cKDTree(joints).query(joints, k=2, p=np.inf)
        alone = nearest[:, 1] > tolerance
    opens = alone.copy()
    belongs_to = np.arange(len(joints))
    compared = np.flatnonzero(~alone)
    firsts = np.zeros(0, dtype=int)   # the compared readings that opened a pose, in order
    start = 0
    while start < len(compared):
        size = min(READINGS_PER_BLOCK, COMPARISONS_PER_BLOCK // max(1, len(firsts)))
        rows = compared[start:start + max(1, size)]
        start += len(rows)
        owner = np.full(len(rows), -1)
        if len(firsts):
            within = _within(joints[rows], joints[firsts], tolerance)
            joined = within.any(axis=1)
            owner[joined] = firsts[within[joined].argmax(axis=1)]
        unowned = owner < 0
        if unowned.any():
            # In order, the block's first reading that joined no pose opens one, which the
            # block's later readings that joined none yet join if they are within reach.
            among = _within(joints[rows], joints[rows], tolerance)
            opened = []
            for position in np.flatnonzero(unowned):
                if unowned[position]:
                    # Itself included: a reading that is not a number is within no reach.
                    joining = among[position] & unowned
                    joining[position] = True
                    owner[joining], unowned[joining] = rows[position], False
                    opened.append(rows[position])
            opens[opened] = True
            firsts = np.concatenate([firsts, opened])
        belongs_to[rows] = owner
    # Poses numbered in order of their first reading.
    return (np.cumsum(opens) - 1)[belongs_to]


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


#: The share of a joint's trained range, at each end, whose poses a range-disjoint fold holds
#: out: together about a third of a campaign spread evenly over the range.
RANGE_FOLD_SHARE = 0.15
#: How much worse (RMS) than the best geometric candidate beyond the trained ranges a
#: candidate must be, besides clearly worse pose by pose, to be vetoed: models that differ
#: by a hair differ consistently, and the paired test alone would count that.
VETO_MARGIN = 1.05
#: Samples further apart in time than this (s) are of two sessions: another day, a remounted
#: tracker, the arm warmed up or cooled down.
SESSION_GAP = 3600.0


def range_folds(joints, share=RANGE_FOLD_SHARE, tolerance=POSE_TOLERANCE) -> list:
    """
    Return range-disjoint (train, test) folds: one per joint the poses move.

    Fold ``j`` holds out the poses (:func:`group_poses`) whose reading of joint ``j`` lies in
    the bottom or the top ``share`` of the poses' range of it, and trains on the rest: a model
    is scored where it must extrapolate, as it will beyond the campaign. A joint the poses
    move by no more than ``tolerance`` has no fold, nor has one that leaves fewer than two
    poses to train on.
    """
    joints = np.asarray(joints, dtype=float)
    groups = group_poses(joints, tolerance)
    labels = np.unique(groups)
    if labels.size < 3:
        return []
    centres = np.stack([joints[groups == label].mean(axis=0) for label in labels])
    low, high = centres.min(axis=0), centres.max(axis=0)
    folds = []
    for joint in range(joints.shape[1]):
        span = high[joint] - low[joint]
        if span <= tolerance:
            continue
        outer = labels[(centres[:, joint] < low[joint] + share * span)
                       | (centres[:, joint] > high[joint] - share * span)]
        if outer.size == 0 or labels.size - outer.size < 2:
            continue
        test = np.isin(groups, outer)
        folds.append((np.flatnonzero(~test), np.flatnonzero(test)))
    return folds


def session_labels(stamps, gap=SESSION_GAP) -> np.ndarray:
    """Label samples by session (N,): a new one after a pause of more than ``gap`` s."""
    stamps = np.asarray(stamps, dtype=float)
    order = np.argsort(stamps, kind='stable')
    starts = np.concatenate([[0], np.cumsum(np.diff(stamps[order]) > gap)])
    labels = np.empty(len(stamps), dtype=int)
    labels[order] = starts
    return labels


def session_folds(sessions) -> list:
    """Return leave-one-session-out (train, test) folds; none for one session (or None)."""
    if sessions is None:
        return []
    sessions = np.asarray(sessions)
    labels = np.unique(sessions)
    if labels.size < 2:
        return []
    return [(np.flatnonzero(sessions != label), np.flatnonzero(sessions == label))
            for label in labels]


def extrapolation_folds(joints, sessions=None) -> list:
    """Return the range-disjoint folds, then the session-disjoint ones (where there are)."""
    return range_folds(joints) + session_folds(sessions)


def held_out_by_pose(squared, joints, folds) -> np.ndarray:
    """
    Return each tested pose's squared error (k,), summed over the folds that test it.

    ``squared`` is a list with, per fold, the squared distance (n_test,) of each test
    sample. A pose is one entry however many folds hold it out (the range-disjoint folds of
    two joints may share a pose), so that candidates compare pose by pose
    (:func:`clearly_better`) over as many entries as there are poses, not more.
    """
    groups = group_poses(joints)
    tested = np.concatenate([test for _, test in folds]) if folds else np.zeros(0, int)
    values = np.concatenate(squared) if squared else np.zeros(0)
    labels, index = np.unique(groups[tested], return_inverse=True)
    return np.bincount(index, weights=values, minlength=labels.size)


def vetoes(extrapolation_cv, geometric=None, order=None) -> dict:
    """
    Return the candidates clearly worse beyond the campaign than the best geometric one.

    ``extrapolation_cv`` maps candidates to ``(rms, per-pose squared errors)`` on the
    extrapolation folds (:func:`extrapolation_folds`), the same folds for all. A candidate
    clearly worse there (:func:`clearly_better`, paired over the held-out poses, and by more
    than :data:`VETO_MARGIN`) than the best of the ``geometric`` ones (default: all; a tie
    goes to the earlier of ``order``) is mapped to the reason.
    """
    scored = {label: value for label, value in (extrapolation_cv or {}).items()
              if value is not None and len(value[1])}
    order = list(scored) if order is None else list(order)
    references = [label for label in scored if geometric is None or label in geometric]
    if not references:
        return {}
    best = min(references, key=lambda label: (scored[label][0], order.index(label)))
    return {label: (f'clearly worse than {best} beyond the trained ranges ({rms * 1e3:.3f} mm '
                    f'against {scored[best][0] * 1e3:.3f} mm on the extrapolation folds)')
            for label, (rms, errors) in scored.items()
            if label != best and rms > VETO_MARGIN * scored[best][0]
            and clearly_better(scored[best][1], errors)}


def choose(pose_cv, extrapolation_cv=None, geometric=None, order=None) -> tuple:
    """
    Return ``(chosen, vetoed)``: the first candidate that no other beats clearly.

    ``pose_cv`` maps a candidate to ``(rms, per-pose squared errors)`` on pose-disjoint folds,
    the same folds for all (None: not scored); ``order`` lists the candidates, the one to
    keep unless the poses say otherwise first (default ``pose_cv``'s order). The choice is
    the first of ``order`` that no candidate is clearly better than (:func:`clearly_better`,
    paired over the poses): the lowest CV where the poses can tell, and the earlier where
    they cannot, since on a few dozen poses one ill-predicted pose moves a CV figure more
    than the candidates differ. Clearly better implies a lower mean, so the relation has no
    cycles and the candidate of the lowest CV always qualifies: a candidate clearly better
    than another always keeps that one out. A candidate that :func:`vetoes` names (beyond the
    trained ranges) takes no part; ``vetoed`` maps it to the reason.
    """
    order = list(pose_cv) if order is None else list(order)
    vetoed = vetoes(extrapolation_cv, geometric, order)
    allowed = [label for label in order if label not in vetoed and pose_cv.get(label)
               is not None and np.isfinite(pose_cv[label][0])]
    for label in allowed:
        if not any(clearly_better(pose_cv[other][1], pose_cv[label][1])
                   for other in allowed if other != label):
            return label, vetoed
    return None, vetoed
