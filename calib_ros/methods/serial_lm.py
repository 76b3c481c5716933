# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Methods ``lm`` and ``lm-relm`` for any serial arm: least squares on constant Adjoint errors.

The estimator stacks the stages that :mod:`calib_ros.methods.stage_cv` fits and gates: the
rigid fit (:mod:`calib_ros.methods.rigid`), the constant errors in their identifiable
combinations (:mod:`calib_ros.methods.constant_errors`), the joint compliance under gravity,
and a RELM on what is left (:class:`~calib_ros.methods.residual.ResidualStage`).
"""

from calib_ros.errors import (
    CalibrationError, ConfigError, ModelFileError, ShapeError)
from calib_ros.kinematics.compliance import JointCompliance
from calib_ros.kinematics.joint_readings import OncePerTurn
from calib_ros.kinematics.poe import SerialArm
from calib_ros.kinematics.transforms import check_joints
from calib_ros.methods.constant_errors import ConstantErrorFit, SOLVERS
from calib_ros.methods.contract import check_settings, NotFittedError
from calib_ros.methods.extrapolation import faded_position, JointRange, narrow_joint_range
from calib_ros.methods.identifiability import error_names, Identifiability, Subspace
from calib_ros.methods.lm import LOSSES
from calib_ros.methods.model_state import (
    arm_state, base_state, check_nominal, constructor_settings, read_base_state, stored_arm,
    stored_array)
from calib_ros.methods.reading_errors import fitted_readings
from calib_ros.methods.report_lines import (
    compliance_lines, identifiability_lines, narrow_lines, parameter_unit, reading_lines,
    residual_line, scale_lines)
from calib_ros.methods.residual import ResidualStage
from calib_ros.methods.stage_cv import fitted_stages, StageMemory
from calib_ros.metrics import flag_outliers, MM
import numpy as np
from sklearn.base import BaseEstimator


class SerialLMCalibration(ResidualStage, BaseEstimator):
    """
    Methods ``lm`` and ``lm-relm`` for any serial arm: least squares on constant errors.

    Stages, each kept only if its pose-disjoint CV beats the one below: the rigid fit (base
    and target, as set), the constant Adjoint errors in their identifiable combinations
    (:mod:`calib_ros.methods.constant_errors`), the joint compliance under gravity
    (:mod:`calib_ros.kinematics.compliance`), the revolute joints' once-per-turn reading
    errors (:mod:`calib_ros.methods.reading_errors`), and with ``residual`` a RELM on what
    is left.

    Parameters
    ----------
    arm : SerialArm
    residual : bool
        Consider the RELM residual stage (method ``lm-relm``).
    estimate_base, estimate_tool : bool
        The points are in the tracker's frame / the target's offset on the flange is unknown.
    fixed : sequence of str
        Errors (:func:`~calib_ros.methods.identifiability.error_names`) held at nominal, as a mask.
    compliance : bool
        Consider the joint compliance stage.
    reading_errors : bool
        Consider the once-per-turn reading errors' stage.
    noise_std : float or None
        The measurements' noise per coordinate (m); None estimates it.
    solver, loss
        ``least_squares`` settings: 'trf' (bounded, robust losses) or 'lm'.
    cv_folds : int
        Folds of the stage gates and of the residual stage's choice.
    seed : int or None
    memory : StageMemory or None
        Remembers the stages for fits that share them (auto's candidates); None: each fit
        uses one of its own.

    """

    def __init__(self, arm, residual=False, estimate_base=False, estimate_tool=False,
                 fixed=(), compliance=True, reading_errors=True, noise_std=None, solver='trf',
                 loss='linear', cv_folds=5, seed=None, memory=None):
        # As given (scikit-learn's convention): fit and from_dict check them.
        self.arm = arm
        self.memory = memory
        self.residual = residual
        self.estimate_base = estimate_base
        self.estimate_tool = estimate_tool
        self.fixed = fixed
        self.compliance = compliance
        self.reading_errors = reading_errors
        self.noise_std = noise_std
        self.solver = solver
        self.loss = loss
        self.cv_folds = cv_folds
        self.seed = seed

    def _check_settings(self):
        """Raise ConfigError for a setting it cannot take (through contract.check_settings)."""
        if not isinstance(self.arm, SerialArm):
            raise ConfigError(f'arm: expected a SerialArm, got {type(self.arm).__name__}')
        names = error_names(self.arm)
        unknown = sorted(set(self.fixed) - set(names))
        if unknown or self.solver not in SOLVERS or self.loss not in LOSSES or \
                not isinstance(self.cv_folds, int) or self.cv_folds < 2:
            raise ConfigError(f'fixed must name errors of {self.arm.name} (e.g. {names[0]}), '
                              f'solver one of {SOLVERS}, loss one of {LOSSES} and cv_folds an '
                              f'int >= 2; got unknown {unknown}, {self.solver!r}, '
                              f'{self.loss!r}, {self.cv_folds!r}')

    @property
    def method(self) -> str:
        """Return the method's name."""
        return 'lm-relm' if self.residual else 'lm'

    @property
    def kinematics(self) -> SerialArm:
        """Return the nominal arm."""
        return self.arm

    def _fit_settings(self) -> dict:
        return {'noise_std': self.noise_std, 'fixed': tuple(self.fixed), 'solver': self.solver,
                'loss': self.loss}

    def fit(self, joints, measured, sessions=None) -> 'SerialLMCalibration':
        """
        Fit the stages of the class docstring; return ``self``.

        ``sessions`` (N,) labels the samples' sessions (:func:`~calib_ros.methods.selection.
        session_labels`): the gates also hold each session out where there are several.
        """
        check_settings(self, self._check_settings)
        joints = check_joints(joints, self.arm.n_joints)
        measured = np.asarray(measured, dtype=float)
        if measured.shape != (len(joints), 3):
            raise ShapeError(f'measured: expected ({len(joints)}, 3), got {measured.shape}')
        # The stage gate's leave-one-pose-out CV needs two poses; a residual stage that its
        # folds are too few for is not a candidate (ResidualStage), not an error.
        if len(joints) < 3:
            raise CalibrationError(f'{self.method} needs at least 3 samples, got {len(joints)}')
        # The constructor's seed stays as given (scikit-learn's random_state): the seed
        # the fit used, drawn where none was given, is seed_ (and in the model file).
        self.seed_ = self.seed if self.seed is not None else \
            int(np.random.SeedSequence().generate_state(1)[0])
        memory = StageMemory() if self.memory is None else self.memory
        stages = fitted_stages(self.arm, joints, measured, self.estimate_base,
                               self.estimate_tool, self.seed_, self.compliance,
                               sessions=sessions, memory=memory, **self._fit_settings())
        self.base_, self.tool_, self.base_tool_rms_ = stages.base, stages.tool, \
            stages.base_tool_rms
        self.nominal_arm_, self.identified_arm_ = stages.nominal, stages.identified
        self.constant_fit_, self.stage_cv_ = stages.constant, stages.stage_cv
        self.compliance_ = None
        if self.compliance and self.stage_cv_['compliance_kept']:
            self.constant_fit_ = stages.loaded
            self.identified_arm_, self.compliance_ = stages.loaded.arm, stages.loaded.compliance
        self.readings_, refit, readings_gate = fitted_readings(
            stages, self.arm, joints, measured, self.estimate_base, self.estimate_tool,
            sessions, memory, **self._fit_settings()) if self.reading_errors else \
            (None, None, None)
        self.stage_cv_ = {**self.stage_cv_, 'readings': readings_gate}
        if self.readings_ is not None:
            self.constant_fit_, self.identified_arm_ = refit, refit.arm
            if self.compliance_ is not None:
                self.compliance_ = refit.compliance
        self.joint_range_ = narrow_joint_range(self.arm, joints)
        geometric = self.predict_geometric(joints)
        self.outliers_ = flag_outliers(measured - geometric)
        self.relm_, self.residual_cv_ = None, []
        if self.residual:
            self._choose_residual(joints, geometric, measured - geometric, sessions)
        return self

    def _check_fitted(self):
        if not hasattr(self, 'identified_arm_'):
            raise NotFittedError(f'{self.method}: not fitted; call fit() first')

    def beyond_range_rmse(self):
        """
        Return the RMS distance (m) its gates measured beyond the trained ranges, or None.

        The chosen constant errors' on the range folds (linearized, as the gate judged them),
        with the reading errors where they were kept, times what the residual stage kept
        makes of it there.
        """
        self._check_fitted()
        gate = self.stage_cv_
        if self.readings_ is not None:
            gate = gate['readings']
        rows = [row for row in gate['candidates'] if row['candidate'] == gate['chosen']]
        if not rows or rows[0]['extrapolation_rmse'] is None:
            return None
        return rows[0]['extrapolation_rmse'] * self._beyond_range_ratio()

    def identifiability(self):
        """Return what the constant errors' least squares found identifiable."""
        return self.constant_fit_.subspace.identifiability

    def predict_nominal(self, joints) -> np.ndarray:
        """Return the rigid fit's points (N, 3) in the measurement frame."""
        self._check_fitted()
        return self.base_.apply(self.nominal_arm_.position(check_joints(joints,
                                                                        self.arm.n_joints)))

    def predict_geometric(self, joints) -> np.ndarray:
        """
        Return the identified arm's points (N, 3) in the measurement frame.

        At the readings corrected by the once-per-turn errors, and deflected by the joint
        compliance, where those stages were kept. Beyond the
        trained range of a joint the training poses barely moved
        (:data:`~calib_ros.methods.extrapolation.TRUSTED_COVERAGE`),
        the correction fades to the rigid fit's: such a joint leaves combinations that no CV
        can check and that extrapolate badly.
        """
        self._check_fitted()
        joints = check_joints(joints, self.arm.n_joints)
        return self.base_.apply(faded_position(self.nominal_arm_, self.identified_arm_, joints,
                                               self.joint_range_, self.compliance_,
                                               self.readings_))

    def predict(self, joints) -> np.ndarray:
        """Return the calibrated points (N, 3): identified arm plus faded residual."""
        joints = check_joints(joints, self.arm.n_joints)
        return self._with_residual(joints)

    def position_covariance(self, joints) -> np.ndarray:
        """
        Return the predicted covariance (N, 3, 3) m^2 of the calibrated points.

        The identified errors' covariance carried through the Jacobian (none where the stage
        gate left the constant errors out), plus what no parameter explains, split evenly
        over the axes: the residual stage's CV RMSE, else the stage's.
        """
        joints = check_joints(joints, self.arm.n_joints)
        fit = self.constant_fit_
        if 'constant_errors' in self.stage_cv_['kept']:
            rotation = self.base_.rotation
            angles = joints if self.readings_ is None else self.readings_.corrected(joints)
            return self._with_unexplained(
                rotation @ fit.position_covariance(angles) @ rotation.T, joints, fit.rmse)
        return self._with_unexplained(np.zeros((len(joints), 3, 3)), joints,
                                      self.stage_cv_['rigid'])

    def summary_lines(self, warnings=True) -> list:
        """Return the report's lines: the fit, its largest sigmas, the stages kept (mm)."""
        self._check_fitted()
        fit = self.constant_fit_
        names = error_names(self.arm)
        free = [i for i, name in enumerate(names) if name not in self.fixed]
        largest = sorted(free, key=lambda i: -fit.std[i])[:3]
        lines = [f'{self.method}: training RMSE {fit.rmse * MM:.3f} mm (rigid fit '
                 f'{fit.rmse_start * MM:.3f} mm), noise {fit.noise_std * MM:.3f} mm per '
                 'coordinate; largest sigmas ' + ', '.join(
                     f'{names[i]} ±{fit.std[i] * MM:.2f} {parameter_unit(names[i])}'
                     for i in largest)]
        lines.extend(identifiability_lines(fit.subspace.identifiability, self.stage_cv_,
                                           warnings))
        lines.extend(scale_lines(self))
        lines.extend(compliance_lines(self))
        lines.extend(reading_lines(self))
        lines.extend(narrow_lines(self))
        if self.residual:
            lines.append(residual_line(self))
        return lines

    def to_dict(self) -> dict:
        """Return the fitted method as JSON types."""
        self._check_fitted()
        fit = self.constant_fit_
        names = error_names(self.arm)
        return {
            'settings': constructor_settings(self), 'seed': self.seed_,
            'nominal_arm': arm_state(self.arm),
            **base_state(self.base_, self.tool_, self.base_tool_rms_),
            'identified_arm': arm_state(self.identified_arm_),
            'parameters': {'names': list(names), 'design': [0.0] * len(names),
                           'identified': fit.x.tolist(),
                           'fitted': [name for name in names if name not in self.fixed],
                           'std': fit.std[[name not in self.fixed for name in names]].tolist(),
                           'correlation': fit.correlation.tolist()},
            'identifiability': fit.subspace.identifiability.to_dict(),
            'lm': {'rmse': fit.rmse, 'rmse_start': fit.rmse_start, 'noise_std': fit.noise_std,
                   'nfev': fit.nfev, 'message': fit.message, 'method': self.solver},
            'stage_cv': self.stage_cv_,
            'compliance': None if self.compliance_ is None else self.compliance_.to_dict(),
            'readings': None if self.readings_ is None else self.readings_.to_dict(),
            'joint_range': self.joint_range_.to_dict(),
            'outliers': {'rows': self.outliers_.tolist()},
            **self._residual_state(),
        }

    @classmethod
    def from_dict(cls, state, method, kinematics) -> 'SerialLMCalibration':
        """Rebuild a fitted method from :meth:`to_dict` output; raise ModelFileError if bad."""
        try:
            model = cls(kinematics, seed=state['seed'], **state['settings'])
            check_settings(model, model._check_settings)
            model.seed_ = model.seed   # the seed its fit used
            if model.method != method:
                raise ModelFileError(f'settings give {model.method!r}, not {method!r}')
            check_nominal(kinematics, state['nominal_arm'])
            read_base_state(model, state)
            model.identified_arm_ = stored_arm(kinematics, state['identified_arm'])
            names = error_names(kinematics)
            parameters = state['parameters']
            free = np.array([name not in model.fixed for name in names])
            std = np.zeros(len(names))
            std[free] = stored_array(parameters['std'], (int(free.sum()),))
            identifiability = Identifiability.from_dict(state['identifiability'])
            lm = state['lm']
            model.constant_fit_ = ConstantErrorFit(
                arm=model.identified_arm_,
                x=stored_array(parameters['identified'], (len(names),)), std=std,
                correlation=stored_array(parameters['correlation'], (len(names), len(names))),
                subspace=Subspace(np.zeros((len(names), 0)), np.zeros(0), identifiability),
                noise_std=float(lm['noise_std']), rmse_start=float(lm['rmse_start']),
                rmse=float(lm['rmse']), nfev=int(lm['nfev']), message=str(lm['message']),
                compliance=None, prior_noise=None)
            gate = state['stage_cv']
            model.stage_cv_ = {'rigid': float(gate['rigid']),
                               'constant_errors': float(gate['constant_errors']),
                               'kept': [str(stage) for stage in gate['kept']],
                               'chosen': str(gate['chosen']),
                               'geometry': str(gate['geometry']),
                               'prior_std': gate['prior_std'],
                               'candidates': list(gate['candidates']),
                               'extrapolation_folds': int(gate['extrapolation_folds']),
                               'prior_cv': gate['prior_cv'],
                               'compliance': gate['compliance'],
                               'compliance_kept': bool(gate['compliance_kept']),
                               'readings': gate['readings']}
            if gate['compliance'] is not None:
                model.stage_cv_['compliance_without'] = float(gate['compliance_without'])
            compliance = state['compliance']
            model.compliance_ = None if compliance is None else \
                JointCompliance.from_dict(model.nominal_arm_, compliance)
            readings = state['readings']
            model.readings_ = None if readings is None else \
                OncePerTurn.from_dict(kinematics, readings)
            model.outliers_ = np.asarray(state['outliers']['rows'], dtype=int)
            model.joint_range_ = JointRange.from_dict(state['joint_range'], kinematics.n_joints)
            model._read_residual_state(state)
        except ModelFileError:
            raise
        except (KeyError, TypeError, ValueError, ConfigError) as err:
            raise ModelFileError(f'{method} model: malformed ({err!r})') from err
        return model
