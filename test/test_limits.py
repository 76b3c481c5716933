# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The one unit rule of joint values, as every reader applies it, on robots the project did not make.

Robots here have limits drawn at random (multi-turn wrists included), and each value goes
through the dataset CSV reader, the JointState conversion (live and from bags) and the CAN
source's check: all three must give the same verdict, and it must be the rule's.
"""

from pathlib import Path
from types import SimpleNamespace

from calib_ros.errors import DatasetError
from calib_ros.kinematics.limits import first_limit_problem, LIMIT_MARGIN, unit_hint
from calib_ros.kinematics.robot import load_robot, robot_from_description
from calib_ros.ros.wire.conversions import joint_state_to_array, MessageRejected, ns_to_stamp
from calib_ros.workflow.dataset import check_joint_values, Dataset, read_csv
from hypothesis import assume, given, settings, strategies as st
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
IRB120 = ROOT / 'examples' / 'abb_irb120' / 'irb120.yaml'


def _arm(limits, kinds):
    """Return a DH arm of len(limits) joints with these limits and types (made here)."""
    return robot_from_description({
        'name': 'random_arm', 'convention': 'standard_dh', 'tool': [0.0, 0.0, 0.1],
        'joints': [{'name': f'j{i}', 'type': kind, 'a': 0.1, 'alpha': 1.0, 'd': 0.2,
                    'theta_offset': 0.0, 'limits': [float(low), float(high)]}
                   for i, ((low, high), kind) in enumerate(zip(limits, kinds))]})


@st.composite
def robots_and_values(draw):
    n = draw(st.integers(min_value=1, max_value=7))
    kinds = draw(st.lists(st.sampled_from(['revolute', 'prismatic']), min_size=n, max_size=n))
    limits = []
    for kind in kinds:
        # Revolute ranges up to +-720 degrees (multi-turn wrists), prismatic up to 20 m.
        span = draw(st.floats(min_value=0.05, max_value=4 * np.pi if kind == 'revolute'
                              else 20.0))
        low = draw(st.floats(min_value=-span, max_value=span))
        limits.append((low - span / 2, low + span / 2))
    values = draw(st.lists(st.floats(min_value=-3000.0, max_value=3000.0, allow_nan=False),
                           min_size=n, max_size=n))
    return _arm(limits, kinds), np.array(values)


def _inside(robot, values):
    low, high = robot.joint_limits.T
    slack = LIMIT_MARGIN * (high - low)
    return bool(np.all((values >= low - slack) & (values <= high + slack)))


def _message(robot, values):
    return SimpleNamespace(name=list(robot.joint_names), position=list(values),
                           header=SimpleNamespace(stamp=ns_to_stamp(10**9)))


def _verdicts(robot, values, tmp_path):
    """Return (csv accepts, JointState accepts, CAN check accepts) for one row of values."""
    path = tmp_path / 'row.csv'
    Dataset([1.0], values[None], [[1.0, 2.0, 3.0]], robot.joint_names,
            robot.joint_types).to_csv(path)
    try:
        read_csv(path, robot)
        csv = True
    except DatasetError:
        csv = False
    try:
        joint_state_to_array(_message(robot, values), robot.joint_names, robot.joint_limits,
                             robot.joint_types)
        live = True
    except MessageRejected as err:
        assert err.reason == 'out_of_limits'
        live = False
    can = first_limit_problem(values, robot.joint_names, robot.joint_types,
                              robot.joint_limits) is None
    return csv, live, can


@settings(max_examples=150, deadline=None)
@given(robots_and_values())
def test_every_reader_accepts_exactly_what_lies_within_the_limits(tmp_path_factory, case):
    robot, values = case
    verdicts = _verdicts(robot, values, tmp_path_factory.mktemp('limits'))
    assert verdicts == (_inside(robot, values),) * 3


@settings(max_examples=150, deadline=None)
@given(robots_and_values())
def test_a_units_hint_needs_a_far_value_whose_conversion_fits(case):
    robot, values = case
    assume(not _inside(robot, values))
    for value, kind, (low, high) in zip(values, robot.joint_types, robot.joint_limits):
        hint = unit_hint(value, kind, low, high)
        factor = np.pi / 180 if kind == 'revolute' else 1e-3
        far = max(low - value, value - high) > high - low
        fits = _inside(_arm([(low, high)], [kind]), np.array([value * factor]))
        assert bool(hint) == (far and fits)


def test_a_400_degree_wrist_takes_multi_turn_readings(tmp_path):
    robot = load_robot(IRB120)       # joint_6 declared to +-400 degrees
    values = np.zeros(6)
    values[5] = np.radians(390.0)
    assert _verdicts(robot, values, tmp_path) == (True, True, True)
    values[5] = np.radians(420.0)    # past 400 by more than the margin (2 % of 800)
    assert _verdicts(robot, values, tmp_path) == (False, False, False)
    message = first_limit_problem(values, robot.joint_names, robot.joint_types,
                                  robot.joint_limits)[2]
    assert message.endswith('is outside [-6.98132, 6.98132]')   # no hint: it is radians


def test_degrees_and_millimetres_are_hinted_and_a_near_miss_is_not():
    bolter = load_robot('roof_bolter')
    names, kinds, limits = bolter.joint_names, bolter.joint_types, bolter.joint_limits
    roll_degrees = np.array([0.1, -0.2, 0.5, 0.1, 0.0, 20.0])
    assert first_limit_problem(roll_degrees, names, kinds, limits)[2] == (
        'mast_roll = 20 is outside [-0.4, 0.4]: looks like degrees, expected radians')
    extension_mm = np.array([0.1, -0.2, 800.0, 0.1, 0.0, 0.0])
    assert first_limit_problem(extension_mm, names, kinds, limits)[2].endswith(
        'looks like millimetres, expected metres')
    near = np.array([0.1, -0.2, 0.5, 0.1, 0.0, 0.49])
    assert first_limit_problem(near, names, kinds, limits)[2] == (
        'mast_roll = 0.49 is outside [-0.4, 0.4]')


def test_a_roof_bolter_with_wider_limits_takes_what_the_built_in_one_refuses(tmp_path):
    wide = tmp_path / 'bolter.yaml'
    text = (ROOT / 'config' / 'roof_bolter.yaml').read_text(encoding='utf-8').replace(
        'limits: [-0.40, 0.40]}', 'limits: [-1.55, 1.55]}')
    wide.write_text(text, encoding='utf-8')
    values = np.array([[0.1, -0.2, 0.5, 0.1, 0.0, 1.2]])
    check_joint_values(values, load_robot(wide))
    with pytest.raises(DatasetError, match=r'mast_roll = 1.2 is outside \[-0.4, 0.4\]$'):
        check_joint_values(values, load_robot('roof_bolter'))
