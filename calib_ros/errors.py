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

"""The exceptions of calib_ros: each says what was expected and what came."""


class CalibRosError(Exception):
    """Base class of every error calib_ros raises on purpose."""


class ShapeError(CalibRosError, ValueError):
    """An array does not have the expected shape."""


class DatasetError(CalibRosError, ValueError):
    """A dataset file or array is malformed; the message names the line and column."""


class ModelFileError(CalibRosError, ValueError):
    """A model file is malformed, of an unknown version, or for another robot."""


class ConfigError(CalibRosError, ValueError):
    """A configuration file or setting is invalid."""


class CalibrationError(CalibRosError, RuntimeError):
    """A calibration could not be carried out (too few samples, degenerate data)."""
