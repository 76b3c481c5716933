# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Property-based tests of the parsers and converters: any input gives a value or our error."""

import traceback
from types import SimpleNamespace

from calib_ros.errors import DatasetError
from calib_ros.kinematics.limits import accepted_bounds
from calib_ros.kinematics.roof_bolter import JOINT_LIMITS, JOINT_NAMES, JOINT_TYPES
from calib_ros.ros.nodes.tracker_bridge import parse_tracker_line
from calib_ros.ros.wire.conversions import (
    checked_stamp, joint_state_to_array, joint_states_to_arrays, MessageRejected, NS, ns_to_stamp,
    point_to_array, points_to_arrays, stamp_to_ns)
from calib_ros.workflow.dataset import Dataset, MAX_POSITION_M, read_csv
from hypothesis import given, settings, strategies as st
import numpy as np

finite = st.floats(min_value=-3.0, max_value=3.0, allow_nan=False)
anything = st.floats(allow_nan=True, allow_infinity=True)


in_limits = st.tuples(*(st.floats(min_value=low, max_value=high) for low, high in JOINT_LIMITS))


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(finite, in_limits, st.lists(finite, min_size=3, max_size=3)),
                min_size=1, max_size=20))
def test_dataset_csv_round_trips_any_si_values_within_the_limits(tmp_path_factory, rows):
    stamps = [r[0] for r in rows]
    dataset = Dataset(stamps, [r[1] for r in rows], [r[2] for r in rows])
    path = tmp_path_factory.mktemp('csv') / 'data.csv'
    dataset.to_csv(path)
    again = read_csv(path)
    assert np.array_equal(again.joints, dataset.joints)
    assert np.array_equal(again.positions, dataset.positions)


HEADER = 'stamp,' + ','.join(JOINT_NAMES) + ',x,y,z\n'
body = st.lists(st.one_of(finite.map(repr), anything.map(repr), st.text(max_size=6)),
                max_size=12).map(','.join)


@settings(max_examples=150, deadline=None)
@given(st.one_of(st.text(max_size=200),
                 st.lists(body, min_size=1, max_size=4).map(lambda rows: HEADER + '\n'.join(
                     rows))))
def test_any_csv_text_reads_or_says_why(tmp_path_factory, text):
    path = tmp_path_factory.mktemp('csv') / 'data.csv'
    path.write_text(text, encoding='utf-8')
    try:
        dataset = read_csv(path)
    except DatasetError as err:
        assert str(path) in str(err)
    else:
        assert np.all(np.isfinite(dataset.joints)) and np.all(np.isfinite(dataset.positions))


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=80), st.sampled_from(['xyz', 'txyz']))
def test_any_tracker_line_parses_or_raises_value_error(line, line_format):
    try:
        stamp, point = parse_tracker_line(line, line_format, 1e-3)
    except ValueError:
        return
    assert point.shape == (3,) and np.all(np.isfinite(point))
    assert (stamp is None) == (line_format == 'xyz')


def _joint_state(names, positions, stamp_ns=1_000_000_000):
    return SimpleNamespace(name=names, position=positions,
                           header=SimpleNamespace(stamp=ns_to_stamp(stamp_ns)))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from([*JOINT_NAMES, 'drill_feed', '']), max_size=8),
       st.lists(anything, max_size=8))
def test_any_joint_state_converts_or_is_rejected_with_a_reason(names, positions):
    try:
        _, values = joint_state_to_array(_joint_state(names, positions), JOINT_NAMES)
    except MessageRejected as err:
        assert err.reason in {'length_mismatch', 'duplicate_joint', 'unknown_joint',
                              'missing_joint', 'not_finite'}
        return
    assert values.shape == (6,) and np.all(np.isfinite(values))
    assert sorted(names) == sorted(JOINT_NAMES)
    assert [positions[names.index(n)] for n in JOINT_NAMES] == list(values)


@settings(max_examples=200, deadline=None)
@given(st.permutations(list(range(6))), st.lists(finite, min_size=6, max_size=6))
def test_joint_order_does_not_matter(order, values):
    names = [JOINT_NAMES[i] for i in order]
    shuffled = [values[i] for i in order]
    _, result = joint_state_to_array(_joint_state(names, shuffled), JOINT_NAMES)
    assert list(result) == values


@settings(max_examples=50, deadline=None)
@given(st.sampled_from([['boom_swing'], [*JOINT_NAMES, 'drill'], [*JOINT_NAMES, JOINT_NAMES[0]]]))
def test_every_rejected_joint_state_gets_an_error_of_its_own(names):
    """A machine that keeps sending bad names does not grow one error's traceback forever."""
    errors = []
    for _ in range(3):
        try:
            joint_state_to_array(_joint_state(names, [0.0] * len(names)), JOINT_NAMES)
        except MessageRejected as err:
            errors.append(err)
    assert len(errors) == 3 and len({id(err) for err in errors}) == 3
    assert len({len(traceback.extract_tb(err.__traceback__)) for err in errors}) == 1


NOW_NS = 1_700_000_000 * NS


def _near_the_bounds(lowest, highest):
    just_outside = [np.nextafter(lowest, -np.inf), np.nextafter(highest, np.inf)]
    return st.one_of(st.sampled_from([lowest, highest, *just_outside]),
                     st.floats(min_value=lowest - 0.1, max_value=highest + 0.1), anything)


positions_near_the_bounds = st.tuples(*(
    _near_the_bounds(lowest, highest) for lowest, highest in zip(*accepted_bounds(JOINT_LIMITS))))


@settings(max_examples=400, deadline=None)
@given(st.one_of(st.permutations(JOINT_NAMES), st.lists(st.sampled_from([*JOINT_NAMES, 'drill']),
                                                        max_size=7)),
       positions_near_the_bounds, st.integers(min_value=4, max_value=7),
       st.one_of(st.sampled_from([0, NOW_NS, NOW_NS + 60 * NS, NOW_NS + 60 * NS + 1]),
                 st.integers(min_value=1, max_value=2**62)),
       st.sampled_from([None, 0, NOW_NS]), st.sampled_from([0.0, 0.5, 60.0]))
def test_a_joint_state_alone_is_judged_as_in_a_batch(names, positions, n_positions, stamp_ns,
                                                     now_ns, max_future_s):
    """
    The converter's path for one message (a pose's) accepts exactly what the batch's does.

    It may only ever accept too much: a message it turns down goes the batch's way, which
    gives the reason.
    """
    positions = [positions[JOINT_NAMES.index(name)] if name in JOINT_NAMES else 0.0
                 for name in names][:n_positions]
    msg = _joint_state(list(names), positions, stamp_ns)
    check = (JOINT_NAMES, JOINT_LIMITS, JOINT_TYPES, now_ns, max_future_s)
    rows, stamps, values, rejected = joint_states_to_arrays([msg], *check)
    batch_rows, batch_stamps, batch_values, batch_rejected = joint_states_to_arrays(
        [msg, msg], *check)
    assert len(rows) + len(rejected) == 1 and len(batch_rows) in (0, 2)
    assert len(rows) == len(batch_rows) // 2
    assert values.shape == (len(rows), 6) and stamps.dtype == np.int64
    if len(rows):
        assert rows.tolist() == [0] and stamps.tolist() == batch_stamps[:1].tolist()
        assert values.tolist() == batch_values[:1].tolist()
    else:
        assert rejected[0][1].reason == batch_rejected[0][1].reason


stamps_near_the_future_limit = st.one_of(
    st.sampled_from([0, NOW_NS, NOW_NS + 60 * NS, NOW_NS + 60 * NS + 1, NOW_NS + NS // 2,
                     NOW_NS + NS // 2 + 1]),
    st.integers(min_value=1, max_value=2**62))


@settings(max_examples=300, deadline=None)
@given(stamps_near_the_future_limit, st.sampled_from([None, 0, NOW_NS]),
       st.sampled_from([0.0, 0.5, 60.0]))
def test_one_stamp_is_judged_as_in_a_batch(stamp_ns, now_ns, max_future_s):
    """checked_stamp (one message) and the batch converters refuse the same stamps."""
    point = SimpleNamespace(header=SimpleNamespace(stamp=ns_to_stamp(stamp_ns), frame_id='base'),
                            point=SimpleNamespace(x=0.0, y=0.0, z=0.0))
    _, _, _, rejected = points_to_arrays([point, point], 'base', now_ns, max_future_s)
    try:
        assert checked_stamp(point.header.stamp, now_ns, max_future_s) == stamp_ns
        alone = None
    except MessageRejected as err:
        alone = err.reason
    assert [err.reason for _, err in rejected] == ([] if alone is None else [alone, alone])


@settings(max_examples=200, deadline=None)
@given(st.integers(min_value=0, max_value=2**62))
def test_stamps_round_trip(stamp_ns):
    assert stamp_to_ns(ns_to_stamp(stamp_ns)) == stamp_ns


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=12), anything, anything, anything)
def test_any_point_converts_or_is_rejected(frame, x, y, z):
    msg = SimpleNamespace(header=SimpleNamespace(frame_id=frame, stamp=ns_to_stamp(5)),
                          point=SimpleNamespace(x=x, y=y, z=z))
    try:
        stamp, point = point_to_array(msg, 'base_link')
    except MessageRejected as err:
        assert err.reason in {'wrong_frame', 'not_finite', 'not_metres'}
        return
    assert frame == 'base_link' and stamp == 5 and np.all(np.isfinite(point))
    assert np.all(np.abs(point) <= MAX_POSITION_M)
