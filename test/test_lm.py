# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Least-squares identification, identifiability, the CV-chosen residual stage, and auto."""

import json

from calib_ros.kinematics.poe import iiwa7_arm
from calib_ros.kinematics.registration import RigidTransform
from calib_ros.methods.auto import AutoCalibration
from calib_ros.methods.identifiability import identifiability
from calib_ros.methods.lm import EXTENDED_NAMES, ExtendedModel, minimize_lm
from calib_ros.methods.registry import evaluate_model, make_method
from calib_ros.methods.residual import JOINT_GRID, RESIDUAL_GRID
from calib_ros.metrics import error_metrics
from calib_ros.sim.twin import error_floor, RoofBolterTwin
from calib_ros.sim.twin_config import TwinConfig
from calib_ros.workflow.dataset import Dataset
from calib_ros.workflow.model_io import load_model, model_document, save_model
import numpy as np
import pytest
from scipy.spatial.transform import Rotation


def _rmse_total(model, part):
    return error_metrics(part.measured - model.predict(part.readings))['rmse_total']


@pytest.mark.parametrize('base', [None, [0.3, -0.2, 2.0, 1.0, -4.0, 0.5]])
def test_analytic_jacobian_matches_finite_differences(pose_split_experiment, base):
    model = ExtendedModel(base=base)
    readings = pose_split_experiment.train.readings[:7]
    theta = model.design + 0.003
    step = 1e-7
    numeric = np.stack([(model.position(readings, theta + step * e)
                         - model.position(readings, theta - step * e)) / (2 * step)
                        for e in np.eye(len(theta))], axis=2)
    assert np.max(np.abs(model.jacobian(readings, theta) - numeric)) < 1e-7


def test_noise_free_parameters_are_recovered_where_identifiable(pose_split_experiment):
    model = ExtendedModel()
    readings = pose_split_experiment.train.readings
    truth = model.design.copy()
    truth[:11] += np.random.default_rng(1).normal(0, 0.02, 11)
    truth[11:17] += np.random.default_rng(2).normal(0, 0.005, 6)
    result = minimize_lm(model, readings, model.position(readings, truth))
    fresh = pose_split_experiment.test.readings
    assert np.max(np.abs(model.position(fresh, result['x'])
                         - model.position(fresh, truth))) < 1e-8
    assert result['rmse'] < 1e-9


def test_structural_degeneracies_are_named(pose_split_experiment):
    model = ExtendedModel()
    readings = pose_split_experiment.train.readings
    names = EXTENDED_NAMES[:17]
    analysis = identifiability(
        model.jacobian(readings, model.design)[:, :, :17].reshape(-1, 17), names)
    assert analysis.rank == 13 and len(analysis.unidentifiable) == 4
    # f and h act along one axis (the note of issue 2): exactly one of them is held.
    assert len({'f', 'h'} & set(analysis.unidentifiable)) == 1
    assert any('cannot be told apart' in text for text in analysis.warnings)


def test_poses_at_one_boom_extension_cannot_give_the_extension_scale(pose_split_experiment):
    model = ExtendedModel()
    readings = pose_split_experiment.train.readings.copy()
    readings[:, 2] = 0.8   # every pose at one extension
    analysis = identifiability(model.jacobian(readings, model.design).reshape(-1, 18),
                               EXTENDED_NAMES)
    assert {'scale_boom_extension', 'offset_boom_extension'} & set(analysis.unidentifiable)


def test_lm_relm_reaches_the_floor_on_the_pose_disjoint_split(pose_split_experiment):
    train, test = pose_split_experiment.train, pose_split_experiment.test
    floor = error_metrics(error_floor(test))['rmse_total']
    elga_relm = _rmse_total(make_method('elga-relm', seed=0).fit(train.readings, train.measured),
                            test)
    lm_relm = make_method('lm-relm', seed=0).fit(train.readings, train.measured)
    # The 18-parameter least squares identifies what ELGA's eight cannot.
    assert _rmse_total(lm_relm, test) < min(1.25 * floor, elga_relm)
    assert lm_relm.has_residual() and lm_relm.residual_cv_[0]['inputs'] is None


def test_the_residual_stage_is_left_out_when_it_does_not_help():
    # Rigid (no sag), no backlash, sensor errors the extended model holds: nothing is left
    # for a residual model but noise and quantization.
    geometric_only = TwinConfig(split='pose', lift_stiffness=1e15, pitch_stiffness=1e15,
                                roll_stiffness=1e15, boom_bending_stiffness=1e15,
                                backlash=(0.0,) * 6, sensor_scale=(1.0,) * 6)
    experiment = RoofBolterTwin(geometric_only).experiment()
    train, test = experiment.train, experiment.test
    lm = make_method('lm', seed=0).fit(train.readings, train.measured)
    lm_relm = make_method('lm-relm', seed=0).fit(train.readings, train.measured)
    assert lm_relm.relm_ is None
    assert _rmse_total(lm_relm, test) == _rmse_total(lm, test)


def test_outliers_are_flagged_by_row(pose_split_experiment):
    train = pose_split_experiment.train
    measured = train.measured.copy()
    measured[[5, 50, 150]] += [0.05, 0.0, 0.0]
    model = make_method('lm', seed=0, loss='soft_l1').fit(train.readings, measured)
    assert set(model.outliers_.tolist()) >= {5, 50, 150}
    assert len(model.outliers_) <= 6


def test_the_residual_fades_outside_the_training_range(pose_split_experiment):
    train = pose_split_experiment.train
    model = make_method('lm-relm', seed=0).fit(train.readings, train.measured)
    assert np.all(model.residual_weight(train.readings) == 1.0)
    beyond = train.readings[:3].copy()
    beyond[:, 2] += 5.0   # far beyond the stroke the training poses covered
    assert np.all(model.residual_weight(beyond) == 0.0)
    assert np.allclose(model.predict(beyond), model.predict_geometric(beyond))


def test_lm_model_file_round_trip(pose_split_experiment, tmp_path):
    train = pose_split_experiment.train
    dataset = Dataset(train.stamps, train.readings, train.measured)
    model = make_method('elga-lm-relm', seed=3).fit(dataset.joints, dataset.positions)
    path = tmp_path / 'model.json'
    save_model(model_document(model, dataset, evaluate_model(model, dataset)), path)
    loaded = load_model(path)
    assert loaded.method == 'elga-lm-relm'
    assert np.array_equal(loaded.predict(pose_split_experiment.test.readings),
                          model.predict(pose_split_experiment.test.readings))
    document = json.loads(path.read_text(encoding='utf-8'))
    # 14 of the 18: four are combinations of the others at these poses.
    assert document['model']['identifiability']['rank'] == 14
    assert len(document['model']['parameters']['std']) == len(
        document['model']['parameters']['fitted'])


@pytest.fixture(scope='module')
def tracker_frame():
    """Return a tracker frame turned 137 degrees about the vertical, tilted, metres away."""
    return RigidTransform(Rotation.from_rotvec([0.02, -0.03, 2.4]).as_matrix(),
                          np.array([5.0, -3.0, 1.2]))


def test_lm_with_the_base_fits_points_in_the_tracker_frame(pose_split_experiment, tracker_frame,
                                                           tmp_path):
    train, test = pose_split_experiment.train, pose_split_experiment.test
    in_base_frame = make_method('lm', seed=0).fit(train.readings, train.measured)
    model = make_method('lm', seed=0, estimate_base=True).fit(
        train.readings, tracker_frame.apply(train.measured))
    measured = tracker_frame.apply(test.measured)
    rmse = error_metrics(measured - model.predict(test.readings))['rmse_total']
    assert rmse < 1.05 * _rmse_total(in_base_frame, test)
    # The "before" is the design model registered to the points, not left in another frame.
    nominal = error_metrics(measured - model.predict_nominal(test.readings))['rmse_total']
    assert 5 * rmse < nominal < 0.1
    # The base's yaw cannot be told apart from the boom-swing sensor's zero: one is held.
    held = set(model.result_['identifiability'].unidentifiable)
    assert len({'base_rz', 'offset_boom_swing'} & held) == 1
    assert np.linalg.norm(Rotation.from_matrix(
        model.base_.rotation @ tracker_frame.rotation.T).as_rotvec()) < 0.02
    dataset = Dataset(train.stamps, train.readings, tracker_frame.apply(train.measured))
    path = tmp_path / 'model.json'
    save_model(model_document(model, dataset, evaluate_model(model, dataset)), path)
    loaded = load_model(path)
    assert np.array_equal(loaded.predict(test.readings), model.predict(test.readings))
    assert np.array_equal(loaded.base_.translation, model.base_.translation)
    assert np.array_equal(loaded.predict_nominal(test.readings),
                          model.predict_nominal(test.readings))
    assert len(loaded.position_covariance(test.readings[:2])) == 2


def test_auto_with_the_base_keeps_the_least_squares_methods():
    auto = AutoCalibration(candidates=('lm', 'elga-lm-relm', 'elga-relm', 'adjoint-ridge'),
                           estimate_base=True, seed=0)
    candidates = auto._candidates()
    assert list(candidates) == ['lm', 'elga-lm-relm', 'adjoint-ridge']
    assert auto._configured(candidates['elga-lm-relm'], 0, None).estimate_base


def test_a_residual_stage_on_the_joints_alone_survives_its_model_file(
        pose_split_experiment, tmp_path, monkeypatch):
    monkeypatch.setitem(RESIDUAL_GRID, 'inputs', ('joints',))
    monkeypatch.setitem(JOINT_GRID, 'n_knots', ())   # RELMs only
    train, test = pose_split_experiment.train, pose_split_experiment.test
    model = make_method('lm-relm', seed=0).fit(train.readings, train.measured)
    assert model.relm_inputs_ == 'joints' and model.relm_.n_features_in_ == 6
    dataset = Dataset(train.stamps, train.readings, train.measured)
    path = tmp_path / 'model.json'
    save_model(model_document(model, dataset, evaluate_model(model, dataset)), path)
    assert np.array_equal(load_model(path).predict(test.readings), model.predict(test.readings))


@pytest.mark.heavy
def test_auto_ranks_by_pose_disjoint_cv_and_fits_the_best(pose_split_experiment):
    train = pose_split_experiment.train
    auto = AutoCalibration(candidates=('lm', 'lm-relm', 'elga-relm'), seed=0)
    auto.fit(train.readings, train.measured)
    ranked = [row['method'] for row in auto.ranking_]
    assert sorted(ranked) == ['elga-relm', 'lm', 'lm-relm']
    assert auto.method == ranked[0] and auto.method != 'elga-relm'
    # The target of issue 6: within 1.25x of the twin's floor on poses it never saw.
    floor = error_metrics(error_floor(pose_split_experiment.test))['rmse_total']
    assert _rmse_total(auto, pose_split_experiment.test) < 1.25 * floor
    complete = [row['cv_rmse'] for row in auto.ranking_ if row['cv_rmse'] is not None]
    assert complete == sorted(complete) and complete
    # ELGA-RELM (twice the error of lm-relm here) and lm (a tenth more) leave the race early:
    # on the folds they ran, they were beyond the margin of the leader.
    raced_out = {row['method']: row for row in auto.ranking_ if row['cv_rmse'] is None}
    assert set(raced_out) == {'elga-relm', 'lm'}
    assert all(row['folds'] < 5 for row in raced_out.values())
    assert all(row['cv_rmse_partial'] > complete[0] for row in raced_out.values())
    assert 'auto_ranking' in auto.to_dict()


def test_auto_on_another_arm_leaves_out_the_roof_bolter_methods():
    auto = AutoCalibration(iiwa7_arm(), candidates=('lm', 'elga-relm', 'elga-lm-relm',
                                                    'adjoint-ridge', 'rigid'))
    assert list(auto._candidates()) == ['lm', 'adjoint-ridge', 'rigid']


def test_calibrate_reports_outliers_by_stamp_and_can_refit_without_them(tmp_path, capsys):
    from calib_ros.cli import main
    from calib_ros.workflow.dataset import read_csv
    assert main(['simulate', '--out', str(tmp_path), '--split', 'pose']) == 0
    train = read_csv(tmp_path / 'train.csv')
    positions = train.positions.copy()
    positions[[7, 70]] += [0.0, 0.04, 0.0]
    Dataset(train.stamps, train.joints, positions).to_csv(tmp_path / 'bad.csv')
    capsys.readouterr()
    assert main(['calibrate', '--data', str(tmp_path / 'bad.csv'), '--out',
                 str(tmp_path / 'm.json'), '--method', 'lm', '--loss', 'soft_l1',
                 '--exclude-outliers', '--seed', '0']) == 0
    out = capsys.readouterr().out
    assert f'{train.stamps[7]:.3f}' in out and f'{train.stamps[70]:.3f}' in out
    assert 'refitted on the other' in out
    document = json.loads((tmp_path / 'm.json').read_text(encoding='utf-8'))
    assert document['data']['n'] < 300


def test_evaluate_says_where_the_residual_correction_fades(tmp_path, capsys):
    from calib_ros.cli import main
    from calib_ros.workflow.dataset import read_csv
    assert main(['simulate', '--out', str(tmp_path), '--split', 'pose']) == 0
    model = tmp_path / 'm.json'
    assert main(['calibrate', '--data', str(tmp_path / 'train.csv'), '--out', str(model),
                 '--method', 'lm-relm', '--seed', '0']) == 0
    test = read_csv(tmp_path / 'test.csv')
    joints = test.joints.copy()
    joints[:5, 0] += 0.3   # five samples swung beyond the trained range
    Dataset(test.stamps, joints, test.positions).to_csv(tmp_path / 'beyond.csv')
    capsys.readouterr()
    assert main(['evaluate', '--model', str(model), '--data', str(tmp_path / 'beyond.csv')]) == 0
    assert 'samples lie outside the range the training poses covered' in capsys.readouterr().out
