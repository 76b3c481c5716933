# Copyright 2026 The calib_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The robot in the form a method models it.

Method A and the roof bolter's least squares model the Appendix-A kinematics; every other
method a product-of-exponentials serial arm, which the roof bolter has an exact form of.
"""

from calib_ros.errors import ConfigError
from calib_ros.kinematics.poe import roof_bolter_arm, SerialArm
from calib_ros.kinematics.roof_bolter import RoofBolterKinematics


def roof_bolter_kinematics(robot=None) -> RoofBolterKinematics:
    """Return the Appendix-A kinematics of ``robot`` (None: the built-in); ConfigError if not."""
    if robot is None:
        return RoofBolterKinematics()
    if isinstance(robot, RoofBolterKinematics):
        return robot
    raise ConfigError(f'Method A (elga*) models the roof bolter of Appendix A only; robot '
                      f'{robot.name!r} is a {robot.n_joints}-joint serial arm')


def serial_arm(robot=None) -> SerialArm:
    """Return ``robot`` as a POE arm (the roof bolter's exact POE form by default)."""
    if isinstance(robot, SerialArm):
        return robot
    return roof_bolter_arm(roof_bolter_kinematics(robot))
