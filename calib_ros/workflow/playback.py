# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
A recorded file's rows played at their recorded spacing: the nodes' ``csv`` sources.

Driven by the caller's clock (monotonic seconds), so the same player serves the joint-state
node and the tracker bridge, and a test can run it without waiting: :meth:`RowPlayer.resume`
starts, or plays on after a pause from the row it stopped at, which goes at once;
:meth:`RowPlayer.due` returns the rows whose time has come with their offset from the first
row (s), which the node adds to its start stamp.
"""

from calib_ros.errors import DatasetError
import numpy as np


class RowPlayer:
    """Plays ``rows`` at the spacing of ``stamps`` (s), ``speed`` times faster than recorded."""

    def __init__(self, stamps, rows, speed=1.0):
        stamps = np.asarray(stamps, dtype=float)
        if stamps.ndim != 1 or stamps.size == 0 or len(rows) != stamps.size:
            raise DatasetError(f'playback: expected one stamp per row and at least one row, '
                               f'got {stamps.size} stamps and {len(rows)} rows')
        if not speed > 0:
            raise DatasetError(f'playback: speed must be positive, got {speed!r}')
        self.offsets = stamps - stamps[0]
        self.rows = rows
        self.speed = float(speed)
        self.next = 0   # the row to play next
        self._start_s = None

    def resume(self, now_s: float) -> None:
        """Play from the next row on, that row now (after a pause, from where it stopped)."""
        played = self.offsets[min(self.next, self.offsets.size - 1)]
        self._start_s = now_s - played / self.speed

    def due(self, now_s: float) -> list:
        """Return [(offset s, row)] of the rows whose time has come by ``now_s``, in order."""
        if self._start_s is None:
            return []
        elapsed = (now_s - self._start_s) * self.speed
        due = []
        while self.next < self.offsets.size and self.offsets[self.next] <= elapsed:
            due.append((float(self.offsets[self.next]), self.rows[self.next]))
            self.next += 1
        return due
