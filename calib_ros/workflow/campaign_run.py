# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
A campaign commanded to an arm: each pose sent, reached, settled, dwelt on; no ROS here.

The machine's controller (ros2_control's joint trajectory controller, a hydraulic valve
controller) follows what it is sent with its own lag and overshoot, so a pose counts as
reached only once every joint has stayed within ``settle_tolerance`` of it for ``settle_s``;
then the arm dwells ``dwell_s`` (longer than the calibrator's own ``dwell_s``: its sample is
formed inside the dwell), and the next pose is taken. A pose not reached within
``move_timeout_s`` is counted unreached and left. Poses outside the joints' limits less
``limit_margin`` of each range are refused, not clamped: a clamped pose is another pose.

:class:`CampaignRun` is fed every joint reading (``update``) and says what to send: a
:class:`Command` (the target, and the time the move should take at ``velocity_scale`` of the
joints' speeds) or nothing. ``pause``, ``resume`` and ``abort`` are the operator's.
"""

from collections import Counter
from dataclasses import dataclass

from calib_ros.errors import ConfigError
import numpy as np

#: The run's states, as its progress names them.
WAITING, MOVING, DWELLING, PAUSED, DONE, ABORTED = (
    'waiting', 'moving', 'dwelling', 'paused', 'done', 'aborted')


@dataclass(frozen=True)
class RunConfig:
    """How poses are commanded and when one is reached (SI: rad or m, s)."""

    max_velocities: tuple
    velocity_scale: float = 0.3
    limit_margin: float = 0.05
    settle_tolerance: float = 0.002
    settle_s: float = 0.5
    dwell_s: float = 2.0
    move_timeout_s: float = 60.0
    min_move_s: float = 0.5


@dataclass(frozen=True)
class Command:
    """A move to send: the target (rad or m, the robot's joint order) and its duration, s."""

    target: np.ndarray
    duration_s: float
    hold: bool = False   # a stop where the arm is (pause, abort), not a pose of the campaign


def move_duration(current, target, config: RunConfig) -> float:
    """Return the seconds a move takes with every joint at most at its scaled speed."""
    speeds = np.asarray(config.max_velocities, dtype=float) * config.velocity_scale
    seconds = np.abs(np.asarray(target, dtype=float) - np.asarray(current, dtype=float)) / speeds
    return float(max(config.min_move_s, seconds.max()))


class CampaignRun:
    """
    The state of a commanded campaign: which pose, what was sent, what was reached.

    ``limits`` (n, 2) are the joints' limits; ``names`` their names, for the messages.
    ``counts``: ``commanded``, ``reached``, ``dwelt``, ``unreached``, ``refused``.
    """

    def __init__(self, names, limits, config: RunConfig):
        self.names, self.config = tuple(names), config
        limits = np.asarray(limits, dtype=float)
        if np.shape(config.max_velocities) != (len(self.names),) or \
                not np.all(np.asarray(config.max_velocities, dtype=float) > 0):
            raise ConfigError(f'max_velocities: expected {len(self.names)} speeds > 0 '
                              f'(rad/s or m/s, {", ".join(self.names)}), got '
                              f'{list(config.max_velocities)}')
        slack = config.limit_margin * (limits[:, 1] - limits[:, 0])
        self.low, self.high = limits[:, 0] + slack, limits[:, 1] - slack
        self.state, self.target, self.refusals = WAITING, None, []
        self.counts = Counter(commanded=0, reached=0, dwelt=0, unreached=0, refused=0)
        self._since = None        # when the state began, or the arm came within tolerance
        self._within_since = None
        self._resume_state = None
        self._reached = False     # whether the target was reached (counted) already

    def refusal(self, pose) -> str:
        """Return why ``pose`` cannot be commanded, or ''."""
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (len(self.names),) or not np.all(np.isfinite(pose)):
            return f'expected {len(self.names)} finite joint values, got {pose.tolist()}'
        outside = [f'{name} {value:.4g} outside [{low:.4g}, {high:.4g}]'
                   for name, value, low, high in zip(self.names, pose, self.low, self.high)
                   if not low <= value <= high]
        return ('beyond the limits less the margin: ' + ', '.join(outside)) if outside else ''

    def start_pose(self, pose, joints, now_s):
        """Take ``pose`` as the next target; return its Command, or None (refused, counted)."""
        if self.state not in (WAITING,):
            raise RuntimeError(f'a pose was given while {self.state}')
        why = self.refusal(pose)
        if why:
            self.counts['refused'] += 1
            self.refusals.append(why)
            return None
        self.target = np.asarray(pose, dtype=float)
        self.state, self._since, self._within_since = MOVING, now_s, None
        self._reached = False
        self.counts['commanded'] += 1
        return Command(self.target.copy(), move_duration(joints, self.target, self.config))

    def update(self, joints, now_s) -> str:
        """
        Take a joint reading; return the event it makes: '', 'reached', 'dwelt', 'unreached'.

        Reached: every joint within ``settle_tolerance`` of the target for ``settle_s``.
        Dwelt: still within it ``dwell_s`` later (a joint that leaves the tolerance while
        dwelling starts the settling again: the calibrator's sample needs the arm still).
        """
        if self.state not in (MOVING, DWELLING):
            return ''
        within = bool(np.all(np.abs(np.asarray(joints, dtype=float) - self.target)
                             <= self.config.settle_tolerance))
        if not within:
            self._within_since = None
            if self.state == DWELLING:
                self.state, self._since = MOVING, now_s
            elif now_s - self._since > self.config.move_timeout_s:
                self.counts['unreached'] += 1
                self.state = WAITING
                return 'unreached'
            return ''
        if self._within_since is None:
            self._within_since = now_s
        if self.state == MOVING and now_s - self._within_since >= self.config.settle_s:
            # A pose is reached once, however often it is settled on again (after a pause, or
            # a joint that slipped out of the tolerance while dwelling).
            self.counts['reached'] += not self._reached
            self._reached = True
            self.state, self._since = DWELLING, now_s
            return 'reached'
        if self.state == DWELLING and now_s - self._since >= self.config.dwell_s:
            self.counts['dwelt'] += 1
            self.state = WAITING
            return 'dwelt'
        return ''

    def pause(self, joints, now_s):
        """Stop where the arm is; return the hold Command (None if nothing moves)."""
        if self.state not in (MOVING, DWELLING, WAITING):
            return None
        self._resume_state, self.state = self.state, PAUSED
        return Command(np.asarray(joints, dtype=float), self.config.min_move_s, hold=True)

    def resume(self, joints, now_s):
        """Go on from a pause: the target again, settled and dwelt on afresh."""
        if self.state != PAUSED:
            return None
        if self._resume_state == WAITING or self.target is None:
            self.state = WAITING
            return None
        self.state, self._since, self._within_since = MOVING, now_s, None
        return Command(self.target.copy(), move_duration(joints, self.target, self.config))

    def abort(self, joints, now_s):
        """End the campaign where the arm is; return the hold Command."""
        if self.state in (DONE, ABORTED):
            return None
        self.state = ABORTED
        return Command(np.asarray(joints, dtype=float), self.config.min_move_s, hold=True)

    def finish(self):
        """End the campaign: the plan is over, or the calibrator has enough."""
        if self.state not in (ABORTED,):
            self.state = DONE

    def distance(self, joints) -> dict:
        """Return each joint's distance to the target (target - joints), or {} without one."""
        if self.target is None:
            return {}
        return dict(zip(self.names, (self.target - np.asarray(joints, dtype=float)).tolist()))
