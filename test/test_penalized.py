# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Method B's penalized regressions on degenerate inputs, and at penalties held fixed."""

from calib_ros.methods import penalized
from calib_ros.methods.penalized import fit_fixed_penalties, fit_penalized
import numpy as np
import pytest
from sklearn.linear_model import Lasso


def _data(seed, n=30, features=6):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, features))
    x[:, 2] = 1.0                       # a constant column, as a feature of a frozen joint
    x[:, 4] = x[:, 3] * 2.0             # a copy: collinear columns
    targets = x[:, :2] @ rng.normal(size=(2, 3)) + rng.normal(0, 0.1, (n, 3))
    folds = [(np.flatnonzero(np.arange(n) % 3 != k), np.flatnonzero(np.arange(n) % 3 == k))
             for k in range(3)]
    return x, targets, folds


def test_lasso_is_scikit_learns_on_constant_and_collinear_columns():
    x, targets, folds = _data(0)
    fit = fit_penalized('lasso', x, targets, folds, n_alphas=10)
    for column in range(targets.shape[1]):
        model = Lasso(alpha=fit.alpha[column], tol=1e-10, max_iter=100000).fit(
            x, targets[:, column])
        assert np.allclose(x @ fit.coef[column] + fit.intercept[column], model.predict(x),
                           atol=1e-6)
        assert fit.coef[column, 2] == 0.0


def test_where_lars_breaks_down_coordinate_descent_takes_the_path(monkeypatch):
    x, targets, folds = _data(1)
    exact = fit_penalized('lasso', x, targets, folds, n_alphas=10, tol=1e-8)

    def broken(*args, **kwargs):
        # What scikit-learn's lars_path raised inside auto's CV on a real arm's 30 poses.
        raise ValueError('shapes (12,2) and (1,) not aligned: 2 (dim 1) != 1 (dim 0)')

    monkeypatch.setattr(penalized, 'lars_path', broken)
    fallback = fit_penalized('lasso', x, targets, folds, n_alphas=10, tol=1e-8)
    assert np.array_equal(fallback.alpha, exact.alpha)
    assert np.allclose(x @ fallback.coef.T, x @ exact.coef.T, atol=1e-4)


def test_lasso_of_constant_inputs_is_the_mean():
    x = np.ones((12, 3))
    targets = np.arange(24.0).reshape(12, 2)
    folds = [(np.arange(6, 12), np.arange(6)), (np.arange(6), np.arange(6, 12))]
    fit = fit_penalized('lasso', x, targets, folds, n_alphas=5)
    assert np.all(fit.coef == 0.0) and np.allclose(fit.intercept, targets.mean(axis=0))


@pytest.mark.parametrize('regression', ['ridge', 'lasso', 'elasticnet'])
def test_fixed_penalties_give_the_chosen_fit_again(regression):
    x, targets, folds = _data(2)
    chosen = fit_penalized(regression, x, targets, folds, n_alphas=10,
                           l1_ratios=(0.5, 1.0), tol=1e-9)
    again = fit_fixed_penalties(regression, x, targets,
                                list(zip(chosen.alpha, chosen.l1_ratio)), tol=1e-9)
    assert again.cv_predictions is None
    assert np.allclose(x @ again.coef.T + again.intercept, x @ chosen.coef.T + chosen.intercept,
                       atol=1e-5)
