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
Calibration methods: fit on (joint readings, measured points), predict corrected points.

Every method has the same shape, so the CLI, the calibrator node and the experiments choose one
by name from :data:`METHODS`:

* ``fit(joints, measured)`` with joints (N, n_joints) in rad/m and measured points (N, 3) in m;
* ``predict(joints)``: the calibrated mast-end positions (N, 3) m;
* ``predict_geometric(joints)``: the identified kinematic model alone;
* ``to_dict()`` / ``from_dict()``: the method's part of the model file (JSON types only).

Method A of the ELGA-RELM paper is :class:`ElgaRelmCalibration`: ELGA identifies the
geometric parameters, then a RELM learns the residual ``E = P_r - P`` from the calibrated
position ``P`` (and optionally the joint readings).
"""

from calib_ros.core.adjoint import AdjointCalibration
from calib_ros.core.elga import BinaryCoding, minimize_elga, PAPER_BIT_WIDTHS, STRATEGIES
from calib_ros.core.errors import CalibrationError, ConfigError, ModelFileError, ShapeError
from calib_ros.core.kinematics import check_joints, RoofBolterKinematics
from calib_ros.core.metrics import evaluation
from calib_ros.core.poe import roof_bolter_arm, SerialArm
from calib_ros.core.relm import ACTIVATIONS, RELMRegressor
import numpy as np

#: The eight parameters the paper identifies (x6, y6, z6 are measured with the tracker).
PAPER_IDENTIFIED = ('a', 'b', 'c', 'd', 'e', 'f', 'g', 'h')
RELM_INPUTS = ('position', 'position+joints')


class GeometricObjective:
    """
    Vectorized training RMSE (Eq. 2) of parameter corrections, in metres.

    Because the mast-end position is affine in the parameters, the squared error of a
    correction ``delta`` is the quadratic form ``(r.r - 2 g.delta + delta.H.delta) / n`` with
    ``H = A^T A`` and ``g = A^T r`` precomputed: a whole population costs one small product.
    """

    def __init__(self, kinematics, joints, measured, identified=PAPER_IDENTIFIED, base=None):
        joints = check_joints(joints, kinematics.n_joints)
        measured = np.asarray(measured, dtype=float)
        if measured.shape != (joints.shape[0], 3):
            raise ShapeError(f'measured: expected shape ({joints.shape[0]}, 3), '
                             f'got {measured.shape}')
        names = list(kinematics.parameter_names)
        unknown = [name for name in identified if name not in names]
        if unknown:
            raise ConfigError(f'identified: unknown parameters {unknown}; known: {names}')
        self.indices = np.array([names.index(name) for name in identified])
        self.base = kinematics.design_parameters if base is None else np.asarray(base, float)
        design, offset = kinematics.position_model(joints)
        residual = (measured - design @ self.base - offset).reshape(-1)
        columns = design[:, :, self.indices].reshape(-1, self.indices.size)
        self.n_samples = joints.shape[0]
        self._rr = float(residual @ residual)
        self._g = columns.T @ residual
        self._h = columns.T @ columns

    def __call__(self, deltas) -> np.ndarray:
        """RMSE (M,) of corrections ``deltas`` (M, k) of the identified parameters."""
        deltas = np.atleast_2d(deltas)
        sse = self._rr - 2.0 * deltas @ self._g + np.einsum('mi,ij,mj->m', deltas, self._h, deltas)
        return np.sqrt(np.maximum(sse, 0.0) / self.n_samples)

    def parameters(self, delta) -> np.ndarray:
        """Return the full parameter vector for a correction of the identified ones."""
        params = self.base.copy()
        params[self.indices] += delta
        return params


def _spawn_seeds(seed, count):
    """Independent 32-bit seeds for each random stage, all derived from one ``seed``."""
    return [int(child.generate_state(1)[0])
            for child in np.random.SeedSequence(seed).spawn(count)]


def _relm_to_dict(relm: RELMRegressor) -> dict:
    return {'n_hidden': relm.n_hidden, 'alpha': relm.alpha, 'activation': relm.activation,
            'gaussian_mean': relm.gaussian_mean, 'random_state': relm.random_state,
            'input_mean': relm.input_mean_.tolist(), 'input_scale': relm.input_scale_.tolist(),
            'input_weights': relm.input_weights_.tolist(), 'biases': relm.biases_.tolist(),
            'beta': relm.beta_.tolist()}


def _relm_from_dict(state: dict, n_features: int) -> RELMRegressor:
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
        setattr(relm, f'{key}_' if key != 'input_weights' else 'input_weights_', value)
    relm.biases_ = np.asarray(state['biases'], dtype=float)
    relm.beta_ = np.asarray(state['beta'], dtype=float)
    relm.n_features_in_ = n_features
    return relm


class ElgaRelmCalibration:
    """
    Method A: ELGA geometric identification, then (``use_relm``) RELM compensation.

    Parameters
    ----------
    kinematics : RoofBolterKinematics, optional
    use_relm : bool
        False gives the method ``elga`` (geometric model alone).
    pop_size, maxiter, error_limit, resolution, bit_widths, strategy
        ELGA settings (:func:`calib_ros.core.elga.minimize_elga`); lengths in metres.
    identified : sequence of str
        Parameters ELGA corrects, one bit width each.
    n_hidden, alpha, activation
        RELM settings (:class:`calib_ros.core.relm.RELMRegressor`).
    relm_inputs : {'position', 'position+joints'}
        The RELM's inputs: the ELGA-calibrated position (the paper), or it and the readings.
    seed : int or None
        One seed for every random stage; None draws one and records it.

    """

    def __init__(self, kinematics=None, use_relm=True, pop_size=30, maxiter=50,
                 error_limit=0.1, resolution=1e-3, bit_widths=PAPER_BIT_WIDTHS, strategy='elga',
                 identified=PAPER_IDENTIFIED, n_hidden=140, alpha=1.0, activation='sigmoid',
                 relm_inputs='position', seed=None):
        self.kinematics = kinematics if kinematics is not None else RoofBolterKinematics()
        self.use_relm = bool(use_relm)
        self.pop_size = int(pop_size)
        self.maxiter = int(maxiter)
        self.error_limit = float(error_limit)
        self.resolution = float(resolution)
        self.bit_widths = tuple(int(width) for width in bit_widths)
        self.strategy = strategy
        self.identified = tuple(identified)
        self.n_hidden = int(n_hidden)
        self.alpha = float(alpha)
        self.activation = activation
        self.relm_inputs = relm_inputs
        self.seed = seed
        self._validate()

    @property
    def method(self) -> str:
        """Return the method's name in :data:`METHODS`."""
        return 'elga-relm' if self.use_relm else 'elga'

    def _validate(self):
        if len(self.bit_widths) != len(self.identified):
            raise ConfigError(f'bit_widths: expected one width per identified parameter '
                              f'({len(self.identified)}), got {len(self.bit_widths)}')
        BinaryCoding(self.bit_widths, self.resolution)
        if self.strategy not in STRATEGIES:
            raise ConfigError(f'strategy: expected one of {STRATEGIES}, got {self.strategy!r}')
        if self.relm_inputs not in RELM_INPUTS:
            raise ConfigError(f'relm_inputs: expected one of {RELM_INPUTS}, '
                              f'got {self.relm_inputs!r}')
        if self.activation not in ACTIVATIONS:
            raise ConfigError(f'activation: expected one of {ACTIVATIONS}, '
                              f'got {self.activation!r}')
        if self.n_hidden < 1 or self.alpha < 0 or self.pop_size < 2 or self.maxiter < 1:
            raise ConfigError('n_hidden >= 1, alpha >= 0, pop_size >= 2 and maxiter >= 1 '
                              f'required; got {self.n_hidden}, {self.alpha}, {self.pop_size}, '
                              f'{self.maxiter}')

    def settings(self) -> dict:
        """Return the constructor arguments as JSON types."""
        return {'pop_size': self.pop_size, 'maxiter': self.maxiter,
                'error_limit': self.error_limit, 'resolution': self.resolution,
                'bit_widths': list(self.bit_widths), 'strategy': self.strategy,
                'identified': list(self.identified), 'n_hidden': self.n_hidden,
                'alpha': self.alpha, 'activation': self.activation,
                'relm_inputs': self.relm_inputs}

    def _relm_features(self, geometric, joints):
        if self.relm_inputs == 'position':
            return geometric
        return np.hstack([geometric, joints])

    def fit(self, joints, measured) -> 'ElgaRelmCalibration':
        """Identify the geometric parameters, then fit the residual model; return ``self``."""
        joints = check_joints(joints, self.kinematics.n_joints)
        measured = np.asarray(measured, dtype=float)
        minimum = 2 if not self.use_relm else 3
        if joints.shape[0] < minimum:
            raise CalibrationError(f'{self.method} needs at least {minimum} samples, '
                                   f'got {joints.shape[0]}')
        if self.seed is None:
            self.seed = int(np.random.SeedSequence().generate_state(1)[0])
        elga_seed, relm_seed = _spawn_seeds(self.seed, 2)
        objective = GeometricObjective(self.kinematics, joints, measured, self.identified)
        self.elga_result_ = minimize_elga(
            objective, self.bit_widths, self.resolution, self.error_limit, self.pop_size,
            self.maxiter, self.strategy, rng=elga_seed)
        self.params_ = objective.parameters(self.elga_result_.x)
        self.relm_ = None
        if self.use_relm:
            geometric = self.kinematics.position(joints, self.params_)
            self.relm_ = RELMRegressor(self.n_hidden, self.alpha, self.activation,
                                       random_state=relm_seed)
            self.relm_.fit(self._relm_features(geometric, joints), measured - geometric)
        return self

    def _check_fitted(self):
        if not hasattr(self, 'params_'):
            raise CalibrationError(f'{self.method}: not fitted; call fit() first')

    def predict_geometric(self, joints) -> np.ndarray:
        """Return the mast-end positions (N, 3) of the identified kinematic model."""
        self._check_fitted()
        return self.kinematics.position(check_joints(joints, self.kinematics.n_joints),
                                        self.params_)

    def predict_nominal(self, joints) -> np.ndarray:
        """Return the mast-end positions (N, 3) of the design parameters."""
        return self.kinematics.position(check_joints(joints, self.kinematics.n_joints))

    def predict(self, joints) -> np.ndarray:
        """Predict the mast-end positions (N, 3): identified model plus learned residual."""
        joints = check_joints(joints, self.kinematics.n_joints)
        geometric = self.predict_geometric(joints)
        if self.relm_ is None:
            return geometric
        return geometric + self.relm_.predict(self._relm_features(geometric, joints))

    def to_dict(self) -> dict:
        """Return the fitted method as JSON types (the model file's method part)."""
        self._check_fitted()
        result = self.elga_result_
        return {
            'settings': self.settings(),
            'seed': self.seed,
            'parameters': {'names': list(self.kinematics.parameter_names),
                           'design': self.kinematics.design_parameters.tolist(),
                           'identified': self.params_.tolist()},
            'elga': {'rmse': result.fun, 'fitness': result.fitness, 'nit': result.nit,
                     'nfev': result.nfev, 'message': result.message,
                     'history': {key: value.tolist() for key, value in result.history.items()}},
            'residual': None if self.relm_ is None else {'type': 'relm',
                                                         **_relm_to_dict(self.relm_)},
        }

    @classmethod
    def from_dict(cls, state: dict, method: str, kinematics=None) -> 'ElgaRelmCalibration':
        """Rebuild a fitted method from :meth:`to_dict` output; raise ModelFileError if bad."""
        kinematics = roof_bolter_kinematics(kinematics)
        try:
            model = cls(kinematics, use_relm=(method == 'elga-relm'), seed=state['seed'],
                        **state['settings'])
            names = list(state['parameters']['names'])
            identified = np.asarray(state['parameters']['identified'], dtype=float)
            elga = state['elga']
            residual = state['residual']
        except (KeyError, TypeError, ValueError) as err:
            raise ModelFileError(f'{method} model: malformed ({err!r})') from err
        if names != list(model.kinematics.parameter_names):
            raise ModelFileError(f'parameters.names: expected '
                                 f'{list(model.kinematics.parameter_names)}, got {names}')
        if identified.shape != (len(names),) or not np.all(np.isfinite(identified)):
            raise ModelFileError(f'parameters.identified: expected {len(names)} finite values')
        model.params_ = identified
        model.elga_result_ = _StoredElgaResult(elga)
        if model.use_relm != (residual is not None):
            raise ModelFileError(f'{method} model: residual must be '
                                 f'{"present" if model.use_relm else "null"}')
        model.relm_ = None
        if residual is not None:
            n_features = 3 if model.relm_inputs == 'position' else 3 + model.kinematics.n_joints
            try:
                model.relm_ = _relm_from_dict(residual, n_features)
            except (KeyError, TypeError, ValueError) as err:
                if isinstance(err, ModelFileError):
                    raise
                raise ModelFileError(f'residual: malformed ({err!r})') from err
        return model


class _StoredElgaResult:
    """The ELGA summary read back from a model file (no bits: they are not stored)."""

    def __init__(self, state):
        self.fun = float(state['rmse'])
        self.fitness = float(state['fitness'])
        self.nit = int(state['nit'])
        self.nfev = int(state['nfev'])
        self.message = str(state['message'])
        self.history = {key: np.asarray(value, dtype=float)
                        for key, value in state['history'].items()}


def roof_bolter_kinematics(robot=None) -> RoofBolterKinematics:
    """Return the Appendix-A kinematics of ``robot``; ConfigError for another arm."""
    if robot is None:
        return RoofBolterKinematics()
    if isinstance(robot, RoofBolterKinematics):
        return robot
    reference = RoofBolterKinematics()
    if robot.name == reference.name and tuple(robot.joint_names) == reference.joint_names:
        return reference
    raise ConfigError(f'Method A (elga, elga-relm) models the roof bolter of Appendix A only; '
                      f'robot {robot.name!r} needs an adjoint-* method')


def serial_arm(robot=None) -> SerialArm:
    """Return ``robot`` as a POE arm (the roof bolter's exact POE form by default)."""
    return robot if isinstance(robot, SerialArm) else roof_bolter_arm(robot)


def _elga(robot=None, **kwargs):
    return ElgaRelmCalibration(roof_bolter_kinematics(robot), use_relm=False, **kwargs)


def _elga_relm(robot=None, **kwargs):
    return ElgaRelmCalibration(roof_bolter_kinematics(robot), use_relm=True, **kwargs)


def _adjoint(regression):
    def factory(robot=None, **kwargs):
        return AdjointCalibration(serial_arm(robot), regression=regression, **kwargs)
    return factory


#: Method name -> factory taking the robot and the method's settings as keyword arguments.
METHODS = {'elga': _elga, 'elga-relm': _elga_relm, 'adjoint-ridge': _adjoint('ridge'),
           'adjoint-lasso': _adjoint('lasso'), 'adjoint-elasticnet': _adjoint('elasticnet')}
#: Method name -> class with ``from_dict(state, method, robot)``.
METHOD_CLASSES = {'elga': ElgaRelmCalibration, 'elga-relm': ElgaRelmCalibration,
                  'adjoint-ridge': AdjointCalibration, 'adjoint-lasso': AdjointCalibration,
                  'adjoint-elasticnet': AdjointCalibration}


def evaluate_model(model, dataset) -> dict:
    """Return the ``evaluate --json`` object of ``model`` on ``dataset``: nominal vs model."""
    return evaluation(dataset.positions - model.predict_nominal(dataset.joints),
                      dataset.positions - model.predict(dataset.joints))


def make_method(name: str, robot=None, **settings):
    """Build the calibration method ``name`` for ``robot`` with ``settings``."""
    if name not in METHODS:
        raise ConfigError(f'method: expected one of {sorted(METHODS)}, got {name!r}')
    return METHODS[name](robot, **settings)
