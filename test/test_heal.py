# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Heal: one change found from check dwells, only where the dwells support it, never on none.

The arm is the iiwa twin (calib_ros's ArmTwin: constant errors, gravity on elastic joints,
a tracker's noise), calibrated by ``lm`` on a campaign of its own, then knocked: a joint's
reading shifted, the tool point moved, or two joints at once.
"""

import copy

from calib_ros.errors import CalibrationError, ModelFileError
from calib_ros.kinematics.poe import iiwa7_arm
from calib_ros.methods.healed import Change, HealedModel
from calib_ros.ros.calibrator.heal import change_dwells
from calib_ros.sim.protocol import make_twin
from calib_ros.workflow.dataset import Dataset
from calib_ros.workflow.heal import heal, heal_detached, MIN_DWELLS
from calib_ros.workflow.health import DRIFTING, HOLDS, NO_LONGER_HOLDS, UNCHECKED
from calib_ros.workflow.model_io import model_from_document
from calib_ros.workflow.recalibration import recalibrate
import numpy as np
import pytest


@pytest.fixture(scope='module')
def calibrated():
    """Return (twin, recalibration) of the iiwa twin's 60-pose campaign, lm."""
    arm = iiwa7_arm()
    twin = make_twin(arm, seed=3)
    rng = np.random.default_rng(3)
    joints = twin.plan_poses(60, rng)
    measured = twin.measure(joints, rng)
    dataset = Dataset(12.0 * np.arange(1, 61), joints, measured, arm.joint_names,
                      arm.joint_types)
    return twin, recalibrate(dataset, 'lm', {'compliance': False}, robot=arm, seed=3)


def _checks(twin, count, seed, joint_shift=(), tool_shift=None):
    """Return the readings and points of ``count`` check dwells of the knocked twin."""
    rng = np.random.default_rng(seed)
    joints = twin.plan_poses(count, rng)
    actual = joints.copy()
    for joint, shift in joint_shift:
        actual[:, joint] += shift
    points = twin.measure(actual, rng)
    if tool_shift is not None:
        points = points + twin.true_arm.transform(actual)[:, :3, :3] @ np.asarray(tool_shift)
    return joints, points


def _reference(result):
    return np.array(result.document['validation']['pose_errors_m'])


def test_a_joint_zero_knock_is_found_and_healed_back_to_the_arm_before_it(calibrated):
    twin, result = calibrated
    joints, points = _checks(twin, 14, 1, joint_shift=[(3, 0.002)])
    healed = heal(result.model, joints, points, _reference(result))
    assert healed.success, healed.message
    assert healed.change == Change('joint_zero', 3)
    assert healed.delta[0] == pytest.approx(0.002, abs=2e-4)
    assert healed.text.startswith('a4 zero +2.0 mrad (sigma ') and healed.message.startswith(
        'healed: a4 zero')
    # On fresh poses of the knocked arm, the healed model is as good as the model was before.
    test, truth = _checks(twin, 200, 2, joint_shift=[(3, 0.002)])
    before_knock = _checks(twin, 200, 2)[1]

    def rms(model, points):
        return np.sqrt(np.mean(np.sum((model.predict(test) - points) ** 2, axis=1)))
    assert rms(healed.model, truth) < 1.1 * rms(result.model, before_knock)
    assert rms(result.model, truth) > 3 * rms(result.model, before_knock)


def test_a_moved_tool_point_is_found(calibrated):
    twin, result = calibrated
    joints, points = _checks(twin, 16, 4, tool_shift=(0.003, -0.002, 0.001))
    healed = heal(result.model, joints, points, _reference(result))
    assert healed.success and healed.change == Change('tool_point'), healed.message
    np.testing.assert_allclose(healed.delta, (0.003, -0.002, 0.001), atol=3e-4)


def test_an_unchanged_arm_is_never_healed(calibrated):
    twin, result = calibrated
    for seed in range(5):
        joints, points = _checks(twin, 25, 10 + seed)
        healed = heal(result.model, joints, points, _reference(result))
        assert not healed.success and healed.model is None, healed.message


def test_too_few_dwells_say_how_many_more_are_needed(calibrated):
    twin, result = calibrated
    joints, points = _checks(twin, MIN_DWELLS - 2, 5, joint_shift=[(3, 0.002)])
    healed = heal(result.model, joints, points, _reference(result))
    assert not healed.success and healed.dwells_needed == 2
    assert healed.message == (f'{MIN_DWELLS - 2} check dwells tell nothing of a change: at '
                              f'least {MIN_DWELLS} are needed, 2 more')
    # A knock too small for the dwells: the message gives the count its spread asks for.
    joints, points = _checks(twin, MIN_DWELLS, 6, joint_shift=[(3, 2e-5)])
    small = heal(result.model, joints, points, _reference(result))
    assert not small.success and small.message.startswith('too few check dwells to heal')
    assert 'more are needed' in small.message or 'no change is seen yet' in small.message


def test_checks_that_one_change_does_not_explain_are_left_to_a_recalibration(calibrated):
    twin, result = calibrated
    joints, points = _checks(twin, 25, 7, joint_shift=[(1, 0.004), (5, -0.006)],
                             tool_shift=(0.004, 0.0, -0.003))
    healed = heal(result.model, joints, points, _reference(result))
    assert not healed.success
    assert healed.message.startswith(f'{NO_LONGER_HOLDS}: the checks do not support one '
                                     'change') or 'cannot tell' in healed.message, \
        healed.message


def test_a_healed_model_file_round_trips_and_a_heal_of_a_heal_nests(calibrated):
    twin, result = calibrated
    joints, points = _checks(twin, 14, 1, joint_shift=[(3, 0.002)])
    document, model_id, answer = heal_detached(result.document, joints, points, twin.nominal)
    assert answer['success'] and model_id.startswith('healed-')
    assert document['validation'] == result.document['validation']
    assert document['healed_from']['n_dwells'] == 14
    healed = model_from_document(document, twin.nominal)
    assert isinstance(healed, HealedModel) and healed.method == 'healed'
    np.testing.assert_allclose(healed.predict(joints),
                               result.model.predict(joints + [0, 0, 0, answer['change'][
                                   'delta'][0], 0, 0, 0]), atol=1e-12)
    # A second knock, healed on the healed model: the file holds both changes.
    joints, points = _checks(twin, 16, 8, joint_shift=[(3, 0.002), (0, -0.003)])
    again, _, answer = heal_detached(document, joints, points, twin.nominal)
    assert answer['success'] and answer['change']['joint'] == 0, answer['message']
    nested = model_from_document(again, twin.nominal)
    assert isinstance(nested.inner, HealedModel) and nested.inner.change == Change(
        'joint_zero', 3)
    with pytest.raises(CalibrationError, match='made by a heal'):
        nested.fit(joints, points)


def test_the_dwells_since_the_change_start_with_the_window_that_turned_the_verdict():
    ids = np.arange(101, 131)
    verdicts = [UNCHECKED] * 4 + [HOLDS] * 16 + [DRIFTING] * 3 + [NO_LONGER_HOLDS] * 7
    rows = change_dwells(ids, verdicts, 10)
    # The first test to turn it was the 21st check's, over checks 12 to 21.
    assert ids[rows].tolist() == list(range(112, 131))
    # Never held (activated on the changed arm), or never turned: all of them.
    assert len(change_dwells(ids, [UNCHECKED] * 4 + [NO_LONGER_HOLDS] * 26, 10)) == 30
    assert len(change_dwells(ids, [UNCHECKED] * 4 + [HOLDS] * 26, 10)) == 30


def test_a_malformed_healed_model_file_is_refused_saying_what(calibrated):
    twin, result = calibrated
    joints, points = _checks(twin, 14, 1, joint_shift=[(3, 0.002)])
    document, _, _ = heal_detached(result.document, joints, points, twin.nominal)
    for change, message in ((lambda state: state.update(inner_method='nonsense'),
                             "inner_method must name a method, got 'nonsense'"),
                            (lambda state: state.update(delta=[0.1, 0.2]),
                             "expected 1 finite values of a 'joint_zero'"),
                            (lambda state: state.pop('change'), 'malformed')):
        bad = copy.deepcopy(document)
        change(bad['model'])
        with pytest.raises(ModelFileError, match=message):
            model_from_document(bad, twin.nominal)
