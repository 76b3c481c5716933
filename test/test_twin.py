# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The digital twin: its errors are in the paper's range and its floor is what it claims."""

import dataclasses
from pathlib import Path

from calib_ros.errors import ConfigError
from calib_ros.kinematics.roof_bolter import JOINT_LIMITS, RoofBolterKinematics
from calib_ros.metrics import error_metrics
from calib_ros.sim.twin import (
    error_floor, latin_hypercube, PAPER_TABLE1_PARAMETERS, RoofBolterTwin)
from calib_ros.sim.twin_config import TwinConfig
import numpy as np
from numpy.testing import assert_allclose
import pytest
from scipy.stats import qmc

DEFAULT_YAML = Path(__file__).resolve().parents[1] / 'calib_ros' / 'data' / 'twin_default.yaml'


def test_default_yaml_documents_the_defaults():
    assert TwinConfig.from_yaml(DEFAULT_YAML) == TwinConfig()


def test_protocol_counts_and_sample_split(paper_experiment):
    experiment = paper_experiment
    samples = experiment.all_samples
    assert len(samples.stamps) == 480
    assert sorted(np.bincount(samples.pose_index)) == [6] * 80
    assert len(experiment.train.stamps) == 300 and len(experiment.test.stamps) == 60
    assert experiment.split == 'sample'
    # Stamps are unique, so train and test samples are disjoint.
    assert not set(experiment.train.stamps) & set(experiment.test.stamps)


def test_pose_split_holds_out_whole_poses(pose_split_experiment):
    experiment = pose_split_experiment
    train_poses, test_poses = set(experiment.train.pose_index), set(experiment.test.pose_index)
    assert len(train_poses) == 50 and len(test_poses) == 10
    assert not train_poses & test_poses


def test_errors_before_calibration_are_in_the_papers_range():
    twin = RoofBolterTwin()
    samples = twin.acquire()
    nominal = RoofBolterKinematics().position(samples.readings)
    metrics = error_metrics((samples.measured - nominal) * 1000)
    # Paper, Table 4: RMSE 74 / 32 / 65 mm, MAXE 115 / 49 / 101 mm.
    assert all(10 <= rmse <= 100 for rmse in metrics['rmse']), metrics
    assert 80 <= max(metrics['maxe']) <= 150, metrics


def test_floor_is_backlash_quantization_and_noise_only():
    config = TwinConfig()
    samples = RoofBolterTwin(config).acquire()
    floor = error_metrics(error_floor(samples) * 1000)
    assert all(0.5 < rmse < 5.0 for rmse in floor['rmse']), floor
    quiet = dataclasses.replace(config, backlash=(0.0,) * 6, tracker_noise_std=0.0,
                                sensor_resolution=(0.0,) * 6)
    assert_allclose(error_floor(RoofBolterTwin(quiet).acquire()), 0.0, atol=1e-12)
    quantized = dataclasses.replace(quiet, sensor_resolution=(1e-4,) * 6)
    # A 1e-4 rad step at a 3-4 m lever: a fraction of a millimetre.
    assert 0.02e-3 < np.max(np.abs(error_floor(RoofBolterTwin(quantized).acquire()))) < 1e-3


def test_readings_are_quantized_to_the_sensor_resolution():
    readings = RoofBolterTwin().acquire().readings
    assert_allclose(readings / 1e-4, np.round(readings / 1e-4), atol=1e-6)


def test_tracker_noise_has_the_configured_spread():
    config = dataclasses.replace(TwinConfig(), backlash=(0.0,) * 6, tracker_noise_std=1e-4,
                                 sensor_resolution=(0.0,) * 6)
    floor = error_floor(RoofBolterTwin(config).acquire())
    assert_allclose(floor.std(axis=0), 1e-4, rtol=0.15)


def test_gravity_sag_grows_with_the_boom_extension():
    twin = RoofBolterTwin()
    weightless = RoofBolterTwin(TwinConfig(mast_mass=1e-9, boom_mass=1e-9))
    poses = np.zeros((2, 6))
    poses[:, 2] = [0.1, 0.9]
    sag = twin.mast_end(poses)[:, 2] - weightless.mast_end(poses)[:, 2]
    assert sag[0] < 0 and sag[1] < sag[0], sag


def test_geometry_defaults_to_table1_and_random_is_seeded():
    assert_allclose(RoofBolterTwin().true_parameters, PAPER_TABLE1_PARAMETERS)
    first = RoofBolterTwin(TwinConfig(geometry='random', seed=3)).true_parameters
    again = RoofBolterTwin(TwinConfig(geometry='random', seed=3)).true_parameters
    other = RoofBolterTwin(TwinConfig(geometry='random', seed=4)).true_parameters
    assert_allclose(first, again)
    assert not np.allclose(first, other)


def test_the_latin_hypercube_is_scipys():
    for seed in range(30):
        n, d = int(seed % 7 * 13 + 1), int(seed % 9 + 1)
        points = latin_hypercube(np.random.default_rng(seed), n, d)
        np.testing.assert_array_equal(points, qmc.LatinHypercube(d=d, seed=seed).random(n))
        # One point in each of the n strata of every axis.
        assert points.shape == (n, d) and np.all((points >= 0) & (points < 1))
        assert all(sorted(np.floor(points[:, axis] * n)) == list(range(n))
                   for axis in range(d))


def test_the_twins_plan_is_the_one_scipy_drew_and_leaves_the_generator_as_it_did():
    # SciPy's LatinHypercube given a generator draws from a child of it: so do the twins,
    # whose plans (and every figure drawn after them) stay what they were.
    twin = RoofBolterTwin(TwinConfig(seed=4))
    box = np.asarray(twin.config.workspace)
    for n_poses in (1, 7, 80):
        ours, scipys = np.random.default_rng(11), np.random.default_rng(11)
        poses = twin.plan_poses(n_poses, ours)
        unit = qmc.LatinHypercube(d=6, seed=scipys).random(n_poses)
        np.testing.assert_array_equal(poses, box[:, 0] + unit * (box[:, 1] - box[:, 0]))
        assert ours.uniform() == scipys.uniform() == np.random.default_rng(11).uniform()


def test_the_workspace_must_lie_within_the_machines_limits():
    wide = TwinConfig().workspace[:5] + ((-1.5, 1.5),)
    with pytest.raises(ConfigError, match='within the joint limits of roof_bolter'):
        RoofBolterTwin(TwinConfig(workspace=wide))
    limits = JOINT_LIMITS.copy()
    limits[5] = (-1.55, 1.55)
    twin = RoofBolterTwin(TwinConfig(workspace=wide), RoofBolterKinematics(joint_limits=limits))
    assert np.max(np.abs(twin.acquire().readings[:, 5])) > 1.0


def test_same_seed_same_campaign():
    first, second = RoofBolterTwin().acquire(), RoofBolterTwin().acquire()
    assert np.array_equal(first.measured, second.measured)
    assert np.array_equal(first.readings, second.readings)


@pytest.mark.parametrize('change, message', [
    ({'split': 'random'}, "split: expected 'sample' or 'pose'"),
    ({'sensor_scale': (1.0, 1.0)}, 'sensor_scale: expected 6 finite values'),
    ({'n_train': 400, 'n_test': 100}, 'exceeds the 480 samples'),
    ({'mast_mass': -1.0}, 'mast_mass: expected a positive number'),
    ({'split': 'pose', 'n_train': 301}, 'multiples of repeats'),
])
def test_invalid_config_is_refused_by_name(change, message):
    with pytest.raises(ConfigError, match=message):
        dataclasses.replace(TwinConfig(), **change)


def test_yaml_with_unknown_key_is_refused(tmp_path):
    path = tmp_path / 'twin.yaml'
    path.write_text('seed: 1\nmast_weight: 2000\n', encoding='utf-8')
    with pytest.raises(ConfigError, match=r"unknown keys \['mast_weight'\]"):
        TwinConfig.from_yaml(path)


def test_non_geometric_errors_invert_and_move_the_mast_end():
    from pathlib import Path
    data = Path(__file__).resolve().parents[1] / 'calib_ros' / 'data'
    config = TwinConfig.from_yaml(data / 'twin_nongeometric.yaml')
    assert config.extension_periodic_error == (0.004, 0.25)
    twin, plain = RoofBolterTwin(config), RoofBolterTwin(TwinConfig())
    actual = plain.plan_poses(20, np.random.default_rng(0))
    # The periodic sensor error is inverted exactly (before quantization).
    unquantized = RoofBolterTwin(TwinConfig.from_mapping(
        {**vars(config), 'sensor_resolution': (0.0,) * 6}))
    np.testing.assert_allclose(
        unquantized.actual_from_readings(unquantized.read_sensors(actual)), actual, atol=1e-12)
    readings_shift = twin.read_sensors(actual)[:, 2] - plain.read_sensors(actual)[:, 2]
    assert 0.001 < np.max(np.abs(readings_shift)) <= 0.0041
    # Boom torsion moves the mast end by millimetres.
    moved = np.linalg.norm(twin.mast_end(actual) - plain.mast_end(actual), axis=1)
    assert 0.5e-3 < np.max(moved) < 0.05
