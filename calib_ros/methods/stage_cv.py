# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The stage gate of the serial arms' least squares.

The rigid fit and the constant errors of one training set, and the CV that chooses among the
rigid fit and the constant errors' candidates (and keeps the compliance only where it beats
the stage below), on poses left out and beyond the trained ranges. Memoized, because
``auto``'s candidates share these fits on each fold.
"""

from collections import OrderedDict
from dataclasses import dataclass
import hashlib

from calib_ros.errors import CalibrationError
from calib_ros.kinematics.poe import hat, SerialArm
from calib_ros.kinematics.registration import RigidTransform
from calib_ros.methods.constant_errors import ConstantErrorFit, fit_constant_errors, Prior
from calib_ros.methods.identifiability import (
    base_parameters, error_names, identifiable_subspace, orthogonal_projector,
    rigid_directions, STRUCTURAL_TOLERANCE)
from calib_ros.methods.rigid import placed, placed_frames
from calib_ros.methods.selection import (
    choose, extrapolation_folds, group_poses, held_out_by_pose, pose_folds)
import numpy as np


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


def held_out_by_stage(fit_stages, joints, measured, folds) -> list:
    """
    Return each stage's ``(rms, per-pose squared errors)`` on ``folds``, bottom stage first.

    As :func:`cv_by_stage`, with the errors of every test pose of every fold kept, for the
    paired comparison of :func:`~calib_ros.methods.selection.choose` on the extrapolation
    folds; None where there are no folds.
    """
    if not folds:
        return None
    squared = []
    for train, test in folds:
        predictors = fit_stages(joints[train], measured[train])
        squared.append([np.sum((predict(joints[test]) - measured[test]) ** 2, axis=1)
                        for predict in predictors])
    n_tested = sum(len(test) for _, test in folds)
    by_stage = []
    for stage in range(len(squared[0])):
        errors = held_out_by_pose([fold[stage] for fold in squared], joints, folds)
        by_stage.append((float(np.sqrt(np.sum(errors) / n_tested)), errors))
    return by_stage


def candidate_label(geometry, prior_std=None) -> str:
    """Return how the gate names a candidate: 'rigid', 'full', 'combinations' or 'prior 3 mm'."""
    return geometry if geometry != 'prior' else f'prior {prior_std * 1e3:g} mm'


def constant_stage_cv(arm, nominal, local, joints, measured, folds, estimate_base,
                      estimate_tool, compliance, memory, candidates=None, sessions=None,
                      **fit_settings) -> dict:
    """
    Choose the constant errors' candidate and gate the stages by cross-validation.

    ``nominal`` and ``local`` are the rigid fit's on all of ``joints`` (:func:`placed`): the
    arm with the target offset, and the points in its base frame.

    The candidates (the rigid fit, then ``candidates``: (geometry, prior_std) pairs, default
    :data:`CONSTANT_CANDIDATES`; see :func:`fit_constant_errors`) are fitted on all the poses
    and judged alike, linearized at each one's fit (:class:`LinearizedGate`: leaving one pose
    out moves the fit little), by leave-one-pose-out CV and on the extrapolation folds. The
    chosen candidate is the lowest in the first among those not clearly worse in the second
    than the best there (:func:`~calib_ros.methods.selection.choose`). ``chosen`` names it;
    ``geometry`` and ``prior_std`` say which constant errors the method fits (the chosen ones,
    or where the rigid fit won the best of the others, for the report); ``kept`` whether they
    are used; ``candidates`` holds every candidate's figures and ``prior_cv`` the priors'.
    With ``compliance``, the constant errors and the joint compliance identified together are
    compared with the constant errors alone on ``folds``, the same folds for both
    (``compliance`` and ``compliance_without``; ``compliance_kept``). ``memory``: the
    :class:`StageMemory` of the fits.
    """
    linear = LinearizedGate(nominal, joints, local, estimate_base, estimate_tool,
                            fit_settings.get('fixed', ()), sessions)
    candidates = [('rigid', None), *(CONSTANT_CANDIDATES if candidates is None
                                     else candidates)]
    labels = {candidate: candidate_label(*candidate) for candidate in candidates}
    fits = {('rigid', None): None}
    for geometry, std in candidates[1:]:
        fits[geometry, std] = constant_fit(nominal, joints, local, fit_settings, memory,
                                           prior_std=std, flat_prior=linear.flat,
                                           full=geometry == 'full')
    # The first noise estimate is every candidate's (it comes before any pass).
    noise = next(fit.prior_noise for fit in fits.values() if fit is not None)
    pose_cv, extrapolation_cv, dof = {}, {}, {}
    for candidate in candidates:
        fit = fits[candidate]
        problem = linear.problem(nominal if fit is None else fit.arm, candidate[0], noise,
                                 candidate[1])
        label = labels[candidate]
        dof[label] = effective_dof(*problem[:2])
        pose_cv[label], beyond = linear.held_out(problem)
        if beyond is not None:
            extrapolation_cv[label] = beyond
    chosen, vetoed = choose(pose_cv, extrapolation_cv, order=[
        labels[candidate] for candidate in (*candidates[1:], candidates[0])])
    by_label = {label: candidate for candidate, label in labels.items()}
    constant = by_label[chosen] if chosen != 'rigid' else min(
        (candidate for candidate in candidates[1:] if labels[candidate] not in vetoed),
        key=lambda candidate: pose_cv[labels[candidate]][0], default=candidates[1])
    gate = {'rigid': pose_cv['rigid'][0], 'constant_errors': pose_cv[labels[constant]][0],
            'chosen': chosen, 'geometry': constant[0], 'prior_std': constant[1],
            'kept': ['rigid'] if chosen == 'rigid' else ['rigid', 'constant_errors'],
            'candidates': [{'candidate': label, 'cv_rmse': pose_cv[label][0],
                            'extrapolation_rmse': extrapolation_cv[label][0]
                            if label in extrapolation_cv else None,
                            'dof': dof[label], 'vetoed': vetoed.get(label)}
                           for label in labels.values()],
            'extrapolation_folds': len(linear.extrapolation),
            'prior_cv': [{'prior_std': std, 'cv_rmse': pose_cv[labels[geometry, std]][0]}
                         for geometry, std in candidates
                         if geometry in ('combinations', 'prior')],
            'compliance': None, 'compliance_kept': False}
    if compliance:
        prior = {'prior_std': constant[1], 'flat_prior': linear.flat,
                 'full': constant[0] == 'full'}

        def fit_stages(train_joints, train_measured):
            base, _, _, nominal, local = placed(arm, train_joints, train_measured,
                                                estimate_base, estimate_tool)
            fit = constant_fit(nominal, train_joints, local, fit_settings, memory, **prior)
            loaded = constant_fit(nominal, train_joints, local, fit_settings, memory,
                                  compliance=True, **prior)
            return [lambda q: base.apply(fit.arm.position(q)),
                    lambda q: base.apply(loaded.arm.position(q + loaded.compliance.delta(q)))]

        without, loaded_cv = cv_by_stage(fit_stages, joints, measured, folds)
        gate.update(compliance=loaded_cv, compliance_without=without,
                    compliance_kept='constant_errors' in gate['kept'] and loaded_cv < without)
    return gate


class LinearizedGate:
    """
    The constant errors' candidates linearized at their fits, and their held-out errors.

    ``nominal`` and ``local`` are the rigid fit's (:func:`placed`). A candidate's problem is
    linear at its fit, so its errors on the poses held out are exact from the fit on all of
    them (:func:`held_out_errors`): leaving one pose out, and on the extrapolation folds (the
    poses at the ends of each joint's trained range, and each session where ``sessions``
    labels several).
    """

    def __init__(self, nominal, joints, local, estimate_base, estimate_tool, fixed=(),
                 sessions=None):
        self.joints, self.local = joints, local
        self.estimate_base, self.estimate_tool = estimate_base, estimate_tool
        names = error_names(nominal)
        self.free = np.array([name not in fixed for name in names])
        self.free_names = [name for name, is_free in zip(names, self.free) if is_free]
        self.flat = placed_frames(estimate_base, estimate_tool)
        self.beyond = orthogonal_projector(rigid_directions(nominal, self.flat))[
            np.ix_(self.free, self.free)]
        self.groups = group_poses(joints)
        self.poses = [np.array([pose]) for pose in np.unique(self.groups)]
        self.extrapolation = [np.unique(self.groups[test])
                              for _, test in extrapolation_folds(joints, sessions)]
        self.n_extrapolated = sum(int(np.isin(self.groups, fold).sum())
                                  for fold in self.extrapolation)

    def problem(self, fitted_arm, geometry, noise=None, prior_std=None, at=None) -> tuple:
        """
        Return (columns, penalty, residual) of a candidate linearized at its fit.

        ``at`` (N, n): the joint angles the arm is evaluated at, if not the readings.
        """
        at = self.joints if at is None else at
        residual = (self.local - fitted_arm.position(at)).reshape(-1)
        rigid = _rigid_jacobian(fitted_arm, at, self.estimate_base, self.estimate_tool)
        if geometry == 'rigid':
            return rigid, np.zeros((rigid.shape[1],) * 2), residual
        errors = fitted_arm.geometry_jacobian(at).reshape(residual.size, -1)[:, self.free]
        if geometry == 'prior':
            return errors, Prior.weight_of(noise, prior_std) ** 2 * self.beyond, residual
        subspace = base_parameters(errors, self.free_names) if geometry == 'full' else \
            identifiable_subspace(errors, self.free_names, noise)
        columns = np.hstack([rigid, errors @ subspace.basis])
        return columns, np.zeros((columns.shape[1],) * 2), residual

    def held_out(self, problem) -> tuple:
        """
        Return ``(rms, per-pose squared errors)`` of ``problem`` on two kinds of folds.

        Leaving one pose out, and on the extrapolation folds (None without them).
        """
        errors = held_out_errors(*problem, self.groups, self.poses)
        pose = (float(np.sqrt(np.sum(errors) / len(self.joints))), errors)
        if not self.extrapolation:
            return pose, None
        errors = held_out_errors(*problem, self.groups, self.extrapolation)
        return pose, (float(np.sqrt(np.sum(errors) / self.n_extrapolated)), errors)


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


def effective_dof(columns, penalty) -> float:
    """Return the effective degrees of freedom of a penalized linear fit: its hat's trace."""
    gram = columns.T @ columns
    inverse = np.linalg.pinv(gram + penalty, rcond=STRUCTURAL_TOLERANCE, hermitian=True)
    return float(np.trace(inverse @ gram))


def held_out_errors(columns, penalty, residual, groups, held_out) -> np.ndarray:
    """
    Return the squared error of each pose held out (k,) by a linear fit, over the folds.

    The fit is ``residual (3N,) ~ columns (3N, k) @ x`` with the Tikhonov penalty
    ``x^T penalty x`` (penalty (k, k), positive semi-definite: zeros leave a column free), and
    ``residual`` is what that fit leaves; ``groups`` (N,) labels the samples' poses and
    ``held_out`` lists the pose labels of each fold's test part. For a linear model the
    errors at the poses a fold leaves out are exact from the fit on all of them:
    ``(I - H_SS)^-1 r_S`` with r that residual and H the hat matrix, whose block at those
    poses alone is formed. A set of poses that alone decides a combination (H_SS's eigenvalue
    1) cannot be predicted without it: its error is the residual's norm over what is left, at
    least. One pose a fold is leave-one-pose-out CV. The entries are the poses that some
    fold holds out, in the order of their labels, each summed over the folds that do.
    """
    # The hat is W W^T, W = columns G^-1/2 with G^-1 the penalized Gram's pseudo-inverse (as
    # numpy's pinv cuts it): a fold's block of it is its rows of W.
    values, vectors = np.linalg.eigh(columns.T @ columns + penalty)
    kept = values > STRUCTURAL_TOLERANCE * np.max(np.abs(values), initial=0.0)
    whitened = columns @ (vectors[:, kept] / np.sqrt(values[kept]))
    coordinates = np.repeat(groups, 3)
    squared = np.zeros(int(groups.max()) + 1)
    tested = np.zeros(squared.size, dtype=bool)
    # Each pose's rows, from one sort; a fold's are its poses' in the order of the rows.
    order = np.argsort(coordinates, kind='stable')
    bounds = np.searchsorted(coordinates[order], np.arange(squared.size + 1))
    by_size = {}
    for fold in held_out:
        rows = np.sort(np.concatenate([order[bounds[pose]:bounds[pose + 1]] for pose in fold]))
        by_size.setdefault(rows.size, []).append(rows)
        tested[fold] = True
    # The folds with as many rows at once: leave-one-pose-out has hundreds of small ones.
    for rows in map(np.stack, by_size.values()):                 # (k, m)
        error = _leverage_solutions(whitened[rows], residual[rows]) ** 2
        squared += np.bincount(coordinates[rows].ravel(), weights=error.ravel(),
                               minlength=squared.size)
    return squared[tested]


def _leverage_solutions(block, targets, rcond=1e-9) -> np.ndarray:
    """
    Return ``(I - B B^T)^+ r`` (k, m) for blocks ``B`` (k, m, r) and targets ``r`` (k, m).

    The least-squares solution of least norm, as :func:`numpy.linalg.lstsq` with ``rcond``
    gives it (eigenvalues at most ``rcond`` times the largest in size taken as zero), from the
    eigenvalues of ``I - B B^T``: ``1 - s^2`` along ``B``'s left singular vectors, 1 across
    them. A block of more rows than columns (a fold of many poses) is solved in its r
    columns, not its m rows.
    """
    if block.shape[2] == 0:
        return targets          # nothing fitted: the held-out poses keep their residual
    if block.shape[1] <= block.shape[2]:
        leverage = np.eye(block.shape[1]) - block @ block.transpose(0, 2, 1)
        eigenvalues, left = np.linalg.eigh(leverage)
        projected = np.einsum('kmi,km->ki', left, targets)
        across, largest = 0.0, np.max(np.abs(eigenvalues), axis=1)
    else:
        left, singular, _ = np.linalg.svd(block, full_matrices=False)
        eigenvalues = 1.0 - singular ** 2
        projected = np.einsum('kmi,km->ki', left, targets)
        across = targets - np.einsum('kmi,ki->km', left, projected)
        largest = np.max(np.abs(eigenvalues), axis=1, initial=1.0)
    usable = np.abs(eigenvalues) > rcond * largest[:, np.newaxis]
    inverse = np.where(usable, 1.0 / np.where(usable, eigenvalues, 1.0), 0.0)
    return np.einsum('kmi,ki->km', left, inverse * projected) + across


def constant_fit(nominal, joints, local, fit_settings, memory, compliance=False,
                 prior_std=None, flat_prior=(), full=False) -> ConstantErrorFit:
    """Return :func:`fit_constant_errors`, remembered by ``memory``: lm and Method B share it."""
    return memory(lambda: fit_constant_errors(nominal, joints, local, compliance=compliance,
                                              prior_std=prior_std, flat_prior=flat_prior,
                                              full=full, **fit_settings),
                  'constant', nominal.twists, nominal.g_st0, joints, local,
                  (sorted(fit_settings.items()), compliance, prior_std, flat_prior, full))


#: The priors that the constant errors' stage CV chooses among (:func:`fit_constant_errors`):
#: None identifies the combinations above the noise alone; a number is a Gaussian prior's
#: standard deviation (m and rad) on every error, from what a machined and assembled arm may
#: be off by (a few mm and mrad) down to what a well-calibrated one is (0.1 mm and mrad).
PRIOR_STDS = (None, 1e-2, 3e-3, 1e-3, 3e-4, 1e-4)
#: The constant errors' candidates of the stage gate besides the rigid fit, as (geometry,
#: prior_std), in the order it keeps them unless a later one is clearly better (the rigid fit
#: last): the combinations above the noise, each prior of PRIOR_STDS, the base parameters
#: unregularized ('full').
CONSTANT_CANDIDATES = (('combinations', None),
                       *(('prior', std) for std in PRIOR_STDS if std is not None),
                       ('full', None))
#: Folds of the stage gates that refit on each fold: the compliance's here, and those of
#: ELGA and the roof bolter's least squares (fewer where there are fewer poses).
STAGE_FOLDS = 3
#: How many results a :class:`StageMemory` keeps (auto asks for each one many times).
STAGE_MEMORY_SIZE = 128


class StageMemory:
    """
    The stages fitted on some arrays with some settings, remembered: ``memory=`` of a fit.

    As scikit-learn's pipelines take a ``memory``: the fits that share one compute what
    they have in common once. auto gives one to all of its candidates, which fit the same
    stages on each fold (lm and lm-relm the same least squares, Method B the constant errors
    of lm); a fit given none uses one of its own, for what it asks for twice. Kept are the
    ``maxsize`` results asked for last. The results are not copied: callers must not change
    them. A memory is its process's: pickled (to a worker, with a model that holds it), it
    arrives empty.
    """

    def __init__(self, maxsize=STAGE_MEMORY_SIZE):
        self.maxsize = int(maxsize)
        self._results = OrderedDict()

    def __call__(self, compute, *key):
        """Return ``compute()``, remembered by ``key`` (arrays and plain values)."""
        digest = hashlib.blake2b(digest_size=16)
        for part in key:
            digest.update(np.ascontiguousarray(part).tobytes() if isinstance(part, np.ndarray)
                          else repr(part).encode())
        digest = digest.digest()
        if digest in self._results:
            self._results.move_to_end(digest)
            return self._results[digest]
        value = compute()
        self._results[digest] = value
        while len(self._results) > self.maxsize:
            self._results.popitem(last=False)
        return value

    def __len__(self) -> int:
        """Return how many results it holds."""
        return len(self._results)

    def __getstate__(self) -> dict:
        return {'maxsize': self.maxsize}

    def __setstate__(self, state):
        self.__init__(state['maxsize'])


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
        return self.constant.arm if 'constant_errors' in self.stage_cv['kept'] else self.nominal


def fitted_stages(arm, joints, measured, estimate_base, estimate_tool, seed,
                  compliance=False, candidates=None, sessions=None, memory=None,
                  **fit_settings) -> Stages:
    """
    Fit the rigid stage and the constant errors on all of ``joints``, and gate them by CV.

    With ``compliance``, the constant errors with the joint compliance too. ``candidates``:
    what the gate chooses from besides the rigid fit (default :data:`CONSTANT_CANDIDATES`).
    ``sessions`` (N,) labels the samples' sessions, for the gate's session-disjoint folds.
    Remembered by ``memory`` (a :class:`StageMemory`; None: one of this call's own) on the
    arrays and settings: ``auto`` fits the same stages for each of its least-squares and
    Adjoint candidates on a fold, and they are the same fits.
    """
    memory = StageMemory() if memory is None else memory
    joints = np.ascontiguousarray(joints, dtype=float)
    measured = np.ascontiguousarray(measured, dtype=float)
    # The defaults spelled out, so that a call that names them hits the same fit.
    fit_settings = {'noise_std': None, 'fixed': (), 'solver': 'trf', 'loss': 'linear',
                    **fit_settings}
    fit_settings['fixed'] = tuple(fit_settings['fixed'])
    candidates = CONSTANT_CANDIDATES if candidates is None else tuple(candidates)
    sessions = None if sessions is None else np.ascontiguousarray(sessions)
    return memory(
        lambda: _fit_stages(arm, joints, measured, estimate_base, estimate_tool, seed,
                            compliance, candidates, sessions, fit_settings, memory),
        'stages', arm.twists, arm.g_st0, joints, measured,
        np.zeros(0) if sessions is None else sessions,
        (estimate_base, estimate_tool, seed, compliance, candidates,
         sorted(fit_settings.items())))


def _fit_stages(arm, joints, measured, estimate_base, estimate_tool, seed, compliance,
                candidates, sessions, fit_settings, memory):
    base, tool, rms, nominal, local = placed(arm, joints, measured, estimate_base,
                                             estimate_tool)
    folds = pose_folds(joints, STAGE_FOLDS, seed, fewer=True)
    if not folds:
        raise CalibrationError('the stage gate needs samples at 2 or more poses')
    stage_cv = constant_stage_cv(arm, nominal, local, joints, measured, folds, estimate_base,
                                 estimate_tool, compliance, memory, candidates, sessions,
                                 **fit_settings)
    prior = {'prior_std': stage_cv['prior_std'], 'full': stage_cv['geometry'] == 'full',
             'flat_prior': placed_frames(estimate_base, estimate_tool)}
    constant = constant_fit(nominal, joints, local, fit_settings, memory, **prior)
    loaded = None
    if compliance:
        loaded = constant_fit(nominal, joints, local, fit_settings, memory, True, **prior)
        # The compliance is solved from a projection, linear in it: a deflection too large
        # for that (the poses cannot tell it from the errors) trains worse than none.
        stage_cv = {**stage_cv, 'compliance_kept': stage_cv['compliance_kept']
                    and loaded.rmse <= constant.rmse}
    return Stages(base, tool, rms, nominal, constant, stage_cv, loaded)
