# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Real data: the ABB IRB120 + FARO example, converted and calibrated through the CLI."""

import importlib.util
import json
from pathlib import Path

from calib_ros.cli import main
from calib_ros.kinematics.robot import load_robot
from calib_ros.methods.registry import make_method
from calib_ros.methods.rigid import fit_base_and_tool
from calib_ros.methods.stage_cv import StageMemory
from calib_ros.workflow.dataset import read_csv
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / 'examples' / 'abb_irb120'
DATA = ROOT.parent / 'shared' / 'data' / 'abb-irb120-faro'
pytestmark = pytest.mark.skipif(not DATA.exists(),
                                reason=f'{DATA} absent: ../shared is not checked out')


def _converter():
    """Return examples/abb_irb120/convert.py as a module (its main() is the script's)."""
    spec = importlib.util.spec_from_file_location('irb120_convert', EXAMPLE / 'convert.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope='module')
def split(tmp_path_factory):
    """Convert SMR 1 (982 poses) and split it: even rows train, odd rows test."""
    out = tmp_path_factory.mktemp('irb120')
    assert _converter().main(['--data', str(DATA), '--smr', '1', '--out',
                              str(out / 'all.csv')]) == 0
    dataset = read_csv(out / 'all.csv', load_robot(EXAMPLE / 'irb120.yaml'))
    assert len(dataset) == 982
    rows = np.arange(len(dataset))
    dataset.subset(rows % 2 == 0).to_csv(out / 'train.csv')
    dataset.subset(rows % 2 == 1).to_csv(out / 'test.csv')
    return out, dataset.subset(rows % 2 == 0), dataset.subset(rows % 2 == 1)


def rms_mm(predicted, measured):
    return float(np.sqrt(np.mean(np.sum((predicted - measured) ** 2, axis=1))) * 1e3)


@pytest.fixture(scope='module')
def base_and_target_only(split):
    """Held-out RMS distance of the nominal arm with only the base and the SMR offset fitted."""
    _, train, test = split
    arm = load_robot(EXAMPLE / 'irb120.yaml')
    base, tool, _ = fit_base_and_tool(arm, train.joints, train.positions)
    poses = arm.transform(test.joints)
    predicted = base.apply(poses[:, :3, 3] + poses[:, :3, :3] @ tool)
    return rms_mm(predicted, test.positions)


def test_base_and_target_fit_is_the_data_sets_0_9_mm(base_and_target_only):
    assert 0.8 < base_and_target_only < 1.0


@pytest.mark.parametrize('method', ['adjoint-ridge', 'adjoint-lasso', 'adjoint-elasticnet'])
def test_method_b_beats_the_base_and_target_fit_on_held_out_poses(
        split, base_and_target_only, method, capsys):
    out, _, test = split
    model = out / f'{method}.json'
    assert main(['calibrate', '--data', str(out / 'train.csv'), '--out', str(model),
                 '--method', method, '--robot', str(EXAMPLE / 'irb120.yaml'), '--seed', '0',
                 '--estimate-base', '--estimate-tool']) == 0
    capsys.readouterr()
    assert main(['evaluate', '--model', str(model), '--data', str(out / 'test.csv'),
                 '--robot', str(EXAMPLE / 'irb120.yaml'), '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    held_out = np.sqrt(np.sum(np.square(report['after']['rmse'])))
    assert held_out < 0.6 * base_and_target_only
    document = json.loads(model.read_text(encoding='utf-8'))
    # The SMR sits about 118 mm out along the flange axis (the data set's README).
    assert abs(np.linalg.norm(document['model']['tool']) - 0.1184) < 0.002


def test_converter_refuses_a_missing_directory(tmp_path, capsys):
    assert _converter().main(['--data', str(tmp_path), '--out', str(tmp_path / 'x.csv')]) == 2
    assert 'cannot read' in capsys.readouterr().err


def _held_out_rms(method, train, test, memory=None):
    """Return ``method``'s held-out RMS (mm); ``memory``: a StageMemory the fits share."""
    arm = load_robot(EXAMPLE / 'irb120.yaml')
    # auto with three folds instead of its five: the suite's time (it still picks lm here).
    # In one process: the suite runs a test per core already (test_auto tests the fork pool).
    settings = {'cv_folds': 3} if method == 'auto' else {}
    if memory is not None:
        settings['memory'] = memory
    model = make_method(method, arm, seed=0, estimate_base=True, estimate_tool=True,
                        **settings).fit(train.joints, train.positions)
    return rms_mm(model.predict(test.joints), test.positions)


def _degenerate_splits(dataset):
    """Training sets that cannot identify everything; the rest of the poses tests them."""
    arm = load_robot(EXAMPLE / 'irb120.yaml')
    span = np.diff(arm.joint_limits[0])[0]
    j1 = dataset.joints[:, 0]
    splits = {'joint_1 within 2.5 % of its range':
              np.flatnonzero(np.abs(j1 - np.median(j1)) <= 0.0125 * span)}
    splits['15 poses'] = np.random.default_rng(0).choice(len(dataset), 15, replace=False)
    return splits


@pytest.mark.parametrize('method', ['lm', 'lm-relm', 'adjoint-ridge', 'adjoint-elasticnet',
                                    pytest.param('auto', marks=pytest.mark.heavy)])
def test_no_method_harms_on_degenerate_training_sets(split, method):
    """Item 4 of issue 13: held-out error at most 10 % above the rigid fit's."""
    dataset = read_csv(split[0] / 'all.csv', load_robot(EXAMPLE / 'irb120.yaml'))
    for name, rows in _degenerate_splits(dataset).items():
        train = dataset.subset(rows)
        test = dataset.subset(np.setdiff1d(np.arange(len(dataset)), rows))
        rigid = _held_out_rms('rigid', train, test)
        assert _held_out_rms(method, train, test) <= 1.10 * rigid, name


@pytest.mark.heavy
def test_least_squares_and_auto_on_the_normal_split(split, base_and_target_only):
    _, train, test = split
    # The geometry alone stops at 0.52 mm (its README's quick identification, and lm
    # without its joint compliance stage); the arm's sag under its links' weights is the rest.
    assert _held_out_rms('lm', train, test) <= 0.5
    assert _held_out_rms('auto', train, test) <= 0.5


@pytest.mark.sweep   # ten campaigns of five methods each: the slow tier's
def test_least_squares_on_37_pose_campaigns_is_near_the_best_and_never_above_rigid(split):
    """Issue 27: 10 random 37-pose training sets, the other 945 poses held out."""
    dataset = read_csv(split[0] / 'all.csv', load_robot(EXAMPLE / 'irb120.yaml'))
    rng = np.random.default_rng(2026)
    for index in range(10):
        rows = rng.choice(len(dataset), 37, replace=False)
        train = dataset.subset(rows)
        test = dataset.subset(np.setdiff1d(np.arange(len(dataset)), rows))
        # One memory for the set, as auto gives its candidates: lm, lm-relm and Method B fit
        # the same rigid stage and constant errors on it, and the results are the same fits.
        memory = StageMemory()
        held_out = {method: _held_out_rms(method, train, test,
                                          None if method == 'rigid' else memory)
                    for method in ('rigid', 'lm', 'lm-relm', 'adjoint-ridge', 'adjoint-lasso')}
        assert held_out['lm'] <= held_out['rigid'], (index, held_out)
        assert held_out['lm'] <= 1.05 * min(held_out.values()), (index, held_out)
