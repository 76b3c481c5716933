# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""A model's state in the model file: arrays checked on reading, the arms and the base frame."""

from dataclasses import replace

from calib_ros.errors import ModelFileError
from calib_ros.kinematics.poe import SerialArm, with_tool_offset
from calib_ros.kinematics.registration import RigidTransform
import numpy as np


#: Constructor arguments that a model file does not keep among the settings: the robot (kept
#: on its own), the fit's memory, and the seed (the file keeps the fit's own, ``seed_``).
NOT_SETTINGS = ('arm', 'robot', 'memory', 'seed')


def constructor_settings(estimator, leave_out=()) -> dict:
    """
    Return ``estimator``'s constructor arguments as JSON types: a model file's settings.

    scikit-learn's ``get_params``, without :data:`NOT_SETTINGS` and ``leave_out``; sequences
    as lists.
    """
    return {name: list(value) if isinstance(value, (tuple, list)) else value
            for name, value in estimator.get_params(deep=False).items()
            if name not in NOT_SETTINGS and name not in leave_out}


def stored_array(value, shape) -> np.ndarray:
    """Return a model file's array as floats of ``shape``; ModelFileError unless finite."""
    array = np.asarray(value, dtype=float)
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise ModelFileError(f'expected finite values of shape {shape}, got shape {array.shape}')
    return array


def arm_state(arm) -> dict:
    return {'twists': arm.twists.tolist(), 'g_st0': arm.g_st0.tolist()}


def base_state(base, tool, rms) -> dict:
    return {'base': {'rotation': base.rotation.tolist(), 'translation': base.translation.tolist(),
                     'base_tool_rms': rms}, 'tool': tool.tolist()}


def read_base_state(model, state):
    """Set ``base_``, ``tool_``, ``base_tool_rms_`` and ``nominal_arm_`` of a stored model."""
    model.base_ = RigidTransform(stored_array(state['base']['rotation'], (3, 3)),
                                 stored_array(state['base']['translation'], (3,)))
    model.base_tool_rms_ = float(state['base']['base_tool_rms'])
    model.tool_ = stored_array(state['tool'], (3,))
    model.nominal_arm_ = with_tool_offset(model.arm, model.tool_)


def check_nominal(arm, state) -> None:
    """Raise ModelFileError unless a stored nominal arm is ``arm``'s (twists and g_st0)."""
    n = arm.n_joints
    if not (np.allclose(stored_array(state['twists'], (n, 6)), arm.twists, atol=1e-9) and
            np.allclose(stored_array(state['g_st0'], (4, 4)), arm.g_st0, atol=1e-9)):
        raise ModelFileError(f'the model was fitted to another nominal {arm.name!r} '
                             '(twists or g_st0 differ from the robot description)')


def stored_arm(arm, state) -> SerialArm:
    """Return ``arm`` with the twists and g_st0 of a model file's identified arm."""
    return replace(arm, twists=stored_array(state['twists'], (arm.n_joints, 6)),
                   g_st0=stored_array(state['g_st0'], (4, 4)))
