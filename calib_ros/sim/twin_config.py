# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The roof-bolter twin's configuration: its true machine, sensors, tracker and protocol.

Every field has a default (the paper's twin); a YAML file or a mapping overrides some
(``calib_ros/data/twin_default.yaml`` lists them all), and :meth:`TwinConfig.validate` says
which value is wrong.
"""

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from calib_ros.errors import ConfigError
from calib_ros.kinematics.roof_bolter import JOINT_NAMES, PARAMETER_NAMES
import numpy as np


#: The non-geometric twin: a periodic extension-sensor error and boom torsion (package data).
NONGEOMETRIC_CONFIG = Path(__file__).resolve().parents[1] / 'data' / 'twin_nongeometric.yaml'


def _joint_vector(values, name):
    array = np.asarray(values, dtype=float)
    if array.shape != (len(JOINT_NAMES),) or not np.all(np.isfinite(array)):
        raise ConfigError(f'{name}: expected {len(JOINT_NAMES)} finite values in the order '
                          f'{", ".join(JOINT_NAMES)}, got {values!r}')
    return array


@dataclass
class TwinConfig:
    """
    Everything that defines a twin machine and its measurement campaign (SI units).

    Load one from YAML with :meth:`from_yaml`; ``docs`` of every field are in
    ``calib_ros/data/twin_default.yaml``.
    """

    seed: int = 0
    # Geometry: 'paper' (Table 1) or 'random' (design + N(0, geometry_std) drawn from the seed).
    geometry: str = 'paper'
    geometry_std: float = 0.03
    true_parameters: tuple = ()
    # Masses and stiffnesses.
    mast_mass: float = 2000.0
    boom_mass: float = 900.0
    lift_stiffness: float = 2.0e7
    pitch_stiffness: float = 5.0e6
    roll_stiffness: float = 5.0e6
    boom_bending_stiffness: float = 2.5e7
    # Joint sensors: reading = scale * actual + offset, quantized to the resolution.
    sensor_offset: tuple = (-0.004, 0.006, -0.008, -0.005, 0.003, -0.003)
    sensor_scale: tuple = (1.0, 1.005, 1.012, 0.996, 1.0, 1.0)
    sensor_resolution: tuple = (1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4)
    # Full clearance of each joint (rad; the prismatic entry is ignored).
    backlash: tuple = (0.0015, 0.0010, 0.0, 0.0015, 0.0015, 0.0010)
    # Non-geometric errors no kinematic model absorbs (0 by default): a periodic error of the
    # extension sensor (amplitude m, period m of stroke), and torsion of the boom about its
    # axis under the mast's weight (rad per N m).
    extension_periodic_error: tuple = (0.0, 0.2)
    boom_torsion_compliance: float = 0.0
    tracker_noise_std: float = 5.0e-5
    # Acquisition protocol (paper, section 5.1).
    n_poses: int = 80
    repeats: int = 6
    n_train: int = 300
    n_test: int = 60
    split: str = 'sample'
    workspace: tuple = (
        (-0.45, 0.45), (-0.45, 0.10), (0.05, 0.90), (-0.25, 0.55), (-0.50, 0.50), (-0.25, 0.25))
    positioning_std: tuple = (0.003, 0.003, 0.003, 0.003, 0.003, 0.003)
    seconds_per_pose: float = 12.0

    def __post_init__(self):
        self.validate()

    def validate(self):
        """Raise :class:`ConfigError` naming the first invalid field."""
        if self.geometry not in ('paper', 'random'):
            raise ConfigError(f"geometry: expected 'paper' or 'random', got {self.geometry!r}")
        amplitude, period = (float(v) for v in self.extension_periodic_error)
        if not period > 0 or amplitude < 0 or self.boom_torsion_compliance < 0:
            raise ConfigError('extension_periodic_error: [amplitude >= 0, period > 0] and '
                              'boom_torsion_compliance >= 0 required')
        if self.split not in ('sample', 'pose'):
            raise ConfigError(f"split: expected 'sample' or 'pose', got {self.split!r}")
        if self.true_parameters and np.shape(self.true_parameters) != (len(PARAMETER_NAMES),):
            raise ConfigError(f'true_parameters: expected {len(PARAMETER_NAMES)} values '
                              f'({", ".join(PARAMETER_NAMES)}), got {self.true_parameters!r}')
        for name in ('sensor_offset', 'sensor_scale', 'sensor_resolution', 'backlash',
                     'positioning_std'):
            _joint_vector(getattr(self, name), name)
        if np.any(np.asarray(self.sensor_resolution) < 0):
            raise ConfigError('sensor_resolution: expected values >= 0 (0: not quantized)')
        for name in ('mast_mass', 'boom_mass', 'lift_stiffness', 'pitch_stiffness',
                     'roll_stiffness', 'boom_bending_stiffness', 'seconds_per_pose'):
            if not getattr(self, name) > 0:
                raise ConfigError(
                    f'{name}: expected a positive number, got {getattr(self, name)!r}')
        if self.tracker_noise_std < 0 or self.geometry_std < 0:
            raise ConfigError('tracker_noise_std and geometry_std must be >= 0')
        workspace = np.asarray(self.workspace, dtype=float)
        if workspace.shape != (len(JOINT_NAMES), 2) or np.any(workspace[:, 0] > workspace[:, 1]):
            raise ConfigError(f'workspace: expected {len(JOINT_NAMES)} [low, high] pairs, '
                              f'got {self.workspace!r}')
        for name in ('n_poses', 'repeats', 'n_train', 'n_test'):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f'{name}: expected a positive integer, got {value!r}')
        total = self.n_poses * self.repeats
        if self.n_train + self.n_test > total:
            raise ConfigError(f'n_train + n_test = {self.n_train + self.n_test} exceeds the '
                              f'{total} samples of {self.n_poses} poses x {self.repeats}')
        if self.split == 'pose' and (self.n_train % self.repeats or self.n_test % self.repeats):
            raise ConfigError(f'split: pose needs n_train and n_test to be multiples of repeats '
                              f'({self.repeats}), got {self.n_train} and {self.n_test}')

    @classmethod
    def from_mapping(cls, mapping) -> 'TwinConfig':
        """Build a config from a dict (the parsed YAML); unknown keys are refused."""
        if not isinstance(mapping, dict):
            raise ConfigError(f'twin config: expected a mapping, got {type(mapping).__name__}')
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(mapping) - known)
        if unknown:
            raise ConfigError(f'twin config: unknown keys {unknown}; known: {sorted(known)}')
        values = {key: tuple(map(tuple, value)) if key == 'workspace' else
                  tuple(value) if isinstance(value, list) else value
                  for key, value in mapping.items()}
        try:
            return cls(**values)
        except (TypeError, ValueError) as err:
            if isinstance(err, ConfigError):
                raise
            raise ConfigError(f'twin config: {err}') from err

    @classmethod
    def from_yaml(cls, path) -> 'TwinConfig':
        """Load a config from a YAML file (safe loader: nothing in it is executed)."""
        import yaml
        try:
            mapping = yaml.safe_load(Path(path).read_text(encoding='utf-8')) or {}
        except (OSError, yaml.YAMLError) as err:
            raise ConfigError(f'{path}: cannot read the twin config: {err}') from err
        try:
            return cls.from_mapping(mapping)
        except ConfigError as err:
            raise ConfigError(f'{path}: {err}') from err
