# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The csv sources' player: rows at their recorded spacing, faster if asked, on after a pause."""

from calib_ros.errors import DatasetError
from calib_ros.workflow.playback import RowPlayer
import numpy as np
import pytest


def test_rows_go_at_their_recorded_spacing_times_the_speed():
    # Recorded stamps of a real log: not from zero, uneven, one repeated.
    stamps = np.array([1000.0, 1000.1, 1000.1, 1000.35, 1001.0])
    player = RowPlayer(stamps, ['a', 'b', 'c', 'd', 'e'], speed=2.0)
    assert player.due(5.0) == []   # not started
    player.resume(10.0)
    assert player.due(10.0) == [(0.0, 'a')]
    assert player.due(10.04) == []
    assert [row for _, row in player.due(10.051)] == ['b', 'c']
    assert player.due(10.1749) == []
    assert [(round(offset, 6), row) for offset, row in player.due(10.2)] == [(0.35, 'd')]
    assert [row for _, row in player.due(20.0)] == ['e']
    assert player.due(30.0) == []


def test_after_a_pause_it_plays_on_from_the_row_it_stopped_at_which_goes_at_once():
    player = RowPlayer([0.0, 1.0, 2.0, 3.0], [0, 1, 2, 3])
    player.resume(100.0)
    assert [row for _, row in player.due(101.5)] == [0, 1]
    # Paused for a minute: nothing is skipped, and row 2 goes as it plays on.
    player.resume(161.5)
    assert [row for _, row in player.due(161.5)] == [2]
    assert player.due(162.4) == []
    assert [offset for offset, _ in player.due(162.5)] == [3.0]


@pytest.mark.parametrize('stamps, rows, speed', [
    ([], [], 1.0), ([0.0, 1.0], [1], 1.0), ([[0.0, 1.0]], [1, 2], 1.0), ([0.0], [1], 0.0)])
def test_what_cannot_be_played_is_refused(stamps, rows, speed):
    with pytest.raises(DatasetError, match='playback'):
        RowPlayer(stamps, rows, speed)
