# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
A method added by one class and its spec, in this file alone, is everywhere a method is.

The toy method places nothing and learns one constant: the mean of the nominal arm's errors,
shrunk by its one setting. Once registered it is an option of the command line, a parameter
of the calibrator, a candidate of auto's race, a model file that reads back, and lines of
the report; unregistered, it is gone again.
"""

import json

from calib_ros.cli import main
from calib_ros.cli.common import method_settings_of
from calib_ros.cli.parser import build_parser
from calib_ros.errors import ModelFileError
from calib_ros.methods import catalog
from calib_ros.methods.arm_forms import serial_arm
from calib_ros.methods.auto import AutoCalibration, race_candidates
from calib_ros.methods.registry import method_names
from calib_ros.methods.spec import MethodSpec, RaceEntry, Setting
from calib_ros.metrics import MM
from calib_ros.ros.nodes.calibrator import CalibratorNode
from calib_ros.sim.arm_twin import ArmTwin, ArmTwinConfig
from calib_ros.workflow.dataset import read_csv
from calib_ros.workflow.model_io import load_model
import numpy as np
import pytest
from rclpy.parameter import Parameter
from sklearn.base import BaseEstimator, clone
from sklearn.utils.validation import check_is_fitted


class ConstantOffsetCalibration(BaseEstimator):
    """The nominal arm plus ``shrink`` times the mean of its errors: a method in one class."""

    method = 'toy-offset'

    def __init__(self, arm=None, shrink=1.0, seed=None):
        self.arm = arm
        self.shrink = shrink
        self.seed = seed

    @property
    def kinematics(self):
        return serial_arm(self.arm)

    def fit(self, joints, measured, sessions=None):
        errors = np.asarray(measured) - self.kinematics.position(np.asarray(joints))
        self.offset_ = self.shrink * errors.mean(axis=0)
        self.seed_ = None   # it draws nothing
        return self

    def predict_nominal(self, joints):
        return self.kinematics.position(np.atleast_2d(joints))

    def predict(self, joints):
        check_is_fitted(self, 'offset_')
        return self.predict_nominal(joints) + self.offset_

    predict_geometric = predict

    def to_dict(self):
        return {'settings': {'shrink': self.shrink}, 'offset': self.offset_.tolist()}

    @classmethod
    def from_dict(cls, state, method, kinematics=None):
        try:
            model = cls(kinematics, **state['settings'])
            model.offset_ = np.asarray(state['offset'], dtype=float).reshape(3)
            model.seed_ = None
        except (KeyError, TypeError, ValueError) as err:
            raise ModelFileError(f'{method} model: malformed ({err!r})') from err
        return model

    def summary_lines(self, warnings=True):
        return [f'toy-offset: constant offset {np.round(self.offset_ * MM, 2).tolist()} mm']


SHRINK = Setting('toy_shrink', 1.0, 'the share of the mean error kept.', '--toy-shrink',
                 'shrink', low=0.0, high=1.0)


@pytest.fixture
def toy():
    catalog.register(MethodSpec(
        'toy-offset', lambda robot=None, **arguments: ConstantOffsetCalibration(robot,
                                                                                **arguments),
        ConstantOffsetCalibration.from_dict, settings=(SHRINK,), race=(RaceEntry(0.5),)))
    yield
    catalog.unregister('toy-offset')
    assert 'toy-offset' not in method_names()


def test_the_toy_method_is_an_option_a_model_file_and_lines_of_the_report(
        toy, tmp_path, capsys):
    assert main(['simulate', '--out', str(tmp_path), '--seed', '3', '--split', 'pose']) == 0
    args = build_parser().parse_args(['calibrate', '--data', 'train.csv', '--out', 'm.json',
                                      '--method', 'toy-offset', '--toy-shrink', '0.5'])
    assert method_settings_of(args) == {'shrink': 0.5, 'seed': args.seed}
    model_path = tmp_path / 'toy.json'
    capsys.readouterr()
    assert main(['calibrate', '--data', str(tmp_path / 'train.csv'), '--out', str(model_path),
                 '--method', 'toy-offset', '--toy-shrink', '0.5']) == 0
    assert 'toy-offset: constant offset' in capsys.readouterr().out
    document = json.loads(model_path.read_text(encoding='utf-8'))
    assert document['method'] == 'toy-offset' and document['model']['settings'] == \
        {'shrink': 0.5}
    # Read back, it predicts what half of the training set's mean error says.
    train, test = read_csv(tmp_path / 'train.csv'), read_csv(tmp_path / 'test.csv')
    model = load_model(model_path)
    mean_error = np.mean(train.positions - model.predict_nominal(train.joints), axis=0)
    np.testing.assert_allclose(model.offset_, 0.5 * mean_error, rtol=1e-12)
    np.testing.assert_allclose(model.predict(test.joints),
                               model.predict_nominal(test.joints) + 0.5 * mean_error,
                               rtol=1e-12)
    assert main(['evaluate', '--model', str(model_path), '--data',
                 str(tmp_path / 'test.csv')]) == 0
    assert 'toy-offset model' in capsys.readouterr().out
    report = tmp_path / 'report'
    assert main(['report', '--model', str(model_path), '--data', str(tmp_path / 'test.csv'),
                 '--out', str(report)]) == 0
    assert 'toy-offset: constant offset' in (report / 'index.html').read_text(encoding='utf-8')


@pytest.mark.heavy
def test_the_toy_method_races_in_auto_and_clones_as_an_estimator(toy):
    twin = ArmTwin(ArmTwinConfig(n_poses=30, seed=5))
    labels = [label for label, _ in race_candidates(twin.nominal)]
    assert labels[:2] == ['rigid', 'toy-offset']
    joints, measured = twin.experiment()
    auto = AutoCalibration(twin.nominal, candidates=('rigid', 'toy-offset', 'lm'), seed=0,
                           cv_folds=3).fit(joints, measured)
    rows = {row['method']: row for row in auto.ranking_}
    assert rows['toy-offset']['cv_rmse'] is not None, rows['toy-offset']
    assert any(line.startswith('  toy-offset: ') for line in auto.summary_lines())
    copy = clone(ConstantOffsetCalibration(twin.nominal, shrink=0.25))
    assert copy.get_params()['shrink'] == 0.25


def test_the_toy_method_is_a_parameter_of_the_calibrator(toy, graph, tmp_path):
    node = graph.add(CalibratorNode(parameter_overrides=[
        Parameter('data_dir', value=str(tmp_path)), Parameter('method', value='toy-offset'),
        Parameter('toy_shrink', value=0.25)]))
    descriptor = node.describe_parameter('toy_shrink')
    assert descriptor.description.startswith('toy-offset: the share of the mean error kept.')
    assert descriptor.floating_point_range[0].to_value == 1.0
    assert node._method_settings() == {'shrink': 0.25}
    refused = node.set_parameters([Parameter('toy_shrink', value=2.0)])[0]
    assert not refused.successful
    assert 'toy-offset' in node.describe_parameter('method').description   # One of: ...
