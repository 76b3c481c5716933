# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The roof bolter's chain as a table of links (Appendix A of the ELGA-RELM paper).

Each link is ``Trans(t) @ R_fixed @ Rz(theta)`` (revolute) or ``Trans(t + d * axis) @
R_fixed`` (the prismatic boom extension), with every translation component one of the eleven
geometric parameters or zero. The tables derived from it say which link and axis each
parameter moves and which links turn; :func:`one_pose` evaluates the chain at one pose on
plain floats, the path a corrected pose takes (:mod:`roof_bolter
<calib_ros.kinematics.roof_bolter>` holds the kinematics over arrays of poses).
"""

from dataclasses import dataclass
import math

import numpy as np

PARAMETER_NAMES = ('a', 'b', 'c', 'd', 'e', 'f', 'g', 'h', 'x6', 'y6', 'z6')

_I3 = np.eye(3)


@dataclass(frozen=True)
class Link:
    """One factor ``Trans(t) @ fixed_rotation @ motion`` of the chain."""

    fixed_rotation: np.ndarray
    # Parameter index feeding each translation component (x, y, z), or -1 for a zero component.
    translation_params: tuple
    # Index into the joint vector of the joint this link moves with, or -1 for a fixed link.
    joint: int = -1
    # For a prismatic joint: the translation direction in the parent frame.
    slide_axis: tuple = ()


def _rot(rows):
    return np.array(rows, dtype=float)


LINKS = (
    Link(_I3, (-1, -1, -1), joint=0),
    Link(_rot([[1, 0, 0], [0, 0, 1], [0, -1, 0]]), (0, -1, 1), joint=1),
    Link(_rot([[0, 0, 1], [0, 1, 0], [-1, 0, 0]]), (2, 3, -1), joint=2, slide_axis=(1., 0., 0.)),
    Link(_rot([[0, 0, -1], [0, 1, 0], [1, 0, 0]]), (-1, -1, -1), joint=3),
    Link(_rot([[1, 0, 0], [0, 0, -1], [0, 1, 0]]), (4, 5, -1), joint=4),
    Link(_rot([[0, 0, 1], [0, 1, 0], [-1, 0, 0]]), (6, -1, 7), joint=5),
    Link(_rot([[0, 0, -1], [0, 1, 0], [1, 0, 0]]), (8, 9, 10)),
)


def _parameter_places() -> tuple:
    """Return each parameter's link and axis: each moves one translation component of one link."""
    links = np.full(len(PARAMETER_NAMES), -1)
    axes = np.full(len(PARAMETER_NAMES), -1)
    for k, link in enumerate(LINKS):
        for axis, index in enumerate(link.translation_params):
            if index >= 0:
                if links[index] >= 0:
                    raise AssertionError(f'parameter {PARAMETER_NAMES[index]} moves two links')
                links[index], axes[index] = k, axis
    if (links < 0).any():
        raise AssertionError('every geometric parameter must move one link')
    return links, axes


#: Per parameter: the link whose translation it moves, and the axis (x, y, z) it moves.
PARAMETER_LINKS, PARAMETER_AXES = _parameter_places()
SLIDING_LINKS = tuple(k for k, link in enumerate(LINKS) if link.slide_axis)
#: The links that turn with a revolute joint, and those joints.
TURNING_LINKS = tuple(k for k, link in enumerate(LINKS) if link.joint >= 0 and
                      not link.slide_axis)
TURN_JOINTS = np.array([LINKS[k].joint for k in TURNING_LINKS])
#: Rz(theta) = Z + cos(theta) C + sin(theta) S; here R_fixed @ Z, @ C, @ S of each turning link.
TURN_TERMS = tuple(
    np.array([LINKS[k].fixed_rotation @ term for k in TURNING_LINKS])
    for term in (np.diag([0.0, 0.0, 1.0]), np.diag([1.0, 1.0, 0.0]),
                 np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])))


def _signed_permutation_columns(rotation) -> tuple:
    """Return, per column of a signed permutation matrix, the (row, sign) of its one entry."""
    columns = []
    for column in np.asarray(rotation).T:
        (rows,) = np.nonzero(column)
        if len(rows) != 1 or abs(column[rows[0]]) != 1.0:
            raise AssertionError(f'fixed rotation {rotation.tolist()} is not a signed permutation')
        columns.append((int(rows[0]), float(column[rows[0]])))
    return tuple(columns)


#: Per link, per column of its fixed rotation: the (row, sign) of its one entry, so that
#: ``R @ R_fixed`` on plain floats picks (and negates) columns of ``R``.
_FIXED_COLUMNS = tuple(_signed_permutation_columns(link.fixed_rotation) for link in LINKS)
#: Per link, the joint whose Rz(theta) follows its fixed rotation, or -1.
_TURN_OF_LINK = tuple(link.joint if k in TURNING_LINKS else -1 for k, link in enumerate(LINKS))
#: Per parameter, as plain ints: (link, axis) of :data:`PARAMETER_LINKS`, ``PARAMETER_AXES``.
_PARAMETER_PLACES = tuple(zip(PARAMETER_LINKS.tolist(), PARAMETER_AXES.tolist()))


def _scaled(column, factor) -> tuple:
    return column if factor == 1.0 else \
        (factor * column[0], factor * column[1], factor * column[2])


def one_pose(q) -> tuple:
    """
    Return one pose's A (its columns) and b of :meth:`position_model`, and R's columns.

    ``q`` is a list of six finite floats. Plain floats: on one pose, a quarter of the time of
    the array code, which a corrected pose waits for; the property tests hold both to the
    same answers.
    """
    columns = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    parents = []
    for fixed, turn in zip(_FIXED_COLUMNS, _TURN_OF_LINK):
        parents.append(columns)
        turned = [_scaled(columns[row], sign) for row, sign in fixed]
        if turn >= 0:
            # R @ Rz(theta): the first two columns turn, the third stays.
            c, s = math.cos(q[turn]), math.sin(q[turn])
            x, y, z = turned
            turned = ((c * x[0] + s * y[0], c * x[1] + s * y[1], c * x[2] + s * y[2]),
                      (c * y[0] - s * x[0], c * y[1] - s * x[1], c * y[2] - s * x[2]), z)
        columns = tuple(turned)
    design = tuple(parents[k][axis] for k, axis in _PARAMETER_PLACES)
    offset = [0.0, 0.0, 0.0]
    for k in SLIDING_LINKS:
        link = LINKS[k]
        for axis, weight in enumerate(link.slide_axis):
            if weight:
                step = _scaled(parents[k][axis], weight * q[link.joint])
                offset = [total + part for total, part in zip(offset, step)]
    return design, tuple(offset), columns


def position_of_one(pose, params) -> list:
    """Return the position [x, y, z] of :func:`one_pose`'s ``pose`` for 11 float params."""
    design, offset, _ = pose
    x, y, z = offset
    for value, (ax, ay, az) in zip(params, design):
        x, y, z = x + value * ax, y + value * ay, z + value * az
    return [x, y, z]


def translation_matrix(link: Link, n_params: int) -> np.ndarray:
    """Return S (3, n_params) with ``t = S @ params``, the link's parameter translation."""
    selector = np.zeros((3, n_params))
    for axis, index in enumerate(link.translation_params):
        if index >= 0:
            selector[axis, index] = 1.0
    return selector
