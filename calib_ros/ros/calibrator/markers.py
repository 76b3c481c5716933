# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibrator's ``calibrator/markers``: the stored samples and the active model's view.

The markers (:mod:`calib_ros.ros.wire.markers` builds them) are latched, and drawn again within
``markers_period_s`` of a change (a sample stored, a check made), at once when the active
model changes, and when the node is activated (what configure drew, drawn for those who
hear it now).
"""

import time

from calib_ros.ros.wire import qos
from calib_ros.ros.wire.markers import build_markers, shown_rows
from geometry_msgs.msg import PointStamped
from visualization_msgs.msg import MarkerArray


class CalibratorMarkers:
    """
    Publishes ``calibrator/markers`` for ``node`` from ``store``, in ``frame_id``.

    ``active()`` returns (model, model id) under the lock that orders an activation against
    a check, so that the model's predictions and its checks are of one model; ``get`` reads
    a parameter of the node.
    """

    def __init__(self, node, store, frame_id, active, get):
        self._node, self._store, self._frame_id = node, store, frame_id
        self._active, self._get = active, get
        self._due, self._shown = float('inf'), 0
        self._publisher = node.create_publisher(MarkerArray, 'calibrator/markers', qos.LATCHED)

    def draw_soon(self):
        """Have the next :meth:`publish_if_due` draw them."""
        self._due = 0.0

    def note(self, checked: bool):
        """Draw them within a period if a check was made or a sample stored since the last."""
        if checked or len(self._store) != self._shown:
            self._due = min(self._due, time.monotonic() + self._get('markers_period_s'))

    def publish_if_due(self):
        """Publish them if they are due."""
        if time.monotonic() >= self._due:
            self.publish()

    def publish(self):
        """Publish them now: the stored samples, the model's predictions, its checks."""
        self._due = float('inf')
        dataset = self._store.dataset()
        self._shown = len(dataset)
        dataset = dataset.subset(shown_rows(len(dataset)))
        header = PointStamped().header
        header.frame_id = self._frame_id
        header.stamp = self._node.get_clock().now().to_msg()
        with self._active() as (model, model_id):
            predicted = None if model is None else model.predict(dataset.joints)
            _, _, check_points, _, verdicts = self._store.checks(model_id) if \
                model is not None else (None, None, None, None, ())
        if check_points is not None:
            rows = shown_rows(len(check_points))
            check_points, verdicts = check_points[rows], [verdicts[i] for i in rows]
        self._publisher.publish(build_markers(
            header, dataset.positions, predicted,
            self._get('markers_residual_scale'), check_points, verdicts))
