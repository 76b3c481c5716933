# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Model files: a clear refusal for every way they can be wrong."""

import json

from calib_ros.errors import ModelFileError
from calib_ros.methods.registry import make_method
from calib_ros.workflow.model_io import load_model, model_document, save_model
import pytest


@pytest.fixture(scope='module')
def document(paper_experiment):
    run = paper_experiment
    dataset = run.train.to_dataset()
    model = make_method('elga-relm', seed=0).fit(dataset.joints, dataset.positions)
    return model_document(model, dataset, {})


def _save(tmp_path, document):
    path = tmp_path / 'model.json'
    save_model(document, path)
    return path


def test_document_records_what_a_user_needs(document):
    assert document['format'] == 'calib_ros-model' and document['version'] == 6
    assert document['method'] == 'elga-relm' and document['robot'] == 'roof_bolter'
    assert len(document['data']['sha256']) == 64 and document['data']['n'] == 300
    state = document['model']
    assert state['seed'] == 0 and len(state['parameters']['identified']) == 11
    assert len(state['elga']['history']['optimal']) == 50
    assert len(state['residual']['beta']) == 140
    assert document['created'].endswith('Z')


def _mutated(document, change):
    copy = json.loads(json.dumps(document))
    change(copy)
    return copy


@pytest.mark.parametrize('change, message', [
    (lambda d: d.update(version=7), r'version 7 is not supported; this calib_ros reads'),
    (lambda d: d.update(format='other'), 'not a calib_ros model file'),
    (lambda d: d.pop('method'), 'missing "method"'),
    (lambda d: d.update(method='magic'), "unknown method 'magic'"),
    (lambda d: d.update(robot='kuka_iiwa'), "the model is for robot 'kuka_iiwa'"),
    (lambda d: d['model']['residual'].update(beta=[[0.0]]), r'residual.beta: expected'),
    (lambda d: d['model']['parameters'].update(identified=[0.1] * 3), 'parameters.identified'),
    (lambda d: d['model'].pop('settings'), 'malformed'),
    (lambda d: d['model']['residual'].update(inputs='joints'), 'residual.inputs'),
])
def test_bad_model_files_are_refused(tmp_path, document, change, message):
    path = _save(tmp_path, _mutated(document, change))
    with pytest.raises(ModelFileError, match=message):
        load_model(path)


def test_not_json_and_missing_file(tmp_path):
    path = tmp_path / 'model.json'
    path.write_text('{"format": "calib_ros-model", ', encoding='utf-8')
    with pytest.raises(ModelFileError, match='not a JSON model file'):
        load_model(path)
    with pytest.raises(ModelFileError, match='cannot read the model file'):
        load_model(tmp_path / 'absent.json')


def test_save_is_atomic_and_leaves_no_temporary(tmp_path, document):
    path = _save(tmp_path, document)
    save_model(document, path)
    assert [p.name for p in tmp_path.iterdir()] == ['model.json']
    assert load_model(path).method == 'elga-relm'
