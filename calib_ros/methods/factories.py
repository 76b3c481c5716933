# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The factories of the methods that fit one model, and the classes that read their files.

A factory takes the robot and the method's settings; it raises ConfigError where the method
does not apply to the robot (Method A on another arm).
"""

from calib_ros.errors import ConfigError
from calib_ros.kinematics.poe import SerialArm
from calib_ros.methods.adjoint import AdjointCalibration
from calib_ros.methods.arm_forms import roof_bolter_kinematics, serial_arm
from calib_ros.methods.elga_relm import ElgaRelmCalibration
from calib_ros.methods.rigid import RigidCalibration
from calib_ros.methods.roof_bolter_lm import LMCalibration
from calib_ros.methods.serial_lm import SerialLMCalibration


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
#: Method name -> factory taking the robot and the method's settings as keyword arguments:
#: every method that fits one model (``auto`` chooses among them).
FACTORIES = {'rigid': _rigid, 'elga': _elga, 'elga-relm': _elga_relm,
             'lm': _least_squares(False), 'lm-relm': _least_squares(True),
             'elga-lm-relm': _elga_lm_relm, 'adjoint-ridge': _adjoint('ridge'),
             'adjoint-lasso': _adjoint('lasso'), 'adjoint-elasticnet': _adjoint('elasticnet')}
#: The methods that fit stages (stage_cv), and take a ``memory`` (a StageMemory) that fits of
#: the same samples share.
SHARES_STAGES = (*LM_METHODS, 'adjoint-ridge', 'adjoint-lasso', 'adjoint-elasticnet')
#: Method name -> class with ``from_dict(state, method, robot)``.
METHOD_CLASSES = {'rigid': _RigidFile, 'elga': ElgaRelmCalibration,
                  'elga-relm': ElgaRelmCalibration, 'lm': _LeastSquaresFile,
                  'lm-relm': _LeastSquaresFile, 'elga-lm-relm': LMCalibration,
                  'adjoint-ridge': AdjointCalibration, 'adjoint-lasso': AdjointCalibration,
                  'adjoint-elasticnet': AdjointCalibration}
