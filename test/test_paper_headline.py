# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The paper's headline on twins it has not seen, and non-geometric errors where they live.

Table 4 of the ELGA-RELM paper cuts every axis's RMSE by at least 78 %. The twins here are
drawn by the test: random geometry, encoder zero offsets, extension-sensor scale and
cylinder stiffness, with the paper's magnitudes (errors of tens to hundreds of millimetres).
"""

import json
from pathlib import Path

from calib_ros.methods.registry import evaluate_model, make_method
from calib_ros.methods.residual import JOINT_GRID, RESIDUAL_GRID
from calib_ros.reporting.report import write_report
from calib_ros.sim.twin import error_floor, RoofBolterTwin
from calib_ros.sim.twin_config import TwinConfig
from calib_ros.workflow.dataset import Dataset
from calib_ros.workflow.model_io import dumps, model_document, model_from_document
import numpy as np
import yaml

DATA = Path(__file__).resolve().parents[1] / 'calib_ros' / 'data'
#: An axis whose design-model error is below this many times the floor cannot show a 78 %
#: cut (the floor alone is 1/10 of it): such a draw is not of the paper's kind.
PAPER_SCALE = 10.0


def _config(name, **changes) -> TwinConfig:
    mapping = yaml.safe_load((DATA / f'twin_{name}.yaml').read_text(encoding='utf-8'))
    return TwinConfig.from_mapping({**mapping, **changes})


def _drawn_twins(rng, count):
    """Yield (seed, train, test) of ``count`` random twins of the paper's error magnitudes."""
    base = _config('default')
    drawn = 0
    while drawn < count:
        config = TwinConfig.from_mapping({
            **vars(base), 'seed': int(rng.integers(1 << 30)), 'geometry': 'random',
            'geometry_std': float(rng.uniform(0.01, 0.05)),
            'sensor_offset': rng.normal(0.0, 0.006, 6).tolist(),
            'sensor_scale': [1.0, 1.0, float(1.0 + rng.normal(0.0, 0.01)), 1.0, 1.0, 1.0],
            'lift_stiffness': float(base.lift_stiffness * rng.uniform(0.5, 2.0)),
            'pitch_stiffness': float(base.pitch_stiffness * rng.uniform(0.5, 2.0))})
        twin = RoofBolterTwin(config)
        experiment = twin.experiment()
        test = experiment.test
        design = np.sqrt(np.mean((test.measured - twin.kinematics.position(test.readings))
                                 ** 2, axis=0))
        floor = np.sqrt(np.mean(error_floor(test) ** 2, axis=0))
        if np.all(design >= PAPER_SCALE * floor):
            drawn += 1
            yield config.seed, experiment.train, test


def test_the_default_elga_relm_cuts_every_axis_by_78_percent_on_unseen_twins():
    rng = np.random.default_rng()
    seed_note = []
    for seed, train, test in _drawn_twins(rng, 10):
        model = make_method('elga-relm', seed=seed).fit(train.readings, train.measured)
        before = np.sqrt(np.mean((test.measured - model.predict_nominal(test.readings)) ** 2,
                                 axis=0))
        after = np.sqrt(np.mean((test.measured - model.predict(test.readings)) ** 2, axis=0))
        reduction = 100.0 * (1.0 - after / before)
        seed_note.append((seed, np.round(reduction, 1).tolist()))
        assert np.all(reduction >= 78.0), seed_note


def test_joint_space_correction_reaches_the_floor_on_the_non_geometric_twin(tmp_path):
    """Periodic extension-sensor error and boom torsion: lm-relm within 1.3x the floor."""
    for seed in (0, 1, 2):
        twin = RoofBolterTwin(_config('nongeometric', seed=seed, split='pose'))
        experiment = twin.experiment(split='pose')
        train, test = experiment.train, experiment.test
        floor = np.sqrt(np.mean(np.sum(error_floor(test) ** 2, axis=1)))
        lm = make_method('lm', seed=seed).fit(train.readings, train.measured)
        model = make_method('lm-relm', seed=seed).fit(train.readings, train.measured)

        def rms(predicted):
            return np.sqrt(np.mean(np.sum((test.measured - predicted) ** 2, axis=1)))
        assert rms(model.predict(test.readings)) <= 1.3 * floor, seed
        assert rms(model.predict(test.readings)) < rms(lm.predict(test.readings)), seed
        # The sensor's period, found by CV: the twin's is 0.25 m.
        assert model.joint_correction_ is not None
        assert model.joint_correction_.period == 0.25
    # The correction survives its model file, and the report plots it.
    dataset = Dataset(train.stamps, train.readings, train.measured)
    document = model_document(model, dataset, evaluate_model(model, dataset))
    again = model_from_document(json.loads(dumps(document)))
    assert np.array_equal(again.predict(test.readings), model.predict(test.readings))
    page = write_report(again, Dataset(test.stamps, test.readings, test.measured), tmp_path)
    assert 'joint_correction.png' in page.read_text(encoding='utf-8')
    assert (tmp_path / 'joint_correction.png').stat().st_size > 10_000


def test_a_gaussian_process_on_a_small_data_set_carries_its_sigma(monkeypatch):
    """The GP candidate alone against none: chosen where it wins, its sigma in the covariance."""
    monkeypatch.setitem(RESIDUAL_GRID, 'inputs', ())
    monkeypatch.setitem(JOINT_GRID, 'n_knots', ())
    twin = RoofBolterTwin(_config('default', seed=0, split='pose', n_poses=30, n_train=120,
                                  n_test=60))
    experiment = twin.experiment(split='pose')
    train, test = experiment.train, experiment.test
    model = make_method('lm-relm', seed=0).fit(train.readings, train.measured)
    rows = {row['inputs']: row['cv_rmse'] for row in model.residual_cv_}
    assert rows['gaussian-process'] < rows[None] and model.gaussian_process_ is not None
    lm = make_method('lm', seed=0).fit(train.readings, train.measured)
    error = test.measured - model.predict(test.readings)
    assert np.mean(np.sum(error ** 2, axis=1)) < np.mean(
        np.sum((test.measured - lm.predict(test.readings)) ** 2, axis=1))
    # Held-out errors against the predicted covariance: about 3 on average (3 axes).
    covariance = model.position_covariance(test.readings)
    assert 1.0 < np.mean(np.einsum('ni,nij,nj->n', error, np.linalg.inv(covariance),
                                   error)) < 9.0
    dataset = Dataset(train.stamps, train.readings, train.measured)
    again = model_from_document(json.loads(dumps(model_document(model, dataset, {}))))
    assert np.allclose(again.predict(test.readings), model.predict(test.readings), atol=1e-9)
