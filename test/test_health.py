# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Model health: the rank test's false-alarm rate, its robustness, the stored history."""

import sqlite3

from calib_ros.errors import ConfigError
from calib_ros.kinematics.robot import load_robot
from calib_ros.methods.selection import group_poses
from calib_ros.workflow.dataset import Dataset
from calib_ros.workflow.health import (
    assess, DRIFTING, HealthConfig, HOLDS, lowest_p, NO_LONGER_HOLDS, pose_errors,
    rank_test_greater, UNCHECKED, UNKNOWN, verdicts_along)
from calib_ros.workflow.pairing import Sample
from calib_ros.workflow.recalibration import recalibrate
from calib_ros.workflow.sample_store import SampleStore
from calib_ros.workflow.session import CalibrationSession
import numpy as np
import pytest
from scipy.stats import mannwhitneyu

#: Error distributions an unchanged arm might give: the test must hold for each.
DISTRIBUTIONS = {
    'gaussian': lambda rng, n: rng.normal(size=(n, 3)),
    'heavy-tailed': lambda rng, n: rng.standard_t(2, size=(n, 3)),
    'skewed': lambda rng, n: rng.exponential(size=(n, 3)) * [1.0, 3.0, 0.2],
    'one axis': lambda rng, n: np.c_[rng.normal(size=n), np.zeros((n, 2))],
}


def test_the_rank_test_is_scipys_exact_mann_whitney_u():
    """Sizes of windows and held-out sets, shifts, and ties (values rounded to 0.1)."""
    rng = np.random.default_rng(7)
    for case in range(200):
        m, n = int(rng.integers(1, 41)), int(rng.integers(1, 100))
        tested = rng.normal(size=m) + rng.choice([0.0, 0.5, 2.0])
        expected = rng.standard_t(3, size=n)
        if case % 3 == 0:
            tested, expected = np.round(tested, 1), np.round(expected, 1)
        statistic, p_value = rank_test_greater(tested, expected)
        scipys = mannwhitneyu(tested, expected, alternative='greater', method='exact')
        assert statistic == scipys.statistic, (m, n)
        # Relative, down to the smallest p-values (pytest's default abs would pass any there).
        assert p_value == pytest.approx(scipys.pvalue, rel=1e-12, abs=1e-300), (m, n)
    assert np.isnan(rank_test_greater([1.0, np.nan], [0.5, 2.0])).all()


@pytest.mark.parametrize('name', sorted(DISTRIBUTIONS))
@pytest.mark.parametrize('n_reference', [4, 16, 60])
def test_false_alarm_rate_is_at_most_alpha_on_an_unchanged_arm(name, n_reference):
    draw = DISTRIBUTIONS[name]
    alpha = 0.05
    config = HealthConfig(warn_alpha=alpha, error_alpha=alpha / 10)
    rng = np.random.default_rng(n_reference)
    trials = 1500
    alarms = sum(assess(draw(rng, n_reference) * 1e-3, draw(rng, 10) * 1e-3,
                        config=config).verdict != HOLDS for _ in range(trials))
    # The exact test's rate is alpha or below (ties and discreteness only lower it); 3 sigma.
    assert alarms / trials <= alpha + 3 * np.sqrt(alpha * (1 - alpha) / trials)


def test_one_wild_dwell_does_not_turn_the_verdict():
    turned = 0
    tested = 0
    for seed in range(300):
        rng = np.random.default_rng(seed)
        reference, checks = rng.normal(size=(16, 3)), rng.normal(size=(10, 3))
        if assess(reference, checks).verdict != HOLDS:
            continue
        tested += 1
        checks[rng.integers(10)] *= 1e4   # a dwell on the wrong target, say
        turned += assess(reference, checks).verdict != HOLDS
    assert tested > 290 and turned == 0


@pytest.mark.parametrize('seed', range(5))
def test_a_change_turns_the_verdict_within_a_window_and_no_longer_holds_stays(seed):
    rng = np.random.default_rng(seed)
    reference = rng.normal(size=(16, 3)) * 1e-3
    before = rng.normal(size=(30, 3)) * 1e-3
    window = HealthConfig().window
    # Errors three times as large: drifting within a window; ten times: no longer holds.
    drifting = verdicts_along(reference, np.r_[before, 3 * rng.normal(size=(30, 3)) * 1e-3])
    knocked = verdicts_along(reference, np.r_[before, 10 * rng.normal(size=(30, 3)) * 1e-3])
    for verdicts in (drifting, knocked):
        assert verdicts[:4] == [UNCHECKED] * 4
        assert set(verdicts[4:30]) <= {HOLDS, DRIFTING}   # a false WARN may happen: rate 1e-3
    assert {DRIFTING, NO_LONGER_HOLDS} & set(drifting[30:30 + window])
    turned = knocked.index(NO_LONGER_HOLDS)
    assert 30 < turned <= 30 + window
    assert set(knocked[turned:]) == {NO_LONGER_HOLDS}


def test_the_history_is_assessed_once_whatever_its_batches():
    rng = np.random.default_rng(3)
    reference, errors = rng.normal(size=(8, 3)), rng.normal(size=(40, 3)) * [1.0] * 3
    errors[25:] *= 4
    whole = verdicts_along(reference, errors)
    first = verdicts_along(reference, errors[:17])
    assert first + verdicts_along(reference, errors, previous=first) == whole


@pytest.mark.parametrize('n_reference', [3, 5, 6, 8, 16, 200])
def test_the_window_grows_until_an_error_is_possible(n_reference):
    config = HealthConfig()
    window = config.window_for(n_reference)
    assert window >= config.window
    reachable = lowest_p(window, n_reference) <= config.error_alpha
    assert reachable or window == config.max_window
    if reachable and window > config.window:
        assert lowest_p(window - 1, n_reference) > config.error_alpha
    # Every check above every held-out pose: the smallest p-value, an ERROR where reachable.
    verdict = assess(np.ones((n_reference, 3)) * 1e-3, np.ones((window, 3)) * 1.0)
    assert verdict.error_reachable == reachable
    assert verdict.verdict == (NO_LONGER_HOLDS if reachable else DRIFTING)
    assert verdict.p_value == pytest.approx(lowest_p(window, n_reference))


def test_the_verdict_names_its_figures_and_the_worst_checks():
    reference = np.array([[1e-3, 0, 0], [0, 2e-3, 0], [0, 0, 3e-3]] * 4)
    checks = np.array([[0, 0, 1e-3]] * 9 + [[0, 5e-3, 0]])
    verdict = assess(reference, checks, sample_ids=np.arange(100, 110),
                     joints=np.arange(20.0).reshape(10, 2))
    data = verdict.to_dict()
    assert data['checks'] == 10 and data['window'] == 10
    assert data['rms_mm'] == pytest.approx(np.sqrt((9 * 1 + 25) / 10))
    assert data['expected_rms_mm'] == pytest.approx(np.sqrt((1 + 4 + 9) / 3))
    assert data['worst'][0] == {'sample_id': 109, 'error_mm': pytest.approx(5.0),
                                'joints': [18.0, 19.0]}
    assert len(data['worst']) == 5
    assert 0 < data['statistic']['p_value'] <= 1
    assert data['threshold'] == {'warn_p': 1e-3, 'error_p': 1e-5, 'error_reachable': True}
    assert assess(None, checks).verdict == UNKNOWN
    assert assess(None, checks).to_dict()['rms_mm'] is None


def test_settings_that_cannot_work_are_refused():
    for bad in ({'min_checks': 0}, {'min_checks': 11}, {'warn_alpha': 1e-6},
                {'error_alpha': 0.0}, {'window': 50}):
        with pytest.raises(ConfigError):
            HealthConfig(**bad)


def test_the_reference_is_one_dwell_per_pose():
    errors = np.array([[1.0, 0, 0], [3.0, 0, 0], [0, 2.0, 0], [0, 4.0, 0]])
    assert pose_errors(errors, [5, 5, 2, 2]).tolist() == [[0, 2.0, 0], [1.0, 0, 0]]


def _sample(joints, position, stamp_ns):
    return Sample(stamp_ns, stamp_ns + 10, np.asarray(joints, float), np.asarray(position, float),
                  3, 5, 'auto', 1e-5)


class _Offset:
    """A model that predicts the measured points of a known arm plus an offset."""

    def __init__(self, offset):
        self.offset = np.asarray(offset)

    def predict(self, joints):
        return np.asarray(joints)[:, :3] + self.offset


def test_the_history_survives_a_restart_and_a_recalibration_or_a_heal_starts_a_new_one(
        tmp_path):
    robot = load_robot('kuka_lbr_iiwa_7_r800')
    rng = np.random.default_rng(0)
    session = CalibrationSession(tmp_path, robot)
    store = session.store
    for i in range(5):
        store.append(_sample(rng.uniform(-1, 1, 7), rng.normal(size=3), i * 100))
    reference = rng.normal(size=(8, 3)) * 1e-3
    model = _Offset([0.0, 0.0, 0.0])
    assert store.activate('model-a') == 5
    assert session.check(model, 'model-a', reference).checks == 0
    for i in range(5, 12):
        joints = rng.uniform(-1, 1, 7)
        store.append(_sample(joints, joints[:3] + rng.normal(size=3) * 1e-3, i * 100))
    first = session.check(model, 'model-a', reference)
    assert first.checks == 7 and first.verdict == HOLDS
    session.close()

    session = CalibrationSession(tmp_path, robot)   # a restart
    assert session.store.activate('model-a') == 5   # its history goes on
    joints = rng.uniform(-1, 1, 7)
    session.store.append(_sample(joints, joints[:3] + 0.5, 1200))   # a wild one
    again = session.check(model, 'model-a', reference)
    assert again.checks == 8 and again.worst[0]['sample_id'] == 13
    ids, _, _, errors, verdicts = session.store.checks('model-a')
    assert ids.tolist() == list(range(6, 14)) and len(verdicts) == 8
    np.testing.assert_allclose(errors[-1], [0.5] * 3)
    assert session.store.activate('model-b') == 13   # a recalibration: a new history
    assert session.check(_Offset([0.0] * 3), 'model-b', reference).checks == 0
    # A heal of model-b on its checks, and its own history from the heal on.
    for i in range(13, 16):
        joints = rng.uniform(-1, 1, 7)
        session.store.append(_sample(joints, joints[:3] + 0.01, i * 100))
    assert session.check(_Offset([0.0] * 3), 'model-b', reference).checks == 3
    session.store.record_heal('healed-c', 'model-b', [14, 15, 16], 'x zero +10 mm')
    assert session.store.activate('healed-c') == 16
    session.close()

    session = CalibrationSession(tmp_path, robot)   # a restart after the heal
    assert session.store.heal_of('healed-c') == {
        'model_id': 'healed-c', 'from_model_id': 'model-b', 'first_sample_id': 14,
        'last_sample_id': 16, 'n_dwells': 3, 'change': 'x zero +10 mm'}
    assert session.store.heal_of('model-b') is None
    # Both histories are kept: model-b's checks as they were; the healed model starts afresh,
    # so no heal is ever made again on the dwells that made this one.
    assert session.store.checks('model-b')[0].tolist() == [14, 15, 16]
    assert session.store.activate('healed-c') == 16
    assert session.check(_Offset([0.01] * 3), 'healed-c', reference).checks == 0
    session.close()


def test_a_store_from_before_the_health_tables_opens_and_keeps_its_samples(tmp_path):
    path = tmp_path / 'samples.sqlite3'
    # The store as schema version 1 first wrote it: meta and samples only.
    db = sqlite3.connect(path)
    db.execute('CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT)')
    db.execute('CREATE TABLE samples ( id INTEGER PRIMARY KEY AUTOINCREMENT, stamp_start_ns '
               'INTEGER NOT NULL, stamp_end_ns INTEGER NOT NULL, joints TEXT NOT NULL, x REAL '
               'NOT NULL, y REAL NOT NULL, z REAL NOT NULL, n_joint_states INTEGER NOT NULL, '
               'n_points INTEGER NOT NULL, source TEXT NOT NULL, point_spread REAL NOT NULL)')
    db.executemany('INSERT INTO meta VALUES (?, ?)', [
        ('schema_version', '1'), ('joint_names', 'q1,q2')])
    db.execute("INSERT INTO samples VALUES (NULL, 1, 2, '0.1,0.2', 1.0, 2.0, 3.0, 4, 5, 'auto',"
               ' 0.0)')
    db.commit()
    db.close()
    store = SampleStore(path, ('q1', 'q2'), ('revolute', 'revolute'))
    assert len(store) == 1 and store.activate('m') == 1
    store.append(_sample([0.3, 0.4], [1.0, 1.0, 1.0], 10))
    ids, joints, positions = store.unchecked('m')
    assert ids.tolist() == [2] and joints.tolist() == [[0.3, 0.4]]
    store.close()


def test_a_recalibration_keeps_its_held_out_pose_errors_in_the_model_file():
    robot = load_robot('kuka_lbr_iiwa_7_r800')
    rng = np.random.default_rng(1)
    poses = rng.uniform(-1.0, 1.0, (40, 7))
    joints = np.repeat(poses, 2, axis=0)
    positions = robot.transform(joints)[:, :3, 3] + rng.normal(size=(80, 3)) * 1e-4
    dataset = Dataset(np.arange(80.0), joints, positions, robot.joint_names, robot.joint_types)
    result = recalibrate(dataset, method='rigid', robot=robot, seed=2)
    reference = np.array(result.document['validation']['pose_errors_m'])
    labels = group_poses(joints, 0.02)
    assert reference.shape == (result.report['n_test_poses'], 3)
    test = result.test
    expected = pose_errors(test.positions - result.model.predict(test.joints),
                           labels[result.test_rows])
    np.testing.assert_allclose(reference, expected)
