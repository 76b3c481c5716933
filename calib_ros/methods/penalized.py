# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Penalized linear regressions of many targets, their penalties chosen by k-fold CV in one pass.

What ``RidgeCV``, ``LassoCV`` and ``ElasticNetCV`` do per target, for all of Method B's error
parameters at once, and without refitting: every fold fits the whole penalty path (Ridge in
closed form from one SVD; LASSO exactly by LARS; Elastic Net by scikit-learn's warm-started
coordinate descent, ``enet_path``, stopped once the fold's held-out error has not improved
for :data:`PATIENCE` penalties), and the held-out predictions of every penalty are kept. The
penalty with the lowest CV error is chosen per target, and the same held-out predictions
give the CV error of the chosen model, which a second round of fits gave before. The models
are those of scikit-learn's ``Ridge``, ``Lasso`` and ``ElasticNet`` with an intercept (inputs
and targets centred on each training part): ``alpha l1_ratio |w|_1 + alpha (1 - l1_ratio) / 2
|w|^2`` beside ``|y - X w|^2 / (2 n)`` for LASSO and Elastic Net, ``alpha |w|^2`` beside
``|y - X w|^2`` for Ridge.
"""

from dataclasses import dataclass
import warnings

import numpy as np
from sklearn import config_context
from sklearn.exceptions import ConvergenceWarning
from sklearn.linear_model import enet_path, lars_path

#: The smallest penalty of a LASSO or Elastic-Net grid, as a fraction of the largest (the one
#: that zeroes every weight), as scikit-learn's default.
GRID_EPS = 1e-3
#: A fold's LASSO or Elastic-Net path stops after this many penalties without a better
#: held-out error.
PATIENCE = 6


def _solvers_unchecked():
    """
    Return a context in which scikit-learn does not validate the path solvers' arguments.

    This module calls ``enet_path`` and ``lars_path`` thousands of times per fit on arrays it
    has made, and their argument checks cost more than a small path's solve.
    """
    return config_context(skip_parameter_validation=True)


@dataclass
class PenalizedFit:
    """Per target: the chosen penalty, its weights and intercept, and its CV predictions."""

    alpha: np.ndarray          # (K,)
    l1_ratio: np.ndarray       # (K,)
    coef: np.ndarray           # (K, F)
    intercept: np.ndarray      # (K,)
    cv_predictions: np.ndarray  # (N, K): each sample predicted by the fold that held it out
    #                             (None for fit_fixed_penalties, which has no folds)
    unconverged: int           # coordinate-descent fits that hit max_iter


def ridge_alphas(n_alphas) -> np.ndarray:
    """Return the Ridge penalties tried: a log grid from 1e-6 to 1e3 (standardized inputs)."""
    return np.logspace(-6, 3, n_alphas)


def _ridge_path(x, y, alphas):
    """Return (coef (A, F, K), intercept (A, K)) of Ridge at every alpha, from one SVD."""
    x_mean, y_mean = x.mean(axis=0), y.mean(axis=0)
    u, s, vt = np.linalg.svd(x - x_mean, full_matrices=False)
    shrink = s / (s ** 2 + alphas[:, None])                          # (A, r)
    coef = np.einsum('rf,ar,rk->afk', vt, shrink, u.T @ (y - y_mean))
    return coef, y_mean - np.einsum('f,afk->ak', x_mean, coef)


def _enet_grid(x, y, l1_ratio, n_alphas) -> np.ndarray:
    """Return each target's penalties (K, A), as ``ElasticNetCV`` draws them."""
    xc = x - x.mean(axis=0)
    largest = np.max(np.abs(xc.T @ (y - y.mean(axis=0))), axis=0) / (len(x) * l1_ratio)
    largest = np.where(largest > 0, largest, np.finfo(float).tiny)
    return np.logspace(np.log10(largest), np.log10(largest * GRID_EPS), n_alphas, axis=1)


def _enet_path(x, y, l1_ratio, alphas, tol, max_iter, x_test=None, y_test=None):
    """
    Return (coef (A, F), intercept (A,)) of one target along its penalties, warm-started.

    With held-out data, the path stops early: once the held-out error has not improved for
    :data:`PATIENCE` penalties, the smaller ones (the slowest to converge, and overfitting
    already) are not fitted; their rows are NaN.
    """
    x_mean, y_mean = x.mean(axis=0), y.mean()
    # Inputs made as the solver takes them, so that it does not check them at every penalty.
    xc, yc = np.asfortranarray(x - x_mean), np.ascontiguousarray(y - y_mean)
    # With more samples than features, a sweep of coordinate descent over the Gram matrix
    # costs fewer operations than one over the samples (scikit-learn's 'auto' rule), with the
    # same iterates to round-off. Made once for the whole path, not at every chunk of it.
    gram, xy = (np.ascontiguousarray(xc.T @ xc), np.ascontiguousarray(xc.T @ yc)) \
        if len(x) > x.shape[1] else (False, None)
    coefs = np.full((len(alphas), x.shape[1]), np.nan)
    coef, best, since_best = None, np.inf, 0
    for start in range(0, len(alphas), PATIENCE):
        chunk = alphas[start:start + PATIENCE]
        _, path, _ = enet_path(xc, yc, l1_ratio=l1_ratio, alphas=chunk, tol=tol,
                               max_iter=max_iter, precompute=gram, Xy=xy, check_input=False,
                               coef_init=coef)
        coefs[start:start + len(chunk)] = path.T
        coef = np.asfortranarray(path[:, -1])
        if x_test is None:
            continue
        errors = np.sum((y_test[:, None] - y_mean - (x_test - x_mean) @ path) ** 2, axis=0)
        for error in errors:
            since_best = 0 if error < best else since_best + 1
            best = min(best, error)
        if since_best >= PATIENCE:
            break
    return coefs, y_mean - coefs @ x_mean


def _lasso_path(x, y, alphas, tol=1e-3, max_iter=5000):
    """
    Return (coef (A, F), intercept (A,)) of LASSO at ``alphas``, exact, by LARS.

    The LASSO path is piecewise linear in the penalty: ``lars_path`` finds its breakpoints
    in a few steps per feature, and the weights at any penalty are interpolated between
    them, with no iterative solver to converge (scikit-learn's LassoLars objective is
    Lasso's). Constant columns carry no weight and are left out of it. Where LARS breaks
    down all the same (its equiangular step on nearly collinear columns of a few samples),
    the path is coordinate descent's (:func:`_enet_path` with an l1_ratio of 1).
    """
    x_mean, y_mean = x.mean(axis=0), y.mean()
    varying = np.ptp(x, axis=0) > 0
    coefs = np.zeros((len(alphas), x.shape[1]))
    if varying.any():
        try:
            with warnings.catch_warnings():
                # LARS's own notes on degenerate steps: what fails is caught below.
                warnings.simplefilter('ignore', ConvergenceWarning)
                breaks, _, path = lars_path(x[:, varying] - x_mean[varying], y - y_mean,
                                            method='lasso', alpha_min=float(np.min(alphas)))
            # Increasing penalties for np.interp; beyond the largest breakpoint every
            # weight is 0.
            order = np.argsort(breaks)
            coefs[:, varying] = np.column_stack([
                np.interp(alphas, breaks[order], path[feature, order], right=0.0)
                for feature in range(int(varying.sum()))])
            broke_down = not np.all(np.isfinite(coefs))
        except (ValueError, np.linalg.LinAlgError, FloatingPointError):
            broke_down = True
        if broke_down:
            coefs[:, varying] = _enet_path(x[:, varying], y, 1.0, alphas, tol, max_iter)[0]
    return coefs, y_mean - coefs @ x_mean


def fit_penalized(regression, x, targets, folds, n_alphas=30, l1_ratios=(1.0,), tol=1e-3,
                  max_iter=5000) -> PenalizedFit:
    """
    Fit ``regression`` ('ridge', 'lasso', 'elasticnet') to every column of ``targets``.

    ``folds`` are (train, test) index pairs; each column's penalty (and ``l1_ratio`` for
    Elastic Net; LASSO is 1) is the one with the lowest summed squared error on the test
    parts. Returns a :class:`PenalizedFit`.
    """
    x, targets = np.asarray(x, dtype=float), np.asarray(targets, dtype=float)
    n, k = targets.shape
    # Ridge has no L1 part; its l1_ratio is reported as 1, as LASSO's.
    ratios = tuple(l1_ratios) if regression == 'elasticnet' else (1.0,)
    if regression == 'ridge':
        grids = np.broadcast_to(ridge_alphas(n_alphas), (1, k, n_alphas))
    else:
        grids = np.stack([_enet_grid(x, targets, ratio, n_alphas) for ratio in ratios])
    # Held-out predictions of every (l1_ratio, penalty) and target: (L, A, N, K).
    held_out = np.zeros((len(ratios), n_alphas, n, k))
    unconverged = 0
    with warnings.catch_warnings(record=True) as caught, _solvers_unchecked():
        # A path's smallest penalties may hit max_iter on few samples; CV then scores those
        # candidates as they are. Counted, not printed per path.
        warnings.simplefilter('always', ConvergenceWarning)
        for train, test in folds:
            if regression == 'ridge':
                coef, intercept = _ridge_path(x[train], targets[train], grids[0, 0])
                held_out[0][:, test] = np.einsum('nf,afk->ank', x[test], coef) + \
                    intercept[:, None, :]
                continue
            for li, ratio in enumerate(ratios):
                for column in range(k):
                    if regression == 'lasso':
                        coef, intercept = _lasso_path(x[train], targets[train, column],
                                                      grids[li, column], tol, max_iter)
                    else:
                        coef, intercept = _enet_path(x[train], targets[train, column], ratio,
                                                     grids[li, column], tol, max_iter, x[test],
                                                     targets[test, column])
                    held_out[li, :, :, column][:, test] = (x[test] @ coef.T + intercept).T
        unconverged += sum(issubclass(w.category, ConvergenceWarning) for w in caught)
    # A penalty a fold stopped before is not a candidate (NaN held-out predictions).
    errors = np.nan_to_num(np.sum((held_out - targets) ** 2, axis=2), nan=np.inf)  # (L, A, K)
    flat = errors.reshape(-1, k).argmin(axis=0)
    best_ratio, best_alpha = np.unravel_index(flat, errors.shape[:2])
    columns = np.arange(k)
    alpha = grids[best_ratio, columns, best_alpha]
    cv_predictions = held_out[best_ratio, best_alpha, :, columns].T
    # The path down to the chosen penalty, warm-started as in the folds.
    warm = [grids[best_ratio[column], column, :best_alpha[column] + 1] for column in columns] \
        if regression == 'elasticnet' else None
    final = fit_fixed_penalties(regression, x, targets,
                                list(zip(alpha, np.asarray(ratios)[best_ratio])), tol, max_iter,
                                warm)
    return PenalizedFit(alpha, np.asarray(ratios)[best_ratio], final.coef, final.intercept,
                        cv_predictions, unconverged + final.unconverged)


def fit_fixed_penalties(regression, x, targets, penalties, tol=1e-3, max_iter=5000,
                        warm_paths=None) -> PenalizedFit:
    """
    Fit ``regression`` to every column of ``targets`` at the given penalties, without CV.

    ``penalties`` holds one (alpha, l1_ratio) per column, as :func:`fit_penalized` chooses
    them; Elastic Net's coordinate descent is warm-started down each column's
    ``warm_paths`` (ending at its penalty) where given. There are no held-out predictions
    (``cv_predictions`` is None).
    """
    k = targets.shape[1]
    alpha = np.array([penalty[0] for penalty in penalties], dtype=float)
    l1_ratio = np.array([penalty[1] for penalty in penalties], dtype=float)
    coef, intercept = np.zeros((k, x.shape[1])), np.zeros(k)
    with warnings.catch_warnings(record=True) as caught, _solvers_unchecked():
        warnings.simplefilter('always', ConvergenceWarning)
        for column in range(k):
            if regression == 'ridge':
                path, offsets = _ridge_path(x, targets[:, column:column + 1], alpha[column:][:1])
                coef[column], intercept[column] = path[0, :, 0], offsets[0, 0]
            elif regression == 'lasso':
                path, offsets = _lasso_path(x, targets[:, column], alpha[column:][:1], tol,
                                            max_iter)
                coef[column], intercept[column] = path[0], offsets[0]
            else:
                grid = alpha[column:][:1] if warm_paths is None else warm_paths[column]
                path, offsets = _enet_path(x, targets[:, column], l1_ratio[column], grid, tol,
                                           max_iter)
                coef[column], intercept[column] = path[-1], offsets[-1]
    unconverged = sum(issubclass(w.category, ConvergenceWarning) for w in caught)
    return PenalizedFit(alpha, l1_ratio, coef, intercept, None, unconverged)
