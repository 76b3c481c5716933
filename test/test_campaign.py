# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0


"""The campaign's recalibration: poses grouped and held out, the report, its warnings."""

import re

from calib_ros.errors import CalibrationError
from calib_ros.sim.twin import RoofBolterTwin
from calib_ros.workflow.dataset import Dataset
from calib_ros.workflow.recalibration import group_poses, recalibrate, split_by_pose
from hypothesis import given, settings, strategies as st
import numpy as np
from numpy.testing import assert_array_equal
import pytest


def test_group_and_split_by_pose():
    rng = np.random.default_rng(0)
    poses = rng.uniform(-0.5, 0.5, (10, 6))
    joints = np.repeat(poses, 3, axis=0) + rng.normal(0, 0.003, (30, 6))
    labels = group_poses(joints, tolerance=0.02)
    assert_array_equal(labels, np.repeat(np.arange(10), 3))
    train, test = split_by_pose(labels, 0.2, seed=1)
    assert len(set(labels[train]) & set(labels[test])) == 0
    assert len(set(labels[test])) == 2 and len(train) + len(test) == 30
    with pytest.raises(CalibrationError, match='at least 2 distinct poses'):
        split_by_pose(np.zeros(5, dtype=int), 0.2, seed=0)


def first_fit_poses(joints, tolerance):
    """
    Return the pose labels by their definition, one reading after the other.

    A reading joins the first pose within ``tolerance`` of the reading that opened it, else
    opens the next pose.
    """
    labels, opened = [], []
    for reading in joints:
        close = [pose for pose, first in enumerate(opened)
                 if np.max(np.abs(first - reading)) <= tolerance]
        labels.append(close[0] if close else len(opened))
        if not close:
            opened.append(reading)
    return np.array(labels, dtype=int)


# Readings a few tolerances apart, on a grid of the tolerance's fractions and at exact
# multiples of it: the boundary cases of a pose's reach, and repeated visits of a pose.
grid_readings = st.integers(1, 6).flatmap(lambda joints: st.lists(
    st.lists(st.sampled_from([0.0, 0.005, 0.01, 0.0199999, 0.02, 0.0200001, 0.03, 0.04, 1.0]),
             min_size=joints, max_size=joints), max_size=40).map(
        lambda rows: np.array(rows, dtype=float).reshape(len(rows), joints)))


@settings(max_examples=150, deadline=None)
@given(grid_readings, st.sampled_from([0.0, 0.01, 0.02, 0.5]),
       st.sampled_from([None, 0, 7]))
def test_poses_are_grouped_as_their_first_fit_definition_says(joints, tolerance, nan_row):
    if nan_row is not None and nan_row < len(joints):
        joints[nan_row, 0] = np.nan   # a reading that is within no tolerance of any
    assert_array_equal(group_poses(joints, tolerance), first_fit_poses(joints, tolerance))


def test_recalibrate_reports_on_held_out_poses():
    twin = RoofBolterTwin()
    samples = twin.acquire()
    dataset = samples.to_dataset()
    result = recalibrate(dataset, 'elga-relm', test_fraction=0.2, seed=0)
    report = result.report
    assert report['split'] == 'pose' and report['n_poses'] == 80 and report['n_test_poses'] == 16
    assert report['n_train'] + report['n_test'] == 480 == report['n_samples']
    assert min(report['reduction_pct']['rmse']) >= 78.0 and max(report['after']['maxe']) < 30
    assert result.model_id.startswith('elga-relm-') and result.document['training']['n'] == 384
    # The protocol moves every joint over the twin's workspace, which is not all of its
    # limits: the one warning says so, with the error predicted beyond.
    assert len(report['warnings']) == 1
    assert report['warnings'][0].startswith('the campaign covered only part of the range of '
                                            'boom_swing')
    assert 'mm RMS (range-disjoint CV)' in report['warnings'][0]
    reach = report['beyond_campaign']
    assert reach == result.document['beyond_campaign'] and reach['folds'] == 6
    assert reach['measured_by'] == 'gates'
    assert 0 < reach['predicted_rmse_beyond_m'] < 0.05
    with pytest.raises(CalibrationError, match='10 samples stored; recalibration needs at least'):
        recalibrate(dataset.subset(np.arange(10)))
    # Degenerate: 40 samples, all of one pose.
    repeated = Dataset(np.arange(40.0), np.repeat(dataset.joints[:1], 40, axis=0),
                       np.repeat(dataset.positions[:1], 40, axis=0))
    with pytest.raises(CalibrationError, match='all samples are at 1 pose'):
        recalibrate(repeated)


@pytest.mark.parametrize('method', ['elga-relm', 'lm'])
def test_recalibrate_warns_when_every_pose_is_at_one_boom_extension(method):
    twin = RoofBolterTwin()
    poses = twin.plan_poses(rng=np.random.default_rng(0))
    poses[:, 2] = poses[0, 2]
    dataset = twin.acquire(poses, rng=np.random.default_rng(1)).to_dataset()
    warnings = recalibrate(dataset, method, seed=0).report['warnings']
    # The readings still move a little: backlash, sensor errors, quantization.
    coverage = re.match(r'the poses hold boom_extension within [\d.]+ mm of its 1000 mm range '
                        r'\(([\d.]+) %\)', warnings[0])
    assert coverage and float(coverage.group(1)) < 5.0, warnings
    # Least squares also says which parameters it held.
    assert any('cannot be told apart' in text for text in warnings) == (method == 'lm')
