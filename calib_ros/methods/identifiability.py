# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
What a set of poses can identify: any Jacobian's rank and names, a serial arm's Adjoint errors.

:func:`identifiability` analyses any stacked Jacobian (the roof bolter's and the serial
arms' least squares report it).

The errors' names, the identifiable subspace of the scaled position Jacobian (orthogonal
combinations whose estimate's standard deviation is well below the size an error may have),
the base parameters (every error the poses can tell from the others at all, chosen by QR
with column pivoting), and the directions that only move the base or the target rigidly.
"""

from dataclasses import dataclass

from calib_ros.errors import ConfigError
from calib_ros.kinematics.poe import adjoint, SerialArm
import numpy as np
from scipy.linalg import qr


#: Relative singular value below which a direction counts as unidentifiable.
RANK_TOLERANCE = 1e-8


@dataclass
class Identifiability:
    """What the poses can identify: rank, condition number, unidentifiable names, warnings."""

    rank: int
    n_parameters: int
    condition_number: float
    unidentifiable: tuple
    warnings: tuple

    def to_dict(self) -> dict:
        """Return JSON types."""
        return {'rank': self.rank, 'n_parameters': self.n_parameters,
                'condition_number': self.condition_number,
                'unidentifiable': list(self.unidentifiable), 'warnings': list(self.warnings)}

    @classmethod
    def from_dict(cls, state) -> 'Identifiability':
        """Read :meth:`to_dict` output (KeyError or TypeError if malformed)."""
        return cls(int(state['rank']), int(state['n_parameters']),
                   float(state['condition_number']), tuple(state['unidentifiable']),
                   tuple(state['warnings']))


def identifiability(jacobian, names, tolerance=RANK_TOLERANCE) -> Identifiability:
    """
    Analyse a stacked Jacobian (rows, p): rank, condition number and unidentifiable names.

    Columns are scaled to unit norm first, so mixed units do not decide. A parameter is named
    unidentifiable when it carries the largest share of a null-space direction; removing it
    and repeating names one parameter per lost rank.
    """
    columns = np.linalg.norm(jacobian, axis=0)
    warnings = [f'{names[i]} has no effect on the measured points at these poses'
                for i in np.flatnonzero(columns == 0)]
    keep = list(np.flatnonzero(columns > 0))
    unidentifiable = [names[i] for i in np.flatnonzero(columns == 0)]
    scaled = jacobian / np.where(columns > 0, columns, 1.0)
    _, singular, vt = np.linalg.svd(scaled[:, keep], full_matrices=False)
    rank = int(np.sum(singular > tolerance * singular[0]))
    while singular[-1] <= tolerance * singular[0]:
        worst = keep[int(np.argmax(np.abs(vt[-1])))]
        partners = [names[keep[j]] for j in np.flatnonzero(np.abs(vt[-1]) > 0.1)
                    if keep[j] != worst]
        warnings.append(f'{names[worst]} cannot be told apart from {", ".join(partners)} at '
                        f'these poses; it is held at its start value')
        unidentifiable.append(names[worst])
        keep.remove(worst)
        _, singular, vt = np.linalg.svd(scaled[:, keep], full_matrices=False)
    # The condition number of what is identified (the held parameters' zeros left out).
    condition = float(singular[0] / singular[-1])
    if condition > 1e4:
        warnings.append(f'the identification is ill-conditioned (condition number '
                        f'{condition:.3g}): poses over more of the workspace would help')
    return Identifiability(rank, jacobian.shape[1], condition, tuple(unidentifiable),
                           tuple(warnings))


#: The components of one Adjoint error, in the twists' order (v, w): m, then rad.
ERROR_COMPONENTS = ('vx', 'vy', 'vz', 'wx', 'wy', 'wz')
#: The size an error may have (m for v, rad for w): the unit of the scaled Jacobian.
PRIOR_SCALE = 0.01
#: A combination is identified when its sigma is below 1 / NOISE_MARGIN of PRIOR_SCALE.
NOISE_MARGIN = 2.0


#: Singular values below this fraction of the largest: no position measurement sees them.
STRUCTURAL_TOLERANCE = 1e-9


#: How many components of an unidentifiable combination are named (the largest).
NAMED_COMPONENTS = 3


def error_names(arm: SerialArm) -> tuple:
    """
    Return the names of the geometry errors: ``SerialArm.with_geometry``'s.

    The 6 (n + 1) Adjoint errors, ``<joint>.<component>`` and ``tool.*``, then each prismatic
    joint's scale, ``<joint>.scale``.
    """
    scales = tuple(f'{arm.joint_names[joint]}.scale' for joint in arm.prismatic_joints)
    return tuple(f'{owner}.{component}' for owner in (*arm.joint_names, 'tool')
                 for component in ERROR_COMPONENTS) + scales


def describe_combination(direction, names) -> str:
    """Return a combination of parameters in words: its largest components with weights."""
    order = np.argsort(-np.abs(direction))[:NAMED_COMPONENTS]
    largest = np.abs(direction[order[0]])
    terms = [f'{direction[i] / largest:+.2f} {names[i]}' for i in order
             if abs(direction[i]) >= 0.2 * largest]
    return ' '.join(terms).lstrip('+')


@dataclass
class Subspace:
    """The identified combinations of a problem's parameters, and what was left at nominal."""

    basis: np.ndarray           # (p, r): parameters = basis @ z, z in PRIOR_SCALE units
    singular_values: np.ndarray  # (r,) of the scaled Jacobian, m per PRIOR_SCALE
    identifiability: Identifiability

    @property
    def rank(self) -> int:
        """Return how many combinations are identified."""
        return self.basis.shape[1]


def identifiable_subspace(jacobian, names, noise_std, free=None, shrunk=False) -> Subspace:
    """
    Return the combinations of ``jacobian``'s (rows, p) parameters that the data identify.

    ``noise_std`` (m) is the measurements' noise per coordinate; ``free`` (p,) bool masks
    the parameters that may change (the others are held, as the structurally invisible ones).
    With ``shrunk`` the basis also holds the combinations below the noise, for a fit whose
    prior shrinks them toward nominal; the identifiability still names them.
    """
    n_params = jacobian.shape[1]
    free = np.ones(n_params, dtype=bool) if free is None else np.asarray(free, dtype=bool)
    columns = np.flatnonzero(free)
    if columns.size == 0:
        raise ConfigError('no parameter is free to be identified')
    _, singular, vt = np.linalg.svd(jacobian[:, columns] * PRIOR_SCALE, full_matrices=False)
    structural = singular <= STRUCTURAL_TOLERANCE * singular[0]
    below_noise = ~structural & (singular < NOISE_MARGIN * noise_std)
    keep = ~structural & ~below_noise
    in_basis = ~structural if shrunk else keep
    basis = np.zeros((n_params, int(in_basis.sum())))
    basis[columns] = PRIOR_SCALE * vt[in_basis].T
    described = [describe_combination(vt[k], [names[i] for i in columns])
                 for k in np.flatnonzero(~keep)]
    warnings = [
        f'{describe_combination(vt[k], [names[i] for i in columns])} cannot be identified '
        f'above the noise at these poses (sigma {noise_std / singular[k] / PRIOR_SCALE:.2g} '
        f'of its prior size); ' + ('the prior shrinks it toward nominal' if shrunk else
                                   'it stays at nominal') for k in np.flatnonzero(below_noise)]
    kept = singular[keep]
    condition = float(kept[0] / kept[-1]) if kept.size else float('inf')
    if kept.size and condition > 1e4:
        warnings.append(f'the identification is ill-conditioned (condition number '
                        f'{condition:.3g}): poses over more of the workspace would help')
    if not kept.size:
        warnings.append('no combination of the parameters is identifiable above the noise at '
                        'these poses: the arm stays at nominal')
    return Subspace(basis, kept, Identifiability(
        int(keep.sum()), n_params, condition, tuple(described), tuple(warnings)))


def base_parameters(jacobian, names, free=None) -> Subspace:
    """
    Return the base parameters of ``jacobian``'s (rows, p): all the poses can identify.

    The standard choice of an identifiable parameter set: QR with column pivoting of the
    Jacobian with its columns scaled to unit norm, which takes the parameters in the order
    of what each adds to those before it, until the rest add nothing the positions can see
    (:data:`STRUCTURAL_TOLERANCE`). The basis holds those parameters themselves (in units of
    :data:`PRIOR_SCALE`), to be fitted unregularized; the others stay at nominal, since
    what they would do is a combination of the chosen ones.
    """
    n_params = jacobian.shape[1]
    free = np.ones(n_params, dtype=bool) if free is None else np.asarray(free, dtype=bool)
    norms = np.linalg.norm(jacobian, axis=0)
    columns = np.flatnonzero(free & (norms > 0))
    if columns.size == 0:
        raise ConfigError('no parameter is free to be identified')
    _, triangle, pivots = qr(jacobian[:, columns] / norms[columns], mode='economic',
                             pivoting=True)
    diagonal = np.abs(np.diag(triangle))
    rank = int(np.sum(diagonal > STRUCTURAL_TOLERANCE * diagonal[0]))
    chosen = np.sort(columns[pivots[:rank]])
    basis = np.zeros((n_params, rank))
    basis[chosen, np.arange(rank)] = PRIOR_SCALE
    singular = np.linalg.svd(jacobian[:, chosen] * PRIOR_SCALE, compute_uv=False)
    condition = float(singular[0] / singular[-1])
    held = [names[i] for i in np.flatnonzero(free) if i not in set(chosen)]
    warnings = [f'{len(held)} of the errors are combinations of the {rank} base parameters '
                'at these poses; they stay at nominal'] if held else []
    if condition > 1e4:
        warnings.append(f'the identification is ill-conditioned (condition number '
                        f'{condition:.3g}): poses over more of the workspace would help')
    return Subspace(basis, singular, Identifiability(rank, n_params, condition, tuple(held),
                                                     tuple(warnings)))


def rigid_directions(arm: SerialArm, frames=('base', 'tool')) -> np.ndarray:
    """
    Return the geometry errors (:func:`error_names`, k) that move ``frames`` of ``arm`` rigidly.

    A base motion ``exp(xi)`` is the same error ``xi`` on every twist and on the tool frame;
    a target offset ``t`` in the tool frame is the tool frame's error ``Ad(g_st0) (t, 0)``.
    Neither changes a prismatic joint's scale.
    """
    unknown = sorted(set(frames) - {'base', 'tool'})
    if unknown:
        raise ConfigError(f"flat_prior: expected 'base' and/or 'tool', got {unknown}")
    n, n_params = arm.n_joints, len(error_names(arm))
    columns = [np.zeros((n_params, 0))]
    if 'base' in frames:
        base = np.zeros((n_params, 6))
        base[:6 * (n + 1)] = np.tile(np.eye(6), (n + 1, 1))
        columns.append(base)
    if 'tool' in frames:
        tool = np.zeros((n_params, 3))
        tool[6 * n:6 * (n + 1)] = adjoint(arm.g_st0)[:, :3]
        columns.append(tool)
    return np.hstack(columns)


def orthogonal_projector(directions) -> np.ndarray:
    """Return the projector (p, p) onto what is orthogonal to ``directions`` (p, k)."""
    if directions.shape[1] == 0:
        return np.eye(directions.shape[0])
    basis, _ = np.linalg.qr(directions)
    return np.eye(directions.shape[0]) - basis @ basis.T
