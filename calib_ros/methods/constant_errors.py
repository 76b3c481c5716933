# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The constant Adjoint errors of a serial arm, identified by least squares.

The rigid fit (:func:`~calib_ros.methods.rigid.fit_base_and_tool`) places the nominal arm in
the measurements' frame and finds the target's offset on the flange; nothing of the arm
changes. The least-squares calibration (:func:`fit_constant_errors`) then identifies
constant Adjoint errors ``eta`` of the registered arm, six per joint and six for the tool
frame: ``xi_i' = Ad(exp(eta_i)) xi_i`` and ``g_st0' = exp(eta_st) g_st0``. They are a
complete and redundant description of the geometry: joint offsets, the link parameters of
any convention (DH, modified DH, URDF joint origins) and base corrections are all
combinations of them. An Adjoint keeps a twist's length, so each prismatic joint has one
error more, its reading's scale (a linear sensor's gain: ``xi_i' = (1 + s_i) xi_i``,
:meth:`~calib_ros.kinematics.poe.SerialArm.with_geometry`). So the arm's convention does not
matter, and what the poses can identify is decided on the combinations:

* **Identifiable subspace** (:mod:`calib_ros.methods.identifiability`). The position
  Jacobian's columns are scaled by the size an error may have (``PRIOR_SCALE``), and its SVD
  gives orthogonal combinations. One is identified when its estimate's standard deviation,
  ``noise / s_k``, is below ``1 / NOISE_MARGIN`` of that size; the others stay at nominal
  and are named. ``noise`` is the measurements' per-coordinate noise: given, or estimated
  from a residual, first the linearized fit's of every error, then each pass's.
* **Base parameters.** Or every error the poses can tell from the others at all, chosen by
  QR with column pivoting and fitted unregularized: the full identifiable geometry.
* **Prior.** Or every combination positions can see is fitted under a Gaussian prior on
  the errors (MAP, Tikhonov), the base and the target free of it; the stage gate
  (:func:`~calib_ros.methods.stage_cv.constant_stage_cv`) chooses among the three, the
  prior's scale and the rigid fit, by leave-one-pose-out CV and beyond the trained ranges.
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

from dataclasses import dataclass, replace

from calib_ros.errors import ConfigError
from calib_ros.kinematics.compliance import JointCompliance
from calib_ros.kinematics.poe import hat, SerialArm
from calib_ros.methods.identifiability import (
    base_parameters, error_names, identifiable_subspace, orthogonal_projector, rigid_directions,
    STRUCTURAL_TOLERANCE)
from calib_ros.methods.joint_space import joint_jacobian
from calib_ros.methods.lm import LOSSES
import numpy as np
from scipy.optimize import least_squares, OptimizeResult


#: At most this many linearizations (passes of least squares), and the least relative
#: fall of the cost for which one more is made.
MAX_PASSES = 4
PASS_GAIN = 1e-3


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
#: converges in a fraction of that (bench/README.md, Figures behind design choices), and one
#: that crawls along a nearly flat valley (a few poses, many combinations) gains nothing
#: measurable from the rest. Each step lowers the cost, so the training error never rises
#: for stopping early.
MAX_EVALUATIONS = 1


class ConstantErrorFit(OptimizeResult):
    """
    The result of :func:`fit_constant_errors`: scipy's OptimizeResult, as every solver's here.

    Its fields: ``arm`` (the identified arm), ``x`` (6 (n + 1),) the passes' Adjoint errors,
    summed (first order), ``std`` their sigma (0 where held at nominal) and ``correlation``;
    ``subspace`` (the identifiable combinations), ``noise_std`` (m per coordinate, the
    threshold's noise), ``rmse_start`` and ``rmse`` (m, the RMS distance of the start arm and
    of the identified one), ``nfev``, ``success``, ``message``; ``compliance`` (identified with
    the errors, if asked for) and ``prior_noise`` (m per coordinate: the first noise
    estimate, the prior's), None where not.
    """

    def position_covariance(self, joints) -> np.ndarray:
        """Return the identified arm's position covariance (N, 3, 3) m^2 from the errors'."""
        jacobian = self.arm.geometry_jacobian(joints)
        covariance = self.correlation * np.outer(self.std, self.std)
        return jacobian @ covariance @ np.swapaxes(jacobian, 1, 2)


def _rms_distance(residual) -> float:
    return float(np.sqrt(np.sum(residual ** 2) / (residual.size / 3)))


def fit_constant_errors(arm: SerialArm, joints, points, noise_std=None, fixed=(),
                        solver='trf', loss='linear', f_scale=1e-3,
                        compliance=False, prior_std=None, flat_prior=(),
                        full=False) -> ConstantErrorFit:
    """
    Identify the constant Adjoint errors of ``arm`` from ``points`` (N, 3) in its frame.

    ``fixed`` names errors (:func:`error_names`) held at zero. ``noise_std`` (m per
    coordinate) sets the identifiability threshold; None estimates it (module docstring).
    ``prior_std`` None identifies the combinations above that threshold and holds the others
    at nominal; with ``full`` (and no prior), the threshold is the structural one instead: the
    base parameters (:func:`base_parameters`) are fitted, unregularized. A number (m for the
    translations, rad for the rotations) is the standard deviation of a Gaussian prior on
    every error instead: the fit is the MAP estimate over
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
    prior = None if prior_std is None else Prior(
        Prior.weight_of(noise, prior_std), orthogonal_projector(rigid_directions(arm, flat_prior)))
    solution, solved, nfev = None, None, 0
    before = 0.5 * float(start_residual @ start_residual)
    for _ in range(MAX_PASSES):
        # Each pass linearizes at the arm the last one ended with: the combinations that
        # positions cannot see turn as the arm changes, and a basis fixed at the start would
        # leave second-order errors (micrometres per mrad squared) unreachable.
        jacobian = projection.apply(current.geometry_jacobian(joints).reshape(-1, len(names)))
        subspace = base_parameters(jacobian, names, free) if full and prior is None else \
            identifiable_subspace(jacobian, names, noise, free, prior is not None)
        if prior is not None:
            prior = replace(prior, errors=errors)
        passed, z = _solve(current, joints, points, subspace.basis, np.zeros(subspace.rank),
                           solver, loss, f_scale, projection, prior)
        if passed is None:
            break
        step = subspace.basis @ z
        current, errors = current.with_geometry(step), errors + step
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
    return ConstantErrorFit(arm=current, x=errors, std=std, correlation=correlation,
                            subspace=solved, noise_std=noise, rmse_start=rmse_start,
                            rmse=_rms_distance(residual), nfev=nfev,
                            success=solution is not None and bool(solution.success),
                            message='no identifiable combination' if solution is None
                            else str(solution.message), compliance=loads,
                            prior_noise=prior_noise)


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
    jacobian = projection.apply(arm.geometry_jacobian(joints)
                                .reshape(len(residual), -1))[:, free]
    step, _, rank, _ = np.linalg.lstsq(jacobian, -residual, rcond=STRUCTURAL_TOLERANCE)
    left = residual + jacobian @ step
    return float(np.sqrt(np.sum(left ** 2) / max(len(residual) - rank - projection.rank, 1)))


@dataclass(frozen=True)
class Prior:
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

    last = {}
    n_adjoint = 6 * (arm.n_joints + 1)

    def current(z):
        # The solvers ask for the Jacobian where they last asked for the residuals: the arm
        # there, and the twist terms it keeps, are made once.
        key = z.tobytes()
        if last.get('z') != key:
            last.update(z=key, arm=arm.with_geometry(basis @ z))
        return last['arm']

    def residuals(z):
        fitted = projection.apply((current(z).position(joints) - points).reshape(-1))
        if prior is None:
            return fitted
        return np.concatenate([fitted, prior.weight * (prior.beyond @ (prior.errors
                                                                       + basis @ z))])

    def jacobian(z):
        # The error Jacobian at the current arm is for errors composed on top of it; the
        # left Jacobian of SE(3) maps a change of the errors themselves onto those, and a
        # scale's column is per unit of the twist it started from, (1 + s) shorter.
        step = basis @ z
        left = _left_jacobians(step[:n_adjoint].reshape(-1, 6))      # (n + 1, 6, 6)
        geometry = current(z).geometry_jacobian(joints).reshape(-1, basis.shape[0])
        composed = np.hstack([
            np.einsum('mbi,bij->mbj', geometry[:, :n_adjoint].reshape(-1, len(left), 6),
                      left).reshape(-1, n_adjoint),
            geometry[:, n_adjoint:] / (1.0 + step[n_adjoint:])])
        fitted = projection.apply(composed @ basis)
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


def _left_jacobians(eta) -> np.ndarray:
    """
    Return SE(3)'s left Jacobians (k, 6, 6) at twists ``eta`` (k, 6) as (v, w), to third order.

    ``exp(eta + d) = exp(J d) exp(eta)`` to first order in ``d``; the errors here are a few
    mrad, so the series' next term is below 1e-10 of the first.
    """
    ad = np.zeros((len(eta), 6, 6))
    ad[:, :3, :3] = ad[:, 3:, 3:] = hat(eta[:, 3:])
    ad[:, :3, 3:] = hat(eta[:, :3])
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
