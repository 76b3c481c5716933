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
The stage gate of the serial arms' least squares.

The rigid fit and the constant errors of one training set, and the pose-disjoint CV that
keeps the errors (and their prior, and the compliance) only where they beat the stage below.
Memoized, because ``auto``'s candidates share these fits on each fold.
"""

from collections import OrderedDict
from dataclasses import dataclass
import hashlib

from calib_ros.errors import CalibrationError
from calib_ros.kinematics.poe import hat, SerialArm
from calib_ros.kinematics.registration import RigidTransform
from calib_ros.methods.constant_errors import ConstantErrorFit, fit_constant_errors, Prior
from calib_ros.methods.identifiability import (
    error_names, identifiable_subspace, orthogonal_projector, rigid_directions,
    STRUCTURAL_TOLERANCE)
from calib_ros.methods.rigid import placed, placed_frames
from calib_ros.methods.selection import clearly_better, group_poses, pose_folds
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
    beyond = orthogonal_projector(rigid_directions(nominal, flat))[np.ix_(free, free)]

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
        return pose_loo_errors(errors, Prior.weight_of(noise, prior_std) ** 2 * beyond,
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


def forget_memoized() -> None:
    """Empty the memo of :func:`memoized`: the next fits compute again (what a bench times)."""
    _stage_cache.clear()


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
