# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""auto: a candidate that fails is ranked out with its reason, and the race is by the whole CV."""

from calib_ros.errors import CalibrationError, ConfigError
from calib_ros.kinematics.poe import iiwa7_arm
from calib_ros.methods import catalog
from calib_ros.methods.auto import AutoCalibration
from calib_ros.methods.contract import NotFittedError
from calib_ros.methods.race import Race
from calib_ros.methods.registry import make_method
from calib_ros.methods.rigid import RigidCalibration
from calib_ros.methods.spec import MethodSpec
from calib_ros.sim.arm_twin import ArmTwin, ArmTwinConfig
import numpy as np
import pytest


class _BrokenInFold(RigidCalibration):
    """The rigid fit, but failing as a bug would on training sets of fewer than 20 poses."""

    def fit(self, joints, measured, sessions=None):
        if len(joints) < 20:
            raise IndexError('index 0 is out of bounds for axis 1 with size 0')
        return super().fit(joints, measured)


@pytest.fixture
def broken():
    """Register the method 'broken' (a placing method, as the rigid fit) for one test."""
    catalog.register(MethodSpec('broken', lambda robot=None, **kw: _BrokenInFold(
        robot, kw.get('estimate_base', False), kw.get('estimate_tool', False)),
        RigidCalibration.from_dict, places_frames=True))
    yield
    catalog.unregister('broken')


@pytest.fixture(scope='module')
def campaign():
    twin = ArmTwin(ArmTwinConfig(n_poses=30, seed=4, tracker_rotation=(0.1, 0.0, 0.5),
                                 tracker_translation=(1.0, 0.5, 0.2)))
    return twin.nominal, *twin.experiment()


@pytest.mark.heavy
def test_a_candidate_that_fails_a_fold_with_any_exception_is_ranked_out_with_its_reason(
        campaign, broken):
    arm, joints, measured = campaign
    auto = AutoCalibration(arm, candidates=('broken', 'rigid', 'adjoint-ridge'),
                           estimate_base=True, estimate_tool=True, seed=0, cv_folds=3)
    auto.fit(joints[:24], measured[:24])
    rows = {row['method']: row for row in auto.ranking_}
    assert rows['broken']['cv_rmse'] is None
    assert rows['broken']['stopped'] == ('failed in fold 1: IndexError: index 0 is out of '
                                         'bounds for axis 1 with size 0')
    assert auto.chosen_label_ == 'adjoint-ridge'
    text = '\n'.join(auto.summary_lines())
    assert 'broken: no CV; failed in fold 1: IndexError' in text


@pytest.mark.heavy
def test_forked_processes_rank_and_choose_as_one_process_does(campaign, broken):
    """n_jobs > 1 (the command line's --jobs): the same ranking, choice and failures."""
    arm, joints, measured = campaign
    fitted = {}
    for jobs in (1, 2):
        fitted[jobs] = AutoCalibration(
            arm, candidates=('broken', 'rigid', 'adjoint-ridge'), estimate_base=True,
            estimate_tool=True, seed=0, cv_folds=4, n_jobs=jobs).fit(joints[:24], measured[:24])
    assert fitted[2].ranking_ == fitted[1].ranking_
    stopped = {row['method']: row['stopped'] for row in fitted[2].ranking_}
    assert stopped['broken'].startswith('failed in fold 1: IndexError')
    assert stopped['rigid'].startswith('dropped after 3 folds')   # the race ran in the pool
    assert fitted[2].chosen_label_ == fitted[1].chosen_label_
    np.testing.assert_array_equal(fitted[2].predict(joints), fitted[1].predict(joints))


@pytest.mark.heavy
def test_a_candidate_is_an_estimator_that_each_fit_clones_with_autos_settings(campaign):
    arm, joints, measured = campaign
    cubic = make_method('adjoint-ridge', arm, degree=3)
    auto = AutoCalibration(arm, candidates=(('cubic', cubic),), estimate_base=True,
                           estimate_tool=True, seed=7, cv_folds=3).fit(joints, measured)
    assert auto.chosen_label_ == 'cubic' and [row['method'] for row in auto.ranking_] == [
        'cubic']
    chosen = auto.chosen_.get_params()
    assert (chosen['degree'], chosen['seed'], chosen['estimate_base'],
            chosen['estimate_tool']) == (3, 7, True, True)
    # The estimator given is left as it was given: each fit is on a clone of it.
    assert cubic.get_params()['seed'] is None and cubic.get_params()['estimate_base'] is False
    with pytest.raises(NotFittedError):
        cubic.predict(joints)


@pytest.mark.parametrize('candidates, message', [
    (('nope',), "'nope' is neither a method nor a"),
    ((('mine', object()),), 'is neither a method nor a'),
    (('rigid', ('rigid', RigidCalibration(iiwa7_arm()))), 'a label given twice'),
    (('elga', 'elga-relm'), 'none of'),
])
def test_candidates_that_are_not_methods_are_refused_by_name(campaign, candidates, message):
    arm, joints, measured = campaign
    with pytest.raises(ConfigError, match=message):
        AutoCalibration(arm, candidates=candidates, cv_folds=3).fit(joints, measured)


def test_when_every_candidate_fails_auto_says_why_each_did(campaign, broken):
    arm, joints, measured = campaign
    auto = AutoCalibration(arm, candidates=('broken',), seed=0, cv_folds=3)
    with pytest.raises(CalibrationError, match='broken: failed in fold 1: IndexError'):
        auto.fit(joints[:24], measured[:24])


def _race(errors_by_label):
    """Run a race on per-fold squared errors (equal folds of 10 samples) as auto does."""
    n_folds = len(next(iter(errors_by_label.values())))
    race = Race(list(errors_by_label), [10] * n_folds)
    for fold in range(n_folds):
        for label in race.running():
            race.record(label, fold, errors_by_label[label][fold], None)
        if 2 <= fold < n_folds - 1:
            race.drop_the_clearly_worse(fold + 1)
    while (resumed := race.resumable()):
        for fold in range(n_folds):
            for label in resumed:
                if race.needs(label, fold):
                    race.record(label, fold, errors_by_label[label][fold], None)
    return race.ranking()


def test_a_candidate_worse_by_chance_on_two_folds_stays_in_the_race():
    ranking = _race({'a': [1.0, 1.0, 5.0, 5.0, 5.0], 'b': [3.0, 3.0, 1.0, 1.0, 1.0]})
    assert [row['method'] for row in ranking] == ['b', 'a']
    assert all(row['cv_rmse'] is not None for row in ranking)


def test_only_the_clearly_worse_leave_and_the_choice_is_by_the_whole_cv():
    ranking = _race({'good': [1.0, 1.1, 0.9, 1.0, 1.0],
                     'bad': [2.0, 2.3, 1.9, 5.0, 5.0],
                     'noisy': [0.5, 3.0, 1.0, 1.0, 1.0]})
    rows = {row['method']: row for row in ranking}
    assert ranking[0]['method'] == 'good' and rows['bad']['folds'] == 3
    assert rows['bad']['stopped'].startswith('dropped after 3 folds: clearly worse than good')
    assert rows['noisy']['cv_rmse'] is not None     # worse on one fold only: not clearly


def test_a_dropped_candidate_better_than_the_choice_where_they_overlap_runs_again():
    # 'late' leads on three folds and falls apart on the last two; 'steady' is dropped after
    # three folds against it, but is better than the choice ('late' falls apart) on them.
    late = [1.0, 1.0, 1.0, 30.0, 30.0]
    steady = [1.5, 1.6, 1.5, 1.5, 1.6]
    also = [2.0, 2.1, 2.0, 2.0, 2.1]
    ranking = _race({'late': late, 'steady': steady, 'also': also})
    assert ranking[0]['method'] == 'steady' and ranking[0]['folds'] == 5


@pytest.mark.heavy
def test_no_dropped_candidate_beats_the_choice_on_the_folds_they_share():
    twin = ArmTwin(ArmTwinConfig(n_poses=60, seed=1))
    joints, measured = twin.experiment()
    arm = iiwa7_arm()
    cubic = ('adjoint-ridge:degree=3', make_method('adjoint-ridge', arm, degree=3))
    auto = AutoCalibration(arm, candidates=('rigid', 'lm', 'adjoint-ridge', cubic), seed=0)
    auto.fit(joints, measured)
    chosen = auto.ranking_[0]
    assert chosen['method'] == auto.chosen_label_ and chosen['folds'] == 5
    for row in auto.ranking_[1:]:
        assert 'stopped' in row
        if row['cv_rmse'] is None and 'cv_rmse_partial' in row:
            assert row['stopped'].startswith('dropped after')
            shared = len(row['fold_rmse'])
            samples = np.array(row['fold_samples'])

            def cv(fold_rmse):
                return np.sqrt(np.sum(samples * np.square(fold_rmse[:shared])) / samples.sum())

            assert cv(row['fold_rmse']) == pytest.approx(row['cv_rmse_partial'])
            assert cv(row['fold_rmse']) >= cv(chosen['fold_rmse'])
