# Copyright 2026 The calib_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""The sample store, the campaign's recalibration, registration, CAN maps, the twin in time."""

import re

from calib_ros.core.campaign import group_poses, recalibrate, split_by_pose
from calib_ros.core.can_map import parse_can_map
from calib_ros.core.dataset import Dataset, read_csv, read_joint_columns, read_point_columns
from calib_ros.core.errors import CalibrationError, ConfigError, DatasetError, ShapeError
from calib_ros.core.kinematics import JOINT_NAMES
from calib_ros.core.pairing import Sample
from calib_ros.core.protocol import MotionConfig, PlanRunner, TwinTracker
from calib_ros.core.registration import fit_rigid_transform, RigidTransform
from calib_ros.core.sample_store import SampleStore
from calib_ros.core.twin import RoofBolterTwin
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
from scipy.spatial.transform import Rotation


def _sample(i, joints=None, source='auto'):
    joints = np.full(6, 0.01 * i) if joints is None else joints
    return Sample(i * 10**9, i * 10**9 + 10**9, joints, np.array([3.0 + i, 0.1, 1.5]), 11, 10,
                  source, 1e-4)


def test_store_persists_across_reopen_and_exports_csv(tmp_path):
    path = tmp_path / 'samples.sqlite3'
    store = SampleStore(path)
    ids = [store.append(_sample(i)) for i in range(5)]
    assert ids == [1, 2, 3, 4, 5] and len(store) == 5
    store.close()
    again = SampleStore(path)
    assert len(again) == 5
    dataset = again.dataset()
    assert_allclose(dataset.joints[3], np.full(6, 0.03))
    assert_allclose(dataset.stamps, np.arange(5) + 0.5)
    assert again.export_csv(tmp_path / 'out.csv') == 5
    assert_array_equal(read_csv(tmp_path / 'out.csv').positions, dataset.positions)


def test_store_of_another_robot_is_refused(tmp_path):
    SampleStore(tmp_path / 's.sqlite3').close()
    with pytest.raises(DatasetError, match='joint_names'):
        SampleStore(tmp_path / 's.sqlite3', ('j1', 'j2'), ('revolute',) * 2)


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
    assert report['warnings'] == []   # the protocol moves every joint over its range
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


def test_registration_recovers_a_known_transform():
    rng = np.random.default_rng(0)
    rotation = Rotation.from_euler('zyx', [0.7, -0.1, 0.2]).as_matrix()
    truth = RigidTransform(rotation, np.array([-4.0, 1.5, 0.3]))
    tracker = rng.uniform(-3, 3, (6, 3))
    base = truth.apply(tracker) + rng.normal(0, 2e-5, (6, 3))
    fitted, rms = fit_rigid_transform(tracker, base)
    assert_allclose(fitted.rotation, rotation, atol=1e-4)
    assert_allclose(fitted.translation, truth.translation, atol=1e-4)
    assert rms < 1e-4
    again = RigidTransform.from_quaternion(fitted.translation, fitted.quaternion())
    assert_allclose(again.apply(tracker), fitted.apply(tracker), atol=1e-12)
    assert_allclose(fitted.inverse().apply(fitted.apply(tracker)), tracker, atol=1e-12)


def test_registration_refuses_degenerate_points():
    with pytest.raises(CalibrationError, match='at least 3 reference points, got 2'):
        fit_rigid_transform(np.zeros((2, 3)), np.zeros((2, 3)))
    line = np.outer(np.arange(4.0), [1.0, 2.0, 3.0])
    with pytest.raises(CalibrationError, match='on one line'):
        fit_rigid_transform(line, line)
    with pytest.raises(ShapeError, match='unit norm'):
        RigidTransform.from_quaternion([0, 0, 0], [0, 0, 0, 2])


CAN_MAP = {'joints': {
    'boom_swing': {'id': 0x181, 'start_byte': 0, 'length': 2, 'scale': 1e-4},
    'boom_lift': {'id': 0x181, 'start_byte': 2, 'length': 2, 'scale': 1e-4, 'offset': 0.1},
    'boom_extension': {'id': 0x182, 'start_byte': 0, 'length': 4, 'signed': False,
                       'scale': 1e-5, 'byte_order': 'big'},
    'mast_pitch': {'id': 0x183, 'scale': 1e-4},
    'mast_swing': {'id': 0x183, 'start_byte': 2, 'scale': 1e-4},
    'mast_roll': {'id': 0x183, 'start_byte': 4, 'scale': 1e-4},
}}


def test_can_map_decodes_signed_unsigned_and_both_byte_orders():
    by_id = parse_can_map(CAN_MAP, JOINT_NAMES)
    assert sorted(by_id) == [0x181, 0x182, 0x183]
    frame = (-1234).to_bytes(2, 'little', signed=True) + (500).to_bytes(2, 'little', signed=True)
    values = {s.joint: s.decode(frame) for s in by_id[0x181]}
    assert values['boom_swing'] == pytest.approx(-0.1234)
    assert values['boom_lift'] == pytest.approx(0.15)
    assert by_id[0x182][0].decode((80000).to_bytes(4, 'big')) == pytest.approx(0.8)
    with pytest.raises(ValueError, match='has 1 bytes, the signal needs 2'):
        by_id[0x181][0].decode(b'\x01')


@pytest.mark.parametrize('change, message', [
    (lambda m: m['joints'].pop('mast_roll'), r"joints missing \['mast_roll'\]"),
    (lambda m: m['joints']['boom_swing'].update(start_byte=7), 'out of range'),
    (lambda m: m['joints']['boom_swing'].pop('scale'), 'expected keys id, scale'),
    (lambda m: m['joints']['boom_swing'].update(bits=3), 'expected keys id, scale'),
])
def test_bad_can_maps_are_refused(change, message):
    import copy
    mapping = copy.deepcopy(CAN_MAP)
    change(mapping)
    with pytest.raises(ConfigError, match=message):
        parse_can_map(mapping, JOINT_NAMES)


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
