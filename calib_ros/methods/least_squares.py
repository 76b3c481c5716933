# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Methods ``lm``, ``lm-relm`` and ``elga-lm-relm``: least squares of the identifiable geometry.

On the roof bolter they fit its Appendix-A parameters and sensor errors
(:class:`~calib_ros.methods.roof_bolter_lm.LMCalibration`); on any other serial arm its
constant errors (:class:`~calib_ros.methods.serial_lm.SerialLMCalibration`). ``-relm`` adds
the residual stage; ``elga-lm-relm`` starts the roof bolter's least squares from ELGA.
"""

from calib_ros.errors import ConfigError
from calib_ros.kinematics.poe import SerialArm
from calib_ros.methods.arm_forms import roof_bolter_kinematics
from calib_ros.methods.lm import LOSSES, SOLVERS
from calib_ros.methods.roof_bolter_lm import LMCalibration
from calib_ros.methods.serial_lm import SerialLMCalibration
from calib_ros.methods.spec import MethodSpec, PLACING_SETTINGS, RaceEntry, Setting
import numpy as np

LEAST_SQUARES_SETTINGS = (
    Setting('lm_solver', 'trf', "scipy's least_squares method: trf (bounded) or lm (MINPACK, "
            'unbounded).', '--solver', 'solver', choices=SOLVERS),
    Setting('lm_loss', 'linear', 'the robust loss (other than linear: the trf solver).',
            '--loss', 'loss', choices=LOSSES))
COMPLIANCE = Setting('lm_compliance', True, "identify a serial arm's joint compliance under "
                     'gravity too (false: leave it out).', '--no-compliance', 'compliance',
                     refused_elsewhere='has no joint compliance stage')
READING_ERRORS = Setting('lm_reading_errors', True, "identify a serial arm's once-per-turn "
                         "errors of its revolute joints' readings too (false: leave them "
                         'out).', '--no-reading-errors', 'reading_errors',
                         refused_elsewhere='has no reading-error stage')


def _arguments(chosen, arguments) -> dict:
    for stage in ('compliance', 'reading_errors'):
        if arguments.get(stage) is True:
            # Only a choice to leave it out: the roof bolter's least squares has no such stage.
            del arguments[stage]
    return arguments


def _roof_bolter_lm(robot=None, **arguments) -> LMCalibration:
    # The roof bolter's least-squares set always holds the target's offset (x6, y6, z6).
    arguments.pop('estimate_tool', None)
    for stage, name in (('compliance', 'joint compliance'), ('reading_errors', 'reading-error')):
        if stage in arguments:
            raise ConfigError(f"the roof bolter's least squares has no {name} stage "
                              '(its Appendix-A parameters are what it fits)')
    return LMCalibration(roof_bolter_kinematics(robot), **arguments)


def _maker(residual):
    def make(robot=None, **arguments):
        if isinstance(robot, SerialArm):
            return SerialLMCalibration(robot, residual=residual, **arguments)
        return _roof_bolter_lm(robot, residual=residual, **arguments)
    return make


def _read(state, method, kinematics=None):
    if isinstance(kinematics, SerialArm):
        return SerialLMCalibration.from_dict(state, method, kinematics)
    return LMCalibration.from_dict(state, method, kinematics)


def _elga_lm_relm(robot=None, **arguments) -> LMCalibration:
    return _roof_bolter_lm(robot, residual=True, start='elga', **arguments)


def _from_version_1(state) -> None:
    """Give a serial arm's gate of version 1 its prior and compliance, which it had not."""
    gate = state['stage_cv']
    if 'nominal_arm' not in state or gate is None:
        return
    gate.setdefault('prior_std', None)
    gate.setdefault('prior_cv', [])
    gate.setdefault('compliance', None)
    gate.setdefault('compliance_kept', False)
    if gate['compliance'] is not None:
        # The compliance was compared then with the constant errors' own CV.
        gate.setdefault('compliance_without', gate['constant_errors'])
    state.setdefault('compliance', None)


def _from_version_4(state) -> None:
    """
    Give a serial arm's constant errors of version 4 each prismatic joint's scale.

    Version 5 identifies it with the Adjoint errors (``<joint>.scale``, last); a version-4 fit
    held it at nominal: zero, with no sigma and no correlation.
    """
    if 'nominal_arm' not in state:
        return
    parameters = state['parameters']
    names = parameters['names']
    twists = np.asarray(state['nominal_arm']['twists'], dtype=float)
    scales = [f"{names[6 * joint].rsplit('.', 1)[0]}.scale"
              for joint, twist in enumerate(twists) if np.linalg.norm(twist[3:]) < 1e-12]
    if not scales or scales[0] in names:
        return
    correlation = np.eye(len(names) + len(scales))
    correlation[:len(names), :len(names)] = parameters['correlation']
    zeros = [0.0] * len(scales)
    parameters.update(names=names + scales, design=parameters['design'] + zeros,
                      identified=parameters['identified'] + zeros,
                      fitted=parameters['fitted'] + scales, std=parameters['std'] + zeros,
                      correlation=correlation.tolist())


def _from_version_5(state) -> None:
    """Give a serial arm's least squares of version 5 its reading errors: none, no gate."""
    if 'nominal_arm' not in state:
        return
    state.setdefault('readings', None)
    if state['stage_cv'] is not None:
        state['stage_cv'].setdefault('readings', None)


_MIGRATIONS = {1: _from_version_1, 4: _from_version_4, 5: _from_version_5}
_SERIAL_SETTINGS = (*LEAST_SQUARES_SETTINGS, COMPLIANCE, READING_ERRORS, *PLACING_SETTINGS)
_SHARED = {'arguments': _arguments, 'family': 'lm*', 'places_frames': True,
           'tool_with_base': True, 'shares_stages': True}
#: The least-squares methods; the inner CVs of auto's residual candidates use 3 folds.
SPECS = (
    MethodSpec('lm', _maker(False), _read,
               settings=_SERIAL_SETTINGS,
               migrations=_MIGRATIONS, race=(RaceEntry(1),), geometric=True, **_SHARED),
    MethodSpec('lm-relm', _maker(True), _read,
               settings=_SERIAL_SETTINGS,
               migrations=_MIGRATIONS, race=(RaceEntry(5, (('cv_folds', 3),)),),
               **_SHARED),
    MethodSpec('elga-lm-relm', _elga_lm_relm, LMCalibration.from_dict,
               settings=(*LEAST_SQUARES_SETTINGS, *PLACING_SETTINGS),
               race=(RaceEntry(6, (('cv_folds', 3),)),), **_SHARED))
