# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Metrics of the paper, on errors whose values are known by hand."""

from calib_ros.errors import ShapeError
from calib_ros.metrics import error_metrics, evaluation, rms_maxe, rmse_total
import numpy as np
from numpy.testing import assert_allclose
import pytest


def test_per_axis_metrics_and_eq2():
    errors = np.array([[3.0, 0.0, -1.0], [-4.0, 0.0, 1.0]])
    metrics = error_metrics(errors)
    assert_allclose(metrics['rmse'], [np.sqrt(12.5), 0.0, 1.0])
    assert_allclose(metrics['mae'], [3.5, 0.0, 1.0])
    assert_allclose(metrics['maxe'], [4.0, 0.0, 1.0])
    # Eq. 2 divides the sum over samples and axes by the number of samples.
    assert rmse_total(errors) == pytest.approx(np.sqrt((9 + 1 + 16 + 1) / 2))


def test_rms_maxe_is_eq13():
    assert rms_maxe([3.0, 4.0, 0.0]) == pytest.approx(np.sqrt(25 / 3))


def test_evaluation_schema_in_millimetres():
    before = np.full((4, 3), 0.010)
    after = np.full((4, 3), 0.002)
    report = evaluation(before, after)
    assert report['n'] == 4 and report['units'] == 'mm'
    assert set(report) == {'n', 'units', 'before', 'after', 'reduction_pct'}
    assert set(report['before']) == {'rmse', 'mae', 'maxe', 'rmse_total', 'distance'}
    assert_allclose(report['before']['rmse'], [10.0] * 3)
    assert_allclose(report['reduction_pct']['maxe'], [80.0] * 3)
    # A 10 mm error on every axis is a distance of 10 sqrt(3) mm.
    assert_allclose(report['before']['distance']['mean'], 10.0 * np.sqrt(3))
    assert_allclose(report['after']['distance']['max'], 2.0 * np.sqrt(3))


def test_bad_shape():
    with pytest.raises(ShapeError, match=r'expected shape \(N, 3\) with N >= 1, got \(0, 3\)'):
        error_metrics(np.zeros((0, 3)))
