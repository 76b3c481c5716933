# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Pairing joint readings and tracker points into samples, on the twin and on crafted streams."""

from calib_ros.sim.protocol import PlanRunner
from calib_ros.sim.twin import RoofBolterTwin, TwinTracker
from calib_ros.sim.twin_config import TwinConfig
from calib_ros.workflow.pairing import CaptureError, NS, PairingConfig, SamplePairer
import numpy as np
from numpy.testing import assert_allclose
import pytest


def _run_plan(twin, runner, rate_hz=10.0, config=None, point_lag=0):
    """Feed the plan to a pairer at ``rate_hz``; points arrive ``point_lag`` readings late."""
    tracker = TwinTracker(twin)
    pairer = SamplePairer(6, config)
    samples, pending = [], []
    steps = int((runner.duration_s + 1.0) * rate_hz)
    for step in range(steps):
        t = step / rate_hz
        actual, _, _ = runner.state_at(t)
        readings = twin.read_sensors(actual)
        stamp = int(round(t * NS))
        pending.append((stamp, tracker.measure(readings)))
        if len(pending) > point_lag:
            late = pairer.add_point(*pending.pop(0))
            if late is not None:
                samples.append(late)
        sample = pairer.add_joint_state(stamp, readings)
        if sample is not None:
            samples.append(sample)
    return pairer, samples


@pytest.fixture(scope='module')
def twin():
    return RoofBolterTwin(TwinConfig(n_poses=12, repeats=2, n_train=12, n_test=6))


def test_one_sample_per_dwell_at_the_right_place(twin):
    runner = PlanRunner(twin, twin.plan_poses(12), 2)
    pairer, samples = _run_plan(twin, runner)
    assert len(samples) == runner.n_visits == 24
    assert not pairer.counts
    for sample, target in zip(samples, runner.targets):
        assert_allclose(sample.joints, twin.read_sensors(target), atol=2e-4)
        truth = twin.mast_end(target[None])[0]
        assert np.linalg.norm(sample.position - truth) < 5e-3   # backlash and noise only
        assert sample.n_points >= 5 and sample.source == 'auto'
        assert sample.stamp_end_ns - sample.stamp_start_ns == pytest.approx(NS, abs=1)


def test_late_points_still_pair_at_the_end_of_the_dwell(twin):
    runner = PlanRunner(twin, twin.plan_poses(12), 1)
    config = PairingConfig(dwell_s=1.0, min_points=11)
    _, samples = _run_plan(twin, runner, config=config, point_lag=1)
    # While the arm dwells, the last point of the window is always still in flight (10 of 11):
    # the window is taken once it has arrived, whole, while the arm still dwells. So is the
    # last dwell of the stream, which never ends (an arm that holds its last pose).
    assert len(samples) == runner.n_visits
    assert all(sample.n_points == 11 for sample in samples)


def test_points_half_a_second_late_still_pair(twin):
    runner = PlanRunner(twin, twin.plan_poses(12), 1)
    config = PairingConfig(dwell_s=1.0, min_points=11, max_point_lag_s=0.5)
    pairer, samples = _run_plan(twin, runner, config=config, point_lag=4)
    # Each dwell's window waits for its last four points; they complete it when they arrive,
    # the last dwell's too.
    assert len(samples) == runner.n_visits
    assert all(sample.n_points == 11 for sample in samples) and not pairer.counts


def test_points_later_than_the_allowed_lag_miss_the_dwell(twin):
    runner = PlanRunner(twin, twin.plan_poses(12), 1)
    config = PairingConfig(dwell_s=1.0, min_points=11, max_point_lag_s=0.2)
    pairer, samples = _run_plan(twin, runner, config=config, point_lag=4)
    assert samples == [] and pairer.counts['dwell_missed_too_few_points'] == 11


def _static_stream(pairer, seconds, rate_hz=20.0, start_s=0.0, joints=None, point=None,
                   spike_at=None):
    joints = np.zeros(6) if joints is None else joints
    point = np.array([3.0, 0.0, 1.5]) if point is None else point
    taken = []
    for step in range(int(seconds * rate_hz)):
        stamp = int(round((start_s + step / rate_hz) * NS))
        offset = np.array([0.01, 0, 0]) if spike_at is not None and step == spike_at else 0.0
        pairer.add_point(stamp, point + offset)
        sample = pairer.add_joint_state(stamp, joints)
        if sample is not None:
            taken.append(sample)
    return taken


def test_an_outlier_spike_is_dropped_and_counted_and_the_dwell_kept():
    pairer = SamplePairer(6, PairingConfig(dwell_s=1.0))
    taken = _static_stream(pairer, 3.0, spike_at=5)
    assert len(taken) == 1
    # The first full second is taken, without the 10 mm spike at 0.25 s.
    assert taken[0].stamp_start_ns == 0
    assert taken[0].n_points == 20 and taken[0].point_spread < 5e-4
    assert np.allclose(taken[0].position, [3.0, 0.0, 1.5])
    assert pairer.counts['tracker_outliers_dropped'] == 1


def test_a_target_jump_mid_dwell_leaves_no_majority_and_the_dwell_is_missed():
    pairer = SamplePairer(6, PairingConfig(dwell_s=1.0, max_point_lag_s=0.1))
    joints = np.zeros(6)
    for step in range(22):
        stamp = int(step / 20 * NS)
        pairer.add_point(stamp, np.array([3.0, 0.0, 1.5 + (0.005 if step >= 11 else 0.0)]))
        assert pairer.add_joint_state(stamp, joints) is None
    # The arm moves on: the dwell is decided, and missed.
    for step in range(22, 30):
        stamp = int(step / 20 * NS)
        pairer.add_point(stamp, np.array([3.0, 0.0, 1.6]))
        pairer.add_joint_state(stamp, joints + 0.01 * step)
    assert pairer.counts['dwell_missed_points_unstable'] == 1
    assert pairer.counts['tracker_outliers_dropped'] == 0


def test_capture_says_why_it_cannot():
    pairer = SamplePairer(6, PairingConfig(dwell_s=1.0, min_points=5, max_gap_s=2.0))
    with pytest.raises(CaptureError, match='no joint states received yet'):
        pairer.capture()
    pairer.add_joint_state(0, np.zeros(6))
    pairer.add_joint_state(int(0.4 * NS), np.zeros(6))
    with pytest.raises(CaptureError, match='static for 0.40 s; dwell_s is 1.00 s'):
        pairer.capture()
    pairer.add_joint_state(int(1.2 * NS), np.zeros(6))
    with pytest.raises(CaptureError, match='0 tracker points in the last 1.00 s'):
        pairer.capture()


def test_capture_takes_a_sample_from_the_static_window():
    pairer = SamplePairer(6, PairingConfig(dwell_s=1.0))
    auto = _static_stream(pairer, 2.0)
    sample = pairer.capture()
    assert len(auto) == 1 and sample.source == 'capture'
    assert_allclose(sample.position, [3.0, 0.0, 1.5])


def test_motion_ends_the_dwell_and_bad_stamps_are_counted():
    pairer = SamplePairer(6, PairingConfig(dwell_s=1.0, max_gap_s=0.5))
    _static_stream(pairer, 0.5)
    assert pairer.dwelling_s == pytest.approx(0.45)
    pairer.add_joint_state(int(0.5 * NS), np.full(6, 0.01))   # moved
    assert pairer.dwelling_s == 0.0
    pairer.add_joint_state(int(0.5 * NS), np.full(6, 0.01))   # same stamp again
    pairer.add_joint_state(int(2.0 * NS), np.full(6, 0.01))   # a 1.5 s gap
    pairer.add_point(int(0.1 * NS), np.zeros(3))              # behind the last point
    assert pairer.counts == {'joint_stamp_not_increasing': 1, 'joint_stream_gap': 1,
                             'point_stamp_backwards': 1}


def test_a_dwell_without_points_is_counted_missed():
    pairer = SamplePairer(6, PairingConfig(dwell_s=0.5))
    for step in range(20):
        pairer.add_joint_state(int(step * 0.1 * NS), np.zeros(6))
    pairer.add_joint_state(int(2.1 * NS), np.ones(6))
    assert pairer.counts == {}       # pending: its points may still come
    pairer.add_joint_state(int(2.7 * NS), np.ones(6))
    assert pairer.counts['dwell_missed_too_few_points'] == 1


def test_invalid_config_is_refused():
    from calib_ros.errors import ConfigError
    with pytest.raises(ConfigError, match='dwell_s: expected a positive value'):
        PairingConfig(dwell_s=0.0)
