# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
A knocked arm healed from its check dwells: the active model with one change.

On a mining machine the boom gets knocked: a sensor is remounted and reads with another zero,
the tool point moves, the machine is set up again under the tracker. A knock changes few
things, and everything else of the model still holds: the healed model is the active one
with *one* change (:func:`changes_of`), found on the check dwells stored since the knock.

* **The candidates**: each joint's zero (its reading is off by ``delta``: the model is
  evaluated at the corrected readings, its residual stage included), the tool point (moved by
  ``delta`` in the tool frame), the base (moved by a small rigid motion).
* **The fit**: each by least squares on the check dwells, weighted by the model's own
  held-out error per axis (what a dwell of the unchanged arm scatters by), under a broad
  zero-mean prior of :data:`KNOCK_STD` (what a knock may change).
* **Their errors on dwells left out** (:func:`loo_errors`): each dwell predicted by the
  change fitted on the others, what :func:`calib_ros.workflow.heal.heal` chooses and tests by.
"""

from dataclasses import dataclass

from calib_ros.errors import CalibrationError, ModelFileError
from calib_ros.methods.contract import PlacesBase, PredictsBeyondRange, resolved
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

#: The standard deviation of what a knock may change, per kind (rad or m): broad.
KNOCK_STD = {'joint_zero': 0.05, 'tool_point': 0.05, 'base': 0.05}


@dataclass(frozen=True)
class Change:
    """One kind of change a knock makes: a joint's zero, the tool point, or the base."""

    kind: str        # 'joint_zero', 'tool_point' or 'base'
    joint: int = -1  # the joint of a 'joint_zero'

    @property
    def size(self) -> int:
        """Return how many numbers the change has."""
        return {'joint_zero': 1, 'tool_point': 3, 'base': 6}[self.kind]

    def label(self, kinematics) -> str:
        """Return the change's name: 'mast_pitch zero', 'tool point', 'base'."""
        if self.kind == 'joint_zero':
            return f'{kinematics.joint_names[self.joint]} zero'
        return self.kind.replace('_', ' ')

    def describe(self, kinematics, delta, sigma) -> str:
        """Return the change in words: 'mast_pitch zero +4.9 mrad (sigma 0.3)'."""
        if self.kind == 'joint_zero':
            unit = 'mm' if kinematics.joint_types[self.joint] == 'prismatic' else 'mrad'
            return f'{self.label(kinematics)} {delta[0] * 1e3:+.1f} {unit} (sigma ' \
                   f'{sigma[0] * 1e3:.1f})'
        if self.kind == 'tool_point':
            return (f'tool point moved by ({", ".join(f"{v * 1e3:+.1f}" for v in delta)}) mm in '
                    f'the tool frame (sigma {", ".join(f"{v * 1e3:.1f}" for v in sigma)})')
        return (f'base turned by ({", ".join(f"{v * 1e3:+.2f}" for v in delta[:3])}) mrad and '
                f'moved by ({", ".join(f"{v * 1e3:+.1f}" for v in delta[3:])}) mm')

    def to_dict(self) -> dict:
        """Return JSON types."""
        return {'kind': self.kind, 'joint': self.joint}


def changes_of(kinematics) -> list:
    """Return the changes a knock of ``kinematics`` may make: each joint's zero, tool, base."""
    return [*(Change('joint_zero', joint) for joint in range(kinematics.n_joints)),
            Change('tool_point'), Change('base')]


def tool_rotations(model, joints) -> np.ndarray:
    """Return the tool frame's orientation (N, 3, 3) in the model's frame, at ``joints``."""
    while isinstance(model, HealedModel):
        model = model.inner   # a change turns the tool frame by mrad at most: nothing here
    chosen = resolved(model)
    rotation = chosen.kinematics.transform(joints)[:, :3, :3]
    if isinstance(chosen, PlacesBase) and chosen.base_ is not None:
        return chosen.base_.rotation @ rotation
    return rotation


def changed(model, change, delta, joints, predict=None) -> np.ndarray:
    """
    Return ``model``'s positions (N, 3) at ``joints`` after ``change`` by ``delta``.

    ``predict``: which of the model's predictions (default ``model.predict``).
    """
    joints = np.asarray(joints, dtype=float)
    predict = model.predict if predict is None else predict
    if change.kind == 'joint_zero':
        shifted = joints.copy()
        shifted[:, change.joint] += delta[0]
        return predict(shifted)
    positions = predict(joints)
    if change.kind == 'tool_point':
        return positions + tool_rotations(model, joints) @ np.asarray(delta[:3])
    return Rotation.from_rotvec(delta[:3]).apply(positions) + np.asarray(delta[3:])


def fit_change(model, change, joints, positions, noise) -> tuple:
    """
    Return (delta, covariance) of ``change`` fitted to the dwells (least squares, MAP).

    ``noise`` (3,) m is a dwell's scatter per axis about the unchanged arm's prediction.
    """
    prior = 1.0 / KNOCK_STD[change.kind]
    weights = 1.0 / np.asarray(noise, dtype=float)

    def residuals(delta):
        error = (changed(model, change, delta, joints) - positions) * weights
        return np.concatenate([error.reshape(-1), prior * delta])

    solution = least_squares(residuals, np.zeros(change.size), method='lm', x_scale=1e-3)
    jacobian = solution.jac
    return solution.x, np.linalg.pinv(jacobian.T @ jacobian)


def loo_errors(model, change, joints, positions, noise) -> np.ndarray:
    """Return each dwell's squared error (N,) with ``change`` fitted on the other dwells."""
    n = len(joints)
    squared = np.zeros(n)
    for left_out in range(n):
        keep = np.arange(n) != left_out
        delta, _ = fit_change(model, change, joints[keep], positions[keep], noise)
        squared[left_out] = np.sum((changed(model, change, delta,
                                            joints[left_out:left_out + 1])
                                    - positions[left_out]) ** 2)
    return squared


class HealedModel:
    """
    A model with one change of its arm (method ``healed``), as a heal makes it.

    :func:`calib_ros.workflow.heal.heal` makes it. It predicts as the ``inner`` model does
    after the ``change`` by ``delta``; its model file holds the inner model's state whole, so
    a heal of a heal nests.
    """

    method = 'healed'

    def __init__(self, inner, change, delta, sigma):
        self.inner, self.change = inner, change
        self.delta, self.sigma = np.asarray(delta, dtype=float), np.asarray(sigma, dtype=float)

    @property
    def kinematics(self):
        """Return the robot's nominal model."""
        return self.inner.kinematics

    def fit(self, joints, measured, sessions=None):
        """Raise CalibrationError: a healed model is made by a heal, not fitted."""
        raise CalibrationError('a healed model is made by a heal of an active model, not '
                               'fitted: recalibrate with a method instead')

    def beyond_range_rmse(self):
        """Return the inner model's error measured beyond the trained ranges (m), or None."""
        inner = self.inner
        return inner.beyond_range_rmse() if isinstance(inner, PredictsBeyondRange) else None

    def predict(self, joints) -> np.ndarray:
        """Return the positions (N, 3) m after the change."""
        return changed(self.inner, self.change, self.delta, np.atleast_2d(joints))

    def predict_nominal(self, joints) -> np.ndarray:
        """Return the inner model's nominal positions (N, 3) m."""
        return self.inner.predict_nominal(joints)

    def predict_geometric(self, joints) -> np.ndarray:
        """Return the inner model's geometric positions after the change (N, 3) m."""
        return changed(self.inner, self.change, self.delta, np.atleast_2d(joints),
                       self.inner.predict_geometric)

    def summary_lines(self, warnings=True) -> list:
        """Return the change, and the inner model's lines."""
        change = self.change.describe(self.kinematics, self.delta, self.sigma)
        return [f'healed: {change}, on the {self.inner.method} model below',
                *self.inner.summary_lines(warnings)]

    def to_dict(self) -> dict:
        """Return the inner model's method and state, and the change."""
        return {'inner_method': self.inner.method, 'inner': self.inner.to_dict(),
                'change': self.change.to_dict(), 'delta': self.delta.tolist(),
                'sigma': self.sigma.tolist()}

    @classmethod
    def from_dict(cls, state, inner) -> 'HealedModel':
        """
        Rebuild from :meth:`to_dict` output and the ``inner`` model read from it.

        The model file's reader (:func:`calib_ros.workflow.model_io.model_from_document`)
        reads the inner model by its ``inner_method``; ModelFileError if malformed.
        """
        try:
            change = Change(str(state['change']['kind']), int(state['change']['joint']))
            delta = np.asarray(state['delta'], dtype=float)
            sigma = np.asarray(state['sigma'], dtype=float)
            if change.kind not in KNOCK_STD or delta.shape != (change.size,) or \
                    sigma.shape != delta.shape or not np.all(np.isfinite(delta)):
                raise ModelFileError(f'change: expected {change.size} finite values of a '
                                     f'{change.kind!r}')
        except ModelFileError:
            raise
        except (KeyError, TypeError, ValueError) as err:
            raise ModelFileError(f'healed model: malformed ({err!r})') from err
        return cls(inner, change, delta, sigma)
