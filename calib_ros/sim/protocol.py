# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Driving the digital twin in time: a pose plan run as move, settle, dwell, next.

:class:`PlanRunner` gives the actuators' positions at any simulated time, so the joint-state
node (and the bag recorder) can sample it at any rate and real-time factor; the twin's own
tracker (:class:`calib_ros.sim.twin.TwinTracker`) measures what the motion leaves.
"""

from dataclasses import dataclass
from pathlib import Path

from calib_ros.errors import ConfigError
from calib_ros.kinematics.roof_bolter import RoofBolterKinematics
from calib_ros.sim.arm_twin import ArmTwin, ArmTwinConfig
from calib_ros.sim.twin import RoofBolterTwin
from calib_ros.sim.twin_config import TwinConfig
import numpy as np
import yaml

PHASES = ('move', 'settle', 'dwell', 'done')


def make_twin(robot, seed=0, config_path=''):
    """
    Return the digital twin of ``robot`` with ``seed``, configured by ``config_path`` (YAML).

    The roof bolter's twin (:class:`RoofBolterTwin`, keys of ``twin_default.yaml``) for an
    Appendix-A robot, within its limits; for a serial arm an :class:`ArmTwin` (keys of
    :class:`ArmTwinConfig`: the iiwa's masses for the iiwa, a rigid arm otherwise).
    """
    if isinstance(robot, RoofBolterKinematics):
        config = TwinConfig.from_yaml(config_path) if config_path else TwinConfig()
        return RoofBolterTwin(TwinConfig.from_mapping({**vars(config), 'seed': seed}), robot)
    overrides = {}
    if config_path:
        try:
            overrides = yaml.safe_load(Path(config_path).read_text(encoding='utf-8')) or {}
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
            raise ConfigError(f'{config_path}: cannot read the twin config: {err}') from err
        if not isinstance(overrides, dict):
            raise ConfigError(f'{config_path}: expected a mapping of arm twin settings')
    return ArmTwin(ArmTwinConfig.for_arm(robot, **{**overrides, 'seed': seed}))


@dataclass(frozen=True)
class MotionConfig:
    """Timing of one visit, seconds, and the hydraulic settling after a move."""

    move_s: float = 2.0
    settle_s: float = 0.5
    dwell_s: float = 1.5
    overshoot: float = 0.002           # rad or m, amplitude of the settling oscillation
    settle_time_constant_s: float = 0.1
    settle_frequency_hz: float = 2.0

    def __post_init__(self):
        for name in ('move_s', 'dwell_s', 'settle_time_constant_s', 'settle_frequency_hz'):
            if not getattr(self, name) > 0:
                raise ConfigError(
                    f'{name}: expected a positive value, got {getattr(self, name)!r}')
        if self.settle_s < 0 or self.overshoot < 0:
            raise ConfigError('settle_s and overshoot must be >= 0')

    @property
    def visit_s(self) -> float:
        """Return the duration of one visit: move, settle and dwell."""
        return self.move_s + self.settle_s + self.dwell_s


class PlanRunner:
    """
    The twin's actuators driven through ``poses``, ``repeats`` passes in random orders.

    Any twin with ``plan_poses``, ``joint_limits``, ``home`` and ``positioning_std`` will do
    (the roof bolter's or a serial arm's). The plan starts at simulated time ``start_s`` from
    ``home`` (default: the twin's).
    """

    def __init__(self, twin, poses=None, repeats=None, motion=None, rng=None,
                 home=None, start_s=0.0):
        self.twin = twin
        rng = np.random.default_rng(twin.config.seed) if rng is None else rng
        poses = twin.plan_poses(rng=rng) if poses is None else np.asarray(poses, dtype=float)
        repeats = twin.config.repeats if repeats is None else repeats
        self.motion = motion or MotionConfig()
        self.order = np.concatenate([rng.permutation(len(poses)) for _ in range(repeats)])
        scatter = rng.normal(0.0, twin.positioning_std, (len(self.order), poses.shape[1]))
        limits = twin.joint_limits
        self.targets = np.clip(poses[self.order] + scatter, limits[:, 0], limits[:, 1])
        self.overshoot = rng.uniform(-1.0, 1.0, self.targets.shape) * self.motion.overshoot
        self.home = twin.home if home is None else np.asarray(home, dtype=float)
        self.start_s = float(start_s)

    @property
    def n_visits(self) -> int:
        """Return the number of visits (poses x passes)."""
        return len(self.targets)

    @property
    def duration_s(self) -> float:
        """Return the simulated duration of the whole plan."""
        return self.n_visits * self.motion.visit_s

    @property
    def end_s(self) -> float:
        """Return the simulated time at which the plan ends."""
        return self.start_s + self.duration_s

    def state_at(self, t: float):
        """Return (actuator positions (6,), phase, visit index) at simulated time ``t`` s."""
        motion = self.motion
        t = t - self.start_s
        if t >= self.duration_s:
            return self.targets[-1].copy(), 'done', self.n_visits - 1
        visit = int(max(t, 0.0) // motion.visit_s)
        local = max(t, 0.0) - visit * motion.visit_s
        start = self.home if visit == 0 else self.targets[visit - 1]
        target = self.targets[visit]
        if local < motion.move_s:
            blend = 0.5 - 0.5 * np.cos(np.pi * local / motion.move_s)
            return start + blend * (target - start), 'move', visit
        since = local - motion.move_s
        decay = np.exp(-since / motion.settle_time_constant_s)
        wobble = self.overshoot[visit] * decay * np.cos(
            2 * np.pi * motion.settle_frequency_hz * since)
        phase = 'settle' if since < motion.settle_s else 'dwell'
        return target + wobble, phase, visit
