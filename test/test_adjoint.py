# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Method B (Adjoint error model + regressions) and the iiwa twin."""

import json

from calib_ros.errors import CalibrationError, ConfigError, ModelFileError
from calib_ros.kinematics.poe import iiwa7_arm, roof_bolter_arm
from calib_ros.methods.adjoint import AdjointCalibration, INPUTS
from calib_ros.methods.constant_errors import fit_constant_errors
from calib_ros.methods.error_regressions import power_features
from calib_ros.methods.model_state import constructor_settings
from calib_ros.methods.registry import evaluate_model, make_method
from calib_ros.methods.rigid import fit_base_and_tool
from calib_ros.sim.arm_twin import ArmTwin, ArmTwinConfig, GRAVITY
from calib_ros.sim.paper.adjoint import table2, table3
from calib_ros.workflow.dataset import Dataset
from calib_ros.workflow.model_io import load_model, model_document, save_model
import numpy as np
import pytest

TRACKER = {'tracker_rotation': (0.05, -0.1, 1.0), 'tracker_translation': (2.0, -1.0, 0.4),
           'tool_offset': (0.01, -0.02, 0.04)}


@pytest.fixture(scope='module')
def campaign():
    twin = ArmTwin(ArmTwinConfig(n_poses=300, seed=4, **TRACKER))
    joints, measured = twin.experiment()
    return twin, joints, measured


def distance_mm(a, b):
    return np.linalg.norm(a - b, axis=1) * 1e3


def test_gravity_torque_is_minus_the_gradient_of_potential_energy():
    twin = ArmTwin(ArmTwinConfig(error_translation=0.0, error_rotation=0.0))
    masses = np.asarray(twin.config.masses)
    q = twin.draw_poses(5)

    def potential(joints):
        products = twin.true_arm.running_products(joints)
        return sum(m * -GRAVITY @ (p[:, :3, :3] @ c + p[:, :3, 3]).T
                   for (m, *c), p in zip(masses, products[1:]))

    torque = twin.joint_deflection(q) * np.asarray(twin.config.stiffness)
    step = 1e-6
    for i in range(q.shape[1]):
        dq = np.zeros_like(q)
        dq[:, i] = step
        gradient = (potential(q + dq) - potential(q - dq)) / (2 * step)
        assert np.allclose(torque[:, i], -gradient, atol=1e-5)


def test_poses_lie_in_the_box_within_the_limits(campaign):
    twin, joints, _ = campaign
    centre, half = np.asarray(twin.config.box_center), np.asarray(twin.config.box_size) / 2
    assert np.all(np.abs(twin.nominal.position(joints) - centre) <= half + 1e-12)
    low, high = twin.nominal.joint_limits.T
    assert np.all((joints >= low) & (joints <= high))


def test_base_and_tool_fit_recovers_the_tracker_and_the_target_offset():
    twin = ArmTwin(ArmTwinConfig(n_poses=60, error_translation=0.0, error_rotation=0.0,
                                 masses=(), tracker_noise=0.0, **TRACKER))
    joints, measured = twin.experiment()
    base, tool, rms = fit_base_and_tool(twin.nominal, joints, measured)
    assert rms < 1e-9
    assert np.allclose(tool, TRACKER['tool_offset'], atol=1e-9)
    # ``base`` maps the arm's base frame into the measurements' (tracker) frame.
    assert np.allclose(base.rotation, twin.tracker_from_base.rotation, atol=1e-9)
    assert np.allclose(base.translation, twin.tracker_from_base.translation, atol=1e-9)


def test_constant_errors_identified_exactly_without_noise_or_elasticity():
    twin = ArmTwin(ArmTwinConfig(n_poses=80, masses=(), tracker_noise=0.0,
                                 error_translation=1e-3, error_rotation=2e-3))
    joints, measured = twin.experiment()
    identified = fit_constant_errors(twin.nominal, joints, measured).arm
    fresh = twin.draw_poses(50)
    assert np.max(distance_mm(identified.position(fresh), twin.true_arm.position(fresh))) < 1e-6


@pytest.mark.parametrize('regression', ['ridge', 'lasso', 'elasticnet'])
def test_each_regression_cuts_the_mean_distance_error_by_85_percent(campaign, regression):
    twin, joints, measured = campaign
    train, test = slice(0, 60), slice(60, None)
    model = make_method(f'adjoint-{regression}', twin.nominal, seed=0, estimate_base=True,
                        estimate_tool=True).fit(joints[train], measured[train])
    before = distance_mm(model.predict_nominal(joints[test]), measured[test]).mean()
    after = distance_mm(model.predict(joints[test]), measured[test]).mean()
    assert after < 0.15 * before
    assert np.allclose(model.tool_, TRACKER['tool_offset'], atol=5e-4)
    fitted = [r2 for r2 in model.r2_ if r2 is not None]
    # Position-only data: the tool's three rotation errors are not modelled.
    assert len(fitted) == 6 * 8 - 3 and all(r2 <= 1.0 for r2 in fitted)


def test_the_regression_stage_learns_what_the_constant_errors_cannot(campaign):
    """Paper stages alone (Eq. 12 + regression) reduce the error; with the stage much more."""
    twin, joints, measured = campaign
    train, test = slice(0, 60), slice(60, None)
    model = AdjointCalibration(twin.nominal, 'ridge', identify_constant=False,
                               estimate_base=True, estimate_tool=True, seed=0)
    model.fit(joints[train], measured[train])
    before = distance_mm(model.predict_nominal(joints[test]), measured[test]).mean()
    regressed = distance_mm(model.predict(joints[test]), measured[test]).mean()
    assert regressed < 0.85 * before


def test_model_file_round_trip_and_refusals(campaign, tmp_path):
    twin, joints, measured = campaign
    arm = twin.nominal
    dataset = Dataset(np.arange(60.0), joints[:60], measured[:60], arm.joint_names,
                      arm.joint_types)
    model = make_method('adjoint-lasso', arm, seed=2, estimate_base=True, estimate_tool=True)
    model.fit(dataset.joints, dataset.positions)
    path = tmp_path / 'model.json'
    save_model(model_document(model, dataset, evaluate_model(model, dataset)), path)
    loaded = load_model(path, arm)
    assert np.array_equal(loaded.predict(joints), model.predict(joints))
    assert loaded.method == 'adjoint-lasso'
    assert constructor_settings(loaded) == constructor_settings(model)
    with pytest.raises(ModelFileError, match="expected 'roof_bolter'"):
        load_model(path)
    other = iiwa7_arm()
    other.twists[1, 0] += 0.01
    with pytest.raises(ModelFileError, match='fitted to another nominal'):
        load_model(path, other)
    document = json.loads(path.read_text(encoding='utf-8'))
    # A version-1 file from before inputs could be chosen by CV names them in its settings
    # only (test_model_versions reads files that earlier commits wrote).
    older = json.loads(json.dumps(document))
    del older['model']['inputs'], older['model']['input_cv']
    older['version'] = 1
    path.write_text(json.dumps(older), encoding='utf-8')
    assert np.array_equal(load_model(path, arm).predict(joints), model.predict(joints))
    document['model']['scaler']['mean'] = [1.0]
    path.write_text(json.dumps(document), encoding='utf-8')
    with pytest.raises(ModelFileError, match='shape'):
        load_model(path, arm)


def test_settings_and_sample_count_are_checked():
    # Settings are checked by fit (scikit-learn's convention: the constructor only keeps them).
    joints, measured = np.zeros((10, 6)), np.zeros((10, 3))
    with pytest.raises(ConfigError, match='regression: expected one of'):
        AdjointCalibration(regression='svm').fit(joints, measured)
    with pytest.raises(ConfigError, match='degree in 1..5'):
        AdjointCalibration(degree=0).fit(joints, measured)
    with pytest.raises(ConfigError, match='a setting of the wrong type'):
        AdjointCalibration(l1_ratios=0.5).fit(joints, measured)
    model = AdjointCalibration(iiwa7_arm(), 'ridge')
    with pytest.raises(CalibrationError, match='at least 3 samples, got 2'):
        model.fit(np.zeros((2, 7)), np.zeros((2, 3)))
    with pytest.raises(CalibrationError, match='not fitted'):
        model.predict(np.zeros((1, 7)))
    with pytest.raises(ConfigError, match='models the roof bolter of Appendix A only'):
        make_method('elga', iiwa7_arm())


def test_power_features_are_the_papers_powers_without_cross_terms():
    x = np.array([[2.0, 3.0]])
    assert np.array_equal(power_features(x, 3), [[2, 3, 4, 9, 8, 27]])


def test_roof_bolter_with_method_b_beats_elga_relm_on_the_same_pose_split(
        pose_split_experiment):
    experiment = pose_split_experiment
    train, test = experiment.train, experiment.test
    errors = {}
    for method in ('elga-relm', 'adjoint-ridge'):
        model = make_method(method, seed=0).fit(train.readings, train.measured)
        errors[method] = np.sqrt(np.mean((model.predict(test.readings) - test.measured) ** 2))
    assert errors['adjoint-ridge'] < errors['elga-relm'] < 0.03


def test_method_b_identifies_the_boom_extension_sensors_scale_and_says_it():
    # The roof bolter's extension reads 0.5 % long: an Adjoint error cannot stretch a twist.
    arm = roof_bolter_arm()
    rng = np.random.default_rng(8)
    errors = np.concatenate([rng.normal(0.0, 1e-3, 6 * (arm.n_joints + 1)), [-5e-3]])
    low, high = arm.joint_limits.T
    joints = rng.uniform(low, high, (120, arm.n_joints))
    points = arm.with_geometry(errors).position(joints) + rng.normal(0.0, 1e-4, (120, 3))
    model = make_method('adjoint-ridge', arm, seed=0).fit(joints, points)
    scale = np.linalg.norm(model.identified_arm_.twists[2, :3])
    assert arm.joint_types[2] == 'prismatic' and scale == pytest.approx(0.995, abs=5e-4)
    assert any(f'boom_extension {scale:.5f}' in line for line in model.summary_lines())
    fresh = rng.uniform(low, high, (200, arm.n_joints))
    truth = arm.with_geometry(errors).position(fresh)
    assert np.sqrt(np.mean(np.sum((model.predict(fresh) - truth) ** 2, axis=1))) < 3e-4


def test_adjoint_tables_have_the_papers_rows():
    config = ArmTwinConfig(n_poses=120, seed=1, **TRACKER)
    result = table2(config, n_train=40, regressions=('ridge', 'lasso'))
    sizes = table3(config, sizes=(20, 40), repeats=1, folds=3, regressions=('ridge',))
    assert list(result['rows']) == ['measured', 'constant', 'ridge', 'lasso',
                                    'lasso, paper stages']
    assert result['n_test'] == 80 and len(result['distances']['ridge']) == 80
    assert result['reduction_pct_mean']['lasso'] > 80
    assert [row['size'] for row in sizes['rows']] == [20, 40]
    assert sizes['rows'][1]['ridge']['mean'] <= sizes['rows'][0]['ridge']['mean']


def test_regressions_that_do_not_beat_the_constant_errors_in_cv_are_left_out():
    rigid = ArmTwin(ArmTwinConfig(n_poses=120, masses=(), seed=3))
    joints, measured = rigid.experiment()
    model = AdjointCalibration(rigid.nominal, 'ridge', seed=0).fit(joints[:60], measured[:60])
    # Nothing is left but noise: the CV says so, and the model is the identified arm alone.
    assert not model.regression_cv_['kept']
    # Both figures are out of fold: the one without the regressions is not the identified
    # arm's training error (it was, and a hair below it made the regressions look useful).
    training = np.sqrt(np.mean(np.sum((model.predict_geometric(joints[:60])
                                       - measured[:60]) ** 2, axis=1)))
    assert model.regression_cv_['without'] > 1.05 * training
    assert all(regressor is None for regressor in model.regressors_)
    assert np.array_equal(model.predict(joints[60:]), model.predict_geometric(joints[60:]))
    # As the paper runs it (no constant stage) the regressions are all there is, and help.
    paper = AdjointCalibration(rigid.nominal, 'ridge', identify_constant=False, seed=0)
    assert paper.fit(joints[:60], measured[:60]).regression_cv_['kept']


def test_too_few_poses_for_the_regressions_leave_them_out_not_the_fit():
    twin = ArmTwin(ArmTwinConfig(n_poses=4, seed=2, **TRACKER))
    joints, measured = twin.experiment()
    joints, measured = np.repeat(joints, 3, axis=0), np.repeat(measured, 3, axis=0)
    model = AdjointCalibration(twin.nominal, 'lasso', estimate_base=True, seed=0).fit(
        joints, measured)
    assert 'too few poses for the regressions' in model.regression_cv_['note']
    assert all(regressor is None for regressor in model.regressors_)
    assert np.array_equal(model.predict(joints), model.predict_geometric(joints))


def test_the_regressions_fade_out_beyond_the_trained_range(campaign):
    twin, joints, measured = campaign
    model = AdjointCalibration(twin.nominal, 'ridge', identify_constant=False, seed=0)
    model.fit(joints[:60], measured[:60])
    assert model.regression_cv_['kept']
    assert np.all(model.residual_weight(joints[:60]) == 1.0)
    beyond = joints[:3].copy()
    beyond[:, 0] += 2.0   # far outside the trained range of joint 1
    assert np.all(model.residual_weight(beyond) == 0.0)
    assert np.allclose(model.predict(beyond), model.predict_geometric(beyond))


@pytest.mark.parametrize('features', ['powers', 'polynomial'])
def test_error_parameters_are_each_regression_s_own_prediction(campaign, features):
    # scikit-learn's own pipeline and predict as the oracle of the model's shortcut past them.
    twin, joints, measured = campaign
    model = AdjointCalibration(twin.nominal, 'lasso', identify_constant=False, seed=0,
                               features=features)
    model.fit(joints[:60], measured[:60])
    modelled = [column for column, regressor in enumerate(model.regressors_)
                if regressor is not None]
    assert 0 < len(modelled) < len(model.regressors_)   # some are constant: left out
    x = model.feature_pipeline_.transform(model.regression_inputs(joints[60:70]))
    expected = np.zeros((10, len(model.regressors_)))
    for column in modelled:
        expected[:, column] = model.regressors_[column].predict(x)
    expected *= model.residual_weight(joints[60:70])[:, None]   # faded beyond the range
    assert np.allclose(model.error_parameters(joints[60:70]), expected, rtol=1e-12, atol=1e-15)
    for row in range(60, 70):   # one joint state at a time, as the calibrator asks
        assert np.allclose(model.error_parameters(joints[row:row + 1]), expected[row - 60],
                           rtol=1e-12, atol=1e-15)


def test_inputs_chosen_by_pose_disjoint_cv(tmp_path, pose_split_experiment):
    experiment = pose_split_experiment
    train, test = experiment.train, experiment.test
    model = make_method('adjoint-ridge', seed=0, inputs='cv').fit(train.readings, train.measured)
    assert [row['inputs'] for row in model.input_cv_] == list(INPUTS)
    assert model.inputs_ == min(model.input_cv_, key=lambda row: row['cv_rmse'])['inputs']
    # The same as asking for the chosen inputs in the first place.
    fixed = make_method('adjoint-ridge', seed=0, inputs=model.inputs_).fit(
        train.readings, train.measured)
    assert np.allclose(model.predict(test.readings), fixed.predict(test.readings), atol=1e-12)
    dataset = Dataset(train.stamps, train.readings, train.measured)
    path = tmp_path / 'model.json'
    save_model(model_document(model, dataset, evaluate_model(model, dataset)), path)
    loaded = load_model(path)
    assert loaded.inputs == 'cv' and loaded.inputs_ == model.inputs_
    assert np.array_equal(loaded.predict(test.readings), model.predict(test.readings))
