# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibrator's heal: ``calibrator/heal`` and the ``heal`` policy, on the solver's side.

A heal updates the active model from its check dwells since the arm changed
(:func:`change_dwells`) in the solver's worker (:func:`calib_ros.workflow.heal.heal_detached`),
and activates the healed model as a recalibration's is: saved in the history and as the
active model file, its activation and its heal recorded in the store (which keeps both over a
restart), the report and the markers published again. With ``heal: auto`` the calibrator
asks for one by itself once the verdict is ERROR, and again only when a new check dwell has
come: it never heals twice on the same dwells.
"""

import json

from calib_ros.errors import CalibRosError
from calib_ros.worker import fault_report
from calib_ros.workflow.heal import heal_detached
from calib_ros.workflow.health import DRIFTING, HOLDS, NO_LONGER_HOLDS
from calib_ros.workflow.model_io import model_from_document
import numpy as np

#: How often (s) the solver looks whether the policy asks for a heal.
HEAL_CHECK_S = 0.5


def change_dwells(ids, verdicts, window) -> np.ndarray:
    """
    Return the rows of the checks (in order) that are the changed arm's: those since it changed.

    That is since the window of the test that first turned the verdict from "holds", or all
    of them where it never held (the model was activated on the changed arm) or never
    turned. Dwells from before the change are of the arm the model fits, and would pull the
    update back toward none.
    """
    verdicts = list(verdicts)
    turned = next((row for row, verdict in enumerate(verdicts)
                   if verdict in (DRIFTING, NO_LONGER_HOLDS)), None)
    if turned is None or HOLDS not in verdicts[:turned]:
        return np.arange(len(ids))
    return np.arange(max(0, turned - window + 1), len(ids))


class Healer:
    """The heal of a :class:`~calib_ros.ros.nodes.calibrator.CalibratorNode`, and its policy."""

    def __init__(self, node, policy):
        self._node = node
        self.policy = policy
        self.requested = False
        self.last_refusal = ''
        self._tried_with = None   # (model id, newest check id) of the last heal tried

    def request_if_due(self, model_id, health, newest_check) -> None:
        """Ask for a heal where the policy is auto, the verdict ERROR, and a dwell is new."""
        if self.policy != 'auto' or health is None or health.verdict != NO_LONGER_HOLDS:
            return
        if self._tried_with != (model_id, newest_check):
            self.requested = True

    def run_requested(self) -> None:
        """Run the heal the policy asked for (the solver node's timer)."""
        if self.requested:
            self.requested = False
            self.heal()

    def heal(self) -> tuple:
        """Heal the active model from its check dwells; return (success, message)."""
        node = self._node
        model_id, document = node.active_model()
        if document is None:
            return False, 'no model yet: recalibrate first'
        store = node.session.store
        ids, joints, positions, _, verdicts = store.checks(model_id)
        rows = change_dwells(ids, verdicts, node.health_config().window)
        self._tried_with = (model_id, int(ids[-1]) if len(ids) else None)
        try:
            healed, healed_id, result = node.worker.submit(
                heal_detached, document, joints[rows], positions[rows], node.kinematics,
                node.health_config()).result()
        except CalibRosError as err:
            return False, f'heal failed: {err}'
        except Exception as err:  # noqa: B902 - a fault is answered, and the service serves on
            answer, log = fault_report(err)
            node.get_logger().error(f'heal failed: {log}')
            return False, f'heal failed: {answer}'
        answer = {**result, 'from_model_id': model_id, 'model_id': healed_id,
                  'dwell_ids': [int(i) for i in ids[rows]]}
        if healed is None:
            self.last_refusal = result['message']
            node.get_logger().warning(f'heal of model {model_id}: {result["message"]}',
                                      throttle_duration_sec=30.0)
            return False, json.dumps(answer)
        try:
            model = model_from_document(healed, node.kinematics)
            node.history.keep(healed, healed_id)   # as a recalibration's model
            store.record_heal(healed_id, model_id, ids[rows], result['text'])
        except CalibRosError as err:
            return False, f'heal failed: {err}'
        self.last_refusal = ''
        node.activate_model(model, healed_id, healed)
        node.publish_report(answer)
        node.get_logger().info(f'healed: model {model_id} -> {healed_id} after {len(rows)} '
                               f'check dwells: {result["text"]}')
        return True, json.dumps(answer)

    def status(self, model_id) -> dict:
        """Return the diagnostics' key-values of the heals: the active model's, the last no."""
        values = {}
        heal = self._node.session.store.heal_of(model_id) if model_id else None
        if heal is not None:
            values['health/healed'] = (f'healed: model {heal["from_model_id"]} -> {model_id} '
                                       f'after {heal["n_dwells"]} check dwells')
        if self.last_refusal:
            values['health/heal_refused'] = self.last_refusal
        return values
