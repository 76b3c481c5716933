# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Method A end to end on the twin: the paper's claims, the floor, and the model file."""

from calib_ros.errors import CalibrationError, ConfigError
from calib_ros.methods.elga import GeometricObjective
from calib_ros.methods.elga_relm import ElgaRelmCalibration
from calib_ros.methods.registry import make_method
from calib_ros.metrics import error_metrics
from calib_ros.sim.twin import error_floor, RoofBolterTwin
from calib_ros.sim.twin_config import TwinConfig
from calib_ros.workflow.model_io import load_model, model_document, save_model
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest


@pytest.fixture(scope='module', params=['sample', 'pose'])
def experiment(request):
    twin = RoofBolterTwin(TwinConfig(split=request.param))
    return twin, twin.experiment()


def _metrics(measured, predicted):
    return error_metrics((measured - predicted) * 1000)


def test_elga_relm_meets_the_papers_claims(experiment):
    twin, run = experiment
    train, test = run.train, run.test
    model = ElgaRelmCalibration(seed=0).fit(train.readings, train.measured)
    before = _metrics(test.measured, twin.kinematics.position(test.readings))
    elga = _metrics(test.measured, model.predict_geometric(test.readings))
    after = _metrics(test.measured, model.predict(test.readings))
    floor = error_metrics(error_floor(test) * 1000)
    reduction = 1 - np.asarray(after['rmse']) / np.asarray(before['rmse'])
    assert np.all(reduction >= 0.78), reduction            # paper: >= 78.23 %
    assert max(after['maxe']) < 30.0, after['maxe']         # paper: < 29.54 mm
    assert after['rmse_total'] < elga['rmse_total'] < before['rmse_total']
    # Not much below the floor on held-out samples, where a leak of test samples would go.
    # Not strictly above it: the floor is each sample's backlash and noise, and a RELM of the
    # readings learns the mean backlash of the usual approach direction at a pose.
    assert all(a > 0.8 * f for a, f in zip(after['rmse'], floor['rmse'])), (after, floor)


def test_geometric_objective_equals_direct_rmse():
    twin = RoofBolterTwin()
    samples = twin.acquire()
    objective = GeometricObjective(twin.kinematics, samples.readings, samples.measured)
    deltas = np.random.default_rng(0).normal(0, 0.02, (5, 8))
    direct = []
    for delta in deltas:
        error = samples.measured - twin.kinematics.position(samples.readings,
                                                            objective.parameters(delta))
        direct.append(np.sqrt(np.sum(error ** 2) / len(error)))
    assert_allclose(objective(deltas), direct, rtol=1e-9)


def test_elga_identifies_the_true_geometry_without_non_geometric_errors():
    config = TwinConfig(mast_mass=1e-9, boom_mass=1e-9, sensor_offset=(0.0,) * 6,
                        sensor_scale=(1.0,) * 6, sensor_resolution=(0.0,) * 6,
                        backlash=(0.0,) * 6)
    twin = RoofBolterTwin(config)
    samples = twin.acquire()
    model = ElgaRelmCalibration(use_relm=False, pop_size=200, maxiter=200, seed=1)
    model.fit(samples.readings, samples.measured)
    true_position = twin.kinematics.position(samples.readings, twin.true_parameters)
    # Parameters f and h act along the same axis, so compare positions, not parameters.
    error = _metrics(true_position, model.predict(samples.readings))
    assert error['rmse_total'] < 6.0, error


def test_model_round_trip_predicts_identically(tmp_path):
    twin = RoofBolterTwin()
    run = twin.experiment()
    model = ElgaRelmCalibration(seed=3, relm_inputs='position+joints')
    model.fit(run.train.readings, run.train.measured)
    document = model_document(model, run.train.to_dataset(), {'note': 'test'})
    path = tmp_path / 'model.json'
    save_model(document, path)
    loaded = load_model(path)
    assert loaded.method == 'elga-relm'
    assert_array_equal(loaded.predict(run.test.readings), model.predict(run.test.readings))
    assert_array_equal(loaded.params_, model.params_)


def test_same_seed_same_model_file_bit_for_bit(tmp_path, monkeypatch, paper_experiment):
    monkeypatch.setenv('SOURCE_DATE_EPOCH', '1765500000')
    run = paper_experiment
    dataset = run.train.to_dataset()
    files = []
    for name, seed in (('first', 7), ('second', 7), ('other', 8)):
        model = make_method('elga-relm', seed=seed).fit(dataset.joints, dataset.positions)
        save_model(model_document(model, dataset, {}), tmp_path / f'{name}.json')
        files.append((tmp_path / f'{name}.json').read_bytes())
    assert files[0] == files[1]
    assert files[0] != files[2]


def test_unseeded_fit_records_the_seed_it_drew(paper_experiment):
    run = paper_experiment
    model = make_method('elga').fit(run.train.readings, run.train.measured)
    again = make_method('elga', seed=model.seed_).fit(run.train.readings, run.train.measured)
    assert_array_equal(model.params_, again.params_)


def test_too_few_samples_and_unknown_method():
    with pytest.raises(CalibrationError, match='needs at least 3 samples, got 2'):
        make_method('elga-relm').fit(np.zeros((2, 6)), np.zeros((2, 3)))
    with pytest.raises(ConfigError, match="method: expected one of .*'elga-relm'"):
        make_method('neural')
    # Settings are checked by fit (scikit-learn's convention: the constructor only keeps them).
    with pytest.raises(ConfigError, match='one width per identified parameter'):
        ElgaRelmCalibration(bit_widths=(7, 7)).fit(np.zeros((10, 6)), np.zeros((10, 3)))
    with pytest.raises(CalibrationError, match='not fitted'):
        make_method('elga').predict(np.zeros((1, 6)))
