# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Pairing of joint readings and tracker points into calibration samples.

A sample is formed when the joint readings have stayed within ``joint_tolerance`` of the
reading that began the dwell for ``dwell_s`` seconds, and the tracker points of the trailing
``dwell_s`` seconds are at least ``min_points`` and all within ``point_tolerance`` of their
mean: the sample is the mean joint reading and the mean point over that trailing window, with
its stamps and counts. Auto-capture takes one sample per dwell; :meth:`SamplePairer.capture`
takes one now, or says why it cannot. Everything is in message stamps (integer nanoseconds),
so pairing is the same live, from a bag, or faster than real time.
"""

from collections import Counter, deque
from dataclasses import dataclass

from calib_ros.errors import CalibrationError, ConfigError
import numpy as np

NS = 1_000_000_000


class CaptureError(CalibrationError):
    """No sample can be formed now; the message says why."""


@dataclass(frozen=True)
class PairingConfig:
    """Tolerances of the pairing, SI units."""

    dwell_s: float = 1.0
    joint_tolerance: float = 2e-4     # rad or m, from the reading that began the dwell
    point_tolerance: float = 5e-4     # m, from the mean point of the window
    min_points: int = 5
    # A gap in the joint readings longer than this ends the dwell (a dropout or a restart).
    max_gap_s: float = 0.5
    # How late (in stamps) tracker points may arrive after the joint states of their window.
    max_point_lag_s: float = 0.5

    def __post_init__(self):
        checks = {'dwell_s': self.dwell_s > 0, 'joint_tolerance': self.joint_tolerance > 0,
                  'point_tolerance': self.point_tolerance > 0,
                  'min_points': isinstance(self.min_points, int) and self.min_points >= 1,
                  'max_gap_s': self.max_gap_s > 0,
                  'max_point_lag_s': self.max_point_lag_s > 0}
        for name, ok in checks.items():
            if not ok:
                raise ConfigError(f'{name}: expected a positive value, got '
                                  f'{getattr(self, name)!r}')


#: The largest share of a window's tracker points that may be dropped as outliers.
MAX_OUTLIER_FRACTION = 0.2


@dataclass(frozen=True)
class Sample:
    """One paired sample: mean joints (n,) and mean point (3,) over a static window."""

    stamp_start_ns: int
    stamp_end_ns: int
    joints: np.ndarray
    position: np.ndarray
    n_joint_states: int
    n_points: int
    source: str               # 'auto' or 'capture'
    point_spread: float       # m, largest distance of a window point from the mean

    @property
    def stamp_s(self) -> float:
        """Return the middle of the window, seconds."""
        return 0.5 * (self.stamp_start_ns + self.stamp_end_ns) / NS


class SamplePairer:
    """Turn streams of joint readings and tracker points into samples (not thread-safe)."""

    def __init__(self, n_joints: int, config: PairingConfig = None):
        self.n_joints = n_joints
        self.config = config or PairingConfig()
        self.counts = Counter()
        self._joints = deque()     # (stamp_ns, reading) of the current dwell, trailing part
        self._points = deque()     # (stamp_ns, point)
        self._anchor = None        # the reading that began the dwell
        self._dwell_start_ns = None
        self._last_joint_ns = None
        self._captured = False
        # A finished dwell whose tracker points may still be on their way: (start, end, joints).
        self._pending = None
        # The window of the current dwell that is due to be taken once the point stream has
        # passed its end: points lag the joint states, and a window taken before they are in
        # would leave its newest points out.
        self._due = None
        # Points received so far, and that count when the current dwell last failed to form:
        # a window that had too few or unstable points cannot form before a new one comes.
        self._points_received = 0
        self._failed_with = None

    # -- input -----------------------------------------------------------------------------------
    def add_joint_state(self, stamp_ns: int, joints) -> 'Sample | None':
        """Feed one joint reading; return the sample auto-capture formed, if any."""
        joints = np.asarray(joints, dtype=float)
        config = self.config
        sample = None
        if self._last_joint_ns is not None:
            gap = stamp_ns - self._last_joint_ns
            if gap <= 0:
                self.counts['joint_stamp_not_increasing'] += 1
                return None
            if gap > config.max_gap_s * NS:
                self.counts['joint_stream_gap'] += 1
                sample = self._end_dwell()
        if self._anchor is not None and \
                np.max(np.abs(joints - self._anchor)) > config.joint_tolerance:
            sample = self._end_dwell()
        if self._pending is not None and \
                stamp_ns - self._pending[1] > config.max_point_lag_s * NS:
            sample = sample or self._settle_pending(final=True)
        self._last_joint_ns = stamp_ns
        if self._anchor is None:
            self._anchor = joints.copy()
            self._dwell_start_ns = stamp_ns
        self._joints.append((stamp_ns, joints))
        horizon = stamp_ns - int(config.dwell_s * NS)
        while len(self._joints) > 1 and self._joints[1][0] <= horizon:
            self._joints.popleft()
        self._prune_points(horizon)
        if not self._captured and stamp_ns - self._dwell_start_ns >= config.dwell_s * NS:
            if self._due is None and self._failed_with != self._points_received:
                self._due = self._window()
            if self._due is not None:
                overdue = stamp_ns - self._due[1] > config.max_point_lag_s * NS
                sample = sample or self._form_due(final=overdue)
        return sample

    def add_point(self, stamp_ns: int, point) -> 'Sample | None':
        """Feed one tracker point (base frame, m); return a late sample it completed, if any."""
        if self._points and stamp_ns < self._points[-1][0]:
            self.counts['point_stamp_backwards'] += 1
            return None
        self._points.append((stamp_ns, np.asarray(point, dtype=float)))
        self._points_received += 1
        if self._last_joint_ns is not None:
            self._prune_points(self._last_joint_ns - int(self.config.dwell_s * NS))
        if self._pending is not None and stamp_ns >= self._pending[1]:
            # The point stream has passed the end of the finished dwell: all its points are in.
            return self._settle_pending(final=True)
        if self._due is not None and stamp_ns >= self._due[1]:
            return self._form_due(final=True)
        return None

    # -- capture ---------------------------------------------------------------------------------
    def capture(self) -> Sample:
        """Form one sample from the current static window now; CaptureError says why not."""
        if self._anchor is None:
            raise CaptureError('no joint states received yet')
        static = (self._last_joint_ns - self._dwell_start_ns) / NS
        if static < self.config.dwell_s:
            raise CaptureError(f'the arm has been static for {static:.2f} s; dwell_s is '
                               f'{self.config.dwell_s:.2f} s')
        sample = self._form('capture')
        self._captured = True
        return sample

    @property
    def dwelling_s(self) -> float:
        """Return how long the joints have been static, seconds (0 before any reading)."""
        if self._anchor is None:
            return 0.0
        return (self._last_joint_ns - self._dwell_start_ns) / NS

    # -- internals -------------------------------------------------------------------------------
    def _prune_points(self, horizon_ns):
        # Keep a dwell and the allowed lag before the horizon: a pending dwell looks back so far.
        keep_from = horizon_ns - int((self.config.dwell_s + self.config.max_point_lag_s) * NS)
        while self._points and self._points[0][0] < keep_from:
            self._points.popleft()

    def _window(self):
        end = self._last_joint_ns
        start = max(self._dwell_start_ns, end - int(self.config.dwell_s * NS))
        joints = [q for stamp, q in self._joints if start <= stamp <= end]
        return start, end, joints

    def _form(self, source, window=None) -> Sample:
        start, end, joints = window or self._window()
        points = [p for stamp, p in self._points if start <= stamp <= end]
        if len(points) < self.config.min_points:
            raise CaptureError(f'{len(points)} tracker points in the last '
                               f'{self.config.dwell_s:.2f} s; min_points is '
                               f'{self.config.min_points}')
        points = np.array(points)
        # A few stray points (a beam break, a reflection: at most a fifth) are dropped if
        # still min_points agree; a jump of the target leaves more: the window is unstable.
        inliers = np.linalg.norm(points - np.median(points, axis=0), axis=1) <= \
            self.config.point_tolerance
        n_outliers = int(np.count_nonzero(~inliers))
        if n_outliers and inliers.sum() >= self.config.min_points and \
                n_outliers <= MAX_OUTLIER_FRACTION * len(points):
            points = points[inliers]
        else:
            n_outliers = 0
        mean_point = points.mean(axis=0)
        spread = float(np.max(np.linalg.norm(points - mean_point, axis=1)))
        if spread > self.config.point_tolerance:
            raise CaptureError(f'tracker points unstable: spread {spread * 1e3:.2f} mm > '
                               f'point_tolerance {self.config.point_tolerance * 1e3:.2f} mm')
        if n_outliers:
            self.counts['tracker_outliers_dropped'] += n_outliers
        return Sample(start, end, np.mean(joints, axis=0), mean_point, len(joints), len(points),
                      source, spread)

    def _end_dwell(self) -> 'Sample | None':
        """
        Close the current dwell; take it late if it was long enough and not taken yet.

        Points stamped inside the dwell may still be on their way: if they do not suffice now,
        the dwell waits, pending, until the point stream passes its end or ``max_point_lag_s``.
        """
        sample = None
        if self._anchor is not None and not self._captured and \
                self._last_joint_ns - self._dwell_start_ns >= self.config.dwell_s * NS:
            if self._pending is not None:
                # Two dwells within the allowed lag: the older one is decided now.
                sample = self._settle_pending(final=True)
            self._pending = self._window()
            if sample is None:
                sample = self._settle_pending(final=False)
        self._joints.clear()
        self._anchor = None
        self._captured = False
        self._due = None
        self._failed_with = None
        return sample

    def _form_due(self, final) -> 'Sample | None':
        """
        Take the due window once its points are in (or, ``final``, with what came in time).

        A window that does not form leaves the dwell open: a later window of it may, once new
        points have come.
        """
        if not final and (not self._points or self._points[-1][0] < self._due[1]):
            return None   # its newest points are still on their way
        window, self._due = self._due, None
        try:
            sample = self._form('auto', window)
        except CaptureError:
            self._failed_with = self._points_received
            return None
        self._captured = True
        return sample

    def _settle_pending(self, final) -> 'Sample | None':
        """Try the pending dwell; when ``final``, count it missed if it still fails."""
        try:
            sample = self._form('auto', self._pending)
        except CaptureError as err:
            if final:
                reason = 'too_few_points' if 'min_points' in str(err) else 'points_unstable'
                self.counts[f'dwell_missed_{reason}'] += 1
                self._pending = None
            return None
        self._pending = None
        return sample
