# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The commanded campaign's core (no ROS): reached, dwelt and the operator's pause."""

from calib_ros.workflow.campaign_run import CampaignRun, RunConfig
import numpy as np

NAMES = ('a', 'b')
LIMITS = [(-1.0, 1.0), (-1.0, 1.0)]
CONFIG = RunConfig(max_velocities=(1.0, 1.0), velocity_scale=1.0, settle_s=0.2, dwell_s=0.5)


def _hold(run, joints, start_s, seconds):
    """Feed readings at ``joints`` every 10 ms from ``start_s``; return the events."""
    times = start_s + np.arange(0.0, seconds, 0.01)
    return [event for t in times if (event := run.update(joints, t))]


def test_a_pose_is_reached_once_though_a_pause_mid_dwell_settles_on_it_again():
    run = CampaignRun(NAMES, LIMITS, CONFIG)
    target = np.array([0.3, -0.2])
    assert run.start_pose(target, np.zeros(2), 0.0) is not None
    assert _hold(run, target, 1.0, 0.3) == ['reached']
    assert run.pause(target, 1.3).hold
    assert run.resume(target, 2.0) is not None
    # Settled on again, dwelt on afresh: one pose commanded, reached and dwelt once each.
    assert _hold(run, target, 2.0, 1.0) == ['reached', 'dwelt']
    assert (run.counts['commanded'], run.counts['reached'], run.counts['dwelt']) == (1, 1, 1)
    # A joint that slips out of the tolerance mid-dwell settles it again, not the count.
    assert run.start_pose(-target, target, 3.0) is not None
    _hold(run, -target, 3.0, 0.3)
    _hold(run, -target + 0.01, 3.3, 0.05)
    _hold(run, -target, 3.35, 1.0)
    assert (run.counts['commanded'], run.counts['reached'], run.counts['dwelt']) == (2, 2, 2)
