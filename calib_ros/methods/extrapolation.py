# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
How far a learned correction may be trusted: the training inputs' range, and a fade.

A learned correction fades beyond the inputs it was trained on (:func:`range_weight`); the
constant errors of a serial arm fade beyond a joint's trained range where the training poses
moved that joint too little to extrapolate from (:class:`JointRange`).
"""

from dataclasses import dataclass

from calib_ros.errors import ModelFileError
from calib_ros.methods.model_state import stored_array
import numpy as np

#: Beyond the training inputs' range, a learned correction fades to zero over this share of
#: the range: it is not trusted far from where the training poses were, and near them it
#: still holds better than the geometry alone (bench/bench_extrapolation.py --fade-study
#: measures the choice).
FADE_FRACTION = 1.0
#: The share of a narrow joint's trained range over which its constant errors fade.
NARROW_FADE_FRACTION = 0.1


def range_weight(inputs, low, high, fade=None) -> np.ndarray:
    """
    Return weights (N,) of inputs (N, d): 1 within [low, high] on every input, else less.

    The weight falls linearly to 0 once any input is ``fade`` of its range outside it
    (default :data:`FADE_FRACTION`).
    """
    fade = FADE_FRACTION if fade is None else fade
    span = np.maximum(np.asarray(high) - np.asarray(low), 1e-12)
    excess = np.maximum(np.asarray(low) - inputs, inputs - np.asarray(high)) / span
    beyond = np.max(np.maximum(excess, 0.0), axis=1)
    if fade == 0:
        return (beyond == 0).astype(float)   # no fade: a step at the range's edge
    return np.clip(1.0 - beyond / fade, 0.0, 1.0)


#: A joint the training poses move over less than this share of its limits: beyond its
#: trained range the constant errors fade to the rigid fit (on the IRB120 they did harm where
#: a joint was trained over a few per cent of its range, and good from a tenth of it:
#: bench/README.md, Figures behind design choices).
TRUSTED_COVERAGE = 0.075


@dataclass
class JointRange:
    """The trained range of the joints whose coverage is too narrow to extrapolate from."""

    low: np.ndarray     # (n,) rad or m
    high: np.ndarray    # (n,)
    narrow: np.ndarray  # (n,) bool: the joints whose range fades the correction

    def weight(self, joints) -> np.ndarray:
        """Weigh the constant errors (N,): 1 unless a narrow joint is beyond its range."""
        if not self.narrow.any():
            return np.ones(len(joints))
        return range_weight(joints[:, self.narrow], self.low[self.narrow],
                            self.high[self.narrow], NARROW_FADE_FRACTION)

    def to_dict(self) -> dict:
        """Return JSON types."""
        return {'low': self.low.tolist(), 'high': self.high.tolist(),
                'narrow': self.narrow.tolist()}

    @classmethod
    def from_dict(cls, state, n_joints) -> 'JointRange':
        """Read :meth:`to_dict` output."""
        narrow = np.asarray(state['narrow'], dtype=bool)
        if narrow.shape != (n_joints,):
            raise ModelFileError(f'joint_range.narrow: expected {n_joints} flags')
        return cls(stored_array(state['low'], (n_joints,)),
                   stored_array(state['high'], (n_joints,)), narrow)


def narrow_joint_range(arm, joints) -> JointRange:
    """Return the training range of ``joints`` and which joints it covers too narrowly."""
    low, high = joints.min(axis=0), joints.max(axis=0)
    limits = arm.joint_limits[:, 1] - arm.joint_limits[:, 0]
    return JointRange(low, high, (high - low) < TRUSTED_COVERAGE * limits)


def faded_position(nominal, identified, joints, joint_range, compliance=None,
                   readings=None) -> np.ndarray:
    """
    Return ``identified``'s positions, faded to ``nominal``'s beyond a narrow range.

    With an :class:`~calib_ros.kinematics.joint_readings.OncePerTurn`, the identified arm's at
    the angles it corrects the readings to; with a :class:`JointCompliance`, at those angles
    deflected.
    """
    weight = joint_range.weight(joints)
    angles = joints if readings is None else readings.corrected(joints)
    position = identified.position(angles if compliance is None else
                                   angles + compliance.delta(angles))
    if np.all(weight == 1.0):
        return position
    start = nominal.position(joints)
    return start + weight[:, None] * (position - start)
