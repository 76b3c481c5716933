# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Model files of older versions, as calib_ros wrote them, still load and predict what they did.

``test/data/model_v1/`` holds files written by earlier commits of calib_ros (each names its
commit), before the stage gates, the CV's choice of inputs, the least squares' prior and the
same-fold compliance comparison; ``test/data/model_v2/`` files of version 2, before the gates
judged beyond the trained ranges; ``test/data/model_v3/`` files of version 3, whose gates
said true or false where ELGA's listed the stages kept; ``test/data/model_v4/`` files of
version 4 of arms with a prismatic joint (the torso arm, and the roof bolter's POE arm),
whose constant errors held its scale at nominal, one of them healed; ``test/data/model_v5/``
files of version 5 of the torso arm's least squares, before the once-per-turn reading
errors. Each with the points its commit's code predicted at 8 readings.
"""

import copy
import json
from pathlib import Path

from calib_ros.errors import ModelFileError
from calib_ros.kinematics.robot import load_robot
from calib_ros.workflow.model_io import migrate, model_from_document, VERSION
import numpy as np
from numpy.testing import assert_allclose
import pytest

ROOT = Path(__file__).resolve().parents[1]
FILES = [path for version in (1, 2, 3, 4, 5)
         for path in sorted((ROOT / 'test' / 'data' / f'model_v{version}').glob('*.json'))]


def _name(path) -> str:
    return f'{path.parent.name}/{path.stem}'


def _fixture(path):
    fixture = json.loads(path.read_text(encoding='utf-8'))
    source = fixture['robot']
    robot = load_robot(source if source == 'roof_bolter' else str(ROOT / source))
    return fixture, robot


@pytest.mark.parametrize('path', FILES, ids=_name)
def test_an_older_file_predicts_what_its_commit_predicted(path):
    fixture, robot = _fixture(path)
    document = fixture['model_file']
    assert document['version'] == int(path.parent.name[-1]) < VERSION
    model = model_from_document(document, robot)
    assert_allclose(model.predict(np.array(fixture['joints'])), fixture['predicted'],
                    rtol=0, atol=1e-12)
    assert model.summary_lines()   # the summary reads the migrated state too


@pytest.mark.parametrize('path', FILES, ids=_name)
def test_migrate_brings_an_older_file_to_the_current_layout_and_leaves_the_file_alone(path):
    fixture, _ = _fixture(path)
    document = fixture['model_file']
    before = copy.deepcopy(document)
    migrated = migrate(document)
    assert document == before   # a copy: the caller's document is not changed
    assert migrated['version'] == VERSION == 6
    state = migrated['model']
    while migrated['method'] == 'healed' and 'inner' in state:
        state = state['inner']   # a healed model's inner model is brought too
    gate = state['stage_cv']
    # Every gate lists the stages it kept, from the base stage up.
    assert gate is None or (isinstance(gate['kept'], list)
                            and gate['kept'][0] in ('rigid', 'nominal'))
    assert migrate(migrated) is migrated   # a current file goes through as it is


def test_a_current_file_is_read_strictly(tmp_path):
    # Version 3 holds every key: a key missing from it is a malformed file, not an old one.
    fixture, robot = _fixture(next(p for p in FILES if p.stem == 'elga-relm'))
    document = migrate(fixture['model_file'])
    del document['model']['stage_cv']
    with pytest.raises(ModelFileError, match='malformed'):
        model_from_document(document, robot)


def test_a_version_3_gate_that_kept_nothing_lists_the_rigid_fit_alone():
    fixture, robot = _fixture(ROOT / 'test' / 'data' / 'model_v3' / 'lm.json')
    document = copy.deepcopy(fixture['model_file'])
    gate = document['model']['stage_cv']
    assert gate['kept'] is True
    assert migrate(document)['model']['stage_cv']['kept'] == ['rigid', 'constant_errors']
    gate['kept'] = False
    assert migrate(document)['model']['stage_cv']['kept'] == ['rigid']
    del gate['kept']
    with pytest.raises(ModelFileError, match='malformed'):
        model_from_document(document, robot)


def test_a_version_4_serial_arm_gains_each_prismatic_joints_scale_held_at_nominal():
    fixture, robot = _fixture(ROOT / 'test' / 'data' / 'model_v4' / 'lm-torso.json')
    old = fixture['model_file']['model']['parameters']
    parameters = migrate(fixture['model_file'])['model']['parameters']
    scale = f'{robot.joint_names[0]}.scale'
    assert robot.joint_types[0] == 'prismatic' and scale not in old['names']
    assert parameters['names'] == old['names'] + [scale]
    assert parameters['identified'][-1] == 0.0 and parameters['std'][-1] == 0.0
    correlation = np.array(parameters['correlation'])
    assert_allclose(correlation[:-1, :-1], old['correlation'])
    assert correlation[-1, -1] == 1.0 and not correlation[-1, :-1].any()
    model = model_from_document(fixture['model_file'], robot)
    assert model.constant_fit_.x.size == len(parameters['names'])
