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
Least-squares kinematic calibration of any serial arm, and the rigid fit below it.

The rigid fit (:func:`fit_base_and_tool`) places the nominal arm in the measurements' frame
and finds the target's offset on the flange; nothing of the arm changes. The least-squares
calibration (:func:`fit_constant_errors`) then identifies constant Adjoint errors ``eta``
of the registered arm, six per joint and six for the tool frame: ``xi_i' = Ad(exp(eta_i))
xi_i`` and ``g_st0' = exp(eta_st) g_st0``. They are a complete and redundant description of
the geometry: joint offsets, the link parameters of any convention (DH, modified DH, URDF
joint origins) and base corrections are all combinations of them. So the arm's convention
does not matter, and what the poses can identify is decided on the combinations:

* **Identifiable subspace.** The position Jacobian's columns are scaled by the size an error
  may have (:data:`PRIOR_SCALE`), and its SVD gives orthogonal combinations. One is
  identified when its estimate's standard deviation, ``noise / s_k``, is below
  ``1 / NOISE_MARGIN`` of that size; the others stay at nominal and are named. ``noise`` is
  the measurements' per-coordinate noise: given, or estimated from a residual, first the
  linearized fit's of every error, then each pass's.
* **Prior.** Or every combination positions can see is fitted under a Gaussian prior on
  the errors (MAP, Tikhonov), the base and the target free of it; the stage gate
  (:func:`constant_stage_cv`) chooses between the two, and the prior's scale, by
  leave-one-pose-out CV.
* **Passes.** Each pass re-linearizes at the arm the last one ended with (the combinations
  positions cannot see turn with the arm), until the cost falls by less than ``PASS_GAIN``.
* **Step control.** scipy's ``least_squares`` (trust region reflective, or MINPACK's
  Levenberg-Marquardt) starts at the rigid fit and accepts a step only where the cost falls,
  so the training error never ends above the rigid fit's.
* **Uncertainty.** ``s^2 (J^T J)^-1`` in the identified combinations (with the prior's
  rows in J: the posterior's), mapped back to each error parameter: its sigma and the
  correlations.
* **Compliance.** Optionally the joints' compliance under gravity
  (:mod:`calib_ros.kinematics.compliance`) is identified with the errors; it is linear, so each
  pass projects it out (variable projection) and it is solved from the pass's end.
"""

from collections import OrderedDict
from dataclasses import dataclass, replace
import hashlib

from calib_ros.errors import CalibrationError, ConfigError, ModelFileError, ShapeError
from calib_ros.kinematics.compliance import JointCompliance
from calib_ros.kinematics.poe import adjoint, hat, SerialArm, with_tool_offset
from calib_ros.kinematics.registration import fit_rigid_transform, RigidTransform
from calib_ros.kinematics.roof_bolter import check_joints
from calib_ros.methods.extrapolation import range_weight
from calib_ros.methods.lm import flag_outliers, Identifiability, LOSSES
from calib_ros.methods.residual import joint_jacobian, ResidualStage
from calib_ros.methods.selection import clearly_better, group_poses, pose_folds
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

#: The components of one Adjoint error, in the twists' order (v, w): m, then rad.
ERROR_COMPONENTS = ('vx', 'vy', 'vz', 'wx', 'wy', 'wz')
#: The size an error may have (m for v, rad for w): the unit of the scaled Jacobian.
PRIOR_SCALE = 0.01
#: A combination is identified when its sigma is below 1 / NOISE_MARGIN of PRIOR_SCALE.
NOISE_MARGIN = 2.0
#: At most this many linearizations (passes of least squares), and the least relative
#: fall of the cost for which one more is made.
MAX_PASSES = 4
PASS_GAIN = 1e-3
#: Singular values below this fraction of the largest: no position measurement sees them.
STRUCTURAL_TOLERANCE = 1e-9
#: Singular values of the compliance's column-scaled design below this share of the
#: largest are left out of its projection: load terms along one link are nearly collinear.
PROJECTION_TOLERANCE = 1e-6
#: The least noise per coordinate (m) that a prior's weight is made of: a fine laser
#: tracker's. A few poses that every error explains exactly give a noise estimate of zero,
#: and with it a prior of no weight.
NOISE_FLOOR = 1e-5
#: The identified combinations may move at most this many PRIOR_SCALEs (trust region only).
BOUND_SCALES = 50.0
SOLVERS = ('trf', 'lm')
#: A pass stops after this many evaluations per combination (and one): a well-posed pass
#: converges in a few, and one that crawls along a nearly flat valley (a few poses, many
#: combinations) gains nothing measurable from the rest. Each step lowers the cost, so the
#: training error never rises for stopping early.
MAX_EVALUATIONS = 10
#: How many components of an unidentifiable combination are named (the largest).
NAMED_COMPONENTS = 3


def fit_base_and_tool(arm: SerialArm, joints, measured, estimate_base=True,
                      estimate_tool=True) -> tuple:
    """
    Fit ``measured ~ base(g_st(q) [tool, 1])``: (base RigidTransform, tool (3,) m, rms m).

    ``tool`` is the measured point's offset in the arm's tool frame ``g_st0``. The rigid SVD
    fit of the nominal points starts the Levenberg-Marquardt fit of both.
    """
    poses = arm.transform(joints)
    rotations, origins = poses[:, :3, :3], poses[:, :3, 3]
    measured = np.asarray(measured, dtype=float)
    base = RigidTransform(np.eye(3), np.zeros(3))
    if estimate_base:
        base, _ = fit_rigid_transform(origins, measured)
    start = np.concatenate([Rotation.from_matrix(base.rotation).as_rotvec(), base.translation,
                            np.zeros(3)])
    free = np.array([estimate_base] * 6 + [estimate_tool] * 3)

    def unpack(x):
        full = start.copy()
        full[free] = x
        return RigidTransform(Rotation.from_rotvec(full[:3]).as_matrix(), full[3:6]), full[6:]

    def residuals(x):
        transform, tool = unpack(x)
        return (transform.apply(origins + rotations @ tool) - measured).reshape(-1)

    x = start[free]
    if free.any():
        x = least_squares(residuals, x, method='lm', x_scale='jac').x
    base, tool = unpack(x)
    rms = np.sqrt(np.mean(np.sum(residuals(x).reshape(-1, 3) ** 2, axis=1)))
    return base, tool, float(rms)


def error_names(arm: SerialArm) -> tuple:
    """Return the names of the 6 (n + 1) Adjoint errors: ``<joint>.<component>``, ``tool.*``."""
    return tuple(f'{owner}.{component}' for owner in (*arm.joint_names, 'tool')
                 for component in ERROR_COMPONENTS)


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


@dataclass
class ConstantErrorFit:
    """The result of :func:`fit_constant_errors`, like scipy's OptimizeResult."""

    arm: SerialArm              # the identified arm
    errors: np.ndarray          # (6 (n + 1),) the passes' Adjoint errors, summed (first order)
    std: np.ndarray             # (6 (n + 1),) their sigma (0 where held at nominal)
    correlation: np.ndarray     # (6 (n + 1), 6 (n + 1))
    subspace: Subspace
    noise_std: float            # m per coordinate: the threshold's noise
    rmse_start: float           # m, the start arm's RMS distance
    rmse: float                 # m, the identified arm's
    nfev: int
    message: str
    compliance: JointCompliance = None  # identified with the errors, if asked for
    prior_noise: float = None   # m per coordinate: the first noise estimate, the prior's

    def position_covariance(self, joints) -> np.ndarray:
        """Return the identified arm's position covariance (N, 3, 3) m^2 from the errors'."""
        jacobian = self.arm.position_error_jacobian(joints)
        covariance = self.correlation * np.outer(self.std, self.std)
        return jacobian @ covariance @ np.swapaxes(jacobian, 1, 2)


def _rms_distance(residual) -> float:
    return float(np.sqrt(np.sum(residual ** 2) / (residual.size / 3)))


def fit_constant_errors(arm: SerialArm, joints, points, noise_std=None, fixed=(),
                        solver='trf', loss='linear', f_scale=1e-3,
                        compliance=False, prior_std=None, flat_prior=()) -> ConstantErrorFit:
    """
    Identify the constant Adjoint errors of ``arm`` from ``points`` (N, 3) in its frame.

    ``fixed`` names errors (:func:`error_names`) held at zero. ``noise_std`` (m per
    coordinate) sets the identifiability threshold; None estimates it (module docstring).
    ``prior_std`` None identifies the combinations above that threshold and holds the others
    at nominal. A number (m for the translations, rad for the rotations) is the standard
    deviation of a Gaussian prior on every error instead: the fit is the MAP estimate over
    all the combinations that positions can see, ``|r|^2 + (noise / prior_std)^2 |errors|^2``
    with ``noise`` the first estimate's, so that the weakly seen ones are shrunk toward
    nominal rather than cut (Tikhonov). The frames that ``flat_prior`` names ('base',
    'tool': those the rigid fit placed) move freely: the prior is on what the errors do
    beyond moving them (:func:`rigid_directions`).
    A robust ``loss`` (trust region only) down-weights residuals beyond ``f_scale`` (m).
    With ``compliance``, the joints' compliance under gravity (:mod:`compliance
    <calib_ros.kinematics.compliance>`) is identified with them: it is linear, so each pass
    projects it out of the residual and the Jacobian (variable projection) and solves it
    from the pass's end.
    """
    names = error_names(arm)
    unknown = sorted(set(fixed) - set(names))
    if unknown or solver not in SOLVERS or loss not in LOSSES:
        raise ConfigError(f'fixed must name errors of {arm.name} ({names[0]} ... '
                          f'{names[-1]}), solver one of {SOLVERS} and loss one of {LOSSES}; '
                          f'got unknown {unknown}, {solver!r}, {loss!r}')
    # MINPACK's LM has no bounds and no robust loss: with a robust loss, the trust region.
    solver = solver if loss == 'linear' else 'trf'
    points = np.asarray(points, dtype=float)
    free = np.array([name not in fixed for name in names])
    loads = JointCompliance(arm).loaded_by(joints) if compliance else None
    current, errors = arm, np.zeros(len(names))
    projection = _Projection(loads, current, joints)
    start_residual = projection.apply((arm.position(joints) - points).reshape(-1))
    rmse_start = _rms_distance(start_residual)
    estimated = noise_std is None
    noise = _linearized_noise(arm, joints, start_residual, free, projection) if estimated \
        else float(noise_std)
    prior_noise = noise
    prior = None if prior_std is None else _Prior(
        _Prior.weight_of(noise, prior_std), _beyond(rigid_directions(arm, flat_prior)))
    solution, solved, nfev = None, None, 0
    before = 0.5 * float(start_residual @ start_residual)
    for _ in range(MAX_PASSES):
        # Each pass linearizes at the arm the last one ended with: the combinations that
        # positions cannot see turn as the arm changes, and a basis fixed at the start would
        # leave second-order errors (micrometres per mrad squared) unreachable.
        jacobian = projection.apply(current.position_error_jacobian(joints)
                                    .reshape(-1, len(names)))
        subspace = identifiable_subspace(jacobian, names, noise, free, prior is not None)
        if prior is not None:
            prior = replace(prior, errors=errors)
        passed, z = _solve(current, joints, points, subspace.basis, np.zeros(subspace.rank),
                           solver, loss, f_scale, projection, prior)
        if passed is None:
            break
        step = subspace.basis @ z
        twists, g_st0 = current.with_errors(step)
        current, errors = replace(current, twists=twists, g_st0=g_st0), errors + step
        solution, solved = passed, subspace
        if estimated:
            # The noise from the calibrated residual, its degrees of freedom counted.
            noise = float(np.sqrt(np.sum(passed.fun[:points.size] ** 2) / max(
                points.size - subspace.rank - projection.rank, 1)))
        nfev += int(passed.nfev)
        if passed.cost >= (1.0 - PASS_GAIN) * before:
            break
        before = passed.cost
        projection = _Projection(loads, current, joints)
    # The last pass that moved gives the covariance, in its own combinations.
    solved = solved or subspace
    residual = (current.position(joints) - points).reshape(-1)
    if loads is not None:
        loads.coef_ = projection.coefficients(-residual)
        residual = (current.position(joints + loads.delta(joints)) - points).reshape(-1)
    std, correlation = _error_covariance(solution, solved.basis, residual,
                                         projection.rank)
    return ConstantErrorFit(current, errors, std, correlation, solved, noise, rmse_start,
                            _rms_distance(residual), nfev, 'no identifiable combination'
                            if solution is None else str(solution.message), loads,
                            prior_noise)


class _Projection:
    """
    The projection out of the compliance's column space at one arm (identity without).

    The compliance's design ``D = J_q diag(f)`` (:meth:`JointCompliance.design`) changes
    little with the constant errors, so each pass holds the one of the arm it starts from.
    """

    def __init__(self, loads, arm, joints):
        self.basis, self.rank = None, 0
        if loads is None or not loads.terms:
            return
        design = loads.design(joints, joint_jacobian(arm.position, joints))
        scale = np.linalg.norm(design, axis=0)
        scale[scale == 0] = 1.0
        left, values, right = np.linalg.svd(design / scale, full_matrices=False)
        keep = values > PROJECTION_TOLERANCE * values[0]
        self.basis, self.rank = left[:, keep], int(keep.sum())
        # The minimum-norm coefficients of a target, from the same decomposition.
        self._solver = (right[keep].T / values[keep]) / scale[:, None]

    def apply(self, array) -> np.ndarray:
        """Return ``array`` (rows: the 3N coordinates) less its part in the column space."""
        if self.basis is None:
            return array
        return array - self.basis @ (self.basis.T @ array)

    def coefficients(self, target) -> np.ndarray:
        """Return the compliances whose deflection best explains ``target`` (3N,)."""
        if self.basis is None:
            return np.zeros(0)
        return self._solver @ (self.basis.T @ target)


def _linearized_noise(arm, joints, residual, free, projection) -> float:
    """
    Return the noise per coordinate (m) left by the linearized fit of every free error.

    A first estimate for the threshold: the rigid fit's residual would hold all the
    geometric error too (100 mm on the roof bolter), and admit almost nothing.
    """
    jacobian = projection.apply(arm.position_error_jacobian(joints)
                                .reshape(len(residual), -1))[:, free]
    step, _, rank, _ = np.linalg.lstsq(jacobian, -residual, rcond=STRUCTURAL_TOLERANCE)
    left = residual + jacobian @ step
    return float(np.sqrt(np.sum(left ** 2) / max(len(residual) - rank - projection.rank, 1)))


def rigid_directions(arm: SerialArm, frames=('base', 'tool')) -> np.ndarray:
    """
    Return the Adjoint errors (6 (n + 1), k) that move ``frames`` of ``arm`` rigidly.

    A base motion ``exp(xi)`` is the same error ``xi`` on every twist and on the tool frame;
    a target offset ``t`` in the tool frame is the tool frame's error ``Ad(g_st0) (t, 0)``.
    """
    unknown = sorted(set(frames) - {'base', 'tool'})
    if unknown:
        raise ConfigError(f"flat_prior: expected 'base' and/or 'tool', got {unknown}")
    n = arm.n_joints
    columns = []
    if 'base' in frames:
        columns.append(np.tile(np.eye(6), (n + 1, 1)))
    if 'tool' in frames:
        tool = np.zeros((6 * (n + 1), 3))
        tool[6 * n:] = adjoint(arm.g_st0)[:, :3]
        columns.append(tool)
    return np.hstack(columns) if columns else np.zeros((6 * (n + 1), 0))


def _beyond(directions) -> np.ndarray:
    """Return the projector (p, p) onto what is orthogonal to ``directions`` (p, k)."""
    if directions.shape[1] == 0:
        return np.eye(directions.shape[0])
    basis, _ = np.linalg.qr(directions)
    return np.eye(directions.shape[0]) - basis @ basis.T


@dataclass(frozen=True)
class _Prior:
    """The Gaussian prior's rows: ``weight * beyond @ (errors + basis @ z)``."""

    weight: float               # the noise over the prior's standard deviation (m / m or rad)
    beyond: np.ndarray          # (p, p) projector: the part of the errors the prior is on
    errors: np.ndarray = None   # (p,) the errors of the passes before this one

    @staticmethod
    def weight_of(noise, prior_std) -> float:
        """Return the rows' weight: noise (m per coordinate, at least NOISE_FLOOR) / sigma."""
        return max(float(noise), NOISE_FLOOR) / float(prior_std)


def _solve(arm, joints, points, basis, z0, solver, loss, f_scale, projection,
           prior=None) -> tuple:
    """Run least_squares over the combinations ``basis`` from ``z0``: (solution, z)."""
    if basis.shape[1] == 0:
        return None, z0
    if prior is not None and loss == 'linear':
        # The prior bounds every combination, as the trust region's bounds would, and its
        # rows make the problem overdetermined: MINPACK's Levenberg-Marquardt, which needs
        # far fewer evaluations than the bounded trust region on a nearly flat one.
        solver = 'lm'
    elif points.size <= basis.shape[1] + projection.rank:
        # MINPACK needs more residuals than unknowns; the bounded trust region does not.
        solver = 'trf'

    def current(z):
        twists, g_st0 = arm.with_errors(basis @ z)
        return replace(arm, twists=twists, g_st0=g_st0)

    def residuals(z):
        fitted = projection.apply((current(z).position(joints) - points).reshape(-1))
        if prior is None:
            return fitted
        return np.concatenate([fitted, prior.weight * (prior.beyond @ (prior.errors
                                                                       + basis @ z))])

    def jacobian(z):
        # The error Jacobian at the current arm is for errors composed on top of it; the
        # left Jacobian of SE(3) maps a change of the errors themselves onto those.
        errors = (basis @ z).reshape(-1, 6)
        composed = np.zeros((basis.shape[0], basis.shape[0]))
        for index, eta in enumerate(errors):
            block = slice(6 * index, 6 * index + 6)
            composed[block, block] = _left_jacobian(eta)
        fitted = projection.apply(current(z).position_error_jacobian(joints)
                                  .reshape(-1, basis.shape[0]) @ composed @ basis)
        if prior is None:
            return fitted
        return np.vstack([fitted, prior.weight * (prior.beyond @ basis)])

    kwargs = {} if solver == 'lm' else {
        'bounds': (np.full(z0.size, -BOUND_SCALES), np.full(z0.size, BOUND_SCALES)),
        'loss': loss, 'f_scale': f_scale}
    solution = least_squares(residuals, np.clip(z0, -BOUND_SCALES, BOUND_SCALES),
                             jac=jacobian, method=solver,
                             max_nfev=MAX_EVALUATIONS * (z0.size + 1), **kwargs)
    return solution, solution.x


def _left_jacobian(eta) -> np.ndarray:
    """
    Return SE(3)'s left Jacobian at a twist ``eta`` (v, w), to third order in ``|eta|``.

    ``exp(eta + d) = exp(J d) exp(eta)`` to first order in ``d``; the errors here are a few
    mrad, so the series' next term is below 1e-10 of the first.
    """
    ad = np.zeros((6, 6))
    ad[:3, :3] = ad[3:, 3:] = hat(eta[3:])
    ad[:3, 3:] = hat(eta[:3])
    return np.eye(6) + ad / 2.0 + ad @ ad / 6.0


def _error_covariance(solution, basis, residual, projected_rank=0) -> tuple:
    """
    Return (sigma, correlation) of the errors from the fit's Jacobian in ``basis``.

    Its Jacobian has the compliance projected out, so the covariance is the errors' with
    the compliance's uncertainty carried in (variable projection's marginal one).
    """
    n_params = basis.shape[0]
    if solution is None:
        return np.zeros(n_params), np.eye(n_params)
    dof = max(residual.size - basis.shape[1] - projected_rank, 1)
    variance = float(np.sum(residual ** 2) / dof)
    covariance = basis @ (variance * np.linalg.pinv(solution.jac.T @ solution.jac)) @ basis.T
    std = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    scale = np.where(std > 0, std, 1.0)
    return std, covariance / np.outer(scale, scale)


def stored_array(value, shape) -> np.ndarray:
    """Return a model file's array as floats of ``shape``; ModelFileError unless finite."""
    array = np.asarray(value, dtype=float)
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise ModelFileError(f'expected finite values of shape {shape}, got shape {array.shape}')
    return array


def cv_by_stage(fit_stages, joints, measured, folds) -> list:
    """
    Return each stage's pose-disjoint CV RMS distance (m), bottom stage first.

    ``fit_stages(train_joints, train_measured)`` fits a method's stages on a fold's training
    poses and returns one predictor (joints -> points) per stage.
    """
    squared = None
    for train, test in folds:
        predictors = fit_stages(joints[train], measured[train])
        errors = [float(np.sum((predict(joints[test]) - measured[test]) ** 2))
                  for predict in predictors]
        squared = errors if squared is None else [a + b for a, b in zip(squared, errors)]
    n_tested = sum(len(test) for _, test in folds)
    return [float(np.sqrt(value / n_tested)) for value in squared]


def constant_stage_cv(arm, nominal, local, joints, measured, folds, estimate_base,
                      estimate_tool, compliance, prior_stds, **fit_settings) -> dict:
    """
    Choose the constant errors' prior and gate the stages by pose-disjoint CV.

    ``nominal`` and ``local`` are the rigid fit's on all of ``joints`` (:func:`placed`): the
    arm with the target offset, and the points in its base frame.

    The constant errors' stage is chosen by leave-one-pose-out CV (:func:`pose_loo_errors`,
    the problem linearized at each candidate's fit on all the poses: exact for a linear
    model, and leaving one pose out moves the fit little) among the rigid fit (``rigid``),
    the combinations above the noise alone (prior None) and each prior of ``prior_stds``
    (numbers; see :func:`fit_constant_errors`). A prior replaces the
    combinations alone only where it is better pose by pose (:func:`clearly_better`), since
    on a few dozen poses one ill-predicted pose moves a CV figure more than the prior's
    choice does; ``prior_cv`` holds each one's figure. ``kept`` says whether the chosen
    constant errors beat the rigid fit. With ``compliance``, the constant errors and the
    joint compliance identified together under that prior are compared with the constant
    errors alone on ``folds``, the same folds for both (``compliance`` and
    ``compliance_without``; ``compliance_kept``).
    """
    groups = group_poses(joints)
    free = np.array([name not in fit_settings.get('fixed', ()) for name in error_names(arm)])

    flat = placed_frames(estimate_base, estimate_tool)
    beyond = _beyond(rigid_directions(nominal, flat))[np.ix_(free, free)]

    def loo_of(fitted_arm, noise=None, prior_std=None):
        """Each pose's squared LOO error around ``fitted_arm``: rigid, None or a prior."""
        residual = (local - fitted_arm.position(joints)).reshape(-1)
        if noise is None:
            rigid = _rigid_jacobian(fitted_arm, joints, estimate_base, estimate_tool)
            return pose_loo_errors(rigid, np.zeros((rigid.shape[1],) * 2), residual, groups)
        errors = fitted_arm.position_error_jacobian(joints).reshape(residual.size, -1)[:, free]
        if prior_std is None:
            rigid = _rigid_jacobian(fitted_arm, joints, estimate_base, estimate_tool)
            errors = np.hstack([rigid, errors @ identifiable_subspace(
                errors, [''] * errors.shape[1], noise).basis])
            return pose_loo_errors(errors, np.zeros((errors.shape[1],) * 2), residual, groups)
        return pose_loo_errors(errors, _Prior.weight_of(noise, prior_std) ** 2 * beyond,
                               residual, groups)

    fits = {std: constant_fit(nominal, joints, local, fit_settings, prior_std=std,
                              flat_prior=flat) for std in (None, *prior_stds)}
    loo = {'rigid': loo_of(nominal)}
    for std, fit in fits.items():
        loo[std] = loo_of(fit.arm, fits[None].prior_noise, std)

    def rms(squared):
        return float(np.sqrt(np.sum(squared) / len(joints)))

    chosen = None
    for std in prior_stds:
        if clearly_better(loo[std], loo[None]) and rms(loo[std]) < rms(loo[chosen]):
            chosen = std
    gate = {'rigid': rms(loo['rigid']), 'constant_errors': rms(loo[chosen]),
            'prior_std': chosen, 'kept': rms(loo[chosen]) < rms(loo['rigid']),
            'prior_cv': [{'prior_std': std, 'cv_rmse': rms(loo[std])}
                         for std in (None, *prior_stds)],
            'compliance': None, 'compliance_kept': False}
    if compliance:
        def fit_stages(train_joints, train_measured):
            base, _, _, nominal, local = placed(arm, train_joints, train_measured,
                                                estimate_base, estimate_tool)
            fit = constant_fit(nominal, train_joints, local, fit_settings, prior_std=chosen,
                               flat_prior=flat)
            loaded = constant_fit(nominal, train_joints, local, fit_settings, compliance=True,
                                  prior_std=chosen, flat_prior=flat)
            return [lambda q: base.apply(fit.arm.position(q)),
                    lambda q: base.apply(loaded.arm.position(q + loaded.compliance.delta(q)))]

        without, loaded_cv = cv_by_stage(fit_stages, joints, measured, folds)
        gate.update(compliance=loaded_cv, compliance_without=without,
                    compliance_kept=gate['kept'] and loaded_cv < without)
    return gate


def _rigid_jacobian(nominal, joints, estimate_base, estimate_tool) -> np.ndarray:
    """Return the rigid fit's position Jacobian (3N, k): base translation, rotation, tool."""
    poses = nominal.transform(joints)
    points = poses[:, :3, 3]
    blocks = []
    if estimate_base:
        blocks += [np.broadcast_to(np.eye(3), (len(joints), 3, 3)),
                   -np.stack([hat(point) for point in points])]
    if estimate_tool:
        blocks.append(poses[:, :3, :3])
    if not blocks:
        return np.zeros((3 * len(joints), 0))
    return np.concatenate(blocks, axis=2).reshape(3 * len(joints), -1)


def pose_loo_errors(columns, penalty, residual, groups) -> np.ndarray:
    """
    Return each pose's squared leave-one-pose-out error (n_poses,) of a linear fit.

    The fit is ``residual (3N,) ~ columns (3N, k) @ x`` with the Tikhonov penalty
    ``x^T penalty x`` (penalty (k, k), positive semi-definite: zeros leave a column free), and
    ``residual`` is what that fit leaves; ``groups`` (N,) labels the samples' poses. For a
    linear model the error at a pose left out is exact from the fit on all of them:
    ``(I - H_pp)^-1 r_p`` with r that residual and H the hat matrix, whose blocks at the pose
    alone are formed. A pose that alone decides a combination (H_pp's eigenvalue 1) cannot
    be predicted without it: its error is the residual's norm over what is left, at least.
    """
    gram = columns.T @ columns + penalty
    inverse = np.linalg.pinv(gram, rcond=STRUCTURAL_TOLERANCE, hermitian=True)
    coordinates = np.repeat(groups, 3)
    squared = []
    for pose in np.unique(groups):
        rows = np.flatnonzero(coordinates == pose)
        block = columns[rows]
        leverage = np.eye(rows.size) - block @ inverse @ block.T
        squared.append(float(np.sum(np.linalg.lstsq(leverage, residual[rows],
                                                    rcond=1e-9)[0] ** 2)))
    return np.array(squared)


def constant_fit(nominal, joints, local, fit_settings, compliance=False,
                 prior_std=None, flat_prior=()) -> ConstantErrorFit:
    """Return :func:`fit_constant_errors`, memoized: lm and Method B share these fits."""
    return memoized(lambda: fit_constant_errors(nominal, joints, local, compliance=compliance,
                                                prior_std=prior_std, flat_prior=flat_prior,
                                                **fit_settings),
                    'constant', nominal.twists, nominal.g_st0, joints, local,
                    (sorted(fit_settings.items()), compliance, prior_std, flat_prior))


#: The priors that the constant errors' stage CV chooses among (:func:`fit_constant_errors`):
#: None identifies the combinations above the noise alone; a number is a Gaussian prior's
#: standard deviation (m and rad) on every error, from what a machined and assembled arm may
#: be off by (a few mm and mrad) down to what a well-calibrated one is (0.1 mm and mrad).
PRIOR_STDS = (None, 1e-2, 3e-3, 1e-3, 3e-4, 1e-4)
#: Folds of the stage gates that refit on each fold: the compliance's here, and those of
#: ELGA and the roof bolter's least squares (fewer where there are fewer poses).
STAGE_FOLDS = 3
#: How many results :func:`memoized` keeps (auto asks for each one many times).
STAGE_CACHE_SIZE = 128
_stage_cache = OrderedDict()


@dataclass
class Stages:
    """The rigid fit and the constant errors of one training set, and the gate between."""

    base: RigidTransform
    tool: np.ndarray
    base_tool_rms: float
    nominal: SerialArm          # the arm with the target offset: the rigid fit's
    constant: ConstantErrorFit
    stage_cv: dict              # :func:`constant_stage_cv`
    loaded: ConstantErrorFit = None  # the constant errors with the joint compliance

    @property
    def identified(self) -> SerialArm:
        """Return the arm the gate lets through: the constant errors' or the rigid fit's."""
        return self.constant.arm if self.stage_cv['kept'] else self.nominal


def fitted_stages(arm, joints, measured, estimate_base, estimate_tool, seed,
                  compliance=False, prior_stds=None, **fit_settings) -> Stages:
    """
    Fit the rigid stage and the constant errors on all of ``joints``, and gate them by CV.

    With ``compliance``, the constant errors with the joint compliance too. ``prior_stds``:
    the priors the gate chooses from besides none (default :data:`PRIOR_STDS`; a None in it
    is that none). Memoized on the
    arrays and settings: ``auto`` fits the same stages for each of its least-squares and
    Adjoint candidates on a fold, and they are the same fits.
    """
    joints = np.ascontiguousarray(joints, dtype=float)
    measured = np.ascontiguousarray(measured, dtype=float)
    # The defaults spelled out, so that a call that names them hits the same fit.
    fit_settings = {'noise_std': None, 'fixed': (), 'solver': 'trf', 'loss': 'linear',
                    **fit_settings}
    fit_settings['fixed'] = tuple(fit_settings['fixed'])
    prior_stds = tuple(std for std in (PRIOR_STDS if prior_stds is None else prior_stds)
                       if std is not None)
    return memoized(
        lambda: _fit_stages(arm, joints, measured, estimate_base, estimate_tool, seed,
                            compliance, prior_stds, fit_settings),
        'stages', arm.twists, arm.g_st0, joints, measured,
        (estimate_base, estimate_tool, seed, compliance, prior_stds,
         sorted(fit_settings.items())))


def memoized(compute, *key):
    """
    Return ``compute()``, remembered by ``key`` (arrays and plain values).

    For the fits that ``auto`` asks for again and again: its candidates share stages, so
    on a fold they fit the same arrays with the same settings. The results are not copied:
    callers must not change them.
    """
    digest = hashlib.blake2b(digest_size=16)
    for part in key:
        digest.update(np.ascontiguousarray(part).tobytes() if isinstance(part, np.ndarray)
                      else repr(part).encode())
    digest = digest.digest()
    if digest in _stage_cache:
        _stage_cache.move_to_end(digest)
        return _stage_cache[digest]
    value = compute()
    _stage_cache[digest] = value
    while len(_stage_cache) > STAGE_CACHE_SIZE:
        _stage_cache.popitem(last=False)
    return value


def _fit_stages(arm, joints, measured, estimate_base, estimate_tool, seed, compliance,
                prior_stds, fit_settings):
    base, tool, rms, nominal, local = placed(arm, joints, measured, estimate_base,
                                             estimate_tool)
    folds = pose_folds(joints, STAGE_FOLDS, seed, fewer=True)
    if not folds:
        raise CalibrationError('the stage gate needs samples at 2 or more poses')
    stage_cv = constant_stage_cv(arm, nominal, local, joints, measured, folds, estimate_base,
                                 estimate_tool, compliance, prior_stds, **fit_settings)
    prior = {'prior_std': stage_cv['prior_std'],
             'flat_prior': placed_frames(estimate_base, estimate_tool)}
    constant = constant_fit(nominal, joints, local, fit_settings, **prior)
    loaded = None
    if compliance:
        loaded = constant_fit(nominal, joints, local, fit_settings, True, **prior)
        # The compliance is solved from a projection, linear in it: a deflection too large
        # for that (the poses cannot tell it from the errors) trains worse than none.
        stage_cv = {**stage_cv, 'compliance_kept': stage_cv['compliance_kept']
                    and loaded.rmse <= constant.rmse}
    return Stages(base, tool, rms, nominal, constant, stage_cv, loaded)


def placed(arm, joints, measured, estimate_base, estimate_tool) -> tuple:
    """
    Return the rigid fit of ``measured``: (base, tool, rms, nominal, local).

    As :func:`fit_base_and_tool`, with ``nominal`` the arm with the target offset and
    ``local`` the points in its base frame: where the constant errors are fitted.
    """
    base, tool, rms = fit_base_and_tool(arm, joints, measured, estimate_base, estimate_tool)
    return base, tool, rms, with_tool_offset(arm, tool), base.inverse().apply(measured)


def placed_frames(estimate_base, estimate_tool) -> tuple:
    """Return the frames that the rigid fit places ('base', 'tool'): free of the prior."""
    return tuple(frame for frame, placed in (('base', estimate_base), ('tool', estimate_tool))
                 if placed)


#: A joint the training poses move over less than this share of its limits: beyond its
#: trained range the constant errors fade to the rigid fit (on the IRB120 they did harm where
#: a joint was trained over a few per cent of its range, and good from a tenth of it:
#: bench/README.md, Figures behind design choices).
TRUSTED_COVERAGE = 0.075


@dataclass
class JointRange:
    """The trained range of the joints whose coverage is too narrow to extrapolate from."""

    low: np.ndarray     # (n,) rad or m
    high: np.ndarray    # (n,)
    narrow: np.ndarray  # (n,) bool: the joints whose range fades the correction

    def weight(self, joints) -> np.ndarray:
        """Weigh the constant errors (N,): 1 unless a narrow joint is beyond its range."""
        if not self.narrow.any():
            return np.ones(len(joints))
        return range_weight(joints[:, self.narrow], self.low[self.narrow],
                            self.high[self.narrow])

    def to_dict(self) -> dict:
        """Return JSON types."""
        return {'low': self.low.tolist(), 'high': self.high.tolist(),
                'narrow': self.narrow.tolist()}

    @classmethod
    def from_dict(cls, state, n_joints) -> 'JointRange':
        """Read :meth:`to_dict` output."""
        narrow = np.asarray(state['narrow'], dtype=bool)
        if narrow.shape != (n_joints,):
            raise ModelFileError(f'joint_range.narrow: expected {n_joints} flags')
        return cls(stored_array(state['low'], (n_joints,)),
                   stored_array(state['high'], (n_joints,)), narrow)


def narrow_joint_range(arm, joints) -> JointRange:
    """Return the training range of ``joints`` and which joints it covers too narrowly."""
    low, high = joints.min(axis=0), joints.max(axis=0)
    limits = arm.joint_limits[:, 1] - arm.joint_limits[:, 0]
    return JointRange(low, high, (high - low) < TRUSTED_COVERAGE * limits)


def faded_position(nominal, identified, joints, joint_range, compliance=None) -> np.ndarray:
    """
    Return ``identified``'s positions, faded to ``nominal``'s beyond a narrow range.

    With a :class:`JointCompliance`, the identified arm's at the deflected joints.
    """
    weight = joint_range.weight(joints)
    position = identified.position(joints if compliance is None else
                                   joints + compliance.delta(joints))
    if np.all(weight == 1.0):
        return position
    start = nominal.position(joints)
    return start + weight[:, None] * (position - start)


def _arm_state(arm) -> dict:
    return {'twists': arm.twists.tolist(), 'g_st0': arm.g_st0.tolist()}


def _base_state(base, tool, rms) -> dict:
    return {'base': {'rotation': base.rotation.tolist(), 'translation': base.translation.tolist(),
                     'base_tool_rms': rms}, 'tool': tool.tolist()}


def read_base_state(model, state):
    """Set ``base_``, ``tool_``, ``base_tool_rms_`` and ``nominal_arm_`` of a stored model."""
    model.base_ = RigidTransform(stored_array(state['base']['rotation'], (3, 3)),
                                 stored_array(state['base']['translation'], (3,)))
    model.base_tool_rms_ = float(state['base']['base_tool_rms'])
    model.tool_ = stored_array(state['tool'], (3,))
    model.nominal_arm_ = with_tool_offset(model.arm, model.tool_)


def check_nominal(arm, state) -> None:
    """Raise ModelFileError unless a stored nominal arm is ``arm``'s (twists and g_st0)."""
    n = arm.n_joints
    if not (np.allclose(stored_array(state['twists'], (n, 6)), arm.twists, atol=1e-9) and
            np.allclose(stored_array(state['g_st0'], (4, 4)), arm.g_st0, atol=1e-9)):
        raise ModelFileError(f'the model was fitted to another nominal {arm.name!r} '
                             '(twists or g_st0 differ from the robot description)')


def stored_arm(arm, state) -> SerialArm:
    """Return ``arm`` with the twists and g_st0 of a model file's identified arm."""
    return replace(arm, twists=stored_array(state['twists'], (arm.n_joints, 6)),
                   g_st0=stored_array(state['g_st0'], (4, 4)))


class RigidCalibration:
    """
    Method ``rigid``: the nominal arm, placed by the base and the target offset only.

    The bottom stage every other method must beat: with ``estimate_base`` and
    ``estimate_tool`` it is the rigid base-and-target fit; without them it is the nominal
    model itself (the points are already in the base frame).
    """

    method = 'rigid'

    def __init__(self, arm, estimate_base=False, estimate_tool=False, seed=None):
        self.arm = arm
        self.estimate_base = bool(estimate_base)
        self.estimate_tool = bool(estimate_tool)
        self.seed = seed

    @property
    def kinematics(self):
        """Return the robot (its POE form for the roof bolter's description)."""
        return self.arm

    def settings(self) -> dict:
        """Return the constructor arguments (but the arm) as JSON types."""
        return {'estimate_base': self.estimate_base, 'estimate_tool': self.estimate_tool}

    def fit(self, joints, measured) -> 'RigidCalibration':
        """Fit the base and the target offset (as set); return ``self``."""
        joints = check_joints(joints, self.arm.n_joints)
        measured = np.asarray(measured, dtype=float)
        if (self.estimate_base or self.estimate_tool) and len(joints) < 3:
            raise CalibrationError(f'rigid needs at least 3 samples, got {len(joints)}')
        self.base_, self.tool_, self.base_tool_rms_ = fit_base_and_tool(
            self.arm, joints, measured, self.estimate_base, self.estimate_tool)
        self.nominal_arm_ = with_tool_offset(self.arm, self.tool_)
        return self

    def _check_fitted(self):
        if not hasattr(self, 'base_'):
            raise CalibrationError('rigid: not fitted; call fit() first')

    def predict(self, joints) -> np.ndarray:
        """Return the placed nominal arm's points (N, 3) in the measurement frame."""
        self._check_fitted()
        joints = check_joints(joints, self.arm.n_joints)
        return self.base_.apply(self.nominal_arm_.position(joints))

    predict_nominal = predict
    predict_geometric = predict

    def to_dict(self) -> dict:
        """Return the fitted method as JSON types."""
        self._check_fitted()
        return {'settings': self.settings(), 'nominal_arm': _arm_state(self.arm),
                **_base_state(self.base_, self.tool_, self.base_tool_rms_)}

    @classmethod
    def from_dict(cls, state, method, kinematics) -> 'RigidCalibration':
        """Rebuild a fitted method from :meth:`to_dict` output; raise ModelFileError if bad."""
        try:
            model = cls(kinematics, **state['settings'])
            check_nominal(kinematics, state['nominal_arm'])
            read_base_state(model, state)
        except ModelFileError:
            raise
        except (KeyError, TypeError, ValueError) as err:
            raise ModelFileError(f'{method} model: malformed ({err!r})') from err
        return model


class SerialLMCalibration(ResidualStage):
    """
    Methods ``lm`` and ``lm-relm`` for any serial arm: least squares on constant errors.

    Stages, each kept only if its pose-disjoint CV beats the one below: the rigid fit (base
    and target, as set), the constant Adjoint errors in their identifiable combinations
    (module docstring), the joint compliance under gravity
    (:mod:`calib_ros.kinematics.compliance`), and with ``residual`` a RELM on what is left.

    Parameters
    ----------
    arm : SerialArm
    residual : bool
        Consider the RELM residual stage (method ``lm-relm``).
    estimate_base, estimate_tool : bool
        The points are in the tracker's frame / the target's offset on the flange is unknown.
    fixed : sequence of str
        Errors (:func:`error_names`) held at nominal, as a mask.
    compliance : bool
        Consider the joint compliance stage.
    noise_std : float or None
        The measurements' noise per coordinate (m); None estimates it.
    solver, loss
        ``least_squares`` settings: 'trf' (bounded, robust losses) or 'lm'.
    cv_folds : int
        Folds of the stage gates and of the residual stage's choice.
    seed : int or None

    """

    def __init__(self, arm, residual=False, estimate_base=False, estimate_tool=False,
                 fixed=(), compliance=True, noise_std=None, solver='trf', loss='linear',
                 cv_folds=5, seed=None):
        self.arm = arm
        self.residual = bool(residual)
        self.estimate_base = bool(estimate_base)
        self.estimate_tool = bool(estimate_tool)
        self.fixed = tuple(fixed)
        self.compliance = bool(compliance)
        self.noise_std = None if noise_std is None else float(noise_std)
        self.solver = solver
        self.loss = loss
        self.cv_folds = int(cv_folds)
        self.seed = seed
        unknown = sorted(set(self.fixed) - set(error_names(arm)))
        if unknown or solver not in SOLVERS or loss not in LOSSES or self.cv_folds < 2:
            raise ConfigError(f'fixed must name errors of {arm.name} (e.g. '
                              f'{error_names(arm)[0]}), solver one of {SOLVERS}, loss one of '
                              f'{LOSSES} and cv_folds >= 2; got unknown {unknown}, '
                              f'{solver!r}, {loss!r}, {self.cv_folds}')

    @property
    def method(self) -> str:
        """Return the method's name."""
        return 'lm-relm' if self.residual else 'lm'

    @property
    def kinematics(self) -> SerialArm:
        """Return the nominal arm."""
        return self.arm

    def settings(self) -> dict:
        """Return the constructor arguments (but the arm) as JSON types."""
        return {'residual': self.residual, 'estimate_base': self.estimate_base,
                'estimate_tool': self.estimate_tool, 'fixed': list(self.fixed),
                'compliance': self.compliance, 'noise_std': self.noise_std,
                'solver': self.solver, 'loss': self.loss, 'cv_folds': self.cv_folds}

    def _fit_settings(self) -> dict:
        return {'noise_std': self.noise_std, 'fixed': self.fixed, 'solver': self.solver,
                'loss': self.loss}

    def fit(self, joints, measured) -> 'SerialLMCalibration':
        """Fit the stages of the class docstring; return ``self``."""
        joints = check_joints(joints, self.arm.n_joints)
        measured = np.asarray(measured, dtype=float)
        if measured.shape != (len(joints), 3):
            raise ShapeError(f'measured: expected ({len(joints)}, 3), got {measured.shape}')
        # The stage gate's leave-one-pose-out CV needs two poses; a residual stage that its
        # folds are too few for is not a candidate (ResidualStage), not an error.
        if len(joints) < 3:
            raise CalibrationError(f'{self.method} needs at least 3 samples, got {len(joints)}')
        if self.seed is None:
            self.seed = int(np.random.SeedSequence().generate_state(1)[0])
        stages = fitted_stages(self.arm, joints, measured, self.estimate_base,
                               self.estimate_tool, self.seed, self.compliance,
                               **self._fit_settings())
        self.base_, self.tool_, self.base_tool_rms_ = stages.base, stages.tool, \
            stages.base_tool_rms
        self.nominal_arm_, self.identified_arm_ = stages.nominal, stages.identified
        self.constant_fit_, self.stage_cv_ = stages.constant, stages.stage_cv
        self.compliance_ = None
        if self.compliance and self.stage_cv_['compliance_kept']:
            self.constant_fit_ = stages.loaded
            self.identified_arm_, self.compliance_ = stages.loaded.arm, stages.loaded.compliance
        self.joint_range_ = narrow_joint_range(self.arm, joints)
        geometric = self.predict_geometric(joints)
        self.outliers_ = flag_outliers(measured - geometric)
        self.relm_, self.residual_cv_ = None, []
        if self.residual:
            self._choose_residual(joints, geometric, measured - geometric)
        return self

    def _check_fitted(self):
        if not hasattr(self, 'identified_arm_'):
            raise CalibrationError(f'{self.method}: not fitted; call fit() first')

    def predict_nominal(self, joints) -> np.ndarray:
        """Return the rigid fit's points (N, 3) in the measurement frame."""
        self._check_fitted()
        return self.base_.apply(self.nominal_arm_.position(check_joints(joints,
                                                                        self.arm.n_joints)))

    def predict_geometric(self, joints) -> np.ndarray:
        """
        Return the identified arm's points (N, 3) in the measurement frame.

        They are deflected by the joint compliance where that stage was kept. Beyond the
        trained range of a joint the training poses barely moved (:data:`TRUSTED_COVERAGE`),
        the correction fades to the rigid fit's: such a joint leaves combinations that no CV
        can check and that extrapolate badly.
        """
        self._check_fitted()
        joints = check_joints(joints, self.arm.n_joints)
        return self.base_.apply(faded_position(self.nominal_arm_, self.identified_arm_, joints,
                                               self.joint_range_, self.compliance_))

    def predict(self, joints) -> np.ndarray:
        """Return the calibrated points (N, 3): identified arm plus faded residual."""
        joints = check_joints(joints, self.arm.n_joints)
        return self._with_residual(joints)

    def position_covariance(self, joints) -> np.ndarray:
        """
        Return the predicted covariance (N, 3, 3) m^2 of the calibrated points.

        The identified errors' covariance carried through the Jacobian (none where the stage
        gate left the constant errors out), plus what no parameter explains, split evenly
        over the axes: the residual stage's CV RMSE, else the stage's.
        """
        joints = check_joints(joints, self.arm.n_joints)
        fit = self.constant_fit_
        if self.stage_cv_['kept']:
            rotation = self.base_.rotation
            return self._with_unexplained(
                rotation @ fit.position_covariance(joints) @ rotation.T, joints, fit.rmse)
        return self._with_unexplained(np.zeros((len(joints), 3, 3)), joints,
                                      self.stage_cv_['rigid'])

    def to_dict(self) -> dict:
        """Return the fitted method as JSON types."""
        self._check_fitted()
        fit = self.constant_fit_
        names = error_names(self.arm)
        return {
            'settings': self.settings(), 'seed': self.seed,
            'nominal_arm': _arm_state(self.arm),
            **_base_state(self.base_, self.tool_, self.base_tool_rms_),
            'identified_arm': _arm_state(self.identified_arm_),
            'parameters': {'names': list(names), 'design': [0.0] * len(names),
                           'identified': fit.errors.tolist(),
                           'fitted': [name for name in names if name not in self.fixed],
                           'std': fit.std[[name not in self.fixed for name in names]].tolist(),
                           'correlation': fit.correlation.tolist()},
            'identifiability': fit.subspace.identifiability.to_dict(),
            'lm': {'rmse': fit.rmse, 'rmse_start': fit.rmse_start, 'noise_std': fit.noise_std,
                   'nfev': fit.nfev, 'message': fit.message, 'method': self.solver},
            'stage_cv': self.stage_cv_,
            'compliance': None if self.compliance_ is None else self.compliance_.to_dict(),
            'joint_range': self.joint_range_.to_dict(),
            'outliers': {'rows': self.outliers_.tolist()},
            **self._residual_state(),
        }

    @classmethod
    def from_dict(cls, state, method, kinematics) -> 'SerialLMCalibration':
        """Rebuild a fitted method from :meth:`to_dict` output; raise ModelFileError if bad."""
        try:
            model = cls(kinematics, seed=state['seed'], **state['settings'])
            if model.method != method:
                raise ModelFileError(f'settings give {model.method!r}, not {method!r}')
            check_nominal(kinematics, state['nominal_arm'])
            read_base_state(model, state)
            model.identified_arm_ = stored_arm(kinematics, state['identified_arm'])
            names = error_names(kinematics)
            parameters = state['parameters']
            free = np.array([name not in model.fixed for name in names])
            std = np.zeros(len(names))
            std[free] = stored_array(parameters['std'], (int(free.sum()),))
            identifiability = Identifiability.from_dict(state['identifiability'])
            lm = state['lm']
            model.constant_fit_ = ConstantErrorFit(
                model.identified_arm_, stored_array(parameters['identified'], (len(names),)),
                std, stored_array(parameters['correlation'], (len(names), len(names))),
                Subspace(np.zeros((len(names), 0)), np.zeros(0), identifiability),
                float(lm['noise_std']), float(lm['rmse_start']), float(lm['rmse']),
                int(lm['nfev']), str(lm['message']))
            gate = state['stage_cv']
            model.stage_cv_ = {'rigid': float(gate['rigid']),
                               'constant_errors': float(gate['constant_errors']),
                               'kept': bool(gate['kept']),
                               'prior_std': gate['prior_std'],
                               'prior_cv': gate['prior_cv'],
                               'compliance': gate['compliance'],
                               'compliance_kept': bool(gate['compliance_kept'])}
            if gate['compliance'] is not None:
                model.stage_cv_['compliance_without'] = float(gate['compliance_without'])
            compliance = state['compliance']
            model.compliance_ = None if compliance is None else \
                JointCompliance.from_dict(model.nominal_arm_, compliance)
            model.outliers_ = np.asarray(state['outliers']['rows'], dtype=int)
            model.joint_range_ = JointRange.from_dict(state['joint_range'], kinematics.n_joints)
            model._read_residual_state(state)
        except ModelFileError:
            raise
        except (KeyError, TypeError, ValueError, ConfigError) as err:
            raise ModelFileError(f'{method} model: malformed ({err!r})') from err
        return model
