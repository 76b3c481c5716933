# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibrator's ``diagnostics`` status: the model's health, the campaign's, the inputs' counts.

:func:`calibrator_status` is a pure function of the node's state, so that what a ``ros2 topic
echo /diagnostics`` shows is made in one place (msg_docs/diagnostics.md lists the keys);
:class:`CalibratorDiagnostics` gathers that state from the calibrator's parts and publishes
it.
"""

from calib_ros.metrics import MM
from calib_ros.ros.wire import qos
from calib_ros.workflow.health import HealthVerdict
from calib_ros.workflow.storage import WORDS
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np

#: The diagnostics level of each health level.
DIAGNOSTIC_LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN,
                     'error': DiagnosticStatus.ERROR}


def health_values(health: HealthVerdict) -> dict:
    """Return the diagnostics key-values of a health verdict (mm)."""
    def text(value, form='.2f'):
        return '' if not np.isfinite(value) else format(value, form)
    return {'health/verdict': health.verdict, 'health/checks': str(health.checks),
            'health/window': str(health.window), 'health/rms_mm': text(health.rms_mm),
            'health/expected_rms_mm': text(health.expected_rms_mm),
            'health/p_value': text(health.p_value, '.3g')}


def campaign_values(campaign: dict) -> dict:
    """Return the diagnostics key-values of the campaign's status (calibrator/campaign)."""
    values = {'campaign': 'enough' if campaign['enough'] else 'continue',
              'campaign/predicted_rmse_mm': f'{campaign["predicted_rmse_mm"]:.2f}',
              'campaign/predicted_rmse_after_mm': f'{campaign["predicted_rmse_after_mm"]:.2f}'}
    measured = [point for point in campaign['learning_curve'] if point['cv_rmse_mm'] is not None]
    if measured:
        values.update({'campaign/cv_poses': str(measured[-1]['poses']),
                       'campaign/cv_rmse_mm': f'{measured[-1]["cv_rmse_mm"]:.2f}'})
    return values


def reach_values(reach) -> dict:
    """Return the diagnostics key-values of the active model's reach (its model document's)."""
    if reach is None:
        return {}
    predicted = reach['predicted_rmse_beyond_m']
    return {'beyond_campaign/left_out': ','.join(reach['left_out']),
            'beyond_campaign/predicted_rmse_mm': '' if predicted is None else
            f'{predicted * MM:.2f}'}


def calibrator_status(hardware_id, health, model_id, model_age_s, statistics, dwelling_s,
                      campaign, reach=None, heals=None) -> DiagnosticStatus:
    """
    Return the calibrator's DiagnosticStatus.

    Its level and message are the health verdict's (WARN "no model yet" without a model);
    while the store cannot be written they are ERROR and "not storing: <why>", the verdict
    after it. ``model_age_s`` is None without one, ``campaign`` None before the first plan,
    ``statistics`` the session's counts, ``reach`` the active model's
    (:func:`~calib_ros.workflow.reach.campaign_reach`; None: not known), and ``heals`` the
    heal's key-values (:meth:`~calib_ros.ros.calibrator.heal.Healer.status`).
    """
    status = DiagnosticStatus(name='calibrator', hardware_id=hardware_id)
    if health is None:
        status.level, status.message = DiagnosticStatus.WARN, 'no model yet'
    else:
        status.level, status.message = DIAGNOSTIC_LEVELS[health.level], health.verdict
    failure = statistics['store_failure']
    if failure is not None:
        status.level = DiagnosticStatus.ERROR
        status.message = f'not storing: {WORDS[failure]}; {status.message}'
    values = {'samples_stored': str(statistics['samples_stored']),
              'store': 'writing' if failure is None else f'not storing: {failure}',
              'model_id': model_id,
              'model_age_s': '' if model_age_s is None else f'{model_age_s:.1f}',
              'dwelling_s': f'{dwelling_s:.2f}'}
    if health is not None:
        values.update(health_values(health))
    values.update(reach_values(reach))
    values.update(heals or {})
    if campaign is not None:
        values.update(campaign_values(campaign))
    for group in ('received', 'rejected', 'pairing'):
        values.update({f'{group}/{name}': str(n) for name, n in sorted(statistics[group].items())})
    values.update({f'store_failed:{cause}': str(n)
                   for cause, n in sorted(statistics['store_failed'].items())})
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    return status


class CalibratorDiagnostics:
    """
    Publishes the calibrator's status on ``diagnostics``, gathered from its parts.

    ``session`` (its counts, read under ``inputs_lock``: the input thread feeds it meanwhile),
    ``active`` (the active model and its health), ``guidance`` (the campaign's status) and
    ``healer`` (the heals' key-values). A store that cannot be written is logged too, once
    for each new sample it could not store (throttled), with why and where.
    """

    def __init__(self, node, session, inputs_lock, active, guidance, healer):
        self._node, self._session, self._inputs_lock = node, session, inputs_lock
        self._active, self._guidance, self._healer = active, guidance, healer
        self._publisher = node.create_publisher(DiagnosticArray, 'diagnostics', qos.DIAGNOSTICS)
        self._store_failed_logged = 0

    def publish(self):
        """Publish the status now."""
        with self._inputs_lock:   # a snapshot of the counts and the pairer's dwell
            statistics = self._session.statistics()
            dwelling_s = self._session.pairer.dwelling_s
        failed = sum(statistics['store_failed'].values())
        if failed > self._store_failed_logged:
            self._node.get_logger().error(
                f'not storing samples: {WORDS[statistics["store_failure"] or "io"]}; '
                f'{failed} not stored so far ({self._session.store.path}); storing resumes '
                'by itself once the store can be written', throttle_duration_sec=10.0)
            self._store_failed_logged = failed
        active = self._active
        reach = None if active.document is None else active.document.get('beyond_campaign')
        status = calibrator_status(self._session.kinematics.name, active.health,
                                   active.model_id, active.age(), statistics, dwelling_s,
                                   self._guidance.campaign, reach,
                                   self._healer.status(active.model_id))
        array = DiagnosticArray(status=[status])
        array.header.stamp = self._node.get_clock().now().to_msg()
        self._publisher.publish(array)
