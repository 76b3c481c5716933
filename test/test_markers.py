# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""calibrator/markers, built from arrays and read back as a subscriber reads them."""

from calib_ros.reporting.plots import marker_picture
from calib_ros.ros.wire.markers import (
    build_markers, LEVEL_COLOURS, marker_layers, residual_redness, residual_scale,
    RMS_SHARE_OF_EXTENT)
from calib_ros.workflow.health import DRIFTING, HOLDS, NO_LONGER_HOLDS, UNCHECKED
import numpy as np
from std_msgs.msg import Header
from visualization_msgs.msg import Marker


def _arrays(n=40, seed=0):
    rng = np.random.default_rng(seed)
    measured = rng.uniform(-2.0, 2.0, (n, 3))
    return measured, measured + rng.normal(0.0, 3e-3, (n, 3))


def test_without_a_model_only_the_measured_points_are_drawn():
    measured, _ = _arrays()
    array = build_markers(Header(frame_id='tracker'), measured)
    assert array.markers[0].action == Marker.DELETEALL
    assert sorted(marker_layers(array)) == ['measured']
    np.testing.assert_allclose(marker_layers(array)['measured'][0], measured)


def test_the_automatic_scale_draws_the_rms_residual_as_a_share_of_the_extent():
    measured, predicted = _arrays()
    array = build_markers(Header(frame_id='tracker'), measured, predicted)
    lines, colours = marker_layers(array)['residuals']
    drawn = np.linalg.norm(lines[1::2] - lines[0::2], axis=1)
    extent = np.max(np.ptp(measured, axis=0))
    assert np.isclose(np.sqrt(np.mean(drawn ** 2)), RMS_SHARE_OF_EXTENT * extent)
    # Colour grows with the residual: the largest is the reddest and the least green.
    magnitudes = np.linalg.norm(measured - predicted, axis=1)
    order = np.argsort(magnitudes)
    assert np.all(np.diff(colours[0::2, 0][order]) >= 0)
    assert np.all(np.diff(colours[0::2, 1][order]) <= 0)
    np.testing.assert_allclose(colours[0::2, 0], residual_redness(magnitudes), atol=1e-6)
    assert residual_scale(measured[:1], measured[:1] - predicted[:1]) == 1.0
    assert residual_scale(measured, np.zeros_like(measured)) == 1.0


def test_checks_are_coloured_by_the_verdict_after_each(tmp_path):
    measured, predicted = _arrays()
    verdicts = [UNCHECKED, HOLDS, DRIFTING, NO_LONGER_HOLDS]
    array = build_markers(Header(frame_id='base_link'), measured, predicted, 10.0,
                          measured[-4:], verdicts)
    layers = marker_layers(array)
    assert sorted(layers) == ['checks', 'measured', 'predicted', 'residuals']
    points, colours = layers['checks']
    np.testing.assert_allclose(points, measured[-4:])
    expected = [LEVEL_COLOURS[level] for level in ('ok', 'ok', 'warn', 'error')]
    np.testing.assert_allclose(colours[:, :3], expected, atol=1e-6)
    lines, _ = layers['residuals']
    np.testing.assert_allclose(lines[1::2] - lines[0::2], 10.0 * (measured - predicted),
                               atol=1e-9)
    assert all(m.header.frame_id == 'base_link' for m in array.markers)
    picture = marker_picture(layers, tmp_path / 'markers.png')
    assert picture.stat().st_size > 20_000


def test_a_long_campaign_is_drawn_by_an_even_share_of_it_the_newest_included():
    from calib_ros.ros.wire.markers import MAX_SHOWN, shown_rows
    np.testing.assert_array_equal(shown_rows(5), np.arange(5))
    for count in (MAX_SHOWN, MAX_SHOWN + 1, 10_000, 123_457):
        rows = shown_rows(count)
        assert len(rows) == min(count, MAX_SHOWN) and rows[0] == 0 and rows[-1] == count - 1
        gaps = np.diff(rows)
        assert gaps.min() >= 1 and gaps.max() - gaps.min() <= 1, 'evenly spread'
