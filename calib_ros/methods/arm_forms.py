# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The robot in the form a method models it.

Method A and the roof bolter's least squares model the Appendix-A kinematics; every other
method a product-of-exponentials serial arm, which the roof bolter has an exact form of.
"""

from functools import lru_cache
import os

from calib_ros.errors import ConfigError
from calib_ros.kinematics.poe import roof_bolter_arm, SerialArm
from calib_ros.kinematics.robot import load_robot
from calib_ros.kinematics.roof_bolter import RoofBolterKinematics


@lru_cache(maxsize=1)
def _built_in() -> RoofBolterKinematics:
    """Return the built-in roof bolter: one object, as no method changes a robot it is given."""
    return RoofBolterKinematics()


@lru_cache(maxsize=1)
def _built_in_arm() -> SerialArm:
    return roof_bolter_arm(_built_in())


def robot_of(robot):
    """
    Return ``robot`` as a robot of calib_ros.kinematics, or None; ConfigError if it is not one.

    A built-in robot's name or a description file is loaded (:func:`load_robot`), as the
    command line's ``--robot`` is.
    """
    if isinstance(robot, (str, os.PathLike)):
        return load_robot(robot)
    if robot is not None and not isinstance(robot, (SerialArm, RoofBolterKinematics)):
        raise ConfigError(f"robot: expected a built-in robot's name, a description file or "
                          f'a robot of calib_ros.kinematics; got {robot!r}')
    return robot


def roof_bolter_kinematics(robot=None) -> RoofBolterKinematics:
    """Return the Appendix-A kinematics of ``robot`` (None: the built-in); ConfigError if not."""
    robot = robot_of(robot)
    if robot is None:
        return _built_in()
    if isinstance(robot, RoofBolterKinematics):
        return robot
    raise ConfigError(f'Method A (elga*) models the roof bolter of Appendix A only; robot '
                      f'{robot.name!r} is a {robot.n_joints}-joint serial arm')


def serial_arm(robot=None) -> SerialArm:
    """Return ``robot`` as a POE arm (the roof bolter's exact POE form by default)."""
    robot = robot_of(robot)
    if isinstance(robot, SerialArm):
        return robot
    return _built_in_arm() if robot is None else roof_bolter_arm(roof_bolter_kinematics(robot))
