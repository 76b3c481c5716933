# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibrator's ``diagnostics`` status: the model's health, the campaign's, the inputs' counts.

Pure functions of the node's state, so that what a ``ros2 topic echo /diagnostics`` shows is
made in one place (msg_docs/diagnostics.md lists the keys).
"""

from calib_ros.metrics import MM
from calib_ros.workflow.health import HealthVerdict
from calib_ros.workflow.storage import WORDS
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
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
