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

from contextlib import contextmanager
import multiprocessing

from calib_ros.errors import (
    CalibrationError, CalibRosError, ConfigError, ModelFileError, ShapeError)
from calib_ros.kinematics.poe import roof_bolter_arm, SerialArm
from calib_ros.kinematics.roof_bolter import check_joints, RoofBolterKinematics
from calib_ros.methods.adjoint import AdjointCalibration
from calib_ros.methods.contract import resolved
from calib_ros.methods.elga import BinaryCoding, minimize_elga, PAPER_BIT_WIDTHS, STRATEGIES
from calib_ros.methods.lm import (
    BASE_NAMES, DEFAULT_IDENTIFIED, ExtendedModel, flag_outliers, Identifiability, LOSSES,
    minimize_lm, registered_base, SOLVERS)
from calib_ros.methods.relm import ACTIVATIONS, relm_from_dict, relm_to_dict, RELMRegressor
from calib_ros.methods.residual import relm_features, relm_width, ResidualStage
from calib_ros.methods.rigid import RigidCalibration
from calib_ros.methods.selection import clearly_better, pose_folds, POSE_TOLERANCE
from calib_ros.methods.serial_lm import SerialLMCalibration
from calib_ros.methods.stage_cv import cv_by_stage, memoized, STAGE_FOLDS
from calib_ros.metrics import evaluation
import numpy as np

#: The eight parameters the paper identifies (x6, y6, z6 are measured with the tracker).
PAPER_IDENTIFIED = ('a', 'b', 'c', 'd', 'e', 'f', 'g', 'h')
#: A RELM's inputs; 'cv': the stage gate's pose-disjoint CV chooses between the other two.
RELM_INPUTS = ('position', 'position+joints', 'cv')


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


class ElgaRelmCalibration:
    """
    Method A: ELGA geometric identification, then (``use_relm``) RELM compensation.

    Parameters
    ----------
    kinematics : RoofBolterKinematics, optional
    use_relm : bool
        False gives the method ``elga`` (geometric model alone).
    pop_size, maxiter, error_limit, resolution, bit_widths, strategy
        ELGA settings (:func:`calib_ros.methods.elga.minimize_elga`); lengths in metres.
    identified : sequence of str
        Parameters ELGA corrects, one bit width each.
    n_hidden, alpha, activation
        RELM settings (:class:`calib_ros.methods.relm.RELMRegressor`).
    relm_inputs : {'cv', 'position', 'position+joints'}
        The RELM's inputs: the ELGA-calibrated position (the paper), or it and the readings,
        or (default) whichever of the two the stage gate's pose-disjoint CV prefers: the
        readings let the RELM see errors that are functions of one sensor.
    stage_gate : bool
        Keep ELGA's parameters only if they beat the design values, and the RELM only if it
        beats ELGA, in a pose-disjoint CV (False: the paper's stages as they are).
    seed : int or None
        One seed for every random stage; None draws one and records it.

    """

    def __init__(self, kinematics=None, use_relm=True, pop_size=30, maxiter=50,
                 error_limit=0.1, resolution=1e-3, bit_widths=PAPER_BIT_WIDTHS, strategy='elga',
                 identified=PAPER_IDENTIFIED, n_hidden=140, alpha=1.0, activation='sigmoid',
                 relm_inputs='cv', stage_gate=True, seed=None):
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
        self.stage_gate = bool(stage_gate)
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
        if self.use_relm and self.relm_inputs == 'cv' and not self.stage_gate:
            raise ConfigError("relm_inputs 'cv' is chosen by the stage gate's CV: it needs "
                              "stage_gate (the paper's configuration: relm_inputs position)")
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
                'relm_inputs': self.relm_inputs, 'stage_gate': self.stage_gate}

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
        candidates = RELM_INPUTS[:-1] if self.relm_inputs == 'cv' else (self.relm_inputs,)
        self.params_, relms, self.elga_result_ = self._fit_stages(
            joints, measured, elga_seed, relm_seed, candidates)
        self.relm_inputs_ = candidates[0]
        self.stage_cv_ = None
        if self.stage_gate:
            self._gate_stages(joints, measured, elga_seed, relm_seed, candidates)
        self.relm_ = relms.get(self.relm_inputs_)
        if self.stage_cv_ is not None and 'relm' not in self.stage_cv_['kept']:
            self.relm_ = None
        if self.stage_cv_ is not None and 'elga' not in self.stage_cv_['kept']:
            self.params_ = self.kinematics.design_parameters.copy()
        return self

    def _fit_stages(self, joints, measured, elga_seed, relm_seed, candidates) -> tuple:
        """Return (parameters, {inputs: RELM} (none for elga), ELGA's result) on these samples."""
        objective = GeometricObjective(self.kinematics, joints, measured, self.identified)
        result = minimize_elga(objective, self.bit_widths, self.resolution, self.error_limit,
                               self.pop_size, self.maxiter, self.strategy, rng=elga_seed)
        params = objective.parameters(result.x)
        relms = {}
        if self.use_relm:
            geometric = self.kinematics.position(joints, params)
            for inputs in candidates:
                relms[inputs] = RELMRegressor(
                    self.n_hidden, self.alpha, self.activation, random_state=relm_seed).fit(
                    relm_features(geometric, joints, inputs), measured - geometric)
        return params, relms, result

    def _gate_stages(self, joints, measured, elga_seed, relm_seed, candidates):
        """
        Keep ELGA, then the RELM, only where pose-disjoint CV says each beats the one below.

        With several RELM input sets the CV also chooses among them (``relm_inputs_``).
        """
        folds = pose_folds(joints, STAGE_FOLDS, self.seed, fewer=True)
        if not folds:
            return
        kinematics = self.kinematics

        def fit_stages(train_joints, train_measured):
            params, relms, _ = self._fit_stages(train_joints, train_measured, elga_seed,
                                                relm_seed, candidates)

            def calibrated(relm, inputs):
                def predict(q):
                    geometric = kinematics.position(q, params)
                    return geometric + relm.predict_unchecked(
                        relm_features(geometric, q, inputs))
                return predict
            return [kinematics.position, lambda q: kinematics.position(q, params),
                    *(calibrated(relms[inputs], inputs) for inputs in relms)]

        cv = cv_by_stage(fit_stages, joints, measured, folds)
        self.stage_cv_ = {'nominal': cv[0], 'elga': cv[1]}
        if len(cv) > 2:
            self.stage_cv_['relm_inputs'] = dict(zip(candidates, cv[2:]))
            self.relm_inputs_ = candidates[int(np.argmin(cv[2:]))]
            self.stage_cv_['relm'] = min(cv[2:])
        kept = ['nominal']
        for name in ('elga', 'relm'):
            if name not in self.stage_cv_ or self.stage_cv_[name] >= self.stage_cv_[kept[-1]]:
                break   # each stage is fitted on the one below: none above a dropped one
            kept.append(name)
        self.stage_cv_['kept'] = kept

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
        return geometric + self.relm_.predict_unchecked(
            relm_features(geometric, joints, self.relm_inputs_))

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
            'residual': None if self.relm_ is None else {
                'type': 'relm', 'inputs': self.relm_inputs_, **relm_to_dict(self.relm_)},
            'stage_cv': self.stage_cv_,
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
            stage_cv = state['stage_cv']
            inputs = model.relm_inputs if residual is None else residual['inputs']
        except (KeyError, TypeError, ValueError) as err:
            raise ModelFileError(f'{method} model: malformed ({err!r})') from err
        if names != list(model.kinematics.parameter_names):
            raise ModelFileError(f'parameters.names: expected '
                                 f'{list(model.kinematics.parameter_names)}, got {names}')
        if identified.shape != (len(names),) or not np.all(np.isfinite(identified)):
            raise ModelFileError(f'parameters.identified: expected {len(names)} finite values')
        model.params_ = identified
        model.elga_result_ = _StoredElgaResult(elga)
        model.stage_cv_ = stage_cv
        if not model.use_relm and residual is not None:
            raise ModelFileError(f'{method} model: residual must be null')
        model.relm_ = None
        model.relm_inputs_ = inputs
        if residual is not None:
            if model.relm_inputs_ not in RELM_INPUTS[:-1]:
                raise ModelFileError(f'residual.inputs: expected one of {RELM_INPUTS[:-1]}, '
                                     f'got {model.relm_inputs_!r}')
            n_features = relm_width(model.relm_inputs_, model.kinematics.n_joints)
            try:
                model.relm_ = relm_from_dict(residual, n_features)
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


class LMCalibration(ResidualStage):
    """
    Methods ``lm``, ``lm-relm`` and ``elga-lm-relm``: least squares, then a residual stage.

    Parameters
    ----------
    kinematics : RoofBolterKinematics, optional
    residual : bool
        Consider a RELM residual stage: chosen and tuned by ``cv_folds``-fold cross-validation
        over whole poses of the training set among
        :data:`~calib_ros.methods.residual.RESIDUAL_GRID` and *none*; kept
        only if it beats the geometric model in CV.
    start : {'design', 'elga'}
        Start LM from the design values, or from ELGA's answer (``elga-lm-relm``).
    identified : sequence of str
        Names of :data:`~calib_ros.methods.lm.EXTENDED_NAMES` to fit; the others stay at their
        design values.
    estimate_base : bool
        The measured points are in the tracker's frame: fit the base-from-tracker transform
        too (the six :data:`BASE_NAMES`), from the rigid registration of the design model.
        Positions are then predicted in the tracker's frame, and ``base_`` is the fitted
        transform (the identity without it).
    solver, loss
        ``least_squares`` settings; a robust loss uses the trust-region solver.
    cv_folds : int
    seed : int or None

    """

    def __init__(self, kinematics=None, residual=True, start='design',
                 identified=DEFAULT_IDENTIFIED, estimate_base=False, solver='lm',
                 loss='linear', cv_folds=5, seed=None):
        self.kinematics = kinematics if kinematics is not None else RoofBolterKinematics()
        self.residual = bool(residual)
        self.start = start
        self.identified = tuple(identified)
        self.estimate_base = bool(estimate_base)
        self.solver = solver
        self.loss = loss
        self.cv_folds = int(cv_folds)
        self.seed = seed
        if start not in ('design', 'elga') or solver not in SOLVERS or loss not in LOSSES:
            raise ConfigError(f"start in ('design', 'elga'), solver in {SOLVERS} and loss in "
                              f'{LOSSES} required; got {start!r}, {solver!r}, {loss!r}')
        if self.cv_folds < 2:
            raise ConfigError(f'cv_folds: expected >= 2, got {self.cv_folds}')
        self._extended = ExtendedModel(self.kinematics)

    @property
    def method(self) -> str:
        """Return the method's name."""
        if self.start == 'elga':
            return 'elga-lm-relm'
        return 'lm-relm' if self.residual else 'lm'

    def settings(self) -> dict:
        """Return the constructor arguments as JSON types."""
        return {'residual': self.residual, 'start': self.start,
                'identified': list(self.identified), 'estimate_base': self.estimate_base,
                'solver': self.solver, 'loss': self.loss, 'cv_folds': self.cv_folds}

    def fit(self, joints, measured) -> 'LMCalibration':
        """Identify the parameters, then choose the residual stage by CV; return ``self``."""
        joints = check_joints(joints, self.kinematics.n_joints)
        measured = np.asarray(measured, dtype=float)
        if joints.shape[0] < 2 * self.cv_folds:
            raise CalibrationError(f'{self.method} needs at least {2 * self.cv_folds} samples, '
                                   f'got {joints.shape[0]}')
        if self.seed is None:
            self.seed = int(np.random.SeedSequence().generate_state(1)[0])
        base = registered_base(self.kinematics, joints, measured) if self.estimate_base else None
        self._extended = ExtendedModel(self.kinematics, base)
        identified = self.identified + (BASE_NAMES if self.estimate_base else ())
        x0 = self._extended.design.copy()
        if self.start == 'elga':
            # ELGA works in the base frame: on the points the registration brings there.
            in_base_frame = self._extended.base_transform(x0).inverse().apply(measured)
            elga = ElgaRelmCalibration(self.kinematics, use_relm=False, seed=self.seed)
            x0[:11] = elga.fit(joints, in_base_frame).params_
        # lm and lm-relm fit the same least squares and gate: on auto's folds, once.
        self.result_, self.stage_cv_ = memoized(
            lambda: self._fit_and_gate(joints, measured, identified, x0), 'lm',
            joints, measured, x0, (identified, self.solver, self.loss, self.estimate_base,
                                   self.seed))
        self.theta_ = self.result_['x'] if self.stage_cv_ is None or self.stage_cv_['kept'] \
            else self._extended.design.copy()
        self.base_ = self._extended.base_transform(self.theta_)
        self.outliers_ = flag_outliers(self.result_['residuals'])
        geometric = self.predict_geometric(joints)
        self.relm_, self.residual_cv_ = None, []
        if self.residual:
            self._choose_residual(joints, geometric, measured - geometric)
        return self

    def _fit_and_gate(self, joints, measured, identified, x0) -> tuple:
        """
        Return LM's result and its stage gate (None with too few poses to fold).

        The fit is kept only if it beats the rigid fit in pose-disjoint CV (the stage below).
        """
        extended, solver, loss = self._extended, self.solver, self.loss
        result = minimize_lm(extended, joints, measured, identified, x0, solver, loss)
        folds = pose_folds(joints, STAGE_FOLDS, self.seed, fewer=True)
        if not folds:
            return result, None
        arm, estimate = serial_arm(self.kinematics), self.estimate_base

        def fit_stages(train_joints, train_measured):
            result = minimize_lm(extended, train_joints, train_measured, identified, x0, solver,
                                 loss)
            # The rigid fit places the base and the target when the base is fitted.
            rigid = RigidCalibration(arm, estimate, estimate).fit(train_joints, train_measured)
            return [rigid.predict, lambda q: extended.position(q, result['x'])]

        bottom, fitted = cv_by_stage(fit_stages, joints, measured, folds)
        return result, {'rigid': bottom, 'least_squares': fitted, 'kept': fitted < bottom}

    def _check_fitted(self):
        if not hasattr(self, 'theta_'):
            raise CalibrationError(f'{self.method}: not fitted; call fit() first')

    def predict_nominal(self, joints) -> np.ndarray:
        """Return the design model's positions (N, 3), registered if the base is fitted."""
        joints = check_joints(joints, self.kinematics.n_joints)
        return self._extended.position(joints, self._extended.design)

    def predict_geometric(self, joints) -> np.ndarray:
        """Return the identified model's positions (N, 3)."""
        self._check_fitted()
        joints = check_joints(joints, self.kinematics.n_joints)
        return self._extended.position(joints, self.theta_)

    def position_covariance(self, joints) -> np.ndarray:
        """
        Return the predicted covariance (N, 3, 3) m^2 of the calibrated positions.

        The identified parameters' covariance carried through the Jacobian, plus the error no
        parameter explains: the residual stage's cross-validated RMSE on unseen poses (or
        LM's training RMSE without one), split evenly over the axes.
        """
        joints = check_joints(joints, self.kinematics.n_joints)
        result = self.result_
        free = [self._extended.names.index(name) for name in result['identified']]
        std = np.asarray(result['std'])
        covariance = np.asarray(result['correlation']) * np.outer(std, std)
        jacobian = self._extended.jacobian(joints, self.theta_)[:, :, free]
        return self._with_unexplained(jacobian @ covariance @ np.swapaxes(jacobian, 1, 2),
                                      joints, result['rmse'])

    def predict(self, joints) -> np.ndarray:
        """Return the calibrated positions (N, 3): identified model plus faded residual."""
        joints = check_joints(joints, self.kinematics.n_joints)
        return self._with_residual(joints)

    def to_dict(self) -> dict:
        """Return the fitted method as JSON types."""
        self._check_fitted()
        result = self.result_
        return {
            'settings': self.settings(), 'seed': self.seed,
            'parameters': {'names': list(self._extended.names),
                           'design': self._extended.design.tolist(),
                           'identified': self.theta_.tolist(),
                           'fitted': list(result['identified']),
                           'std': result['std'].tolist(),
                           'correlation': result['correlation'].tolist()},
            'identifiability': result['identifiability'].to_dict(),
            'lm': {'rmse': result['rmse'], 'nfev': result['nfev'], 'message': result['message'],
                   'method': result['method']},
            'stage_cv': self.stage_cv_,
            'outliers': {'rows': self.outliers_.tolist(),
                         'distance_mm': (np.linalg.norm(result['residuals'][self.outliers_],
                                                        axis=1) * 1e3).tolist()},
            **self._residual_state(),
        }

    @classmethod
    def from_dict(cls, state: dict, method: str, kinematics=None) -> 'LMCalibration':
        """Rebuild a fitted method from :meth:`to_dict` output; ModelFileError if bad."""
        try:
            model = cls(roof_bolter_kinematics(kinematics), seed=state['seed'],
                        **state['settings'])
            if model.method != method:
                raise ModelFileError(f'settings give {model.method!r}, not {method!r}')
            design = np.asarray(state['parameters']['design'], dtype=float)
            model._extended = ExtendedModel(model.kinematics,
                                            design[18:] if model.estimate_base else None)
            theta = np.asarray(state['parameters']['identified'], dtype=float)
            expected = len(model._extended.names)
            if (design.shape != (expected,) or theta.shape != (expected,)
                    or not np.all(np.isfinite(theta)) or not np.all(np.isfinite(design))):
                raise ModelFileError(f'parameters.design and .identified: expected {expected} '
                                     'finite values each')
            model.theta_ = theta
            model.base_ = model._extended.base_transform(theta)
            model.result_ = {'identified': tuple(state['parameters']['fitted']),
                             'std': np.asarray(state['parameters']['std'], dtype=float),
                             'correlation': np.asarray(state['parameters']['correlation'],
                                                       dtype=float),
                             'identifiability': Identifiability.from_dict(
                                 state['identifiability']),
                             'residuals': np.zeros((0, 3)), **state['lm']}
            model.outliers_ = np.asarray(state['outliers']['rows'], dtype=int)
            model.stage_cv_ = state['stage_cv']
            model._read_residual_state(state)
        except ModelFileError:
            raise
        except (KeyError, TypeError, ValueError, ConfigError) as err:
            raise ModelFileError(f'{method} model: malformed ({err!r})') from err
        return model


def roof_bolter_kinematics(robot=None) -> RoofBolterKinematics:
    """Return the Appendix-A kinematics of ``robot`` (None: the built-in); ConfigError if not."""
    if robot is None:
        return RoofBolterKinematics()
    if isinstance(robot, RoofBolterKinematics):
        return robot
    raise ConfigError(f'Method A (elga*) models the roof bolter of Appendix A only; robot '
                      f'{robot.name!r} is a {robot.n_joints}-joint serial arm')


def serial_arm(robot=None) -> SerialArm:
    """Return ``robot`` as a POE arm (the roof bolter's exact POE form by default)."""
    if isinstance(robot, SerialArm):
        return robot
    return roof_bolter_arm(roof_bolter_kinematics(robot))


def _elga(robot=None, **kwargs):
    return ElgaRelmCalibration(roof_bolter_kinematics(robot), use_relm=False, **kwargs)


def _elga_relm(robot=None, **kwargs):
    return ElgaRelmCalibration(roof_bolter_kinematics(robot), use_relm=True, **kwargs)


def _least_squares(residual):
    def factory(robot=None, **kwargs):
        if isinstance(robot, SerialArm):
            return SerialLMCalibration(robot, residual=residual, **kwargs)
        # The roof bolter's least-squares set always holds the target's offset (x6, y6, z6).
        kwargs.pop('estimate_tool', None)
        if 'compliance' in kwargs:
            raise ConfigError("the roof bolter's least squares has no joint compliance stage "
                              '(its Appendix-A parameters are what it fits)')
        return LMCalibration(roof_bolter_kinematics(robot), residual=residual, **kwargs)
    return factory


def _rigid(robot=None, **kwargs):
    return RigidCalibration(serial_arm(robot), **kwargs)


class _LeastSquaresFile:
    """Reads an ``lm`` or ``lm-relm`` model file: the roof bolter's, or any serial arm's."""

    @staticmethod
    def from_dict(state, method, kinematics=None):
        if isinstance(kinematics, SerialArm):
            return SerialLMCalibration.from_dict(state, method, kinematics)
        return LMCalibration.from_dict(state, method, kinematics)


class _RigidFile:
    """Reads a ``rigid`` model file, for the robot's POE form."""

    @staticmethod
    def from_dict(state, method, kinematics=None):
        return RigidCalibration.from_dict(state, method, serial_arm(kinematics))


def _elga_lm_relm(robot=None, **kwargs):
    kwargs.pop('estimate_tool', None)
    return LMCalibration(roof_bolter_kinematics(robot), residual=True, start='elga', **kwargs)


def _adjoint(regression):
    def factory(robot=None, **kwargs):
        return AdjointCalibration(serial_arm(robot), regression=regression, **kwargs)
    return factory


#: The least-squares methods (settings: solver, loss).
LM_METHODS = ('lm', 'lm-relm', 'elga-lm-relm')
#: Method name -> factory taking the robot and the method's settings as keyword arguments.
METHODS = {'rigid': _rigid, 'elga': _elga, 'elga-relm': _elga_relm,
           'lm': _least_squares(False), 'lm-relm': _least_squares(True),
           'elga-lm-relm': _elga_lm_relm, 'adjoint-ridge': _adjoint('ridge'),
           'adjoint-lasso': _adjoint('lasso'), 'adjoint-elasticnet': _adjoint('elasticnet')}
#: Method name -> class with ``from_dict(state, method, robot)``.
METHOD_CLASSES = {'rigid': _RigidFile, 'elga': ElgaRelmCalibration,
                  'elga-relm': ElgaRelmCalibration, 'lm': _LeastSquaresFile,
                  'lm-relm': _LeastSquaresFile, 'elga-lm-relm': LMCalibration,
                  'adjoint-ridge': AdjointCalibration, 'adjoint-lasso': AdjointCalibration,
                  'adjoint-elasticnet': AdjointCalibration}


#: The methods ``auto`` compares, in this order (ties go to the earlier one, the fast ones
#: come first, the rigid fit first of all: nothing is chosen that does not beat it); a name
#: with settings after a colon is that method so configured. The inner CVs that choose a
#: residual stage or a penalty use fewer folds than the methods alone (3; LASSO's exact path
#: 2; Elastic Net one l1_ratio): the outer CV judges each configuration as a whole, and on
#: every data set here LASSO and Elastic Net came within 0.05 mm of Ridge at 5 to 20 times
#: its cost. Ridge with its inputs chosen by an inner CV is not among them: it tied with
#: Ridge on every data set here at three times its cost.
AUTO_CANDIDATES = ('rigid', 'lm', 'adjoint-ridge', 'adjoint-ridge:degree=3', 'elga-relm',
                   'lm-relm:cv_folds=3', 'elga-lm-relm:cv_folds=3', 'adjoint-lasso:cv_folds=2',
                   'adjoint-elasticnet:cv_folds=3,l1_ratios=0.5')
#: How much worse (RMSE, on the same folds) than the leader a candidate of ``auto`` must be,
#: besides clearly worse fold by fold, to leave the race (from its third fold on).
RACE_MARGIN = 1.05


def _candidate(label) -> tuple:
    """Split an auto candidate label into (method name, settings)."""
    name, _, options = label.partition(':')
    settings = {}
    for option in filter(None, options.split(',')):
        key, _, value = option.partition('=')
        if key == 'l1_ratios':
            settings[key] = tuple(float(ratio) for ratio in value.split('/'))
        else:
            settings[key] = int(value) if value.isdigit() else value
    return name, settings


def _why(error) -> str:
    """Return why a candidate failed: a CalibRosError's message, else the exception's too."""
    return str(error) if isinstance(error, CalibRosError) else \
        f'{type(error).__name__}: {error}'


def _fold_error(job) -> tuple:
    """
    Fit an ``auto`` candidate on one fold; return (squared error on its test part, None).

    A candidate that cannot be fitted on the fold returns (None, why): a CalibRosError's
    message, or the type and text of any other exception, so that one candidate's failure
    takes only that candidate out of the ranking.
    """
    auto, label, joints, measured, train, test = job
    try:
        predicted = auto._make(label).fit(joints[train], measured[train]).predict(joints[test])
    except Exception as err:  # noqa: B902 - any failure of a candidate ranks it out, said why
        return None, _why(err)
    if not np.all(np.isfinite(predicted)):
        return None, 'it predicted non-finite points'
    return float(np.sum((predicted - measured[test]) ** 2)), None


@contextmanager
def _fold_pool(n_jobs, n_candidates):
    """
    Yield ``run(function, jobs)``: in this process, or in ``n_jobs`` forked ones.

    Forked, not spawned: the children need this process's imports and data, and starting
    fresh interpreters would cost seconds. Only for a process without other threads that a
    fork could leave in a bad state (the CLI, the calibrator's worker), so never by default.
    """
    if n_jobs == 1 or n_candidates == 1:
        yield lambda function, jobs: [function(job) for job in jobs]
        return
    with multiprocessing.get_context('fork').Pool(n_jobs) as pool:
        yield lambda function, jobs: pool.map(function, jobs, chunksize=1)


class _Race:
    """
    The folds' squared errors of ``auto``'s candidates, and which of them still run.

    A candidate leaves the race only when it is clearly worse than the leader, the one of
    the lowest mean error over the folds they both ran: by :func:`clearly_better` on the
    per-fold mean squared errors, and by more than :data:`RACE_MARGIN`.
    """

    def __init__(self, labels, fold_sizes):
        self.labels = list(labels)
        self.sizes = np.asarray(fold_sizes, dtype=float)
        self.sse = {label: {} for label in labels}     # label -> {fold: squared error}
        self.failed = {}                                # label -> (fold, why)
        self.dropped = {}                               # label -> why

    def record(self, label, fold, sse, error):
        """Record one fold's result of a candidate: its squared error, or why it failed."""
        if error is not None:
            self.failed[label] = (fold, error)
        else:
            self.sse[label][fold] = sse

    def running(self) -> list:
        """Return the candidates neither failed nor dropped."""
        return [label for label in self.labels
                if label not in self.failed and label not in self.dropped]

    def needs(self, label, fold) -> bool:
        """Return whether ``label`` runs and has no result on ``fold`` yet."""
        return label in self.running() and fold not in self.sse[label]

    def _mse(self, label, folds) -> np.ndarray:
        return np.array([self.sse[label][fold] / self.sizes[fold] for fold in folds])

    def _cv(self, label, folds=None) -> float:
        folds = sorted(self.sse[label]) if folds is None else folds
        return float(np.sqrt(sum(self.sse[label][fold] for fold in folds)
                             / self.sizes[list(folds)].sum()))

    def drop_the_clearly_worse(self, n_folds):
        """After ``n_folds`` folds, take out each candidate clearly worse than the leader."""
        folds = list(range(n_folds))
        running = [label for label in self.running() if len(self.sse[label]) == n_folds]
        if len(running) < 2:
            return
        leader = min(running, key=lambda label: self._cv(label, folds))
        margin = RACE_MARGIN * self._cv(leader, folds)
        for label in running:
            if label == leader or self._cv(label, folds) <= margin:
                continue
            if clearly_better(self._mse(leader, folds), self._mse(label, folds)):
                self.dropped[label] = (
                    f'dropped after {n_folds} folds: clearly worse than {leader} on them '
                    f'(CV {self._cv(label, folds) * 1e3:.3f} mm against '
                    f'{self._cv(leader, folds) * 1e3:.3f} mm, paired over the folds)')

    def _complete(self) -> list:
        return [label for label in self.running() if len(self.sse[label]) == len(self.sizes)]

    def resumable(self) -> list:
        """
        Take back into the race each dropped candidate that may beat the choice after all.

        That is one better than the choice on the folds they share, or better on its own
        folds than the choice on all of them: the leader it was dropped against may have
        fallen behind on the folds after.
        """
        complete = self._complete()
        if not complete:
            return []
        chosen = min(complete, key=self._cv)
        resumed = [label for label in self.dropped
                   if self._cv(label) < max(self._cv(chosen, sorted(self.sse[label])),
                                            self._cv(chosen))]
        for label in resumed:
            del self.dropped[label]
        return resumed

    def ranking(self) -> list:
        """Return a row per candidate, best first: its CV over the folds it ran, and why."""
        rows = []
        for label in self.labels:
            done = len(self.sse[label])
            folds = sorted(self.sse[label])
            row = {'method': label, 'cv_rmse': None, 'folds': done,
                   'fold_samples': [int(self.sizes[fold]) for fold in folds],
                   'fold_rmse': [float(np.sqrt(self.sse[label][fold] / self.sizes[fold]))
                                 for fold in folds]}
            if label in self.failed:
                fold, why = self.failed[label]
                row.update(error=why, stopped=f'failed in fold {fold + 1}: {why}')
                if done:
                    row['cv_rmse_partial'] = self._cv(label)
            elif label in self.dropped:
                row.update(cv_rmse_partial=self._cv(label), stopped=self.dropped[label])
            else:
                row.update(cv_rmse=self._cv(label), stopped=f'ran all {done} folds')
            rows.append(row)
        rows.sort(key=lambda row: (row['cv_rmse'] is None, row['cv_rmse'] or 0.0,
                                   -row['folds'], row.get('cv_rmse_partial', 0.0)))
        return rows


class AutoCalibration:
    """
    Method ``auto``: every applicable method, ranked by pose-disjoint cross-validation.

    The training samples are grouped by pose and split by :class:`~sklearn.model_selection.
    GroupKFold`, so a method is scored on poses it never saw. The best is fitted on all the
    training samples and is what this object predicts with and saves (its own method name);
    ``ranking_`` lists every candidate's CV RMSE (m).

    The candidates race through the folds together (:class:`_Race`): after the third fold
    and each one after it but the last, a candidate clearly worse than the leader on the
    folds so far (a paired test over the folds, and :data:`RACE_MARGIN`) is stopped; its row
    gives ``cv_rmse_partial`` over its ``folds``. The choice is by the whole CV among the
    candidates that ran every fold, and a stopped candidate that is better than the choice
    on the folds they share (or on its folds than the choice on all) runs the rest of its
    folds, until none is. A candidate that
    fails a fold, by any exception, is out (its ``error``); each row says in ``stopped``
    why it has the folds it has. With ``n_jobs`` > 1 the candidates of a fold are fitted in
    that many forked processes (the same ranking; for a process with no other threads,
    such as the command line).
    """

    def __init__(self, robot=None, candidates=AUTO_CANDIDATES, cv_folds=5,
                 pose_tolerance=POSE_TOLERANCE, estimate_base=False, estimate_tool=False,
                 n_jobs=1, seed=None):
        self.robot = robot
        self.n_jobs = int(n_jobs)
        # Measurements in the tracker's frame: only the methods that fit the frame apply.
        self.estimate = {'estimate_base': bool(estimate_base),
                         'estimate_tool': bool(estimate_tool)}
        self.candidates = tuple(candidates)
        self.cv_folds = int(cv_folds)
        self.pose_tolerance = float(pose_tolerance)
        self.seed = seed
        unknown = [label for label in self.candidates
                   if _candidate(label)[0] not in METHODS or label == 'auto']
        if unknown or not self.candidates:
            raise ConfigError(f'candidates: unknown {unknown}; choose from {AUTO_CANDIDATES}')
        if self.n_jobs < 1:
            raise ConfigError(f'n_jobs: expected >= 1, got {self.n_jobs}')

    def _make(self, label):
        name, settings = _candidate(label)
        if name.startswith('adjoint-') or name in LM_METHODS or name == 'rigid':
            settings = {**settings, **self.estimate}
        return METHODS[name](self.robot, seed=self.seed, **settings)

    def _applicable(self):
        labels = []
        for label in self.candidates:
            if any(self.estimate.values()) and _candidate(label)[0] in ('elga', 'elga-relm'):
                continue   # ELGA's model has neither the tracker frame nor all of the tool
            try:
                self._make(label)
            except ConfigError:
                continue   # Method A on another arm
            labels.append(label)
        return labels

    @property
    def method(self) -> str:
        """Return the chosen method's name once fitted, else 'auto'."""
        return self.chosen_.method if hasattr(self, 'chosen_') else 'auto'

    @property
    def kinematics(self):
        """Return the chosen method's robot once fitted, else the robot's nominal model."""
        if hasattr(self, 'chosen_'):
            return self.chosen_.kinematics
        return self._make(self._applicable()[0]).kinematics

    def fit(self, joints, measured) -> 'AutoCalibration':
        """Rank the candidates by CV, fit the best on everything; return ``self``."""
        joints = np.asarray(joints, dtype=float)
        measured = np.asarray(measured, dtype=float)
        if self.seed is None:
            self.seed = int(np.random.SeedSequence().generate_state(1)[0])
        folds = pose_folds(joints, self.cv_folds, tolerance=self.pose_tolerance, fewer=True)
        if not folds:
            raise CalibrationError('auto needs samples at 2 or more poses to cross-validate')
        labels = self._applicable()
        race = _Race(labels, [len(test) for _, test in folds])
        with _fold_pool(self.n_jobs, len(labels)) as pool:
            def run(fold, names):
                train, test = folds[fold]
                jobs = [(self, label, joints, measured, train, test) for label in names]
                for label, result in zip(names, pool(_fold_error, jobs)):
                    race.record(label, fold, *result)

            for fold in range(len(folds)):
                run(fold, race.running())
                if 2 <= fold < len(folds) - 1:
                    race.drop_the_clearly_worse(fold + 1)
            # A candidate dropped early that is better than the choice on the folds they
            # share runs the rest of its folds, and the choice is made again.
            while (resumed := race.resumable()):
                for fold in range(len(folds)):
                    pending = [label for label in resumed if race.needs(label, fold)]
                    if pending:
                        run(fold, pending)
        self.ranking_ = race.ranking()
        self.chosen_, self.chosen_label_ = None, None
        failures = {}
        for row in self.ranking_:
            if row['cv_rmse'] is None:
                continue
            try:
                self.chosen_ = self._make(row['method']).fit(joints, measured)
            except Exception as err:  # noqa: B902 - the next candidate is tried, said why
                failures[row['method']] = _why(err)
                continue
            self.chosen_label_ = row['method']
            break
        if self.chosen_ is None:
            raise CalibrationError('auto: no candidate could be fitted: ' + '; '.join(
                f'{row["method"]}: {row["stopped"]}' for row in self.ranking_) + ''.join(
                f'; {label} on all the samples: {why}' for label, why in failures.items()))
        for row in self.ranking_:
            if row['method'] in failures:
                row['stopped'] += f'; failed on all the samples: {failures[row["method"]]}'
        scored = [row for row in self.ranking_ if row['cv_rmse'] is not None]
        self.note_ = ('no candidate beat the rigid fit in pose-disjoint CV: auto returns the '
                      'rigid fit' if _candidate(self.chosen_label_)[0] == 'rigid'
                      and len(scored) > 1 else None)
        return self

    def predict(self, joints) -> np.ndarray:
        """Return the chosen method's calibrated positions."""
        return self.chosen_.predict(joints)

    def predict_geometric(self, joints) -> np.ndarray:
        """Return the chosen method's geometric positions."""
        return self.chosen_.predict_geometric(joints)

    def predict_nominal(self, joints) -> np.ndarray:
        """Return the nominal positions."""
        return self.chosen_.predict_nominal(joints)

    def to_dict(self) -> dict:
        """Return the chosen method's state with the ranking that chose it."""
        return {**self.chosen_.to_dict(), 'auto_ranking': self.ranking_,
                'auto_note': self.note_}


def identifiability_of(model):
    """Return what a fitted model's least-squares stage found identifiable, or None."""
    chosen = resolved(model)   # auto: the method it chose
    result = getattr(chosen, 'result_', None)
    if result is not None:
        return result['identifiability']
    fit = getattr(chosen, 'constant_fit_', None)
    if fit is not None:
        return fit.subspace.identifiability
    return getattr(chosen, 'identifiability_', None)


def evaluate_model(model, dataset) -> dict:
    """Return the ``evaluate --json`` object of ``model`` on ``dataset``: nominal vs model."""
    return evaluation(dataset.positions - model.predict_nominal(dataset.joints),
                      dataset.positions - model.predict(dataset.joints))


METHODS['auto'] = AutoCalibration


def applicable_methods(robot=None) -> list:
    """Return the names of the methods of :data:`METHODS` that can calibrate ``robot``."""
    names = []
    for name in sorted(METHODS):
        try:
            METHODS[name](robot)
        except ConfigError:
            continue
        names.append(name)
    return names


def check_method(name: str, robot=None) -> None:
    """Raise ConfigError, with the reason and the methods that do, unless ``name`` applies."""
    if name not in METHODS:
        raise ConfigError(f'method: expected one of {sorted(METHODS)}, got {name!r}')
    try:
        METHODS[name](robot)
    except ConfigError as err:
        robot_name = 'roof_bolter' if robot is None else robot.name
        raise ConfigError(f'method {name} does not apply to robot {robot_name!r}: {err}; '
                          f'methods that do: {", ".join(applicable_methods(robot))}') from err


def make_method(name: str, robot=None, **settings):
    """Build the calibration method ``name`` for ``robot`` with ``settings``."""
    if name not in METHODS:
        raise ConfigError(f'method: expected one of {sorted(METHODS)}, got {name!r}')
    return METHODS[name](robot, **settings)
