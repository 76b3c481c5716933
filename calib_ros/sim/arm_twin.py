# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Digital twin of a serial arm measured by a laser tracker: the Adjoint paper's experiment.

The "true" arm is the nominal one with small constant Adjoint errors on every twist and on
the tool frame, and elastic joints: each joint yields ``tau_i / k_i`` under the gravity torque
of the links beyond it (point masses that move with their link). The tracker sees the target
with Gaussian noise, in its own frame (``base_from_tracker``). Poses are drawn within the joint
limits so that the nominal target lies in a box (the paper: 875 poses in 170 x 520 x 520 mm).
"""

from dataclasses import dataclass, field, fields, replace

from calib_ros.errors import ConfigError
from calib_ros.kinematics.poe import adjoint, cross, iiwa7_arm, SerialArm, with_tool_offset
from calib_ros.kinematics.registration import RigidTransform
import numpy as np
from scipy.spatial.transform import Rotation

GRAVITY = np.array([0.0, 0.0, -9.81])

#: The iiwa 7 R800's links as point masses [kg, x, y, z] (m, base frame at zero joints),
#: rounded from its data sheet (23.9 kg in all) plus a 0.5 kg target holder on the flange.
IIWA7_MASSES = ((3.4, 0.0, -0.03, 0.27), (3.4, 0.0, 0.04, 0.42), (2.8, 0.0, 0.03, 0.60),
                (2.7, 0.0, 0.07, 0.80), (1.7, 0.0, 0.0, 0.97), (1.8, 0.0, 0.0, 1.14),
                (0.8, 0.0, 0.0, 1.24))


@dataclass
class ArmTwinConfig:
    """Settings of :class:`ArmTwin`; lengths in m, angles in rad, stiffness in N m/rad."""

    seed: int = 0
    n_poses: int = 875
    box_center: tuple = (0.50, 0.0, 0.55)
    box_size: tuple = (0.17, 0.52, 0.52)
    #: Standard deviations of the translation and rotation parts of the Adjoint errors.
    error_translation: float = 7e-5
    error_rotation: float = 1.2e-4
    #: One point mass per link [kg, x, y, z]; empty for a rigid arm.
    masses: tuple = IIWA7_MASSES
    #: Joint stiffness, one per joint (N m/rad or N/m).
    stiffness: tuple = (2e5, 2e5, 1.5e5, 1.5e5, 1e5, 1e5, 1e5)
    tracker_noise: float = 1.5e-5
    #: The tracker's pose in the arm's base frame: rotation vector (rad) and translation.
    tracker_rotation: tuple = (0.0, 0.0, 0.0)
    tracker_translation: tuple = (0.0, 0.0, 0.0)
    #: The target's true offset from the nominal tool point, in the tool frame.
    tool_offset: tuple = (0.0, 0.0, 0.0)
    joint_margin: float = 0.1
    #: Repeatability (rad or m, every joint) with which the arm reaches a commanded pose.
    positioning_std: float = 0.0
    arm: SerialArm = field(default_factory=iiwa7_arm)

    def __post_init__(self):
        n = self.arm.n_joints
        if self.masses and len(self.masses) != n or len(self.stiffness) != n:
            raise ConfigError(f'masses and stiffness: expected one per joint ({n}), got '
                              f'{len(self.masses)} and {len(self.stiffness)}')
        if min(self.stiffness) <= 0 or self.n_poses < 1 or self.tracker_noise < 0 or \
                self.positioning_std < 0:
            raise ConfigError('stiffness > 0, n_poses >= 1, tracker_noise >= 0 and '
                              'positioning_std >= 0 required')
        if self.box_size and len(self.box_size) != 3:
            raise ConfigError(f'box_size: expected 3 lengths or none, got {self.box_size!r}')

    @classmethod
    def for_arm(cls, arm: SerialArm, **overrides) -> 'ArmTwinConfig':
        """
        Return the twin settings for ``arm``: the paper's for the iiwa, else a rigid arm.

        Another arm has no known masses, so its joints do not yield; its poses are drawn over
        its joint limits (no target box). ``overrides`` set any field (a twin YAML's keys).
        """
        known = {f.name for f in fields(cls)} - {'arm'}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ConfigError(f'arm twin config: unknown keys {unknown}; known: {sorted(known)}')
        if arm.name == iiwa7_arm().name:
            defaults = {}
        else:
            defaults = {'masses': (), 'stiffness': (1e5,) * arm.n_joints, 'box_size': ()}
        values = {key: tuple(value) if isinstance(value, list) else value
                  for key, value in {**defaults, **overrides}.items()}
        try:
            return cls(arm=arm, **values)
        except (TypeError, ValueError) as err:
            if isinstance(err, ConfigError):
                raise
            raise ConfigError(f'arm twin config: {err}') from err


class ArmTwin:
    """The true arm, its tracker and the poses of one experiment, drawn from ``config.seed``."""

    def __init__(self, config: ArmTwinConfig = None):
        self.config = config or ArmTwinConfig()
        self.nominal = self.config.arm
        rng = np.random.default_rng(self.config.seed)
        n = self.nominal.n_joints
        errors = np.zeros((n + 1, 6))
        errors[:, :3] = rng.normal(0.0, self.config.error_translation, (n + 1, 3))
        errors[:, 3:] = rng.normal(0.0, self.config.error_rotation, (n + 1, 3))
        self.true_errors = errors
        twists, g_st0 = self.nominal.with_errors(errors)
        self.true_arm = with_tool_offset(replace(self.nominal, twists=twists, g_st0=g_st0),
                                         self.config.tool_offset)
        self.tracker_from_base = RigidTransform(
            Rotation.from_rotvec(self.config.tracker_rotation).as_matrix(),
            np.asarray(self.config.tracker_translation, dtype=float)).inverse()
        self._rng = rng

    @property
    def joint_limits(self) -> np.ndarray:
        """Return the arm's joint limits (n, 2)."""
        return self.nominal.joint_limits

    @property
    def home(self) -> np.ndarray:
        """Return where a plan starts: the middle of the joint ranges."""
        return self.nominal.joint_limits.mean(axis=1)

    @property
    def positioning_std(self) -> np.ndarray:
        """Return the repeatability per joint of a commanded pose."""
        return np.full(self.nominal.n_joints, self.config.positioning_std)

    def read_sensors(self, actual) -> np.ndarray:
        """Return the joint readings: exact (this twin's errors are in the arm, not sensors)."""
        return np.asarray(actual, dtype=float)

    def tracker(self, rng=None) -> 'ArmTracker':
        """Return a tracker measuring this twin with noise from ``rng``."""
        return ArmTracker(self, rng)

    def draw_poses(self, count=None) -> np.ndarray:
        """Return the experiment's poses (count, n), drawn with the twin's own generator."""
        return self.plan_poses(count, self._rng)

    def plan_poses(self, count=None, rng=None) -> np.ndarray:
        """
        Return joint values (count, n) within the limits (less ``joint_margin``).

        With a target box (``box_size``), only poses whose nominal point lies in it.
        """
        count = self.config.n_poses if count is None else count
        rng = np.random.default_rng(self.config.seed) if rng is None else rng
        low, high = self.nominal.joint_limits.T
        margin = np.minimum(self.config.joint_margin, 0.25 * (high - low))
        if not self.config.box_size:
            return rng.uniform(low + margin, high - margin, (count, len(low)))
        centre = np.asarray(self.config.box_center)
        half = np.asarray(self.config.box_size) / 2.0
        accepted = []
        total = 0
        for _ in range(1000):
            candidates = rng.uniform(low + margin, high - margin, (20000, len(low)))
            inside = np.all(np.abs(self.nominal.position(candidates) - centre) <= half, axis=1)
            accepted.append(candidates[inside])
            total += int(inside.sum())
            if total >= count:
                return np.vstack(accepted)[:count]
        raise ConfigError(f'only {total} of {count} poses found in the box: is it reachable?')

    def joint_deflection(self, joints) -> np.ndarray:
        """Return the elastic joint deflections (N, n) under gravity (zero for a rigid arm)."""
        joints = np.atleast_2d(joints)
        n = self.nominal.n_joints
        if not self.config.masses:
            return np.zeros_like(joints)
        masses = np.asarray(self.config.masses, dtype=float)
        products = self.true_arm.running_products(joints)
        # Link j (after joint j) carries its mass point, which moves with P_j.
        centres = np.stack([(products[j + 1][:, :3, :3] @ masses[j, 1:]
                             + products[j + 1][:, :3, 3]) for j in range(n)], axis=1)
        forces = masses[:, 0, None] * GRAVITY
        deflection = np.zeros_like(joints)
        for i, (twist, kind) in enumerate(zip(self.true_arm.twists, self.true_arm.joint_types)):
            # Joint i's twist in space at the current pose: Ad_{P_(i-1)} xi_i.
            spatial = adjoint(products[i]) @ twist
            v, w = spatial[:, :3], spatial[:, 3:]
            beyond_force = forces[i:].sum(axis=0)
            if kind == 'prismatic':
                load = v @ beyond_force
            else:
                # A point on the axis: w x v for a unit w.
                axis_point = cross(w, v)
                arms = centres[:, i:] - axis_point[:, None, :]
                torque = cross(arms, forces[i:]).sum(axis=1)
                load = np.einsum('ni,ni->n', w, torque)
            deflection[:, i] = load / self.config.stiffness[i]
        return deflection

    def expected_from_readings(self, joints) -> np.ndarray:
        """Return the true target (N, 3) in the tracker frame at ``joints``, without noise."""
        joints = np.atleast_2d(joints)
        points = self.true_arm.position(joints + self.joint_deflection(joints))
        return self.tracker_from_base.apply(points)

    def measure(self, joints, rng=None) -> np.ndarray:
        """Return tracker readings (N, 3) of the target at ``joints``, in the tracker frame."""
        expected = self.expected_from_readings(joints)
        rng = self._rng if rng is None else rng
        return expected + rng.normal(0.0, self.config.tracker_noise, expected.shape)

    def experiment(self) -> tuple:
        """Return (joints (n_poses, n), tracker readings (n_poses, 3)) of one campaign."""
        joints = self.draw_poses()
        return joints, self.measure(joints)


class ArmTracker:
    """A laser tracker on an :class:`ArmTwin`: ``measure(readings)`` gives one point (3,)."""

    def __init__(self, twin: ArmTwin, rng=None):
        self.twin = twin
        self.rng = np.random.default_rng(twin.config.seed + 1) if rng is None else rng

    def measure(self, readings) -> np.ndarray:
        """Return the measured target (3,), in the twin's tracker frame, for one reading."""
        return self.measure_sequence(np.asarray(readings, dtype=float)[None])[0]

    def measure_sequence(self, readings) -> np.ndarray:
        """Return the measured targets (N, 3) for readings (N, n) in turn."""
        return self.twin.measure(readings, self.rng)
