# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
A revolute joint's reading that errs once per turn: ``q_true = q + a sin q + b cos q``.

An encoder mounted off its shaft's centre, or a gear that runs eccentric, reads an angle
that is off by a sine of the angle itself, one period per turn. Unlike a residual learned
from the training poses, the term is physical and periodic, so it holds beyond the joints'
trained ranges. The least squares fits it with the geometry
(:mod:`calib_ros.methods.reading_errors`).
"""

from calib_ros.kinematics.poe import SerialArm
import numpy as np


class OncePerTurn:
    """
    The once-per-turn reading errors ``dq_j = a_j sin q_j + b_j cos q_j`` of some joints.

    ``joints`` are the revolute joints that carry a term; ``coef_`` (k, 2) rad their
    ``(a, b)``.
    """

    def __init__(self, arm: SerialArm, joints):
        self.arm = arm
        self.joints = [int(joint) for joint in joints]
        revolute = [index for index, kind in enumerate(arm.joint_types) if kind == 'revolute']
        if not set(self.joints) <= set(revolute):
            raise ValueError(f'once-per-turn terms on {sorted(set(self.joints) - set(revolute))}'
                             f': not revolute joints of {arm.name}')
        self.coef_ = np.zeros((len(self.joints), 2))

    def features(self, readings) -> np.ndarray:
        """Return ``(sin q_j, cos q_j)`` of each term's joint (N, k, 2)."""
        angles = np.asarray(readings, dtype=float)[:, self.joints]
        return np.stack([np.sin(angles), np.cos(angles)], axis=2)

    def design(self, readings, jacobian) -> np.ndarray:
        """Return d position / d coef_ (3N, 2k) through the joint Jacobian (N, 3, n)."""
        features = self.features(readings)
        columns = jacobian[:, :, self.joints, np.newaxis] * features[:, np.newaxis]
        return columns.reshape(3 * len(features), -1)

    def delta(self, readings) -> np.ndarray:
        """Return dq (N, n) rad at the readings (zero for the joints without a term)."""
        readings = np.asarray(readings, dtype=float)
        out = np.zeros(readings.shape)
        out[:, self.joints] = np.sum(self.features(readings) * self.coef_, axis=2)
        return out

    def corrected(self, readings) -> np.ndarray:
        """Return the true angles ``q + dq(q)`` (N, n) of the readings."""
        return np.asarray(readings, dtype=float) + self.delta(readings)

    def amplitudes(self) -> np.ndarray:
        """Return each term's amplitude ``sqrt(a^2 + b^2)`` (k,) rad."""
        return np.hypot(self.coef_[:, 0], self.coef_[:, 1])

    def to_dict(self) -> dict:
        """Return JSON types."""
        return {'joints': list(self.joints),
                'names': [self.arm.joint_names[joint] for joint in self.joints],
                'coef': self.coef_.tolist()}

    @classmethod
    def from_dict(cls, arm, state) -> 'OncePerTurn':
        """Rebuild from :meth:`to_dict` output (KeyError or ValueError if malformed)."""
        model = cls(arm, state['joints'])
        model.coef_ = np.asarray(state['coef'], dtype=float).reshape(-1, 2) \
            if len(state['coef']) else np.zeros((0, 2))
        if model.coef_.shape != (len(model.joints), 2) or not np.all(np.isfinite(model.coef_)):
            raise ValueError(f'once-per-turn terms: expected {len(model.joints)} finite '
                             '(a, b) pairs')
        return model
