# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Method A of the ELGA-RELM paper: ELGA identifies the geometric parameters, then a RELM.

The RELM learns the residual ``E = P_r - P`` from the calibrated position ``P`` (and
optionally the joint readings); a stage gate keeps each stage only where its pose-disjoint
CV beats the one below.
"""

from calib_ros.errors import CalibrationError, ConfigError, ModelFileError
from calib_ros.kinematics.roof_bolter import RoofBolterKinematics
from calib_ros.kinematics.transforms import check_joints
from calib_ros.methods.arm_forms import roof_bolter_kinematics
from calib_ros.methods.contract import check_settings, NotFittedError
from calib_ros.methods.elga import (
    BinaryCoding, GeometricObjective, minimize_elga, PAPER_BIT_WIDTHS, PAPER_IDENTIFIED,
    STRATEGIES)
from calib_ros.methods.model_state import constructor_settings
from calib_ros.methods.relm import ACTIVATIONS, relm_from_dict, relm_to_dict, RELMRegressor
from calib_ros.methods.residual import relm_features, relm_width
from calib_ros.methods.selection import extrapolation_folds, pose_folds, vetoes
from calib_ros.methods.spec import MethodSpec, PAPER_STAGES, RaceEntry, Setting
from calib_ros.methods.stage_cv import cv_by_stage, held_out_by_stage, STAGE_FOLDS
from calib_ros.metrics import MM
import numpy as np
from scipy.optimize import OptimizeResult
from sklearn.base import BaseEstimator


#: A RELM's inputs; 'cv': the stage gate's pose-disjoint CV chooses between the other two.
RELM_INPUTS = ('position', 'position+joints', 'cv')


def spawn_seeds(seed, count):
    """Independent 32-bit seeds for each random stage, all derived from one ``seed``."""
    return [int(child.generate_state(1)[0])
            for child in np.random.SeedSequence(seed).spawn(count)]


class ElgaRelmCalibration(BaseEstimator):
    """
    Method A: ELGA geometric identification, then (``use_relm``) RELM compensation.

    Parameters
    ----------
    robot : RoofBolterKinematics, optional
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
        One seed for every random stage; None: each fit draws one, kept as ``seed_``.

    """

    def __init__(self, robot=None, use_relm=True, pop_size=30, maxiter=50,
                 error_limit=0.1, resolution=1e-3, bit_widths=PAPER_BIT_WIDTHS, strategy='elga',
                 identified=PAPER_IDENTIFIED, n_hidden=140, alpha=1.0, activation='sigmoid',
                 relm_inputs='cv', stage_gate=True, seed=None):
        # As given (scikit-learn's convention): fit and from_dict check them.
        self.robot = robot
        self.use_relm = use_relm
        self.pop_size = pop_size
        self.maxiter = maxiter
        self.error_limit = error_limit
        self.resolution = resolution
        self.bit_widths = bit_widths
        self.strategy = strategy
        self.identified = identified
        self.n_hidden = n_hidden
        self.alpha = alpha
        self.activation = activation
        self.relm_inputs = relm_inputs
        self.stage_gate = stage_gate
        self.seed = seed

    @property
    def kinematics(self) -> RoofBolterKinematics:
        """Return the Appendix-A kinematics of ``robot`` (None: the built-in roof bolter)."""
        return roof_bolter_kinematics(self.robot)

    @property
    def method(self) -> str:
        """Return the method's name (its spec's, in :data:`SPECS`)."""
        return 'elga-relm' if self.use_relm else 'elga'

    def _widths(self) -> tuple:
        return tuple(int(width) for width in self.bit_widths)

    def _check_settings(self):
        """Raise ConfigError for a setting it cannot take (through contract.check_settings)."""
        if len(self.bit_widths) != len(self.identified):
            raise ConfigError(f'bit_widths: expected one width per identified parameter '
                              f'({len(self.identified)}), got {len(self.bit_widths)}')
        BinaryCoding(self._widths(), self.resolution)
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

    def fit(self, joints, measured, sessions=None) -> 'ElgaRelmCalibration':
        """
        Identify the geometric parameters, then fit the residual model; return ``self``.

        ``sessions`` (N,) labels the samples' sessions: the stage gate also holds each
        session out where there are several.
        """
        check_settings(self, self._check_settings)
        joints = check_joints(joints, self.kinematics.n_joints)
        measured = np.asarray(measured, dtype=float)
        minimum = 2 if not self.use_relm else 3
        if joints.shape[0] < minimum:
            raise CalibrationError(f'{self.method} needs at least {minimum} samples, '
                                   f'got {joints.shape[0]}')
        # The constructor's seed stays as given (scikit-learn's random_state): the seed
        # the fit used, drawn where none was given, is seed_ (and in the model file).
        self.seed_ = self.seed if self.seed is not None else \
            int(np.random.SeedSequence().generate_state(1)[0])
        elga_seed, relm_seed = spawn_seeds(self.seed_, 2)
        candidates = RELM_INPUTS[:-1] if self.relm_inputs == 'cv' else (self.relm_inputs,)
        self.params_, relms, self.elga_result_ = self._fit_stages(
            joints, measured, elga_seed, relm_seed, candidates)
        self.relm_inputs_ = candidates[0]
        self.stage_cv_ = None
        if self.stage_gate:
            self._gate_stages(joints, measured, elga_seed, relm_seed, candidates, sessions)
        self.relm_ = relms.get(self.relm_inputs_)
        if self.stage_cv_ is not None and 'relm' not in self.stage_cv_['kept']:
            self.relm_ = None
        if self.stage_cv_ is not None and 'elga' not in self.stage_cv_['kept']:
            self.params_ = self.kinematics.design_parameters.copy()
        return self

    def _fit_stages(self, joints, measured, elga_seed, relm_seed, candidates) -> tuple:
        """Return (parameters, {inputs: RELM} (none for elga), ELGA's result) on these samples."""
        objective = GeometricObjective(self.kinematics, joints, measured, self.identified)
        result = minimize_elga(objective, self._widths(), self.resolution, self.error_limit,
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

    def _gate_stages(self, joints, measured, elga_seed, relm_seed, candidates, sessions):
        """
        Keep ELGA, then the RELM, only where pose-disjoint CV says each beats the one below.

        With several RELM input sets the CV also chooses among them (``relm_inputs_``). A
        stage clearly worse beyond the trained ranges than the better of the design and ELGA
        there (:func:`~calib_ros.methods.selection.vetoes`, on the extrapolation folds) is
        not kept either: ``extrapolation`` holds each stage's figure, ``vetoed`` why.
        """
        folds = pose_folds(joints, STAGE_FOLDS, self.seed_, fewer=True)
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
        labels = ['nominal', 'elga', *(f'relm {inputs}' for inputs in candidates[:len(cv) - 2])]
        beyond = held_out_by_stage(fit_stages, joints, measured,
                                   extrapolation_folds(joints, sessions))
        extrapolation = None if beyond is None else dict(zip(labels, beyond))
        vetoed = vetoes(extrapolation, geometric=('nominal', 'elga'), order=labels)
        self.stage_cv_ = {'nominal': cv[0], 'elga': cv[1],
                          'extrapolation': None if beyond is None else
                          {label: rms for label, (rms, _) in extrapolation.items()},
                          'vetoed': vetoed}
        allowed = [index for index in range(len(cv) - 2)
                   if f'relm {candidates[index]}' not in vetoed]
        if len(cv) > 2:
            self.stage_cv_['relm_inputs'] = dict(zip(candidates, cv[2:]))
            if allowed:
                best = min(allowed, key=lambda index: cv[2 + index])
                self.relm_inputs_ = candidates[best]
                self.stage_cv_['relm'] = cv[2 + best]
        kept = ['nominal']
        for name in ('elga', 'relm'):
            if name not in self.stage_cv_ or self.stage_cv_[name] >= self.stage_cv_[kept[-1]] \
                    or name in vetoed:
                break   # each stage is fitted on the one below: none above a dropped one
            kept.append(name)
        self.stage_cv_['kept'] = kept

    def _check_fitted(self):
        if not hasattr(self, 'params_'):
            raise NotFittedError(f'{self.method}: not fitted; call fit() first')

    def beyond_range_rmse(self):
        """
        Return the RMS distance (m) its gate measured beyond the trained ranges, or None.

        The stages it kept, on the range folds; None without a gate or without the folds.
        """
        self._check_fitted()
        gate = self.stage_cv_
        if gate is None or not gate['extrapolation']:
            return None
        last = gate['kept'][-1]
        return gate['extrapolation'][f'relm {self.relm_inputs_}' if last == 'relm' else last]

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

    def summary_lines(self, warnings=True) -> list:
        """Return the report's lines: ELGA's corrections and the stages the gate kept (mm)."""
        self._check_fitted()
        names = self.kinematics.parameter_names
        delta = (self.params_ - self.kinematics.design_parameters) * MM
        lines = ['ELGA training RMSE {:.2f} mm; identified corrections (mm): '.format(
            self.elga_result_.fun * MM) + ', '.join(
                f'Δ{name} {value:+.0f}' for name, value in zip(names, delta)
                if name in self.identified)]
        gate = self.stage_cv_
        if gate is not None:
            lines.append('stages kept by pose-disjoint CV: ' + ' -> '.join(gate['kept']) + ' ('
                         + ', '.join(f'{name} {gate[name] * MM:.2f} mm' for name in
                                     ('nominal', 'elga', 'relm') if name in gate) + ')')
            beyond = gate['extrapolation']
            if beyond:
                lines.append('beyond the trained ranges (range-disjoint CV RMSE, mm): '
                             + ', '.join(f'{label} {value * MM:.2f}'
                                         + (' (vetoed)' * (label in gate['vetoed']))
                                         for label, value in beyond.items()))
        return lines

    def to_dict(self) -> dict:
        """Return the fitted method as JSON types (the model file's method part)."""
        self._check_fitted()
        result = self.elga_result_
        return {
            'settings': constructor_settings(self, leave_out=('use_relm',)),
            'seed': self.seed_,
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
            check_settings(model, model._check_settings)
            model.seed_ = model.seed   # the seed its fit used
            names = list(state['parameters']['names'])
            identified = np.asarray(state['parameters']['identified'], dtype=float)
            elga = state['elga']
            residual = state['residual']
            stage_cv = state['stage_cv']
            inputs = model.relm_inputs if residual is None else residual['inputs']
        except (KeyError, TypeError, ValueError, ConfigError) as err:
            raise ModelFileError(f'{method} model: malformed ({err!r})') from err
        if names != list(model.kinematics.parameter_names):
            raise ModelFileError(f'parameters.names: expected '
                                 f'{list(model.kinematics.parameter_names)}, got {names}')
        if identified.shape != (len(names),) or not np.all(np.isfinite(identified)):
            raise ModelFileError(f'parameters.identified: expected {len(names)} finite values')
        model.params_ = identified
        model.elga_result_ = _stored_elga_result(elga)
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


def _stored_elga_result(state) -> OptimizeResult:
    """Return the ELGA summary a model file keeps (no x and no bits: they are not stored)."""
    return OptimizeResult(fun=float(state['rmse']), fitness=float(state['fitness']),
                          nit=int(state['nit']), nfev=int(state['nfev']),
                          message=str(state['message']),
                          history={key: np.asarray(value, dtype=float)
                                   for key, value in state['history'].items()})


ELGA_SETTINGS = (
    Setting('elga_pop_size', 30, 'the ELGA population.', '--pop-size', 'pop_size', low=2,
            high=100000),
    Setting('elga_generations', 50, 'the ELGA generations.', '--generations', 'maxiter',
            low=1, high=100000),
    Setting('elga_error_limit', 0.1, 'the ELGA error limit (fitness = limit - RMSE).',
            '--error-limit', 'error_limit', low=1e-6, high=100.0, units='m', cli_units='mm',
            cli_per_unit=1000.0),
    Setting('elga_resolution', 0.001, 'the ELGA coding resolution of the parameters.',
            '--resolution', 'resolution', low=1e-9, high=1.0, units='m', cli_units='mm',
            cli_per_unit=1000.0))
RELM_SETTINGS = (
    Setting('relm_hidden_nodes', 140, 'the RELM hidden nodes.', '--hidden-nodes', 'n_hidden',
            low=1, high=100000),
    Setting('relm_lambda', 1.0, 'the RELM regularization (0: plain ELM).', '--lambda',
            'alpha', low=0.0),
    Setting('relm_activation', 'sigmoid', 'the RELM activation.', '--activation',
            'activation', choices=tuple(ACTIVATIONS)),
    Setting('relm_inputs', 'cv', 'the RELM inputs (cv: the position, as the paper, or with the '
            'readings, by pose-disjoint CV).', '--relm-inputs', 'relm_inputs',
            choices=RELM_INPUTS))


def _arguments(chosen, arguments) -> dict:
    paper = chosen['paper_stages']
    arguments['stage_gate'] = not paper
    if paper and arguments.get('relm_inputs') == 'cv':
        # The paper's stages have no CV to choose the inputs by: its own, the position.
        arguments['relm_inputs'] = 'position'
    return arguments


def _maker(use_relm):
    def make(robot=None, **arguments) -> ElgaRelmCalibration:
        return ElgaRelmCalibration(roof_bolter_kinematics(robot), use_relm=use_relm,
                                   **arguments)
    return make


def _from_version_1(state) -> None:
    """Name the RELM's inputs, which a version-1 file left to its settings."""
    if state.get('residual') is not None:
        state['residual'].setdefault('inputs', state['settings']['relm_inputs'])


#: Methods ``elga`` (the paper's geometric stage alone) and ``elga-relm`` (Method A).
SPECS = (
    MethodSpec('elga', _maker(False), ElgaRelmCalibration.from_dict,
               settings=(*ELGA_SETTINGS, PAPER_STAGES), arguments=_arguments,
               migrations={1: _from_version_1}, geometric=True),
    MethodSpec('elga-relm', _maker(True), ElgaRelmCalibration.from_dict,
               settings=(*ELGA_SETTINGS, *RELM_SETTINGS, PAPER_STAGES), arguments=_arguments,
               migrations={1: _from_version_1}, race=(RaceEntry(4),)))
