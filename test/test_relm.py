# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""RELM: a scikit-learn estimator that solves Eq. 10 and Eq. 11 exactly."""

from calib_ros.methods.relm import ACTIVATIONS, RELMRegressor
import numpy as np
from numpy.testing import assert_allclose
import pytest
from sklearn.utils.estimator_checks import parametrize_with_checks


@parametrize_with_checks([RELMRegressor(), RELMRegressor(activation='tanh'),
                          RELMRegressor(activation='gaussian'), RELMRegressor(activation='rbf'),
                          RELMRegressor(n_hidden=300, alpha=0.0)])
def test_sklearn_estimator_checks(estimator, check, monkeypatch):
    # The array-API check runs only where the environment says SciPy's mode is on, as
    # conftest.py switched it on for this process.
    monkeypatch.setenv('SCIPY_ARRAY_API', '1')
    check(estimator)


def _problem(n=60, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (n, 3))
    y = np.column_stack([np.sin(2 * X[:, 0]), X[:, 1] * X[:, 2], np.cos(X.sum(axis=1))])
    return X, y


def _hidden_and_beta(model, X):
    return model._hidden(X), model.beta_


def test_eq10_when_nodes_do_not_exceed_samples():
    X, y = _problem(n=60)
    model = RELMRegressor(n_hidden=40, alpha=0.5, random_state=0).fit(X, y)
    H, beta = _hidden_and_beta(model, X)
    assert_allclose(beta, np.linalg.inv(H.T @ H + 0.5 * np.eye(40)) @ H.T @ y, rtol=1e-8)


def test_eq11_when_nodes_exceed_samples():
    X, y = _problem(n=30)
    model = RELMRegressor(n_hidden=80, alpha=0.5, random_state=0).fit(X, y)
    H, beta = _hidden_and_beta(model, X)
    assert_allclose(beta, H.T @ np.linalg.inv(H @ H.T + 0.5 * np.eye(30)) @ y, rtol=1e-8)
    # Eq. 10 and Eq. 11 are the same ridge solution (push-through identity).
    assert_allclose(beta, np.linalg.solve(H.T @ H + 0.5 * np.eye(80), H.T @ y), rtol=1e-6)


def test_zero_lambda_is_the_plain_elm():
    X, y = _problem(n=60)
    model = RELMRegressor(n_hidden=40, alpha=0.0, random_state=0).fit(X, y)
    H, beta = _hidden_and_beta(model, X)
    assert_allclose(beta, np.linalg.pinv(H) @ y, rtol=1e-6, atol=1e-9)


def test_inputs_are_standardized_so_units_do_not_matter():
    X, y = _problem()
    metres = RELMRegressor(random_state=3).fit(X, y).predict(X)
    millimetres = RELMRegressor(random_state=3).fit(X * 1000.0 + 3000.0, y).predict(
        X * 1000.0 + 3000.0)
    assert_allclose(metres, millimetres, rtol=1e-7, atol=1e-10)


def test_regularization_shrinks_the_output_weights():
    X, y = _problem()
    norms = [np.linalg.norm(RELMRegressor(n_hidden=50, alpha=a, random_state=0).fit(X, y).beta_)
             for a in (0.0, 0.1, 1.0, 10.0)]
    assert norms == sorted(norms, reverse=True)


def test_seeded_hidden_layer_is_reproducible():
    X, y = _problem()
    first = RELMRegressor(random_state=5).fit(X, y)
    second = RELMRegressor(random_state=5).fit(X, y)
    other = RELMRegressor(random_state=6).fit(X, y)
    assert np.array_equal(first.predict(X), second.predict(X))
    assert not np.array_equal(first.input_weights_, other.input_weights_)


def test_fits_a_smooth_function_well():
    X, y = _problem(n=200, seed=1)
    X_test, y_test = _problem(n=100, seed=2)
    model = RELMRegressor(n_hidden=100, alpha=1e-3, random_state=0).fit(X, y)
    assert model.score(X_test, y_test) > 0.95


@pytest.mark.parametrize('kwargs, message', [
    ({'n_hidden': 0}, 'n_hidden: expected a positive integer'),
    ({'alpha': -1.0}, r'alpha: expected a number >= 0'),
    ({'activation': 'relu'}, 'activation: expected one of'),
])
def test_bad_hyperparameters_are_refused_at_fit(kwargs, message):
    X, y = _problem()
    with pytest.raises(ValueError, match=message):
        RELMRegressor(**kwargs).fit(X, y)


@pytest.mark.parametrize('activation', ACTIVATIONS)
@pytest.mark.parametrize('single_output', [False, True])
def test_one_row_is_predicted_as_in_a_batch(activation, single_output):
    # A corrected pose asks for one row (sigmoid and tanh take folded weights for it), the
    # evaluations for many: the same answers, whatever the activation and target shape.
    X, y = _problem(n=80)
    y = y[:, 0] if single_output else y
    model = RELMRegressor(n_hidden=60, activation=activation, random_state=0).fit(X, y)
    batch = model.predict_unchecked(X)
    for row in range(0, len(X), 7):
        one = model.predict_unchecked(X[row:row + 1])
        assert one.shape == batch[row:row + 1].shape
        assert_allclose(one, batch[row:row + 1], rtol=1e-12, atol=1e-13)


def test_one_row_follows_a_refit_and_a_new_activation():
    # Whatever is kept for one row must not outlive the weights or the activation it was made of.
    X, y = _problem(n=80)
    model = RELMRegressor(n_hidden=60, random_state=0).fit(X, y)
    model.predict_unchecked(X[:1])
    for change in ({'random_state': 1}, {'alpha': 1e-3}, {'activation': 'tanh'}):
        model.set_params(**change).fit(X, y)
        assert_allclose(model.predict_unchecked(X[:1]), model.predict_unchecked(X)[:1],
                        rtol=1e-12, atol=1e-13)
    model.set_params(activation='sigmoid')   # the same weights, a different activation
    assert_allclose(model.predict_unchecked(X[:1]), model._hidden(X[:1]) @ model.beta_,
                    rtol=1e-12, atol=1e-13)
