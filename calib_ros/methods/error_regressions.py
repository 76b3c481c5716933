# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Method B's regressions of the error parameters: their features, and the gates that keep them.

:func:`feature_pipeline` makes the inputs' polynomial features; :func:`linear_model` the
plain Ridge, Lasso or ElasticNet that the model file stores. The gates of
:class:`~calib_ros.methods.adjoint.AdjointCalibration`: :func:`regression_cv` chooses the
regressions' inputs, :func:`out_of_fold_cv` keeps the regressions only where they beat the
identified geometry on unseen poses, and :func:`veto_beyond_range` leaves them out where
they are clearly worse beyond the trained ranges.
"""

from calib_ros.errors import CalibrationError, ModelFileError
from calib_ros.methods.extrapolation import range_weight
from calib_ros.methods.model_state import stored_array
from calib_ros.methods.penalized import fit_fixed_penalties, fit_penalized
from calib_ros.methods.selection import (
    clearly_better, extrapolation_folds, group_poses, held_out_by_pose, vetoes)
from calib_ros.metrics import MM
import numpy as np
from sklearn.linear_model import ElasticNet, Lasso, Ridge
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import FunctionTransformer, PolynomialFeatures, StandardScaler

FEATURES = ('powers', 'polynomial')
#: Error parameters whose per-pose values vary less than this are not modelled (zero).
MIN_TARGET_STD = 1e-12


def power_features(x, degree):
    """Return the paper's polynomial inputs ``[x_1, x_1^2, ..., x_1^p, ..., x_n^p]``."""
    x = np.asarray(x, dtype=float)
    return np.hstack([x ** power for power in range(1, degree + 1)])


def feature_pipeline(kind, degree):
    """Return the regressions' features of ``kind`` (:data:`FEATURES`), standardized."""
    expand = (PolynomialFeatures(degree, include_bias=False) if kind == 'polynomial'
              else FunctionTransformer(power_features, kw_args={'degree': degree}))
    return make_pipeline(expand, StandardScaler())


def transformed(pipeline, inputs) -> np.ndarray:
    """
    Return ``pipeline.transform(inputs)`` of a :func:`feature_pipeline`, for float inputs.

    The same operations less scikit-learn's checks of the input at each of the two steps,
    which cost more than the operations: a corrected pose makes one call
    (bench/bench_correction.py measures the pose's time).
    """
    expand, scaler = pipeline[0], pipeline[-1]
    expanded = expand.func(inputs, **expand.kw_args) \
        if isinstance(expand, FunctionTransformer) else expand.transform(inputs)
    return (expanded - scaler.mean_) / scaler.scale_


def r_squared(target, predicted) -> float:
    """Return the coefficient of determination, as ``r2_score`` of one varying target."""
    return float(1.0 - np.sum((target - predicted) ** 2) / np.sum((target - target.mean()) ** 2))


def linear_model(regression, alpha, l1_ratio, coef, intercept):
    """Return a plain Ridge, Lasso or ElasticNet with the given penalty and fitted weights."""
    alpha = float(alpha)
    model = {'ridge': lambda: Ridge(alpha=alpha), 'lasso': lambda: Lasso(alpha=alpha),
             'elasticnet': lambda: ElasticNet(alpha=alpha, l1_ratio=float(l1_ratio))}[
        regression]()
    model.coef_, model.intercept_ = np.asarray(coef, dtype=float), float(intercept)
    model.n_features_in_ = model.coef_.size
    return model


def regression_cv(arm, joints, local, held_out) -> dict:
    """
    Return the position RMSE (m) of the identified arm with and without the regressions.

    ``held_out`` (N, 6 (n + 1)) are the error parameters of each pose as predicted by the
    fold that did not train on it, on the arm identified from all the poses: what
    chooses the regressions' inputs. Whether the regressions are kept is decided out of
    fold (:func:`out_of_fold_cv`).
    """
    jacobian = arm.position_error_jacobian(joints)
    residual = local - arm.position(joints)
    corrected = residual - np.einsum('nij,nj->ni', jacobian, held_out)

    def rms(values):
        return float(np.sqrt(np.sum(values ** 2) / len(values)))

    with_rms, without_rms = rms(corrected), rms(residual)
    return {'with': with_rms, 'without': without_rms, 'kept': with_rms < without_rms}


def out_of_fold_cv(model, joints, measured, folds, sessions, memory) -> dict:
    """
    Return the CV RMS distance (m) with and without the regressions, out of fold.

    Each fold fits the method again on its training poses (the rigid fit, the constant
    errors and the regressions, with the inputs, the prior and the penalties chosen on
    all the poses) and predicts its test poses with and without the regressions: both
    figures are of unseen poses, on the same folds. The regressions are kept only where
    they are better pose by pose (:func:`~calib_ros.methods.selection.clearly_better`): on
    noise alone a penalty that all but zeroes them still wins by a hair. A fold too
    small for the method leaves the regressions out, said in ``note``.
    """
    with_squared, without_squared = np.zeros(len(joints)), np.zeros(len(joints))
    # The model's own constructor arguments but the inputs it chose (as clone() and
    # set_params() would give, without copying the robot and the memory).
    settings = {**model.get_params(deep=False), 'inputs': model.inputs_, 'memory': memory,
                'seed': model.seed_}
    held = {'geometry': None if model.stage_cv_ is None else
            (model.stage_cv_['geometry'], model.stage_cv_['prior_std']),
            'penalties': model.penalties_}
    for train, test in folds:
        inner = type(model)(**settings)
        try:
            inner.fit(joints[train], measured[train],
                      None if sessions is None else np.asarray(sessions)[train], held=held)
        except CalibrationError as err:
            return {'with': None, 'without': None, 'kept': False,
                    'note': f'a CV fold cannot fit the regressions: {err}'}
        with_squared[test] = np.sum((inner.predict(joints[test]) - measured[test]) ** 2,
                                    axis=1)
        without_squared[test] = np.sum((inner.predict_geometric(joints[test])
                                        - measured[test]) ** 2, axis=1)
    poses = group_poses(joints)
    by_pose = [np.bincount(poses, weights=squared)
               for squared in (with_squared, without_squared)]
    return {'with': float(np.sqrt(np.mean(with_squared))),
            'without': float(np.sqrt(np.mean(without_squared))),
            'kept': clearly_better(*by_pose)}


def veto_beyond_range(model, joints, local, errors, sessions):
    """
    Leave the regressions out where they are clearly worse beyond the trained ranges.

    On each extrapolation fold (:func:`~calib_ros.methods.selection.extrapolation_folds`)
    the regressions are fitted again with their penalties on the fold's training poses
    and predict its test poses as the model's ``predict`` does, faded beyond the fold's
    training inputs; on the arm identified from all the poses, with and without them (a fold's
    geometry is the same for both). ``regression_cv_['extrapolation']`` holds both
    figures; the regressions stay only where :func:`~calib_ros.methods.selection.choose`
    does not veto them against the geometry alone.
    """
    folds = extrapolation_folds(joints, sessions)
    modelled = [column for column, regressor in enumerate(model.regressors_)
                if regressor is not None]
    if not folds or not modelled:
        return
    inputs = model.regression_inputs(joints)
    features = model.regression_features(inputs)
    scales = np.std(errors[:, modelled], axis=0)
    jacobian = model.identified_arm_.position_error_jacobian(joints)
    residual = local - model.identified_arm_.position(joints)
    with_squared, without_squared = [], []
    for train, test in folds:
        fit = fit_fixed_penalties(model.regression, features[train],
                                  errors[np.ix_(train, modelled)] / scales,
                                  [model.penalties_[column] for column in modelled],
                                  model.tol)
        predicted = np.zeros((len(test), errors.shape[1]))
        predicted[:, modelled] = (features[test] @ fit.coef.T + fit.intercept) * scales
        predicted *= range_weight(inputs[test], inputs[train].min(axis=0),
                                  inputs[train].max(axis=0))[:, None]
        corrected = residual[test] - np.einsum('nij,nj->ni', jacobian[test], predicted)
        with_squared.append(np.sum(corrected ** 2, axis=1))
        without_squared.append(np.sum(residual[test] ** 2, axis=1))
    n_tested = sum(len(test) for _, test in folds)
    beyond = {label: held_out_by_pose(squared, joints, folds)
              for label, squared in (('with', with_squared), ('without', without_squared))}
    figures = {label: (float(np.sqrt(np.sum(value) / n_tested)), value)
               for label, value in beyond.items()}
    model.regression_cv_['extrapolation'] = {label: rms for label, (rms, _) in
                                             figures.items()}
    vetoed = vetoes(figures, geometric=('without',))
    if 'with' in vetoed:
        model.regression_cv_.update(kept=False, note='the regressions are ' + vetoed['with'])


def fit_regressions(model, inputs_name, joints, local, errors, folds, held=None) -> dict:
    """
    Fit ``model``'s regressions on one input set; return the fitted attributes by name.

    ``errors`` (N, 6 (n + 1)): the per-pose error parameters on the identified arm; ``held``:
    the penalties of the fit on all the poses, for a fold of the out-of-fold CV (None:
    chosen by CV on ``folds``).
    """
    pipeline = feature_pipeline(model.features, model.degree)
    inputs = model.regression_inputs(joints, inputs_name)
    x = pipeline.fit_transform(inputs)
    varying = np.std(errors, axis=0) >= MIN_TARGET_STD
    if folds is None:
        varying[:] = False
    elif held is not None:
        # A fold of the out-of-fold CV models what the fit on all the poses modelled.
        varying &= np.array([penalty is not None for penalty in held['penalties']])
    modelled = np.flatnonzero(varying)
    # Unit-variance targets: the coordinate-descent tolerance is relative to |y|^2, and
    # error parameters of 1e-5 would make it chase round-off. Weights are scaled back.
    scales = np.std(errors[:, modelled], axis=0)
    regressors, r2, penalties = ([None] * errors.shape[1] for _ in range(3))
    held_out = np.zeros_like(errors)
    unconverged = 0
    if modelled.size and held is None:
        fit = fit_penalized(model.regression, x, errors[:, modelled] / scales, folds,
                            model.n_alphas, model.l1_ratios, model.tol)
        held_out[:, modelled] = fit.cv_predictions * scales
    elif modelled.size:
        fit = fit_fixed_penalties(model.regression, x, errors[:, modelled] / scales,
                                  [held['penalties'][column] for column in modelled],
                                  model.tol)
    # With nothing modelled, the identified arm explains every pose: nothing to regress.
    for index, (column, scale) in enumerate(zip(modelled, scales)):
        # The plain model with the chosen penalty is what the model file stores.
        regressor = linear_model(model.regression, fit.alpha[index], fit.l1_ratio[index],
                                 fit.coef[index] * scale, fit.intercept[index] * scale)
        regressors[column] = regressor
        penalties[column] = (float(fit.alpha[index]), float(fit.l1_ratio[index]))
        r2[column] = r_squared(errors[:, column], x @ regressor.coef_ + regressor.intercept_)
    if modelled.size:
        unconverged = fit.unconverged
    # The CV of the regressions: each pose corrected by the fold that held it out.
    return {'inputs_': inputs_name, 'feature_pipeline_': pipeline,
            'input_low_': inputs.min(axis=0), 'input_high_': inputs.max(axis=0),
            'unconverged_fits_': unconverged, 'regressors_': regressors, 'r2_': r2,
            'penalties_': penalties,
            'regression_cv_': regression_cv(model.identified_arm_, joints, local, held_out)}


def regressors_state(regressors, r2) -> list:
    """Return the fitted regressions as the model file keeps them (None: not modelled)."""
    return [None if regressor is None else {
        'alpha': float(regressor.alpha), 'l1_ratio': float(getattr(regressor, 'l1_ratio', 1.0)),
        'coef': regressor.coef_.tolist(), 'intercept': float(regressor.intercept_),
        'r2_train': value} for regressor, value in zip(regressors, r2)]


def read_regressors(regression, stored, count, n_features) -> tuple:
    """Return (regressions, training R^2) of a model file's ``stored`` list of ``count``."""
    if not isinstance(stored, list) or len(stored) != count:
        raise ModelFileError(f'regressors: expected a list of {count}')
    regressors = [None if item is None else linear_model(
        regression, float(item['alpha']), float(item['l1_ratio']),
        stored_array(item['coef'], (n_features,)), item['intercept']) for item in stored]
    return regressors, [None if item is None else float(item['r2_train']) for item in stored]


def regression_verdict(cv) -> str:
    """Return whether the regressions were kept, and by which out-of-fold CV (mm)."""
    if cv['with'] is None:
        return f'left out: {cv.get("note", "no out-of-fold CV")}'
    if cv['kept']:
        return (f'kept: out-of-fold pose-disjoint CV RMSE {cv["with"] * MM:.3f} mm with them, '
                f'{cv["without"] * MM:.3f} mm without, on the same folds')
    return ('left out: they were not clearly better in out-of-fold pose-disjoint CV '
            f'({cv["with"] * MM:.3f} mm with, {cv["without"] * MM:.3f} mm without, on the '
            'same folds)')
