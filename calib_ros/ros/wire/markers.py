# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibrator's RViz markers (``calibrator/markers``, visualization_msgs/MarkerArray).

One array holds the whole picture, so a late subscriber (transient local) gets all of it: a
DELETEALL, then one marker per layer that has points, each in the points' frame (namespaces
below). A residual's colour goes from green (0) to red (3 x the residuals' RMS and beyond),
the check dwells' colour is the verdict after each (green holds, yellow drifting, red no
longer holds).
"""

from calib_ros.workflow.health import LEVELS
from geometry_msgs.msg import Point
import numpy as np
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

#: The namespaces, in the array's order after the DELETEALL.
MEASURED, PREDICTED, RESIDUALS, CHECKS = 'measured', 'predicted', 'residuals', 'checks'
#: The namespaces of calibrator/next_pose_marker: where the arm is, where the next pose puts
#: it, and the line between.
NOW, NEXT_POSE, TO_NEXT_POSE = 'now', 'next_pose', 'to_next_pose'
#: Sphere diameters (m) of the measured points, the predictions and the check dwells, and the
#: residual lines' width (m): sized for a roof bolter's few-metre workspace.
SIZES = {MEASURED: 0.02, PREDICTED: 0.015, CHECKS: 0.03, RESIDUALS: 0.004,
         NOW: 0.05, NEXT_POSE: 0.08, TO_NEXT_POSE: 0.01}
LEVEL_COLOURS = {'ok': (0.1, 0.8, 0.1), 'warn': (1.0, 0.8, 0.0), 'error': (0.9, 0.1, 0.1)}
#: A residual this many times the residuals' RMS (and beyond) is drawn red.
RED_AT_RMS = 3.0
#: The most samples (and the most checks) one array shows: beyond, an evenly spread share of
#: them, the newest always among it. RViz draws a campaign's shape from a few thousand, and
#: the array is made again every markers_period_s: all of 10,000 would cost 150 ms of Python
#: objects each time, and their memory (bench/README.md, "Soak").
MAX_SHOWN = 2000
#: The automatic residual scale draws the residuals' RMS as this share of the points' extent:
#: millimetres made visible beside metres, whatever the arm's size.
RMS_SHARE_OF_EXTENT = 0.05


def shown_rows(count, most=MAX_SHOWN) -> np.ndarray:
    """Return the rows of ``count`` to show: all, or ``most`` evenly spread, the newest last."""
    if count <= most:
        return np.arange(count)
    return np.unique(np.round(np.linspace(0, count - 1, most)).astype(int))


def residual_scale(measured, residuals) -> float:
    """Return the automatic scale of the residual lines (1 where there is nothing to scale)."""
    rms = np.sqrt(np.mean(np.sum(np.square(residuals), axis=1))) if len(residuals) else 0.0
    extent = float(np.max(np.ptp(measured, axis=0))) if len(measured) > 1 else 0.0
    return RMS_SHARE_OF_EXTENT * extent / rms if rms > 0 and extent > 0 else 1.0


def residual_redness(magnitudes) -> np.ndarray:
    """Return each residual's red share, 0 (none) to 1 (``RED_AT_RMS`` x RMS and beyond)."""
    magnitudes = np.asarray(magnitudes, dtype=float)
    rms = np.sqrt(np.mean(np.square(magnitudes))) if len(magnitudes) else 0.0
    if rms == 0.0:
        return np.zeros(len(magnitudes))
    return np.clip(magnitudes / (RED_AT_RMS * rms), 0.0, 1.0)


def build_markers(header, measured, predicted=None, scale=0.0, check_points=None,
                  check_verdicts=()) -> MarkerArray:
    """
    Return the marker array of the stored samples and, with a model, its view of them.

    ``measured`` (N, 3) m: the stored samples' tracker points; ``predicted`` (N, 3) m: the
    model's positions for their readings (None: no model); the residual lines go from the
    prediction towards the measurement, ``scale`` times as long as the residual (0: the
    residuals' RMS drawn as RMS_SHARE_OF_EXTENT of the points' extent).
    ``check_points`` (M, 3) m and ``check_verdicts`` (M verdicts): the check dwells since the
    model's activation.
    """
    array = MarkerArray()
    clear = Marker(header=header, action=Marker.DELETEALL)
    array.markers.append(clear)
    measured = np.asarray(measured, dtype=float).reshape(-1, 3)
    _add(array, header, MEASURED, Marker.SPHERE_LIST, measured, [(0.2, 0.4, 1.0)] * len(measured))
    if predicted is not None:
        predicted = np.asarray(predicted, dtype=float).reshape(-1, 3)
        _add(array, header, PREDICTED, Marker.SPHERE_LIST, predicted,
             [(0.85, 0.85, 0.85)] * len(predicted))
        residuals = measured - predicted
        redness = residual_redness(np.linalg.norm(residuals, axis=1))
        ends = predicted + (scale or residual_scale(measured, residuals)) * residuals
        colours = [(r, 1.0 - r, 0.0) for r in redness]
        _add(array, header, RESIDUALS, Marker.LINE_LIST,
             np.stack([predicted, ends], axis=1).reshape(-1, 3),
             [colour for colour in colours for _ in range(2)])
    if check_points is not None and len(check_points):
        _add(array, header, CHECKS, Marker.SPHERE_LIST, check_points,
             [LEVEL_COLOURS[LEVELS[verdict]] for verdict in check_verdicts])
    return array


def next_pose_markers(header, now, next_pose) -> MarkerArray:
    """
    Return the markers that steer an operator to the next pose: the mast end now and there.

    ``now`` and ``next_pose`` (3,) m: where the present readings and the next pose put the
    point the tracker measures; a line joins them.
    """
    array = MarkerArray()
    array.markers.append(Marker(header=header, action=Marker.DELETEALL))
    _add(array, header, NOW, Marker.SPHERE_LIST, [now], [(0.2, 0.4, 1.0)])
    _add(array, header, NEXT_POSE, Marker.SPHERE_LIST, [next_pose], [(1.0, 0.5, 0.0)])
    _add(array, header, TO_NEXT_POSE, Marker.LINE_LIST, [now, next_pose],
         [(1.0, 0.5, 0.0)] * 2)
    return array


def _add(array, header, namespace, marker_type, points, colours):
    if not len(points):
        return
    size = SIZES[namespace]
    marker = Marker(header=header, ns=namespace, id=0, type=marker_type, action=Marker.ADD)
    marker.pose.orientation.w = 1.0
    marker.scale.x = marker.scale.y = marker.scale.z = size
    marker.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
    marker.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in points]
    marker.colors = [ColorRGBA(r=float(r), g=float(g), b=float(b), a=1.0)
                     for r, g, b in colours]
    array.markers.append(marker)


def marker_layers(array) -> dict:
    """Return {namespace: (points (n, 3), colours (n, 4))} of a received marker array."""
    layers = {}
    for marker in array.markers:
        if marker.action != Marker.ADD:
            continue
        points = np.array([(p.x, p.y, p.z) for p in marker.points]).reshape(-1, 3)
        colours = np.array([(c.r, c.g, c.b, c.a) for c in marker.colors]).reshape(-1, 4)
        layers[marker.ns] = (points, colours)
    return layers
