# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Regularized extreme learning machine (RELM, section 4 of the ELGA-RELM paper).

A single hidden layer with random, fixed input weights and biases; only the output weights
``beta`` are learned, in closed form (Eq. 9-11):

* ``L <= N``: ``beta = (H^T H + alpha I)^-1 H^T T``  (Eq. 10)
* ``L > N``:  ``beta = H^T (H H^T + alpha I)^-1 T``   (Eq. 11)

``alpha`` is the paper's λ; ``alpha = 0`` gives the plain ELM (Moore-Penrose solution). Inputs
are standardized with the training statistics: raw positions in metres or millimetres would
saturate the sigmoid.
"""

import numbers
import operator

from calib_ros.errors import ModelFileError
import numpy as np
import scipy.linalg
from sklearn.base import BaseEstimator, clone, MultiOutputMixin, RegressorMixin
from sklearn.utils import check_random_state
from sklearn.utils.validation import check_is_fitted, validate_data

ACTIVATIONS = ('sigmoid', 'tanh', 'gaussian', 'rbf')


def hidden_activation(name, z, gaussian_mean=0.0):
    """Apply activation ``name`` to the hidden pre-activations ``z``."""
    if name == 'sigmoid':
        # exp of a negative argument never overflows; this form is exact for both signs.
        return 0.5 * (1.0 + np.tanh(0.5 * z))
    if name == 'tanh':
        return np.tanh(z)
    if name == 'gaussian':
        return np.exp(-0.5 * (z - gaussian_mean) ** 2)
    raise ValueError(f'activation: expected one of {ACTIVATIONS}, got {name!r}')


class RELMRegressor(MultiOutputMixin, RegressorMixin, BaseEstimator):
    """
    Regularized extreme learning machine regressor.

    Parameters
    ----------
    n_hidden : int, default=140
        Number of hidden nodes L.
    alpha : float, default=1.0
        Regularization strength λ of Eq. 9; 0 gives the plain ELM.
    activation : {'sigmoid', 'tanh', 'gaussian', 'rbf'}, default='sigmoid'
        Hidden-node function. 'gaussian' is ``exp(-(z - gaussian_mean)**2 / 2)`` of the
        projection ``z = w.x + b`` (the paper's Gaussian(mean, 1)); 'rbf' is
        ``exp(-gamma_j * ||x - c_j||**2)`` around random centres.
    gaussian_mean : float, default=0.0
        Mean of the 'gaussian' activation; ignored by the others.
    random_state : int, RandomState instance or None, default=None
        Draws the input weights and biases (uniform in [-1, 1] and [0, 1]).

    Attributes
    ----------
    input_mean_, input_scale_ : ndarray of shape (n_features,)
        Standardization of the inputs, from the training data.
    input_weights_ : ndarray of shape (n_features, n_hidden)
        Random input weights (for 'rbf': the centres, one column per node).
    biases_ : ndarray of shape (n_hidden,)
        Random biases (for 'rbf': the widths gamma).
    beta_ : ndarray of shape (n_hidden, n_outputs) or (n_hidden,)
        Output weights.
    n_features_in_ : int
        Number of input features.

    """

    def __init__(self, n_hidden=140, alpha=1.0, activation='sigmoid', gaussian_mean=0.0,
                 random_state=None):
        self.n_hidden = n_hidden
        self.alpha = alpha
        self.activation = activation
        self.gaussian_mean = gaussian_mean
        self.random_state = random_state

    def _check_params(self):
        if (not isinstance(self.n_hidden, numbers.Integral) or isinstance(self.n_hidden, bool)
                or self.n_hidden < 1):
            raise ValueError(f'n_hidden: expected a positive integer, got {self.n_hidden!r}')
        if not isinstance(self.alpha, numbers.Real) or not self.alpha >= 0:
            raise ValueError(f'alpha: expected a number >= 0, got {self.alpha!r}')
        if self.activation not in ACTIVATIONS:
            raise ValueError(f'activation: expected one of {ACTIVATIONS}, '
                             f'got {self.activation!r}')

    def _hidden(self, X):
        Z = (X - self.input_mean_) / self.input_scale_
        if self.activation == 'rbf':
            distance2 = (np.einsum('ij,ij->i', Z, Z)[:, None]
                         - 2.0 * Z @ self.input_weights_
                         + np.einsum('ij,ij->j', self.input_weights_, self.input_weights_))
            return np.exp(-self.biases_ * np.maximum(distance2, 0.0))
        return hidden_activation(self.activation, Z @ self.input_weights_ + self.biases_,
                                 self.gaussian_mean)

    def _draw_hidden_layer(self, X, y):
        """Validate, draw the hidden layer from ``random_state``; return (X, y, H)."""
        self._check_params()
        X, y = validate_data(self, X, y, multi_output=True, y_numeric=True,
                             dtype=np.float64)
        rng = check_random_state(self.random_state)
        self.input_mean_ = X.mean(axis=0)
        scale = X.std(axis=0)
        self.input_scale_ = np.where(scale > 0, scale, 1.0)
        n_features = X.shape[1]
        self.input_weights_ = rng.uniform(-1.0, 1.0, size=(n_features, self.n_hidden))
        self.biases_ = rng.uniform(0.0, 1.0, size=self.n_hidden)
        return X, y, self._hidden(X)

    def fit_alphas(self, X, y, alphas) -> list:
        """
        Return one fitted copy of this RELM per ``alpha`` in ``alphas``, for a penalty search.

        The hidden layer depends on ``random_state`` and the data only, not on ``alpha``: it
        is drawn once, and every ``beta`` comes from one eigendecomposition of the Gram matrix
        of Eq. 10 (``H^T H``) or Eq. 11 (``H H^T``), whichever is smaller, as the same
        equations give it. Each copy equals ``fit`` with that ``alpha`` to rounding (for
        ``alpha > 0``; use ``fit`` for the plain ELM of ``alpha = 0``).
        """
        X, y, H = self._draw_hidden_layer(X, y)
        # The eigenvectors of the smaller Gram matrix, as Eq. 10 or 11 would solve with it.
        wide = H.shape[1] > H.shape[0]
        gram = H @ H.T if wide else H.T @ H
        values, vectors = np.linalg.eigh(gram)
        kept = values > np.finfo(float).eps * max(H.shape) * values[-1]
        values, vectors = values[kept], vectors[:, kept]
        projected = vectors.T @ (y if wide else H.T @ y)
        fitted = []
        for alpha in alphas:
            copy = clone(self).set_params(alpha=float(alpha))
            for name in ('n_features_in_', 'input_mean_', 'input_scale_', 'input_weights_',
                         'biases_'):
                setattr(copy, name, getattr(self, name))
            solved = vectors @ (projected / (values + alpha).reshape(-1, *[1] * (y.ndim - 1)))
            copy.beta_ = H.T @ solved if wide else solved
            fitted.append(copy)
        return fitted

    def fit(self, X, y):
        """Draw the hidden layer and solve for the output weights; return ``self``."""
        X, y, H = self._draw_hidden_layer(X, y)
        n_samples = H.shape[0]
        if self.alpha == 0:
            self.beta_ = scipy.linalg.lstsq(H, y)[0]
        elif self.n_hidden <= n_samples:
            gram = H.T @ H
            gram[np.diag_indices_from(gram)] += self.alpha
            self.beta_ = scipy.linalg.solve(gram, H.T @ y, assume_a='pos')
        else:
            gram = H @ H.T
            gram[np.diag_indices_from(gram)] += self.alpha
            self.beta_ = H.T @ scipy.linalg.solve(gram, y, assume_a='pos')
        return self

    def predict(self, X):
        """Predict the targets for ``X``."""
        check_is_fitted(self, 'beta_')
        X = validate_data(self, X, reset=False, dtype=np.float64)
        return self._hidden(X) @ self.beta_

    def predict_unchecked(self, X):
        """
        Predict for ``X`` that the caller has already made a float (N, n_features_in_) array.

        :meth:`predict` less scikit-learn's input checks, which cost more than the prediction
        itself: the calibration models call this once per corrected pose, on the features
        they built themselves (bench/bench_correction.py measures the pose's time).
        """
        if len(X) == 1 and self.activation in ('sigmoid', 'tanh'):
            constant, weights, biases, beta = self._folded()
            return (constant + np.tanh(X[0] @ weights + biases) @ beta)[np.newaxis]
        return self._hidden(X) @ self.beta_

    def _folded(self) -> tuple:
        """
        Return (c, W, b, beta) with which a row's prediction is ``c + tanh(x @ W + b) @ beta``.

        The input standardization goes into W and b, and for 'sigmoid', ``(1 + tanh(z / 2))
        / 2``, the halves too: five array operations for one row instead of nine (a corrected
        pose waits for them). Kept while the fitted arrays and the activation are the same.
        """
        fitted = (self.activation, self.input_mean_, self.input_scale_, self.input_weights_,
                  self.biases_, self.beta_)
        kept = getattr(self, '_folded_weights', None)
        if kept is None or any(map(operator.is_not, fitted, kept[0])):
            weights = self.input_weights_ / self.input_scale_[:, np.newaxis]
            biases = self.biases_ - (self.input_mean_ / self.input_scale_) @ self.input_weights_
            if self.activation == 'sigmoid':
                folded = (0.5 * self.beta_.sum(axis=0), 0.5 * weights, 0.5 * biases,
                          0.5 * self.beta_)
            else:
                folded = (np.zeros(self.beta_.shape[1:]), weights, biases, self.beta_)
            kept = self._folded_weights = (fitted, folded)
        return kept[1]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags


def relm_to_dict(relm: RELMRegressor) -> dict:
    """Return a fitted RELM as JSON types (settings, input scaling, weights)."""
    return {'n_hidden': relm.n_hidden, 'alpha': relm.alpha, 'activation': relm.activation,
            'gaussian_mean': relm.gaussian_mean, 'random_state': relm.random_state,
            'input_mean': relm.input_mean_.tolist(), 'input_scale': relm.input_scale_.tolist(),
            'input_weights': relm.input_weights_.tolist(), 'biases': relm.biases_.tolist(),
            'beta': relm.beta_.tolist()}


def relm_from_dict(state: dict, n_features: int) -> RELMRegressor:
    """Rebuild a fitted RELM from :func:`relm_to_dict`; ModelFileError if it is bad."""
    relm = RELMRegressor(n_hidden=int(state['n_hidden']), alpha=float(state['alpha']),
                         activation=state['activation'],
                         gaussian_mean=float(state['gaussian_mean']),
                         random_state=state['random_state'])
    relm._check_params()
    shapes = {'input_mean': (n_features,), 'input_scale': (n_features,),
              'input_weights': (n_features, relm.n_hidden), 'biases': (relm.n_hidden,),
              'beta': (relm.n_hidden, 3)}
    for key, shape in shapes.items():
        value = np.asarray(state[key], dtype=float)
        if value.shape != shape or not np.all(np.isfinite(value)):
            raise ModelFileError(f'residual.{key}: expected finite values of shape {shape}, '
                                 f'got shape {value.shape}')
        setattr(relm, f'{key}_', value)
    relm.n_features_in_ = n_features
    return relm
