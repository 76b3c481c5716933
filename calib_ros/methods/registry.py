# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibration methods by name: :data:`METHODS`, and the calls that build and check them.

Every method has the same shape (:mod:`calib_ros.methods.contract`), so the CLI, the
calibrator node and the experiments choose one by name:

* ``fit(joints, measured)`` with joints (N, n_joints) in rad/m and measured points (N, 3) in m;
* ``predict(joints)``: the calibrated positions (N, 3) m;
* ``predict_geometric(joints)``: the identified kinematic model alone;
* ``to_dict()`` / ``from_dict()``: the method's part of the model file (JSON types only).
"""

from calib_ros.errors import ConfigError
from calib_ros.methods.auto import AutoCalibration
from calib_ros.methods.contract import ReportsIdentifiability, resolved
from calib_ros.methods.factories import FACTORIES, SHARES_STAGES
from calib_ros.metrics import evaluation


def identifiability_of(model):
    """Return what a fitted model's least-squares stage found identifiable, or None."""
    chosen = resolved(model)   # auto: the method it chose
    return chosen.identifiability() if isinstance(chosen, ReportsIdentifiability) else None


def evaluate_model(model, dataset) -> dict:
    """Return the ``evaluate --json`` object of ``model`` on ``dataset``: nominal vs model."""
    return evaluation(dataset.positions - model.predict_nominal(dataset.joints),
                      dataset.positions - model.predict(dataset.joints))


#: Method name -> factory taking the robot and the method's settings as keyword arguments.
METHODS = {**FACTORIES, 'auto': AutoCalibration}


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


def make_method(name: str, robot=None, memory=None, **settings):
    """
    Build the calibration method ``name`` for ``robot`` with ``settings``.

    ``memory``: a :class:`~calib_ros.methods.stage_cv.StageMemory` for methods fitted on the
    same samples to share, given to those that fit stages
    (:data:`~calib_ros.methods.factories.SHARES_STAGES`) and to auto, which shares it among
    its candidates.
    """
    if name not in METHODS:
        raise ConfigError(f'method: expected one of {sorted(METHODS)}, got {name!r}')
    if memory is not None and (name in SHARES_STAGES or name == 'auto'):
        settings['memory'] = memory
    return METHODS[name](robot, **settings)
