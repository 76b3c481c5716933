# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Method B: the Adjoint error model with Ridge, LASSO or Elastic-Net models of its parameters.

Stages of :meth:`AdjointCalibration.fit` (positions measured, as with a laser tracker):

1. Optionally the base-from-tracker transform and the target's offset on the flange: the
   rigid fit (:func:`~calib_ros.methods.rigid.fit_base_and_tool`).
2. ``identify_constant``: the constant Adjoint errors, by least squares with step control in
   their identifiable combinations
   (:func:`~calib_ros.methods.constant_errors.fit_constant_errors`),
   kept only if their pose-disjoint CV beats the rigid fit's. The paper skips this stage;
   without it the per-pose parameters of Eq. 12 are minimum-norm projections of the constant
   errors, which change with the pose in a way low-degree polynomials follow badly (on the
   iiwa twin far less of the error was removed without it: bench/README.md, Figures behind
   design choices). It also refines the base and the tool
   jointly, since both are Adjoint errors too.
3. Per-pose minimum-norm error parameters of what is left (Eq. 12), and one regression model
   per parameter (Eq. 16-20) on polynomial features of the nominal position and the joints,
   standardized on the training set, penalties chosen by k-fold cross-validation; kept only
   if their pose-disjoint CV beats stage 2.

Prediction adds the modelled parameters to the identified arm at first order.
"""

from calib_ros.errors import CalibrationError, ConfigError, ModelFileError, ShapeError
from calib_ros.kinematics.poe import (
    minimum_norm_errors, SerialArm, with_tool_offset)
from calib_ros.kinematics.transforms import check_joints
from calib_ros.methods.arm_forms import serial_arm
from calib_ros.methods.contract import check_settings, NotFittedError
from calib_ros.methods.error_regressions import (
    feature_pipeline, FEATURES, fit_regressions, out_of_fold_cv, read_regressors,
    regression_verdict, regressors_state, transformed, veto_beyond_range)
from calib_ros.methods.extrapolation import (
    faded_position, JointRange, narrow_joint_range, range_weight)
from calib_ros.methods.identifiability import Identifiability
from calib_ros.methods.model_state import (
    arm_state, check_nominal, constructor_settings, read_base_state, stored_arm, stored_array)
from calib_ros.methods.report_lines import identifiability_lines, narrow_lines, scale_lines
from calib_ros.methods.rigid import fit_base_and_tool
from calib_ros.methods.selection import pose_folds
from calib_ros.methods.spec import MethodSpec, PAPER_STAGES, PLACING_SETTINGS, RaceEntry, Setting
from calib_ros.methods.stage_cv import fitted_stages, StageMemory
from calib_ros.metrics import MM
import numpy as np
from sklearn.base import BaseEstimator

REGRESSIONS = ('ridge', 'lasso', 'elasticnet')
INPUTS = ('position+joints', 'position', 'joints')
#: ``inputs`` may also be 'cv': each of :data:`INPUTS` is tried, the pose-disjoint CV chooses.
INPUT_CHOICES = (*INPUTS, 'cv')


class AdjointCalibration(BaseEstimator):
    """
    Method B: Adjoint error parameters modelled by Ridge, LASSO or Elastic Net regression.

    Parameters
    ----------
    arm : SerialArm, optional
        The nominal arm (default: the roof bolter in POE form).
    regression : {'ridge', 'lasso', 'elasticnet'}
    degree : int
        Polynomial degree p of the inputs.
    inputs : {'position+joints', 'position', 'joints', 'cv'}
        The paper uses the nominal position and the joint values; 'cv' fits the regressions
        on each input set and keeps the one with the lowest pose-disjoint CV RMSE (three
        times the fitting time).
    features : {'powers', 'polynomial'}
        'powers' is the paper's ``x_i^k`` without cross terms; 'polynomial' adds them.
    identify_constant : bool
        Identify constant Adjoint errors before the regression (module docstring).
    cv_folds : int
        k of the k-fold cross-validation of the penalties (folds of whole poses).
    n_alphas : int
        Penalties tried per model (a log grid chosen by scikit-learn or 1e-6..1e3 for Ridge).
    l1_ratios : sequence of float
        Elastic Net's second dimension of the 2-D search.
    estimate_base, estimate_tool : bool
        Also fit the base-from-tracker transform and the target offset (stage 1).
    tol : float
        Coordinate-descent tolerance of LASSO and Elastic Net (targets have unit variance).
    seed : int or None
        Seeds the fold shuffling; None: each fit draws one, kept as ``seed_``.
    memory : StageMemory or None
        Remembers the stages for fits that share them (auto's candidates, the out-of-fold
        CV's); None: each fit uses one of its own.

    """

    # Method B models no joint compliance and no reading errors (its regressions take what
    # the geometry leaves).
    compliance_ = None
    readings_ = None

    def __init__(self, arm=None, regression='elasticnet', degree=2, inputs='position+joints',
                 features='powers', identify_constant=True, cv_folds=5, n_alphas=30,
                 l1_ratios=(0.1, 0.5, 0.9, 1.0), estimate_base=False, estimate_tool=False,
                 tol=1e-3, seed=None, memory=None):
        # As given (scikit-learn's convention): fit and from_dict check them.
        self.arm = arm
        self.memory = memory
        self.regression = regression
        self.degree = degree
        self.inputs = inputs
        self.features = features
        self.identify_constant = identify_constant
        self.cv_folds = cv_folds
        self.n_alphas = n_alphas
        self.l1_ratios = l1_ratios
        self.estimate_base = estimate_base
        self.estimate_tool = estimate_tool
        self.tol = tol
        self.seed = seed

    @property
    def method(self) -> str:
        """Return the method's name (its spec's, in :data:`SPECS`)."""
        return f'adjoint-{self.regression}'

    @property
    def kinematics(self) -> SerialArm:
        """Return the nominal arm (``arm``; None: the roof bolter's POE form)."""
        return serial_arm(self.arm)

    def _check_settings(self):
        """Raise ConfigError for a setting it cannot take (through contract.check_settings)."""
        for name, value, allowed in (('regression', self.regression, REGRESSIONS),
                                     ('inputs', self.inputs, INPUT_CHOICES),
                                     ('features', self.features, FEATURES)):
            if value not in allowed:
                raise ConfigError(f'{name}: expected one of {allowed}, got {value!r}')
        if not 1 <= self.degree <= 5 or self.cv_folds < 2 or self.n_alphas < 1:
            raise ConfigError(f'degree in 1..5, cv_folds >= 2 and n_alphas >= 1 required; got '
                              f'{self.degree}, {self.cv_folds}, {self.n_alphas}')
        if not self.l1_ratios or not all(0 < ratio <= 1 for ratio in self.l1_ratios):
            raise ConfigError(f'l1_ratios: expected values in (0, 1], got {self.l1_ratios}')

    def regression_inputs(self, joints, inputs=None):
        """Return the regressions' inputs at ``joints``: ``inputs``, or the fitted ones."""
        inputs = inputs or self.inputs_
        if inputs == 'joints':
            return joints
        position = self.nominal_arm_.position(joints)
        return position if inputs == 'position' else np.hstack([position, joints])

    def fit(self, joints, measured, sessions=None, *, held=None) -> 'AdjointCalibration':
        """
        Run the three stages of the module docstring; return ``self``.

        ``sessions`` (N,) labels the samples' sessions: the gates also hold each session out
        where there are several. ``held`` is for the fits of
        :func:`~calib_ros.methods.error_regressions.out_of_fold_cv`: what they take from the
        fit on all the poses instead of choosing it again ({'geometry': (the kept stage, the
        prior), 'penalties': the regressions' penalties}); None, the default, chooses all.
        """
        check_settings(self, self._check_settings)
        memory = StageMemory() if self.memory is None else self.memory
        joints = check_joints(joints, self.kinematics.n_joints)
        measured = np.asarray(measured, dtype=float)
        if measured.shape != (joints.shape[0], 3):
            raise ShapeError(f'measured: expected ({joints.shape[0]}, 3), got {measured.shape}')
        if joints.shape[0] < 3:
            raise CalibrationError(f'{self.method} needs at least 3 samples, got '
                                   f'{joints.shape[0]}')
        # The constructor's seed stays as given (scikit-learn's random_state): the seed
        # the fit used, drawn where none was given, is seed_ (and in the model file).
        self.seed_ = self.seed if self.seed is not None else \
            int(np.random.SeedSequence().generate_state(1)[0])
        # Folds of whole poses: a pose measured in several passes must not be in both parts.
        # Too few poses for them leave the regressions out (the stages below them stay).
        try:
            folds = pose_folds(joints, self.cv_folds, self.seed_)
        except CalibrationError as err:
            folds, too_few = None, str(err)
        if self.identify_constant:
            # The constant errors are kept only if they beat the rigid fit on unseen poses.
            stages = fitted_stages(self.kinematics, joints, measured, self.estimate_base,
                                   self.estimate_tool, self.seed_,
                                   candidates=None if held is None else
                                   (held['geometry'],), sessions=sessions,
                                   memory=memory)
            self.base_, tool, self.base_tool_rms_ = stages.base, stages.tool, \
                stages.base_tool_rms
            self.nominal_arm_, self.identified_arm_ = stages.nominal, stages.identified
            self.identifiability_ = stages.constant.subspace.identifiability
            self.stage_cv_ = stages.stage_cv
        else:
            self.base_, tool, self.base_tool_rms_ = fit_base_and_tool(
                self.kinematics, joints, measured, self.estimate_base, self.estimate_tool)
            self.nominal_arm_ = self.identified_arm_ = with_tool_offset(self.kinematics, tool)
            self.identifiability_, self.stage_cv_ = None, None
        self.tool_ = tool
        self.joint_range_ = narrow_joint_range(self.kinematics, joints)
        local = self.base_.inverse().apply(measured)
        errors = minimum_norm_errors(self.identified_arm_, joints, local)
        candidates = INPUTS if self.inputs == 'cv' else (self.inputs,)
        fitted = [fit_regressions(self, inputs, joints, local, errors, folds, held)
                  for inputs in candidates]
        self.input_cv_ = [{'inputs': inputs, 'cv_rmse': result['regression_cv_']['with']}
                          for inputs, result in zip(candidates, fitted)]
        best = min(fitted, key=lambda result: result['regression_cv_']['with'])
        for name, value in best.items():
            setattr(self, name, value)
        if folds is None:
            self.regression_cv_ = {'with': None, 'without': None, 'kept': False,
                                   'note': f'too few poses for the regressions: {too_few}'}
        elif held is None:
            self.regression_cv_ = out_of_fold_cv(self, joints, measured, folds, sessions, memory)
            if self.regression_cv_['kept']:
                veto_beyond_range(self, joints, local, errors, sessions)
        if not self.regression_cv_['kept'] and held is None:
            # The regressions do not beat the constant errors on unseen poses: left out.
            self.regressors_ = [None] * errors.shape[1]
        return self

    def _check_fitted(self):
        if not hasattr(self, 'regressors_'):
            raise NotFittedError(f'{self.method}: not fitted; call fit() first')

    def error_parameters(self, joints) -> np.ndarray:
        """Return the modelled per-pose error parameters (N, 6 (n + 1)) on the identified arm."""
        self._check_fitted()
        joints = check_joints(joints, self.kinematics.n_joints)
        inputs = self.regression_inputs(joints)
        x = self.regression_features(inputs)
        out = np.zeros((joints.shape[0], len(self.regressors_)))
        columns = [column for column, regressor in enumerate(self.regressors_)
                   if regressor is not None]
        if columns:
            # One product for all the linear models: each one's predict() would validate
            # its input again, and that made a single joint state cost milliseconds.
            coef = np.stack([self.regressors_[column].coef_ for column in columns], axis=1)
            intercept = np.array([self.regressors_[column].intercept_ for column in columns])
            out[:, columns] = x @ coef + intercept
        # Polynomials extrapolate wildly: the correction fades out beyond the trained range.
        return out * range_weight(inputs, self.input_low_, self.input_high_)[:, None]

    def regression_features(self, inputs) -> np.ndarray:
        """Return the fitted regressions' features of ``inputs`` (``transformed``)."""
        return transformed(self.feature_pipeline_, inputs)

    def beyond_range_rmse(self):
        """
        Return the RMS distance (m) its gates measured beyond the trained ranges, or None.

        The chosen constant errors' on the range folds (linearized, as the gate judged them),
        times what the regressions kept make of it there
        (:func:`~calib_ros.methods.error_regressions.veto_beyond_range`).
        """
        self._check_fitted()
        gate = self.stage_cv_
        rows = [] if gate is None else [row for row in gate['candidates']
                                        if row['candidate'] == gate['chosen']]
        if not rows or rows[0]['extrapolation_rmse'] is None:
            return None
        beyond = self.regression_cv_.get('extrapolation')
        ratio = beyond['with'] / beyond['without'] if self.regression_cv_['kept'] and beyond \
            and beyond['without'] else 1.0
        return rows[0]['extrapolation_rmse'] * ratio

    def identifiability(self):
        """Return what the constant errors' stage found identifiable (None: not run)."""
        return self.identifiability_

    def has_residual(self) -> bool:
        """Return whether any regression of the error parameters was kept."""
        self._check_fitted()
        return any(regressor is not None for regressor in self.regressors_)

    def residual_weight(self, joints) -> np.ndarray:
        """Return the weight (N,) of the regressions' correction: 1 inside the trained range."""
        self._check_fitted()
        joints = check_joints(joints, self.kinematics.n_joints)
        if not self.has_residual():
            return np.zeros(len(joints))
        return range_weight(self.regression_inputs(joints), self.input_low_, self.input_high_)

    def predict_nominal(self, joints) -> np.ndarray:
        """Return the nominal points (N, 3) in the measurement frame (stage 1 only)."""
        self._check_fitted()
        joints = check_joints(joints, self.kinematics.n_joints)
        return self.base_.apply(self.nominal_arm_.position(joints))

    def predict_geometric(self, joints) -> np.ndarray:
        """
        Return the identified arm's points (N, 3) in the measurement frame (stages 1-2).

        The constant errors fade to the rigid fit beyond the range of a joint the training
        poses barely moved, as in
        :meth:`~calib_ros.methods.serial_lm.SerialLMCalibration.predict_geometric`.
        """
        self._check_fitted()
        joints = check_joints(joints, self.kinematics.n_joints)
        return self.base_.apply(faded_position(self.nominal_arm_, self.identified_arm_, joints,
                                               self.joint_range_))

    def predict(self, joints) -> np.ndarray:
        """Return the calibrated points (N, 3) in the measurement frame (all stages)."""
        joints = check_joints(joints, self.kinematics.n_joints)
        errors = self.error_parameters(joints)
        position, jacobian = self.identified_arm_.position_and_error_jacobian(joints)
        weight = self.joint_range_.weight(joints)[:, None]
        if np.any(weight < 1.0):
            start = self.nominal_arm_.position(joints)
            position = start + weight * (position - start)
        return self.base_.apply(position + np.einsum('nij,nj->ni', jacobian, errors))

    def summary_lines(self, warnings=True) -> list:
        """Return the report's lines: the frame fit, the regressions, the constant errors."""
        self._check_fitted()
        modelled = sum(regressor is not None for regressor in self.regressors_)
        r2 = [value for value in self.r2_ if value is not None]
        inputs = self.inputs_ + (' (by pose-disjoint CV: ' + ', '.join(
            f'{row["inputs"]} {row["cv_rmse"] * MM:.3f} mm' for row in self.input_cv_) + ')'
            if len(self.input_cv_) > 1 else '')
        return [f'base+target fit RMS {self.base_tool_rms_ * MM:.3f} mm, target offset '
                f'{np.round(self.tool_ * MM, 2).tolist()} mm; {modelled} error parameters '
                f'modelled on {inputs} (regressions {regression_verdict(self.regression_cv_)}),'
                f' training R^2 median {np.median(r2) if r2 else float("nan"):.2f}'
                + (f'; {self.unconverged_fits_} CV fits stopped at the iteration limit'
                   if self.unconverged_fits_ else ''),
                *identifiability_lines(self.identifiability_, self.stage_cv_, warnings),
                *scale_lines(self), *narrow_lines(self)]

    def to_dict(self) -> dict:
        """Return the fitted method as JSON types (the model file's method part)."""
        self._check_fitted()
        scaler = self.feature_pipeline_[-1]
        return {
            'settings': constructor_settings(self),
            'seed': self.seed_,
            'base': {'rotation': self.base_.rotation.tolist(),
                     'translation': self.base_.translation.tolist(),
                     'base_tool_rms': self.base_tool_rms_},
            'tool': self.tool_.tolist(),
            'nominal_arm': arm_state(self.kinematics),
            'identified_arm': arm_state(self.identified_arm_),
            'identifiability': (None if self.identifiability_ is None
                                else self.identifiability_.to_dict()),
            'stage_cv': self.stage_cv_,
            'joint_range': self.joint_range_.to_dict(),
            'input_range': {'low': self.input_low_.tolist(), 'high': self.input_high_.tolist()},
            'scaler': {'n_inputs': int(self.feature_pipeline_[0].n_features_in_),
                       'mean': scaler.mean_.tolist(), 'scale': scaler.scale_.tolist()},
            'unconverged_fits': self.unconverged_fits_,
            'inputs': self.inputs_, 'input_cv': self.input_cv_,
            'regression_cv': self.regression_cv_,
            'regressors': regressors_state(self.regressors_, self.r2_),
        }

    @classmethod
    def from_dict(cls, state: dict, method: str, kinematics=None) -> 'AdjointCalibration':
        """Rebuild a fitted method from :meth:`to_dict` output; raise ModelFileError if bad."""
        arm = serial_arm(kinematics)
        if not isinstance(state, dict):
            raise ModelFileError(f'{method} model: expected an object, got {type(state).__name__}')
        try:
            model = cls(arm, seed=state['seed'], **state['settings'])
            check_settings(model, model._check_settings)
            model.seed_ = model.seed   # the seed its fit used
            if model.method != method:
                raise ModelFileError(f'settings.regression {model.regression!r} does not '
                                     f'match method {method!r}')
            n = arm.n_joints
            check_nominal(arm, state['nominal_arm'])
            read_base_state(model, state)
            model.identified_arm_ = stored_arm(arm, state['identified_arm'])
            stored = state['identifiability']
            model.identifiability_ = None if stored is None else \
                Identifiability.from_dict(stored)
            model.stage_cv_ = state['stage_cv']
            model.joint_range_ = JointRange.from_dict(state['joint_range'], n)
            model.inputs_ = state['inputs']
            if model.inputs_ not in INPUTS:
                raise ModelFileError(f'inputs: expected one of {INPUTS}, got {model.inputs_!r}')
            model.input_cv_ = list(state['input_cv'])
            model.feature_pipeline_ = feature_pipeline(model.features, model.degree)
            n_inputs = int(state['scaler']['n_inputs'])
            model.input_low_ = stored_array(state['input_range']['low'], (n_inputs,))
            model.input_high_ = stored_array(state['input_range']['high'], (n_inputs,))
            model.feature_pipeline_.fit(np.zeros((2, n_inputs)))
            scaler = model.feature_pipeline_[-1]
            n_features = scaler.mean_.size
            scaler.mean_ = stored_array(state['scaler']['mean'], (n_features,))
            scaler.scale_ = stored_array(state['scaler']['scale'], (n_features,))
            model.regressors_, model.r2_ = read_regressors(
                model.regression, state['regressors'], 6 * (n + 1), n_features)
            model.unconverged_fits_ = int(state['unconverged_fits'])
            cv = state['regression_cv']
            model.regression_cv_ = {'with': None if cv['with'] is None else float(cv['with']),
                                    'without': None if cv['without'] is None else
                                    float(cv['without']), 'kept': bool(cv['kept'])}
            if 'note' in cv:
                model.regression_cv_['note'] = str(cv['note'])
        except ModelFileError:
            raise
        except (KeyError, TypeError, ValueError, ConfigError) as err:
            raise ModelFileError(f'{method} model: malformed ({err!r})') from err
        if n_inputs != model.regression_inputs(np.zeros((1, n))).shape[1]:
            raise ModelFileError(f'scaler.n_inputs: {n_inputs} does not fit inputs '
                                 f'{model.inputs_!r}')
        return model


ADJOINT_SETTINGS = (
    Setting('adjoint_degree', 2, 'the polynomial degree of the error-parameter regressions.',
            '--degree', 'degree', low=1, high=5),
    Setting('adjoint_inputs', 'position+joints', 'the inputs of the regressions (cv: chosen by '
            'pose-disjoint CV).', '--regression-inputs', 'inputs', choices=INPUT_CHOICES),
    Setting('adjoint_features', 'powers', "the regressions' features: the paper's powers, or "
            'all monomials.', '--features', 'features', choices=FEATURES))


def _arguments(chosen, arguments) -> dict:
    arguments['identify_constant'] = not chosen['paper_stages']
    return arguments


def _maker(regression):
    def make(robot=None, **arguments) -> AdjointCalibration:
        return AdjointCalibration(serial_arm(robot), regression=regression, **arguments)
    return make


def _from_version_1(state) -> None:
    """Give a version-1 state the constant errors and the inputs' CV, which it had not."""
    state.setdefault('identifiability', None)
    state.setdefault('inputs', state['settings']['inputs'])
    state.setdefault('input_cv', [])


def _spec(regression, *race) -> MethodSpec:
    return MethodSpec(f'adjoint-{regression}', _maker(regression), AdjointCalibration.from_dict,
                      settings=(*ADJOINT_SETTINGS, *PLACING_SETTINGS, PAPER_STAGES),
                      arguments=_arguments, migrations={1: _from_version_1}, race=race,
                      family='adjoint-*', places_frames=True, shares_stages=True)


#: Method B with each regression. In auto's race LASSO's exact path has 2 inner folds and
#: Elastic Net one l1_ratio: on every data set here they came within 0.05 mm of Ridge at 5
#: to 20 times its cost. Ridge with its inputs chosen by an inner CV is not raced: it tied
#: with Ridge on every data set here at three times its cost.
SPECS = (_spec('ridge', RaceEntry(2), RaceEntry(3, (('degree', 3),))),
         _spec('lasso', RaceEntry(7, (('cv_folds', 2),))),
         _spec('elasticnet', RaceEntry(8, (('cv_folds', 3), ('l1_ratios', (0.5,))))))
