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
The contract of a calibration model: what every fitted method offers, and its named options.

Every method of :data:`calib_ros.methods.registry.METHODS` is a :class:`CalibrationModel`. What
only some offer is named by a protocol of its own, so that a caller asks "does it?" by name
(``isinstance(model, HasPositionCovariance)``) instead of probing attributes: the choice of a
model that picks among candidates (``auto``), a predicted covariance, a base frame.
:func:`resolved` is the model that makes the predictions.
"""

from typing import Protocol, runtime_checkable


@runtime_checkable
class CalibrationModel(Protocol):
    """A calibration method: positions (N, 3) m of joint readings (N, n), fitted on samples."""

    method: str

    @property
    def kinematics(self):
        """Return the robot's nominal model: a RoofBolterKinematics or a SerialArm."""

    def fit(self, joints, measured):
        """Fit on readings (N, n) and measured positions (N, 3) m; return the model."""

    def predict(self, joints):
        """Return the calibrated positions (N, 3) m."""

    def predict_nominal(self, joints):
        """Return the positions (N, 3) m of the design geometry, in the model's frame."""

    def predict_geometric(self, joints):
        """Return the positions (N, 3) m of the identified geometry, without residual stages."""

    def to_dict(self) -> dict:
        """Return the model's state for the model file (its class reads it with from_dict)."""


@runtime_checkable
class ChoosesCandidate(Protocol):
    """A model that fits candidates and predicts with the one it chose (``auto``)."""

    chosen_: CalibrationModel
    chosen_label_: str


@runtime_checkable
class HasPositionCovariance(Protocol):
    """A model that predicts the covariance of its positions (least squares)."""

    def position_covariance(self, joints):
        """Return the predicted position covariances (N, 3, 3) m^2."""


@runtime_checkable
class PlacesBase(Protocol):
    """A model whose frame is placed by a base transform (None: the robot's base frame)."""

    base_: object


def resolved(model) -> CalibrationModel:
    """Return the model that makes ``model``'s predictions: the chosen candidate, or itself."""
    return model.chosen_ if isinstance(model, ChoosesCandidate) else model
