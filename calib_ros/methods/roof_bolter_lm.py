# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The roof bolter's least squares: methods ``lm``, ``lm-relm`` and ``elga-lm-relm``.

Levenberg-Marquardt on the Appendix-A parameters (sensor offsets too, and optionally the
tracker's frame), started from the design values or from ELGA's answer, then a residual
stage where its CV beats the geometric model.
"""

from calib_ros.errors import CalibrationError, ConfigError, ModelFileError
from calib_ros.kinematics.roof_bolter import RoofBolterKinematics
from calib_ros.kinematics.transforms import check_joints
from calib_ros.methods.arm_forms import roof_bolter_kinematics, serial_arm
from calib_ros.methods.contract import check_settings, NotFittedError
from calib_ros.methods.elga_relm import ElgaRelmCalibration
from calib_ros.methods.identifiability import Identifiability
from calib_ros.methods.lm import (
    BASE_NAMES, DEFAULT_IDENTIFIED, EXTENDED_NAMES, ExtendedModel, LOSSES, minimize_lm,
    registered_base, SOLVERS)
from calib_ros.methods.model_state import constructor_settings
from calib_ros.methods.report_lines import parameter_unit, residual_line
from calib_ros.methods.residual import ResidualStage
from calib_ros.methods.rigid import RigidCalibration
from calib_ros.methods.selection import choose, extrapolation_folds, pose_folds
from calib_ros.methods.stage_cv import held_out_by_stage, STAGE_FOLDS, StageMemory
from calib_ros.metrics import flag_outliers, MM
import numpy as np
from scipy.optimize import OptimizeResult
from sklearn.base import BaseEstimator


class LMCalibration(ResidualStage, BaseEstimator):
    """
    Methods ``lm``, ``lm-relm`` and ``elga-lm-relm``: least squares, then a residual stage.

    Parameters
    ----------
    robot : RoofBolterKinematics, optional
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
    memory : StageMemory or None
        Remembers the least squares and its gate for fits that share them (auto's lm and
        lm-relm); None: each fit uses one of its own.

    """

    def __init__(self, robot=None, residual=True, start='design',
                 identified=DEFAULT_IDENTIFIED, estimate_base=False, solver='trf',
                 loss='linear', cv_folds=5, seed=None, memory=None):
        # As given (scikit-learn's convention): fit and from_dict check them.
        self.robot = robot
        self.residual = residual
        self.start = start
        self.identified = identified
        self.estimate_base = estimate_base
        self.solver = solver
        self.loss = loss
        self.cv_folds = cv_folds
        self.seed = seed
        self.memory = memory

    @property
    def kinematics(self) -> RoofBolterKinematics:
        """Return the Appendix-A kinematics of ``robot`` (None: the built-in roof bolter)."""
        return roof_bolter_kinematics(self.robot)

    def _check_settings(self):
        """Raise ConfigError for a setting it cannot take (through contract.check_settings)."""
        if self.start not in ('design', 'elga') or self.solver not in SOLVERS or \
                self.loss not in LOSSES:
            raise ConfigError(f"start in ('design', 'elga'), solver in {SOLVERS} and loss in "
                              f'{LOSSES} required; got {self.start!r}, {self.solver!r}, '
                              f'{self.loss!r}')
        if not isinstance(self.cv_folds, int) or self.cv_folds < 2:
            raise ConfigError(f'cv_folds: expected an int >= 2, got {self.cv_folds!r}')
        unknown = sorted(set(self.identified) - set(EXTENDED_NAMES))
        if unknown:
            raise ConfigError(f'identified: {unknown} are not of {list(EXTENDED_NAMES)}')

    @property
    def method(self) -> str:
        """Return the method's name."""
        if self.start == 'elga':
            return 'elga-lm-relm'
        return 'lm-relm' if self.residual else 'lm'

    def fit(self, joints, measured, sessions=None) -> 'LMCalibration':
        """
        Identify the parameters, then choose the residual stage by CV; return ``self``.

        ``sessions`` (N,) labels the samples' sessions: the gates also hold each session out
        where there are several.
        """
        check_settings(self, self._check_settings)
        joints = check_joints(joints, self.kinematics.n_joints)
        measured = np.asarray(measured, dtype=float)
        if joints.shape[0] < 2 * self.cv_folds:
            raise CalibrationError(f'{self.method} needs at least {2 * self.cv_folds} samples, '
                                   f'got {joints.shape[0]}')
        # The constructor's seed stays as given (scikit-learn's random_state): the seed
        # the fit used, drawn where none was given, is seed_ (and in the model file).
        self.seed_ = self.seed if self.seed is not None else \
            int(np.random.SeedSequence().generate_state(1)[0])
        base = registered_base(self.kinematics, joints, measured) if self.estimate_base else None
        self._extended = ExtendedModel(self.kinematics, base)
        identified = tuple(self.identified) + (BASE_NAMES if self.estimate_base else ())
        x0 = self._extended.design.copy()
        if self.start == 'elga':
            # ELGA works in the base frame: on the points the registration brings there.
            in_base_frame = self._extended.base_transform(x0).inverse().apply(measured)
            elga = ElgaRelmCalibration(self.kinematics, use_relm=False, seed=self.seed_)
            x0[:11] = elga.fit(joints, in_base_frame).params_
        # lm and lm-relm fit the same least squares and gate: on auto's folds, once.
        memory = StageMemory() if self.memory is None else self.memory
        self.result_, self.stage_cv_ = memory(
            lambda: self._fit_and_gate(joints, measured, identified, x0, sessions), 'lm',
            joints, measured, x0, np.zeros(0) if sessions is None else np.asarray(sessions),
            (identified, self.solver, self.loss, self.estimate_base, self.seed_))
        kept = self.stage_cv_ is None or 'least_squares' in self.stage_cv_['kept']
        self.theta_ = self.result_['x'] if kept else self._extended.design.copy()
        self.base_ = self._extended.base_transform(self.theta_)
        self.outliers_ = flag_outliers(self.result_['residuals'])
        geometric = self.predict_geometric(joints)
        self.relm_, self.residual_cv_ = None, []
        if self.residual:
            self._choose_residual(joints, geometric, measured - geometric, sessions)
        return self

    def _fit_and_gate(self, joints, measured, identified, x0, sessions) -> tuple:
        """
        Return LM's result and its stage gate (None with too few poses to fold).

        The fit is kept only if it beats the rigid fit in pose-disjoint CV (the stage below)
        and is not clearly worse than it beyond the trained ranges
        (:func:`~calib_ros.methods.selection.choose`).
        """
        extended, solver, loss = self._extended, self.solver, self.loss
        result = minimize_lm(extended, joints, measured, identified, x0, solver, loss)
        folds = pose_folds(joints, STAGE_FOLDS, self.seed_, fewer=True)
        if not folds:
            return result, None
        arm, estimate = serial_arm(self.kinematics), self.estimate_base

        def fit_stages(train_joints, train_measured):
            result = minimize_lm(extended, train_joints, train_measured, identified, x0, solver,
                                 loss)
            # The rigid fit places the base and the target when the base is fitted.
            rigid = RigidCalibration(arm, estimate, estimate).fit(train_joints, train_measured)
            return [rigid.predict, lambda q: extended.position(q, result['x'])]

        stages = ('rigid', 'least_squares')
        pose_cv = dict(zip(stages, held_out_by_stage(fit_stages, joints, measured, folds)))
        beyond = held_out_by_stage(fit_stages, joints, measured,
                                   extrapolation_folds(joints, sessions))
        extrapolation = None if beyond is None else dict(zip(stages, beyond))
        chosen, vetoed = choose(pose_cv, extrapolation)
        return result, {**{stage: rms for stage, (rms, _) in pose_cv.items()},
                        'kept': list(stages[:stages.index(chosen) + 1]),
                        'extrapolation': None if beyond is None else
                        {stage: rms for stage, (rms, _) in extrapolation.items()},
                        'vetoed': vetoed.get('least_squares')}

    def _check_fitted(self):
        if not hasattr(self, 'theta_'):
            raise NotFittedError(f'{self.method}: not fitted; call fit() first')

    def beyond_range_rmse(self):
        """
        Return the RMS distance (m) its gates measured beyond the trained ranges, or None.

        The kept geometry's (the least squares', or the rigid fit's) on the range folds,
        times what the residual stage kept makes of it there.
        """
        self._check_fitted()
        gate = self.stage_cv_
        if gate is None or gate['extrapolation'] is None:
            return None
        geometry = gate['extrapolation'][gate['kept'][-1]]
        return geometry * self._beyond_range_ratio()

    def identifiability(self):
        """Return what the least squares found identifiable of its parameters."""
        return self.result_['identifiability']

    def predict_nominal(self, joints) -> np.ndarray:
        """Return the design model's positions (N, 3), registered if the base is fitted."""
        self._check_fitted()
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

    def summary_lines(self, warnings=True) -> list:
        """Return the report's lines: the fit, its sigmas, the gate's verdict, the residual."""
        self._check_fitted()
        result = self.result_
        std = dict(zip(result['identified'], np.asarray(result['std']) * MM))
        lines = [f'{self.method}: LM training RMSE {result["rmse"] * MM:.2f} mm; '
                 + ', '.join(f'{name} ±{value:.2f} {parameter_unit(name)}'
                             for name, value in std.items()) + ' (1 sigma)']
        if warnings:
            lines.extend(f'warning: {text}' for text in result['identifiability'].warnings)
        gate = self.stage_cv_
        beyond = '' if gate is None or gate['extrapolation'] is None else (
            f'; beyond the trained ranges {gate["extrapolation"]["least_squares"] * MM:.3f} mm '
            f'against {gate["extrapolation"]["rigid"] * MM:.3f} mm')
        if gate is not None and 'least_squares' not in gate['kept']:
            why = gate['vetoed'] or 'it did not beat the rigid fit in pose-disjoint CV'
            lines.append(f'least squares left out: {why} ({gate["least_squares"] * MM:.3f} mm '
                         f'against {gate["rigid"] * MM:.3f} mm{beyond})')
        elif gate is not None:
            lines.append('least squares kept: pose-disjoint CV RMSE '
                         f'{gate["least_squares"] * MM:.3f} mm against the rigid fit\'s '
                         f'{gate["rigid"] * MM:.3f} mm{beyond}')
        lines.append(residual_line(self))
        return lines

    def to_dict(self) -> dict:
        """Return the fitted method as JSON types."""
        self._check_fitted()
        result = self.result_
        return {
            'settings': constructor_settings(self), 'seed': self.seed_,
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
            check_settings(model, model._check_settings)
            model.seed_ = model.seed   # the seed its fit used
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
            model.result_ = OptimizeResult(
                identified=tuple(state['parameters']['fitted']),
                std=np.asarray(state['parameters']['std'], dtype=float),
                correlation=np.asarray(state['parameters']['correlation'], dtype=float),
                identifiability=Identifiability.from_dict(state['identifiability']),
                residuals=np.zeros((0, 3)), **state['lm'])
            model.outliers_ = np.asarray(state['outliers']['rows'], dtype=int)
            model.stage_cv_ = state['stage_cv']
            model._read_residual_state(state)
        except ModelFileError:
            raise
        except (KeyError, TypeError, ValueError, ConfigError) as err:
            raise ModelFileError(f'{method} model: malformed ({err!r})') from err
        return model
