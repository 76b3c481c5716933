# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The contract of a calibration model: what every fitted method offers, and its named options.

Every method of :func:`calib_ros.methods.registry.method_specs` is a
:class:`CalibrationModel`. What only some offer is named by a protocol of its own, so that a
caller asks "does it?" by name (``isinstance(model, HasPositionCovariance)``) instead of
probing attributes: the choice of a model that picks among candidates (``auto``), a
predicted covariance, a base frame, a residual stage that fades, flagged outliers, an
identifiability analysis, the identified geometry of a serial arm, the error its fit
measured beyond the trained ranges. :func:`resolved` is the
model that makes the predictions.
"""

from typing import Protocol, runtime_checkable

from calib_ros.errors import CalibrationError, ConfigError
from sklearn.exceptions import NotFittedError as SklearnNotFittedError


class NotFittedError(CalibrationError, SklearnNotFittedError):
    """A model asked for what only a fit gives: scikit-learn's NotFittedError, and ours."""


def check_settings(model, check) -> None:
    """
    Run ``check()``, which raises ConfigError for a setting ``model`` cannot take.

    The constructors keep their arguments as given (scikit-learn's convention), and fit and
    ``from_dict`` check them: a setting of a type the check cannot compare is a ConfigError
    too, not the TypeError of the comparison.
    """
    try:
        check()
    except (TypeError, ValueError) as err:
        raise ConfigError(f'{type(model).__name__}: a setting of the wrong type ({err})') \
            from err


@runtime_checkable
class CalibrationModel(Protocol):
    """A calibration method: positions (N, 3) m of joint readings (N, n), fitted on samples."""

    method: str

    @property
    def kinematics(self):
        """Return the robot's nominal model: a RoofBolterKinematics or a SerialArm."""

    def fit(self, joints, measured, sessions=None):
        """
        Fit on readings (N, n) and measured positions (N, 3) m; return the model.

        The fit sets ``seed_``: the seed of its random choices (the constructor's ``seed``, or
        one drawn where that is None; a fit that draws nothing may leave it None).

        ``sessions`` (N,) labels each sample's measurement session
        (:func:`~calib_ros.methods.selection.session_labels`), or None for one session.
        """

    def predict(self, joints):
        """Return the calibrated positions (N, 3) m."""

    def predict_nominal(self, joints):
        """Return the positions (N, 3) m of the design geometry, in the model's frame."""

    def predict_geometric(self, joints):
        """Return the positions (N, 3) m of the identified geometry, without residual stages."""

    def to_dict(self) -> dict:
        """Return the model's state for the model file (its class reads it with from_dict)."""

    def summary_lines(self, warnings=True) -> list:
        """Return the report's lines on the fit (mm); ``warnings``: identifiability too."""


@runtime_checkable
class ChoosesCandidate(Protocol):
    """A model that fits candidates and predicts with the one it chose (``auto``)."""

    chosen_: CalibrationModel
    chosen_label_: str
    ranking_: list   # every candidate's row: its CV RMSE (m) and why it has the folds it has
    note_: str       # None, or why the choice is the rigid fit


@runtime_checkable
class HasPositionCovariance(Protocol):
    """A model that predicts the covariance of its positions (least squares)."""

    def position_covariance(self, joints):
        """Return the predicted position covariances (N, 3, 3) m^2."""


@runtime_checkable
class PlacesBase(Protocol):
    """A model whose frame is placed by a base transform (None: the robot's base frame)."""

    base_: object


@runtime_checkable
class HasResidualStage(Protocol):
    """A model whose geometric model a residual stage may correct, faded beyond its range."""

    def has_residual(self) -> bool:
        """Return whether the fitted model kept a residual stage."""

    def residual_weight(self, joints):
        """Return the weight (N,) of the residual correction: 1 inside the training range."""


@runtime_checkable
class FlagsOutliers(Protocol):
    """A least-squares model that flags the training rows its fit does not explain."""

    outliers_: object   # (k,) int: the training rows flagged


@runtime_checkable
class ReportsIdentifiability(Protocol):
    """A model with a least-squares stage that analyses what the poses can identify."""

    def identifiability(self):
        """Return the stage's Identifiability, or None where the stage was not run."""


@runtime_checkable
class IdentifiesSerialArm(Protocol):
    """A model of a serial arm: its identified geometry, with the target, in its base frame."""

    identified_arm_: object    # SerialArm with the target offset
    base_: object              # RigidTransform: the base in the measurements' frame
    joint_range_: object       # JointRange the constant errors fade beyond (None: never)
    compliance_: object        # JointCompliance, or None
    readings_: object          # OncePerTurn reading errors, or None


@runtime_checkable
class PredictsBeyondRange(Protocol):
    """A model whose fit measured its error beyond the trained ranges (the range folds)."""

    def beyond_range_rmse(self):
        """Return its RMS distance (m) on the range-disjoint folds of its fit, or None."""


def resolved(model) -> CalibrationModel:
    """Return the model that makes ``model``'s predictions: the chosen candidate, or itself."""
    return model.chosen_ if isinstance(model, ChoosesCandidate) else model
