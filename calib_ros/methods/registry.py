# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibration methods by name, and the calls that build and check them.

The methods are their specs (:mod:`calib_ros.methods.spec`): those of the methods that fit
one model (:mod:`calib_ros.methods.catalog`, where one more is registered) and ``auto``'s.
Every method has the same shape (:mod:`calib_ros.methods.contract`), so the CLI, the
calibrator node and the experiments choose one by name:

* ``fit(joints, measured)`` with joints (N, n_joints) in rad/m and measured points (N, 3) in m;
* ``predict(joints)``: the calibrated positions (N, 3) m;
* ``predict_geometric(joints)``: the identified kinematic model alone;
* ``to_dict()`` / ``from_dict()``: the method's part of the model file (JSON types only).
"""

from calib_ros.errors import ConfigError
from calib_ros.methods import auto
from calib_ros.methods.arm_forms import robot_of
from calib_ros.methods.catalog import single_methods
from calib_ros.methods.contract import ReportsIdentifiability, resolved
from calib_ros.methods.spec import MethodSpec
from calib_ros.metrics import evaluation


def identifiability_of(model):
    """Return what a fitted model's least-squares stage found identifiable, or None."""
    chosen = resolved(model)   # auto: the method it chose
    return chosen.identifiability() if isinstance(chosen, ReportsIdentifiability) else None


def evaluate_model(model, dataset) -> dict:
    """Return the ``evaluate --json`` object of ``model`` on ``dataset``: nominal vs model."""
    return evaluation(dataset.positions - model.predict_nominal(dataset.joints),
                      dataset.positions - model.predict(dataset.joints))


def method_specs() -> dict:
    """Return {name: MethodSpec} of every method: the registered ones, then ``auto``."""
    return {**single_methods(), auto.SPEC.name: auto.SPEC}


def method_names() -> list:
    """Return the names of every method, sorted."""
    return sorted(method_specs())


def spec_of(name: str) -> MethodSpec:
    """Return the spec of the method ``name``; ConfigError, naming the methods, if unknown."""
    specs = method_specs()
    if name not in specs:
        raise ConfigError(f'method: expected one of {sorted(specs)}, got {name!r}')
    return specs[name]


def applicable_methods(robot=None) -> list:
    """Return the names of the methods that can calibrate ``robot``, sorted."""
    robot = robot_of(robot)
    names = []
    for name, spec in sorted(method_specs().items()):
        try:
            spec.make(robot)
        except ConfigError:
            continue
        names.append(name)
    return names


def check_method(name: str, robot=None) -> None:
    """Raise ConfigError, with the reason and the methods that do, unless ``name`` applies."""
    spec, robot = spec_of(name), robot_of(robot)
    try:
        spec.make(robot)
    except ConfigError as err:
        robot_name = 'roof_bolter' if robot is None else robot.name
        raise ConfigError(f'method {name} does not apply to robot {robot_name!r}: {err}; '
                          f'methods that do: {", ".join(applicable_methods(robot))}') from err


def make_method(name: str, robot=None, memory=None, **settings):
    """
    Build the calibration method ``name`` for ``robot`` with ``settings``.

    ``robot``: a robot of calib_ros.kinematics, a built-in robot's name or a description file
    (:func:`~calib_ros.kinematics.robot.load_robot`, as ``--robot`` takes it); None: the roof
    bolter.
    ``memory``: a :class:`~calib_ros.methods.stage_cv.StageMemory` for methods fitted on the
    same samples to share, given to those that fit stages (``shares_stages`` in their specs),
    auto among them, which shares it among its candidates.
    """
    spec = spec_of(name)
    if memory is not None and spec.shares_stages:
        settings['memory'] = memory
    return spec.make(robot_of(robot), **settings)
