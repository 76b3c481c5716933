# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The campaign's guidance: the next pose, its gain, the predicted error, the stopping rule."""

from pathlib import Path

from calib_ros.errors import ConfigError
from calib_ros.kinematics.robot import load_robot
from calib_ros.workflow.guidance import CampaignGuide, GuidanceConfig, guided_plan
from calib_ros.workflow.learning_curve import CurvePoint
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ['roof_bolter', 'kuka_lbr_iiwa_7_r800',
          str(ROOT / 'examples' / 'abb_irb120' / 'irb120.yaml'),
          str(ROOT / 'examples' / 'torso_arm' / 'torso_arm.urdf')]


@pytest.fixture(scope='module', params=ROBOTS, ids=lambda source: Path(source).stem)
def guide(request):
    return CampaignGuide(load_robot(request.param), GuidanceConfig(n_candidates=500))


def test_every_pose_is_within_the_limits_less_the_margin(guide):
    plan = guided_plan(guide, 12)
    limits = np.asarray(guide.robot.joint_limits)
    span = limits[:, 1] - limits[:, 0]
    assert np.all(plan >= limits[:, 0] + 0.05 * span - 1e-12)
    assert np.all(plan <= limits[:, 1] - 0.05 * span + 1e-12)


def test_the_predicted_error_never_rises_and_each_pose_is_a_new_one(guide):
    stored = []
    previous = np.inf
    for _ in range(15):
        guidance = guide.guide(np.array(stored))
        assert guidance.predicted_error_after_m <= guidance.predicted_error_m <= previous
        assert guidance.gain > 0
        if stored:   # not a pose already stored (within the spacing of every joint's range)
            span = guide.high - guide.low
            assert not np.any(np.all(np.abs(np.array(stored) - guidance.joints) <
                                     0.1 * span, axis=1))
        previous = guidance.predicted_error_m
        stored.append(guidance.joints)
    # The parameters' spread only shrinks.
    first, last = guide.guide(np.zeros((0, len(guide.low)))), guide.guide(np.array(stored))
    assert all(last.parameter_stds[name] <= first.parameter_stds[name] for name in guide.names)


def test_each_criterion_picks_its_best_candidate_and_beats_random_poses(guide):
    robot = guide.robot
    d_guide = CampaignGuide(robot, GuidanceConfig(criterion='d-optimal', n_candidates=500))
    stored = guided_plan(guide, 5)
    information = guide.information(stored)

    def predicted_after(pose):
        jacobian = guide.jacobians(pose[None])[0]
        return guide.predicted_error(np.linalg.inv(
            information + jacobian.T @ jacobian / guide.config.noise_std ** 2))

    def log_det(poses):   # of the information with the prior, as the guidance counts it
        return np.linalg.slogdet(guide.information(poses))[1]
    # One step: I-optimal cuts the predicted error most, D-optimal adds the most information,
    # of every candidate that is not a stored pose.
    i_next, d_next = guide.guide(stored), d_guide.guide(stored)
    span = guide.high - guide.low
    new = ~np.all(np.abs(guide.candidates[:, None] - stored[None]) < 0.1 * span, axis=2).any(1)
    others = guide.candidates[new][::10]
    assert predicted_after(i_next.joints) <= min(predicted_after(pose) for pose in others) + 1e-15
    assert log_det(np.vstack([stored, d_next.joints])) >= max(
        log_det(np.vstack([stored, pose])) for pose in others) - 1e-9
    assert d_next.gain >= i_next.gain - 1e-12
    # And over a campaign of 20, each beats random poses on its own terms.
    rng = np.random.default_rng(0)
    randoms = [rng.uniform(guide.low, guide.high, (20, len(guide.low))) for _ in range(10)]

    def predicted(poses):
        return guide.predicted_error(np.linalg.inv(guide.information(poses)))
    assert log_det(guided_plan(d_guide, 20)) > max(log_det(poses) for poses in randoms)
    assert predicted(guided_plan(guide, 20)) < min(predicted(poses) for poses in randoms)


def test_the_next_pose_is_conditioned_on_what_is_stored(guide):
    empty = guide.guide(np.zeros((0, len(guide.low))))
    after = guide.guide(empty.joints[None])
    # The pose just stored would tell less now than it did; the one chosen tells at most as
    # much as the first did.
    information = guide.information(empty.joints[None])
    jacobian = guide.jacobians(empty.joints[None])[0]
    again = np.linalg.slogdet(np.eye(3) + jacobian @ np.linalg.inv(information) @ jacobian.T /
                              guide.config.noise_std ** 2)[1]
    assert again < empty.gain and after.gain <= empty.gain


@pytest.mark.parametrize('spacing', [0.0, 0.05, 0.1, 0.4])
def test_the_candidates_near_a_stored_pose_are_those_within_the_spacing_of_every_joint(
        guide, spacing):
    # The definition, every candidate against every stored pose, on sets a campaign makes:
    # repeated visits of candidates with sensor noise, a pose exactly at the spacing of a
    # candidate in one joint (not near: the bound is strict), poses beyond the candidates, a
    # reading that is not a number (near nothing).
    rng = np.random.default_rng(7)
    near_guide = CampaignGuide(guide.robot, GuidanceConfig(spacing=spacing, n_candidates=500))
    candidates, span = near_guide.candidates, near_guide.high - near_guide.low
    for n in (1, 40, 480):
        visited = candidates[rng.integers(len(candidates), size=n)]
        at_spacing = visited.copy()
        joint = rng.integers(candidates.shape[1], size=n)
        at_spacing[np.arange(n), joint] += rng.choice([-1, 1], n) * spacing * span[joint]
        unread = visited.copy()
        unread[::3, 0] = np.nan
        for stored in (visited, visited + rng.normal(0, 1e-3, visited.shape), at_spacing,
                       rng.uniform(near_guide.low - 0.2 * span, near_guide.high + 0.2 * span,
                                   visited.shape), unread):
            expected = np.all(np.abs(candidates[:, None] - stored[None]) < spacing * span,
                              axis=2).any(axis=1)
            assert np.array_equal(near_guide.near_stored(stored), expected), (n, spacing)


def test_enough_needs_the_fewest_samples_a_small_gain_and_a_flat_curve():
    robot = load_robot('roof_bolter')
    guide = CampaignGuide(robot, GuidanceConfig(n_candidates=500, min_samples=10))
    plan = guided_plan(guide, 40)
    flat = {n: CurvePoint(n, 5e-3, 1e-4) for n in range(2, 41)}
    verdicts = [guide.guide(plan[:n], curve=flat) for n in range(41)]
    assert not any(v.enough for v in verdicts[:10])
    assert verdicts[-1].enough
    first = next(n for n, v in enumerate(verdicts) if v.enough)
    gain = verdicts[first].predicted_error_m - verdicts[first].predicted_error_after_m
    assert gain < 0.01 * verdicts[first].predicted_error_m
    assert all(v.enough == (n >= 10 and v.geometric_enough) for n, v in enumerate(verdicts))
    document = verdicts[first].to_dict(robot.joint_names)
    assert set(document['next_pose']) == set(robot.joint_names)
    assert document['poses'] == first and document['enough'] is True
    assert document['curve_flat'] is True and document['geometric_enough'] is True
    assert document['predicted_rmse_after_mm'] <= document['predicted_rmse_mm']
    # While the method still learns (its curve falls beyond its noise), or before its curve
    # is measured, never enough, however little the geometric stage still gains.
    falling = {n: CurvePoint(n, 1e-1 / n, 1e-6) for n in range(2, 41)}
    for curve in (falling, None):
        later = [guide.guide(plan[:n], curve=curve) for n in range(41)]
        assert not any(v.enough for v in later) and later[-1].geometric_enough


@pytest.mark.parametrize('bad', [{'prior_std': 0.0}, {'noise_std': -1.0}, {'margin': 0.5},
                                 {'n_candidates': 0}, {'enough_fraction': 1.0},
                                 {'spacing': 1.0}, {'min_samples': -1},
                                 {'curve_window': 0},
                                 {'criterion': 'e-optimal'}])
def test_settings_that_cannot_work_are_refused(bad):
    with pytest.raises(ConfigError):
        GuidanceConfig(**bad)
