# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibrator's ``calibrator/recalibrate``, on the solver's side.

The fit runs in the solver's worker process
(:func:`calib_ros.workflow.recalibration.recalibrate_detached`): in the node's process it would
hold the GIL for the whole solve and stall the sensor callbacks, and corrected_pose with
them. Its model is activated only as :mod:`calib_ros.workflow.model_history` allows, kept in
the history first; the HTML report is written by the worker after the answer is sent.
"""

import json
import time

from calib_ros.errors import CalibRosError
from calib_ros.reporting.pages import report_page, write_report_of
from calib_ros.worker import fault_report, WorkerDied
from calib_ros.workflow.model_history import activation_refusal
from calib_ros.workflow.model_io import model_from_document
from calib_ros.workflow.recalibration import recalibrate_detached


class Recalibrator:
    """The recalibration of a :class:`~calib_ros.ros.nodes.calibrator.CalibratorNode`."""

    def __init__(self, node, outcomes):
        self._node = node
        # (level, text) of the report's writing, logged on the node's executor: this runs
        # on the worker's answer thread, which may still run while a SIGINT shuts the context
        # down, and rcl's logging with it.
        self._outcomes = outcomes

    def recalibrate(self) -> tuple:
        """Recalibrate on every stored sample; return (success, the answer's message)."""
        node = self._node
        started = time.monotonic()
        dataset = node.session.store.dataset()
        reports_dir = node.history.model_path.parent / 'reports'
        active_id, active_document = node.active_model()
        try:
            document, report, model_id, test_rows = node.worker.submit(
                recalibrate_detached, dataset.stamps, dataset.joints, dataset.positions,
                incumbent_document=active_document, robot=node.kinematics,
                **node.recalibration_settings()).result()
            for warning in report['warnings']:
                node.get_logger().warning(f'recalibration data: {warning}')
            report = {**report, 'report_html': str(report_page(reports_dir, model_id)),
                      'solve_s': time.monotonic() - started}
            self._write_report(document, dataset.subset(test_rows), reports_dir)
            refusal = activation_refusal(report, active_id)
            if refusal:
                node.get_logger().warning(refusal)
                return False, refusal
            model = model_from_document(document, node.kinematics)
            node.history.keep(document, model_id)
        except (CalibRosError, OSError) as err:
            message = f'recalibration failed: {err}'
            node.get_logger().error(message)
            return False, message
        except Exception as err:  # noqa: B902 - a fault is answered, and the service serves on
            answer, log = fault_report(err)
            node.get_logger().error(f'recalibration failed: {log}')
            return False, f'recalibration failed: {answer}'
        node.activate_model(model, model_id, document, report)
        node.publish_report(report)
        after = report['after']['rmse']
        node.get_logger().info(
            f'recalibrated: model {model_id} on {report["n_train"]} samples in '
            f'{report["solve_s"]:.2f} s; held-out RMSE x {after[0]:.2f} y {after[1]:.2f} '
            f'z {after[2]:.2f} mm')
        return True, json.dumps(report)

    def _write_report(self, document, test, reports_dir):
        """Have the worker write the HTML report, after the answer; note how it went."""
        future = self._node.worker.submit(write_report_of, document, test, reports_dir,
                                          self._node.kinematics)

        def done(finished):
            try:
                self._outcomes.append(('info', f'report written: {finished.result()}'))
            except WorkerDied:
                self._outcomes.append(('error', 'the HTML report was not written: the worker '
                                       'process died'))
            except (CalibRosError, OSError, ValueError) as err:
                self._outcomes.append(('error', f'the HTML report could not be written: {err}'))
        future.add_done_callback(done)
