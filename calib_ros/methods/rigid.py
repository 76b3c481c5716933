# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Method ``rigid``, and the rigid fit below every serial-arm method.

The nominal arm is placed in the measurements' frame (the base), with the target's offset on
the flange (the tool); nothing of the arm itself changes.
"""

from calib_ros.errors import CalibrationError, ConfigError, ModelFileError
from calib_ros.kinematics.poe import SerialArm, with_tool_offset
from calib_ros.kinematics.registration import fit_rigid_transform, RigidTransform
from calib_ros.kinematics.transforms import check_joints
from calib_ros.methods.arm_forms import serial_arm
from calib_ros.methods.contract import NotFittedError
from calib_ros.methods.model_state import (
    arm_state, base_state, check_nominal, constructor_settings, read_base_state)
from calib_ros.methods.spec import MethodSpec, PLACING_SETTINGS, RaceEntry
from calib_ros.metrics import MM
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation
from sklearn.base import BaseEstimator


def fit_base_and_tool(arm: SerialArm, joints, measured, estimate_base=True,
                      estimate_tool=True) -> tuple:
    """
    Fit ``measured ~ base(g_st(q) [tool, 1])``: (base RigidTransform, tool (3,) m, rms m).

    ``tool`` is the measured point's offset in the arm's tool frame ``g_st0``. The rigid SVD
    fit of the nominal points starts the Levenberg-Marquardt fit of both.
    """
    poses = arm.transform(joints)
    rotations, origins = poses[:, :3, :3], poses[:, :3, 3]
    measured = np.asarray(measured, dtype=float)
    base = RigidTransform(np.eye(3), np.zeros(3))
    if estimate_base:
        base, _ = fit_rigid_transform(origins, measured)
    start = np.concatenate([Rotation.from_matrix(base.rotation).as_rotvec(), base.translation,
                            np.zeros(3)])
    free = np.array([estimate_base] * 6 + [estimate_tool] * 3)

    def unpack(x):
        full = start.copy()
        full[free] = x
        return RigidTransform(Rotation.from_rotvec(full[:3]).as_matrix(), full[3:6]), full[6:]

    def residuals(x):
        transform, tool = unpack(x)
        return (transform.apply(origins + rotations @ tool) - measured).reshape(-1)

    x = start[free]
    if free.any():
        x = least_squares(residuals, x, method='lm', x_scale='jac').x
    base, tool = unpack(x)
    rms = np.sqrt(np.mean(np.sum(residuals(x).reshape(-1, 3) ** 2, axis=1)))
    return base, tool, float(rms)


def placed(arm, joints, measured, estimate_base, estimate_tool) -> tuple:
    """
    Return the rigid fit of ``measured``: (base, tool, rms, nominal, local).

    As :func:`fit_base_and_tool`, with ``nominal`` the arm with the target offset and
    ``local`` the points in its base frame: where the constant errors are fitted.
    """
    base, tool, rms = fit_base_and_tool(arm, joints, measured, estimate_base, estimate_tool)
    return base, tool, rms, with_tool_offset(arm, tool), base.inverse().apply(measured)


def placed_frames(estimate_base, estimate_tool) -> tuple:
    """Return the frames that the rigid fit places ('base', 'tool'): free of the prior."""
    return tuple(frame for frame, placed in (('base', estimate_base), ('tool', estimate_tool))
                 if placed)


class RigidCalibration(BaseEstimator):
    """
    Method ``rigid``: the nominal arm, placed by the base and the target offset only.

    The bottom stage every other method must beat: with ``estimate_base`` and
    ``estimate_tool`` it is the rigid base-and-target fit; without them it is the nominal
    model itself (the points are already in the base frame).
    """

    method = 'rigid'
    # The rigid fit changes no joint: nothing of it fades beyond a range, no compliance, no
    # reading errors.
    joint_range_ = None
    compliance_ = None
    readings_ = None

    def __init__(self, arm, estimate_base=False, estimate_tool=False, seed=None):
        # As given (scikit-learn's convention): fit and from_dict check them.
        self.arm = arm
        self.estimate_base = estimate_base
        self.estimate_tool = estimate_tool
        self.seed = seed

    @property
    def kinematics(self):
        """Return the robot (its POE form for the roof bolter's description)."""
        return self.arm

    def fit(self, joints, measured, sessions=None) -> 'RigidCalibration':
        """Fit the base and the target offset (as set); return ``self`` (``sessions``: unused)."""
        if not isinstance(self.arm, SerialArm):
            raise ConfigError(f'rigid: arm: expected a SerialArm, got {type(self.arm).__name__}')
        self.seed_ = self.seed   # the rigid fit draws nothing
        joints = check_joints(joints, self.arm.n_joints)
        measured = np.asarray(measured, dtype=float)
        if (self.estimate_base or self.estimate_tool) and len(joints) < 3:
            raise CalibrationError(f'rigid needs at least 3 samples, got {len(joints)}')
        self.base_, self.tool_, self.base_tool_rms_ = fit_base_and_tool(
            self.arm, joints, measured, self.estimate_base, self.estimate_tool)
        self.nominal_arm_ = self.identified_arm_ = with_tool_offset(self.arm, self.tool_)
        return self

    def _check_fitted(self):
        if not hasattr(self, 'base_'):
            raise NotFittedError('rigid: not fitted; call fit() first')

    def predict(self, joints) -> np.ndarray:
        """Return the placed nominal arm's points (N, 3) in the measurement frame."""
        self._check_fitted()
        joints = check_joints(joints, self.arm.n_joints)
        return self.base_.apply(self.nominal_arm_.position(joints))

    predict_nominal = predict
    predict_geometric = predict

    def summary_lines(self, warnings=True) -> list:
        """Return the report's lines on the fit (mm)."""
        self._check_fitted()
        return [f'rigid: base and target fit RMS {self.base_tool_rms_ * MM:.3f} mm, target '
                f'offset {np.round(self.tool_ * MM, 2).tolist()} mm; the arm at nominal']

    def to_dict(self) -> dict:
        """Return the fitted method as JSON types."""
        self._check_fitted()
        return {'settings': constructor_settings(self), 'nominal_arm': arm_state(self.arm),
                **base_state(self.base_, self.tool_, self.base_tool_rms_)}

    @classmethod
    def from_dict(cls, state, method, kinematics) -> 'RigidCalibration':
        """Rebuild a fitted method from :meth:`to_dict` output; raise ModelFileError if bad."""
        try:
            model = cls(kinematics, **state['settings'])
            model.seed_ = model.seed   # the seed its fit used
            check_nominal(kinematics, state['nominal_arm'])
            read_base_state(model, state)
            model.identified_arm_ = model.nominal_arm_
        except ModelFileError:
            raise
        except (KeyError, TypeError, ValueError) as err:
            raise ModelFileError(f'{method} model: malformed ({err!r})') from err
        return model


def _make(robot=None, **arguments) -> RigidCalibration:
    return RigidCalibration(serial_arm(robot), **arguments)


def _read(state, method, kinematics=None) -> RigidCalibration:
    return RigidCalibration.from_dict(state, method, serial_arm(kinematics))


#: Method ``rigid``: the first of auto's candidates, which every other must beat.
SPECS = (MethodSpec('rigid', _make, _read, settings=PLACING_SETTINGS, race=(RaceEntry(0),),
                    places_frames=True, geometric=True),)
