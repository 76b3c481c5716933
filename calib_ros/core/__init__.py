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
The numerical core of calib_ros: numpy, scipy and scikit-learn only, never ROS.

Arrays in, arrays out, SI units (metres, radians, seconds). The ROS 2 nodes are thin layers
that convert messages and call into this package.
"""

from calib_ros.core.adjoint import AdjointCalibration
from calib_ros.core.arm_twin import ArmTwin, ArmTwinConfig
from calib_ros.core.dataset import Dataset, read_csv
from calib_ros.core.elga import BinaryCoding, ELGAResult, minimize_elga
from calib_ros.core.errors import (
    CalibrationError, CalibRosError, ConfigError, DatasetError, ModelFileError, ShapeError)
from calib_ros.core.kinematics import (
    DESIGN_PARAMETERS, JOINT_LIMITS, JOINT_NAMES, PARAMETER_NAMES, RoofBolterKinematics)
from calib_ros.core.methods import ElgaRelmCalibration, GeometricObjective, make_method, METHODS
from calib_ros.core.metrics import error_metrics, evaluation, rms_maxe, rmse_total
from calib_ros.core.model_io import load_model, model_document, save_model
from calib_ros.core.poe import SerialArm
from calib_ros.core.relm import RELMRegressor
from calib_ros.core.robot import load_robot
from calib_ros.core.twin import error_floor, RoofBolterTwin, TwinConfig

__all__ = [
    'AdjointCalibration', 'ArmTwin', 'ArmTwinConfig', 'BinaryCoding', 'CalibRosError',
    'CalibrationError', 'ConfigError', 'DESIGN_PARAMETERS', 'Dataset', 'DatasetError',
    'ELGAResult', 'ElgaRelmCalibration', 'GeometricObjective', 'JOINT_LIMITS', 'JOINT_NAMES',
    'METHODS', 'ModelFileError', 'PARAMETER_NAMES', 'RELMRegressor', 'RoofBolterKinematics',
    'RoofBolterTwin', 'SerialArm', 'ShapeError', 'TwinConfig', 'error_floor', 'error_metrics',
    'evaluation', 'load_model', 'load_robot', 'make_method', 'minimize_elga', 'model_document',
    'read_csv', 'rms_maxe', 'rmse_total', 'save_model',
]
