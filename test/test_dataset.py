# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The dataset CSV contract: round trip, and every bad file refused by line and column."""

from calib_ros.errors import CalibrationError, DatasetError
from calib_ros.kinematics.roof_bolter import JOINT_LIMITS, JOINT_NAMES
from calib_ros.methods.selection import group_poses, pose_folds
from calib_ros.workflow.dataset import Dataset, read_csv, read_joint_columns, read_point_columns
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest

HEADER = 'stamp,boom_swing,boom_lift,boom_extension,mast_pitch,mast_swing,mast_roll,x,y,z'
GOOD_ROW = '12.0,0.1,-0.2,0.5,0.1,0.0,0.05,3.7,-0.1,1.5'


def _write(tmp_path, *lines):
    path = tmp_path / 'data.csv'
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path


def test_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(0)
    joints = rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], (5, 6))
    dataset = Dataset(np.arange(5) * 0.1, joints, rng.normal(2, 1, (5, 3)))
    dataset.to_csv(tmp_path / 'd.csv')
    assert (tmp_path / 'd.csv').read_text(encoding='utf-8').splitlines()[0] == HEADER
    again = read_csv(tmp_path / 'd.csv')
    for name in ('stamps', 'joints', 'positions'):
        assert_array_equal(getattr(again, name), getattr(dataset, name))
    assert again.fingerprint() == dataset.fingerprint()


def test_repeated_poses_and_blank_lines_are_fine(tmp_path):
    dataset = read_csv(_write(tmp_path, HEADER, GOOD_ROW, '', GOOD_ROW))
    assert len(dataset) == 2


@pytest.mark.parametrize('lines, message', [
    ([], 'empty file'),
    ([HEADER], 'no samples after the header'),
    ([HEADER.replace(',z', '')], r"bad header \(missing \['z'\]\)"),
    ([HEADER + ',w'], r"bad header \(unexpected \['w'\]\)"),
    ([HEADER.replace('x,y,z', 'y,x,z')], 'columns out of order'),
    ([HEADER, GOOD_ROW + ',1.0'], r'data.csv:2: expected 10 columns, got 11'),
    ([HEADER, GOOD_ROW, GOOD_ROW.replace('0.5', 'nan')],
     r'data.csv:3, column boom_extension: value nan is not finite'),
    ([HEADER, GOOD_ROW.replace('3.7', '3700.0')],
     r'data.csv:2, column x: value 3700.0 looks like millimetres'),
    ([HEADER, GOOD_ROW.replace('0.5', '500.0')],
     r'data.csv:2, column boom_extension: boom_extension = 500 is outside \[0, 1\]: looks '
     'like millimetres'),
    ([HEADER, GOOD_ROW.replace('-0.2', '-20.0')],
     r'data.csv:2, column boom_lift: boom_lift = -20 is outside \[-0.6, 0.3\]: looks like '
     'degrees'),
    # Just past a limit: refused, and no units hint (0.49 rad is not degrees).
    ([HEADER, GOOD_ROW.replace('0.05,3.7', '0.49,3.7')],
     r'column mast_roll: mast_roll = 0.49 is outside \[-0.4, 0.4\]$'),
    ([HEADER, GOOD_ROW.replace('12.0', 'noon')], r"data.csv:2, column stamp: 'noon' is not"),
    ([HEADER, GOOD_ROW.replace('12.0', 'inf')], r'data.csv:2, column stamp: value inf'),
])
def test_bad_files_are_refused_by_line_and_column(tmp_path, lines, message):
    path = tmp_path / 'data.csv'
    path.write_text('\n'.join(lines), encoding='utf-8')
    with pytest.raises(DatasetError, match=message):
        read_csv(path)


def test_missing_file_is_a_dataset_error(tmp_path):
    with pytest.raises(DatasetError, match='cannot read'):
        read_csv(tmp_path / 'absent.csv')


def test_shapes_are_checked():
    with pytest.raises(DatasetError, match=r'joints: expected shape \(3, 6\), got \(3, 5\)'):
        Dataset(np.zeros(3), np.zeros((3, 5)), np.zeros((3, 3)))


def test_column_readers_read_plans_and_scale_points(tmp_path):
    plan = tmp_path / 'plan.csv'
    plan.write_text(','.join(JOINT_NAMES) + '\n' + ','.join(['0.1'] * 6) + '\n',
                    encoding='utf-8')
    stamps, poses = read_joint_columns(plan, stamped=False)
    assert stamps is None and poses.shape == (1, 6)
    points = tmp_path / 'points.csv'
    points.write_text('stamp,x,y,z\n0.0,3700,-100,1500\n', encoding='utf-8')
    _, xyz = read_point_columns(points, scale=1e-3)
    assert_allclose(xyz, [[3.7, -0.1, 1.5]])
    with pytest.raises(DatasetError, match='column x: value 3700.0 looks like millimetres'):
        read_point_columns(points)


def test_pose_folds_keep_every_visit_of_a_pose_in_one_fold():
    rng = np.random.default_rng(3)
    poses = rng.uniform(-1, 1, (12, 4))
    # Each pose visited three times, within the arm's repeatability, in shuffled order.
    joints = np.repeat(poses, 3, axis=0) + rng.normal(0, 1e-3, (36, 4))
    joints = joints[rng.permutation(36)]
    labels = group_poses(joints)
    for seed in (None, 0, 7):
        folds = pose_folds(joints, 5, seed)
        assert len(folds) == 5
        tested = np.concatenate([test for _, test in folds])
        assert sorted(tested) == list(range(36))   # every sample tested once
        for train, test in folds:
            assert not set(labels[train]) & set(labels[test])


def test_pose_folds_with_too_few_poses():
    joints = np.repeat(np.eye(3), 2, axis=0)
    with pytest.raises(CalibrationError, match='5-fold cross-validation needs at least 5'):
        pose_folds(joints, 5)
    assert len(pose_folds(joints, 5, fewer=True)) == 3
    assert pose_folds(joints[:2], 5, fewer=True) == []
