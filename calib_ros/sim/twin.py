# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Digital twin of a roof bolter: a "true" machine, its sensors, a laser tracker, the protocol.

The twin is what the demos and tests calibrate instead of a machine underground. Its mast end
differs from the design model by

* geometry: true parameters ``a..h`` (default: the paper's identified Table 1 values);
* gravity: the 2000 kg mast and the boom load the lift cylinder, the mast pitch and roll
  cylinders (torsional compliance ``delta = torque / stiffness``) and bend the telescopic boom
  as a cantilever (tip droop and tip rotation growing with the extended length);
* approach-direction backlash of every revolute joint: the link lags the actuator by half the
  clearance in the direction the joint last moved;
* joint-sensor offset and scale errors, and their resolution (1e-4 rad, 0.1 mm);
* laser-tracker noise (isotropic Gaussian, 0.05 mm per axis by default).

Backlash, sensor quantization and tracker noise cannot be predicted from the joint readings:
they set the *irreducible floor* that :func:`error_floor` reports, so every calibration result
can be read against the physical limit.
"""

import dataclasses
from dataclasses import dataclass, field

from calib_ros.errors import ConfigError
from calib_ros.kinematics.poe import cross
from calib_ros.kinematics.roof_bolter import JOINT_NAMES, JOINT_TYPES, RoofBolterKinematics
from calib_ros.kinematics.transforms import cumulative_transforms, rot_x, rot_z
from calib_ros.sim.twin_config import TwinConfig
from calib_ros.workflow.dataset import Dataset
import numpy as np


def latin_hypercube(rng, n, d) -> np.ndarray:
    """
    Return ``n`` points of a scrambled Latin hypercube in [0, 1)^d, drawn from ``rng``.

    What SciPy's ``LatinHypercube(d).random(n)`` draws from the generator it uses, in the same
    order: each axis cut into ``n`` strata, a point at a uniform place in each, the strata
    shuffled axis by axis. Written out because importing scipy.stats for it would be most of
    the start-up of the nodes that plan a twin's poses.
    """
    offsets = rng.uniform(size=(n, d))
    strata = np.tile(np.arange(1, n + 1), (d, 1))
    for axis in strata:
        rng.shuffle(axis)
    return (strata.T - offsets) / n


#: The paper's identified parameters a..h (Table 1), with the design tool offset x6, y6, z6.
PAPER_TABLE1_PARAMETERS = np.array(
    [0.282, 0.131, 2.122, 0.031, 0.235, -0.175, 0.692, -0.222, -1.385, -0.131, 0.435])
GRAVITY = np.array([0.0, 0.0, -9.81])


_REVOLUTE = np.array([kind == 'revolute' for kind in JOINT_TYPES])


@dataclass
class Acquisition:
    """What a measurement campaign on the twin produced, one row per sample."""

    stamps: np.ndarray       # (N,) s
    readings: np.ndarray     # (N, 6) joint sensor readings, rad and m
    measured: np.ndarray     # (N, 3) tracker points in the base frame, m
    expected: np.ndarray     # (N, 3) what the readings determine: no backlash, no noise
    pose_index: np.ndarray   # (N,) which of the planned poses
    repetition: np.ndarray   # (N,) which pass of the protocol

    def subset(self, rows) -> 'Acquisition':
        """Return rows ``rows`` of every field."""
        return Acquisition(**{f.name: getattr(self, f.name)[rows]
                              for f in dataclasses.fields(self)})

    def to_dataset(self) -> Dataset:
        """Return the rows as a :class:`Dataset` (what a real campaign would record)."""
        return Dataset(self.stamps, self.readings, self.measured)


@dataclass
class Experiment:
    """The paper's protocol run on the twin, split into training and test samples."""

    train: Acquisition
    test: Acquisition
    split: str
    all_samples: Acquisition = field(repr=False, default=None)


class RoofBolterTwin:
    """
    A "true" roof bolter, its joint sensors and a laser tracker.

    ``kinematics`` is the machine's description (:class:`RoofBolterKinematics`: joint names,
    limits and design values; the built-in one by default): the twin moves within its limits,
    and ``config.workspace`` must lie within them.
    """

    def __init__(self, config: TwinConfig = None, kinematics: RoofBolterKinematics = None):
        self.config = config if config is not None else TwinConfig()
        self.kinematics = kinematics if kinematics is not None else RoofBolterKinematics()
        limits = self.kinematics.joint_limits
        workspace = np.asarray(self.config.workspace, dtype=float)
        if np.any((workspace[:, 0] < limits[:, 0]) | (workspace[:, 1] > limits[:, 1])):
            raise ConfigError(f'workspace: every range must lie within the joint limits of '
                              f'{self.kinematics.name}, {limits.tolist()}; got '
                              f'{workspace.tolist()}')
        rng = np.random.default_rng(self.config.seed)
        if self.config.true_parameters:
            true = np.asarray(self.config.true_parameters, dtype=float)
        elif self.config.geometry == 'paper':
            true = PAPER_TABLE1_PARAMETERS.copy()
        else:
            true = self.kinematics.design_parameters.copy()
            true[:8] += rng.normal(0.0, self.config.geometry_std, 8)
        self.true_parameters = true
        self._offset = np.asarray(self.config.sensor_offset, dtype=float)
        self._scale = np.asarray(self.config.sensor_scale, dtype=float)
        self._resolution = np.asarray(self.config.sensor_resolution, dtype=float)
        self._half_backlash = 0.5 * np.asarray(self.config.backlash, dtype=float) * _REVOLUTE

    @property
    def joint_limits(self) -> np.ndarray:
        """Return the machine's joint limits (6, 2), rad and m."""
        return self.kinematics.joint_limits

    @property
    def home(self) -> np.ndarray:
        """Return where a plan starts: the middle of the workspace."""
        return np.asarray(self.config.workspace, dtype=float).mean(axis=1)

    @property
    def positioning_std(self) -> np.ndarray:
        """Return the hydraulic repeatability per joint (rad, m) of a commanded pose."""
        return np.asarray(self.config.positioning_std, dtype=float)

    def tracker(self, rng=None):
        """Return a laser tracker on this twin (:class:`TwinTracker`)."""
        return TwinTracker(self, rng)

    # -- sensors -------------------------------------------------------------------------------
    def _periodic(self, extension):
        amplitude, period = self.config.extension_periodic_error
        return amplitude * np.sin(2.0 * np.pi * extension / period)

    def read_sensors(self, actual) -> np.ndarray:
        """Joint sensor readings for the actuators' actual positions (quantized)."""
        actual = np.asarray(actual, dtype=float)
        reading = self._scale * actual + self._offset
        reading[..., 2] += self._periodic(actual[..., 2])
        quantized = np.round(reading / np.where(self._resolution > 0, self._resolution, 1.0))
        return np.where(self._resolution > 0, quantized * self._resolution, reading)

    def actual_from_readings(self, readings) -> np.ndarray:
        """Invert :meth:`read_sensors` (the periodic error by fixed-point iteration)."""
        readings = np.asarray(readings, dtype=float)
        actual = (readings - self._offset) / self._scale
        if self.config.extension_periodic_error[0]:
            linear = actual[..., 2].copy()
            for _ in range(50):   # a contraction: 2 pi amplitude / period << scale
                actual[..., 2] = linear - self._periodic(actual[..., 2]) / self._scale[2]
        return actual

    # -- mechanics -----------------------------------------------------------------------------
    def mast_end(self, actual, approach=None) -> np.ndarray:
        """
        Return the true mast-end position (N, 3) for actuator positions ``actual`` (N, 6).

        ``approach`` (N, 6) in [-1, +1] is where each link sits in its clearance, as a
        fraction of half of it: +1 after a move in the positive direction, 0 (the default)
        in the middle.
        """
        return self.mast_end_transform(actual, approach)[:, :3, 3]

    def mast_end_transform(self, actual, approach=None) -> np.ndarray:
        """Return the true base-to-mast-end transforms (N, 4, 4), gravity and backlash in."""
        q = np.array(actual, dtype=float, ndmin=2)
        if approach is not None:
            q = q + np.asarray(approach) * self._half_backlash
        links = self.kinematics.link_transforms(q, self.true_parameters)
        torque, bending = self._gravity_loads(links)
        loaded = q.copy()
        loaded[:, 1] += torque[:, 0] / self.config.lift_stiffness
        loaded[:, 3] += torque[:, 1] / self.config.pitch_stiffness
        loaded[:, 5] += torque[:, 2] / self.config.roll_stiffness
        links = self.kinematics.link_transforms(loaded, self.true_parameters)
        droop, tilt = bending
        boom = links[2]
        boom[:, :3, :3] = rot_z(tilt) @ boom[:, :3, :3]
        boom[:, 1, 3] += droop
        if self.config.boom_torsion_compliance:
            twist = self.config.boom_torsion_compliance * self._boom_torque(links)
            boom[:, :3, :3] = boom[:, :3, :3] @ rot_x(twist)
        return cumulative_transforms(links)[-1]

    def _boom_torque(self, links):
        """Return the mast weight's torque (N m) about the boom's own axis at its tip."""
        frames = cumulative_transforms(links)
        origin = frames[:, :, :3, 3]
        mast_com = 0.5 * (origin[4] + origin[6])
        moment = cross(mast_com - origin[2], self.config.mast_mass * GRAVITY)
        return np.einsum('ni,ni->n', frames[2][:, :3, 0], moment)

    def _gravity_loads(self, links):
        """Compute gravity torques about the lift, mast-pitch and mast-roll axes; boom bending."""
        frames = cumulative_transforms(links)
        origin = frames[:, :, :3, 3]
        lift_origin, boom_tip = origin[1], origin[2]
        mast_pivot, roll_origin, tip = origin[3], origin[5], origin[6]
        mast_com = 0.5 * (origin[4] + tip)
        boom_com = 0.5 * (lift_origin + boom_tip)
        mast_weight = self.config.mast_mass * GRAVITY
        boom_weight = self.config.boom_mass * GRAVITY

        def torque_about(axis_frame, point, loads):
            axis = frames[axis_frame][:, :3, 2]
            moment = sum(cross(com - point, weight) for com, weight in loads)
            return np.einsum('ni,ni->n', axis, moment)

        torques = np.stack([
            torque_about(1, lift_origin, [(mast_com, mast_weight), (boom_com, boom_weight)]),
            torque_about(3, mast_pivot, [(mast_com, mast_weight)]),
            torque_about(5, roll_origin, [(mast_com, mast_weight)]),
        ], axis=1)
        # Cantilever boom in its own frame {2}: the weight component along y2 bends it about z2.
        boom_y = frames[1][:, :3, 1]
        length = np.linalg.norm(boom_tip - lift_origin, axis=1)
        tip_force = boom_y @ mast_weight
        distributed = (boom_y @ boom_weight) / length
        stiffness = self.config.boom_bending_stiffness
        droop = tip_force * length**3 / (3 * stiffness) + distributed * length**4 / (8 * stiffness)
        tilt = tip_force * length**2 / (2 * stiffness) + distributed * length**3 / (6 * stiffness)
        return torques, (droop, tilt)

    def measure(self, actual, approach, rng) -> np.ndarray:
        """Measure the mast-end target: truth plus tracker noise."""
        truth = self.mast_end(actual, approach)
        return truth + rng.normal(0.0, self.config.tracker_noise_std, truth.shape)

    def expected_from_readings(self, readings) -> np.ndarray:
        """Return what the readings determine: the mast end without backlash and noise."""
        return self.mast_end(self.actual_from_readings(readings))

    # -- protocol ------------------------------------------------------------------------------
    def plan_poses(self, n_poses=None, rng=None) -> np.ndarray:
        """Spread poses evenly over the workspace box (Latin hypercube); actuator values."""
        n_poses = self.config.n_poses if n_poses is None else n_poses
        rng = np.random.default_rng(self.config.seed) if rng is None else rng
        box = np.asarray(self.config.workspace, dtype=float)
        # From a child of rng, as SciPy's LatinHypercube draws from a generator it is given:
        # rng's own draws after the plan do not depend on its size.
        unit = latin_hypercube(rng.spawn(1)[0], n_poses, len(JOINT_NAMES))
        return box[:, 0] + unit * (box[:, 1] - box[:, 0])

    def acquire(self, poses=None, repeats=None, rng=None) -> Acquisition:
        """
        Visit ``poses`` ``repeats`` times, each pass in a new random order.

        The hydraulic arm reaches each pose only to its positioning repeatability, and the
        approach direction of every joint follows from the previous pose of the pass.
        """
        rng = np.random.default_rng(self.config.seed) if rng is None else rng
        poses = self.plan_poses(rng=rng) if poses is None else np.asarray(poses, dtype=float)
        repeats = self.config.repeats if repeats is None else repeats
        order = np.concatenate([rng.permutation(len(poses)) for _ in range(repeats)])
        repetition = np.repeat(np.arange(repeats), len(poses))
        scatter = rng.normal(0.0, self.config.positioning_std, (len(order), len(JOINT_NAMES)))
        actual = np.clip(poses[order] + scatter, self.joint_limits[:, 0], self.joint_limits[:, 1])
        previous = np.vstack([self.home, actual[:-1]])
        approach = np.sign(actual - previous)
        readings = self.read_sensors(actual)
        measured = self.measure(actual, approach, rng)
        stamps = self.config.seconds_per_pose * (1.0 + np.arange(len(order)))
        return Acquisition(stamps, readings, measured, self.expected_from_readings(readings),
                           order, repetition)

    def experiment(self, split=None, rng=None) -> Experiment:
        """
        Run the paper's protocol: 80 poses x 6, of which 300 train and 60 test samples.

        ``split='sample'`` draws the samples at random (test poses were seen in training from
        other passes, as in the paper); ``split='pose'`` holds out whole poses.
        """
        config = self.config
        split = config.split if split is None else split
        rng = np.random.default_rng(config.seed) if rng is None else rng
        samples = self.acquire(rng=rng)
        if split == 'sample':
            rows = rng.permutation(len(samples.stamps))
            train_rows = np.sort(rows[:config.n_train])
            test_rows = np.sort(rows[config.n_train:config.n_train + config.n_test])
        elif split == 'pose':
            poses = rng.permutation(config.n_poses)
            n_train_poses = config.n_train // config.repeats
            n_test_poses = config.n_test // config.repeats
            train_rows = np.flatnonzero(np.isin(samples.pose_index, poses[:n_train_poses]))
            test_rows = np.flatnonzero(np.isin(
                samples.pose_index, poses[n_train_poses:n_train_poses + n_test_poses]))
        else:
            raise ConfigError(f"split: expected 'sample' or 'pose', got {split!r}")
        return Experiment(samples.subset(train_rows), samples.subset(test_rows), split, samples)


def error_floor(acquisition: Acquisition) -> np.ndarray:
    """
    Return the per-sample errors (N, 3) that no model of the joint readings can remove.

    They are the measured points minus what the readings determine (backlash and tracker
    noise); their RMSE per axis is the floor to read any calibration result against.
    """
    return acquisition.measured - acquisition.expected


class TwinTracker:
    """
    A laser tracker on the twin: truth for the readings it hears, backlash and noise.

    Backlash is the play operator: a link moves only when its actuator pushes it across the
    clearance, so a settling wobble inside the clearance leaves the link where it is.
    """

    def __init__(self, twin: RoofBolterTwin, rng=None):
        self.twin = twin
        self.rng = np.random.default_rng(twin.config.seed + 1) if rng is None else rng
        self._half = 0.5 * np.asarray(twin.config.backlash, dtype=float)
        self._link = None

    def measure_sequence(self, readings) -> np.ndarray:
        """
        Return the points (N, 3) that :meth:`measure` would give for readings (N, 6) in turn.

        The clearances follow the sequence as in N calls; the mechanics and the noise run on
        all N at once (a benchmark's whole stream in one pass).
        """
        actual = self.twin.actual_from_readings(np.asarray(readings, dtype=float))
        approach = np.zeros_like(actual)
        for row, position in enumerate(actual):
            if self._link is None:
                self._link = position.copy()
            self._link = np.clip(self._link, position - self._half, position + self._half)
            approach[row] = np.divide(self._link - position, self._half,
                                      out=np.zeros_like(position), where=self._half > 0)
        return self.twin.measure(actual, approach, self.rng)

    def measure(self, readings) -> np.ndarray:
        """Return the measured mast-end point (3,), base frame, for one set of readings."""
        actual = self.twin.actual_from_readings(np.asarray(readings, dtype=float))
        if self._link is None:
            self._link = actual.copy()
        self._link = np.clip(self._link, actual - self._half, actual + self._half)
        # The twin takes the link's lag as a fraction of half the clearance.
        approach = np.divide(self._link - actual, self._half, out=np.zeros_like(actual),
                             where=self._half > 0)
        return self.twin.measure(actual[None], approach[None], self.rng)[0]
