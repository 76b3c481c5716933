# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0


"""The twin in time: the plan runner's move, settle and dwell, the tracker's backlash."""

from calib_ros.sim.protocol import MotionConfig, PlanRunner
from calib_ros.sim.twin import RoofBolterTwin, TwinTracker
import numpy as np
from numpy.testing import assert_allclose


def test_plan_runner_moves_settles_and_dwells():
    twin = RoofBolterTwin()
    motion = MotionConfig(move_s=2.0, settle_s=0.5, dwell_s=1.5)
    runner = PlanRunner(twin, twin.plan_poses(3), 2, motion, start_s=10.0)
    assert runner.n_visits == 6 and runner.duration_s == 24.0 and runner.end_s == 34.0
    assert runner.state_at(10.0 + 1.0)[1] == 'move'
    assert runner.state_at(10.0 + 2.2)[1] == 'settle'
    actual, phase, visit = runner.state_at(10.0 + 3.9)
    assert phase == 'dwell' and visit == 0
    assert_allclose(actual, runner.targets[0], atol=2e-5)
    assert runner.state_at(40.0)[1] == 'done'


def test_twin_tracker_backlash_is_a_play_operator():
    twin = RoofBolterTwin()
    quiet = RoofBolterTwin(type(twin.config)(tracker_noise_std=0.0))
    tracker = TwinTracker(quiet)
    pose = np.zeros(6)
    pose[2] = 0.5
    tracker.measure(quiet.read_sensors(pose - 0.01))      # approach from below
    at_rest = tracker.measure(quiet.read_sensors(pose))
    wobble = tracker.measure(quiet.read_sensors(pose - 1e-4))  # inside the clearance
    # A wobble smaller than the clearance leaves the links where they were.
    assert np.linalg.norm(wobble - at_rest) < 1e-3
    back = tracker.measure(quiet.read_sensors(pose - 0.01))   # a real move back
    assert np.linalg.norm(back - at_rest) > 5e-3
