# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The residual stage's candidates in joint space: corrections of the readings, and a GP.

A hydraulic arm's residual is often a function of a joint reading (a cylinder's sensor
scale, a rack's pitch): :class:`JointCorrection` fits splines (and periodic features of the
prismatic joints) of each reading, through the geometric model's joint Jacobian
(:func:`joint_jacobian`); :class:`JointGaussianProcess` models the residual as a Gaussian
process of the readings. :class:`~calib_ros.methods.residual.ResidualStage` chooses among
them and the RELMs by pose-disjoint CV.
"""

import warnings

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, RBF, WhiteKernel
from sklearn.preprocessing import SplineTransformer

#: Finite-difference step (rad or m) of the geometric model's joint Jacobian.
JACOBIAN_STEP = 1e-6


def joint_jacobian(predict, joints) -> np.ndarray:
    """Return d predict / d joints (N, 3, n) by central differences of any geometric model."""
    columns = []
    for index in range(joints.shape[1]):
        step = np.zeros(joints.shape[1])
        step[index] = JACOBIAN_STEP
        columns.append((predict(joints + step) - predict(joints - step)) / (2 * JACOBIAN_STEP))
    return np.stack(columns, axis=2)


class JointCorrection:
    """
    A correction of the joint readings, ``q' = q + dq(q)``, each joint's a function of its own.

    ``dq_j(q_j)`` is a cubic spline of ``n_knots`` uniform knots over the training range (the
    sensor's nonlinearity), plus for the prismatic joints a sine and a cosine of period
    ``period`` (a periodic, magnetostrictive error). It is fitted by ridge regression through
    the geometric model's joint Jacobian (``p(q + dq) ~ p(q) + J dq``) and predicted through
    the model itself.
    """

    def __init__(self, n_knots, period, alpha, low, high, periodic):
        self.n_knots, self.period, self.alpha = int(n_knots), period, float(alpha)
        self.low, self.high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
        self.periodic = np.asarray(periodic, dtype=bool)
        self._splines = SplineTransformer(self.n_knots, degree=3, extrapolation='constant',
                                          include_bias=True).fit(np.vstack([low, high]))

    def _blocks(self, joints) -> list:
        """Return each joint's features (N, k_j): its spline basis, its periodic pair."""
        basis = self._splines.transform(joints)
        width = basis.shape[1] // joints.shape[1]
        blocks = []
        for index in range(joints.shape[1]):
            block = [basis[:, index * width:(index + 1) * width]]
            if self.period is not None and self.periodic[index]:
                phase = 2 * np.pi * joints[:, index:index + 1] / self.period
                block += [np.sin(phase), np.cos(phase)]
            blocks.append(np.hstack(block))
        return blocks

    def design(self, joints, jacobian) -> np.ndarray:
        """Return the linear map (3N, F) from the coefficients to the position change."""
        return np.hstack([np.einsum('nk,nf->nkf', jacobian[:, :, index], block)
                          .reshape(-1, block.shape[1])
                          for index, block in enumerate(self._blocks(joints))])

    def fit_coefficients(self, design, residual) -> 'JointCorrection':
        """Solve the ridge problem for the coefficients; return ``self``."""
        target = residual.reshape(-1)
        self.coef_ = ridge_solutions(design.T @ design, design.T @ target, len(target),
                                     (self.alpha,))[0]
        return self

    def delta(self, joints) -> np.ndarray:
        """Return dq (N, n) at the readings."""
        blocks, out, start = self._blocks(joints), np.zeros(joints.shape), 0
        for index, block in enumerate(blocks):
            out[:, index] = block @ self.coef_[start:start + block.shape[1]]
            start += block.shape[1]
        return out

    def to_dict(self) -> dict:
        """Return JSON types."""
        return {'type': 'joint-correction', 'n_knots': self.n_knots, 'period': self.period,
                'alpha': self.alpha, 'low': self.low.tolist(), 'high': self.high.tolist(),
                'periodic': self.periodic.tolist(), 'coef': self.coef_.tolist()}

    @classmethod
    def from_dict(cls, state) -> 'JointCorrection':
        """Rebuild from :meth:`to_dict` output (KeyError or ValueError if malformed)."""
        model = cls(state['n_knots'], state['period'], state['alpha'], state['low'],
                    state['high'], state['periodic'])
        model.coef_ = np.asarray(state['coef'], dtype=float)
        expected = sum(block.shape[1] for block in model._blocks(np.vstack([model.low])))
        if model.coef_.shape != (expected,) or not np.all(np.isfinite(model.coef_)):
            raise ValueError(f'joint correction: expected {expected} finite coefficients')
        return model


class JointGaussianProcess:
    """
    The residual as a Gaussian process of the joint readings, with its predictive sigma.

    An anisotropic squared-exponential kernel (one length scale per joint) plus white noise,
    its hyperparameters by maximum likelihood (scikit-learn's GaussianProcessRegressor); the
    three axes share the kernel. Stored as the training samples and the fitted kernel, and
    rebuilt by a fit with that kernel held.
    """

    def __init__(self, kernel=None):
        # A stored kernel is held; without one, maximum likelihood from the prior's.
        self.kernel = kernel

    @staticmethod
    def kernel_for(n_joints):
        """Return the prior kernel: unit-ish amplitude, length scales of about a radian."""
        return (ConstantKernel(1.0, (1e-3, 1e3)) * RBF(np.ones(n_joints), (1e-2, 1e2))
                + WhiteKernel(0.1, (1e-6, 10.0)))

    def fit(self, joints, residual) -> 'JointGaussianProcess':
        """Fit on the training readings (N, n) and residuals (N, 3); return ``self``."""
        held = self.kernel is not None
        self.regressor = GaussianProcessRegressor(
            kernel=self.kernel if held else self.kernel_for(joints.shape[1]),
            normalize_y=True, optimizer=None if held else 'fmin_l_bfgs_b', random_state=0)
        with warnings.catch_warnings():
            # A length scale at its bound (a joint the residual does not depend on) is an
            # answer, not a problem.
            warnings.simplefilter('ignore', ConvergenceWarning)
            self.regressor.fit(joints, residual)
        self.joints_, self.residual_ = joints, residual
        return self

    def predict(self, joints, return_std=False):
        """Return the residual (N, 3), and with ``return_std`` its sigma (N, 3)."""
        return self.regressor.predict(joints, return_std=return_std)

    def to_dict(self) -> dict:
        """Return JSON types: the training samples and the fitted kernel's parameters."""
        return {'type': 'gaussian-process', 'joints': self.joints_.tolist(),
                'residual': self.residual_.tolist(),
                'theta': self.regressor.kernel_.theta.tolist()}

    @classmethod
    def from_dict(cls, state) -> 'JointGaussianProcess':
        """Rebuild from :meth:`to_dict` output: a fit with the stored kernel held."""
        joints = np.asarray(state['joints'], dtype=float)
        residual = np.asarray(state['residual'], dtype=float)
        if joints.ndim != 2 or residual.shape != (len(joints), 3):
            raise ValueError('gaussian process: joints (N, n) and residual (N, 3) expected')
        kernel = cls.kernel_for(joints.shape[1]).clone_with_theta(
            np.asarray(state['theta'], dtype=float))
        return cls(kernel).fit(joints, residual)


def ridge_solutions(gram, moment, n_rows, alphas) -> list:
    """
    Return the ridge coefficients for each penalty from ``A^T A`` and ``A^T y``.

    The columns are standardized first (a penalty per unit-variance column) and one
    eigendecomposition serves every penalty; from the Gram matrix, so that a fold's is the
    whole one less its test rows'.
    """
    scale = np.sqrt(np.maximum(np.diag(gram), 0.0) / n_rows)
    scale[scale == 0] = 1.0
    values, vectors = np.linalg.eigh(gram / np.outer(scale, scale))
    projected = vectors.T @ (moment / scale)
    return [vectors @ (projected / (np.maximum(values, 0.0) + n_rows * alpha)) / scale
            for alpha in alphas]
