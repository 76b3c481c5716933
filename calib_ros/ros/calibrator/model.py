# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibrator's active model: loaded from the history, activated, and checked.

Every sample stored after a model is activated is a check of it
(:mod:`calib_ros.workflow.health`): :meth:`ActiveModel.check` stores the checks and the
verdict after them. The model is read by the sensor path (its corrected poses), the
executor's callbacks (health, guidance, commands) and the solver's thread (a recalibration
or a heal activates another): an activation and a check hold one lock, and the sensor path
reads the model as one reference.
"""

from contextlib import contextmanager
import json
import threading
import time

from calib_ros.errors import CalibRosError, ModelFileError
from calib_ros.workflow.model_io import model_from_document, read_document
from calib_ros.workflow.recalibration import model_id_of
import numpy as np


class ActiveModel:
    """
    The active model of a calibrator, its document and its health.

    ``session`` is the calibration session whose store keeps the checks, ``history`` the
    model file and the accepted ones (:class:`~calib_ros.workflow.model_history.ModelHistory`),
    ``health_config`` returns the :class:`~calib_ros.workflow.health.HealthConfig` of the
    parameters now, and ``activated`` is called after each activation.
    """

    def __init__(self, session, history, kinematics, logger, health_config, activated):
        self._session, self.history, self._kinematics = session, history, kinematics
        self._logger, self._health_config, self._activated = logger, health_config, activated
        self._lock = threading.Lock()
        self.model, self.model_id, self.document, self._loaded_at = None, '', None, None
        self._reference = None
        self.health = None
        #: Per-axis variances (3,) m^2 of the corrected poses: the held-out errors.
        self.position_variance = np.zeros(3)

    def load(self) -> bool:
        """Load the model file; if it is corrupt, the newest good one. Return whether one was."""
        for path in self.history.candidates():
            try:
                document = read_document(path)
                model = model_from_document(document, self._kinematics, path)
            except ModelFileError as err:
                self._session.rejected['model_file_invalid'] += 1
                self._logger.error(f'not using the model file: {err}')
                continue
            model_id = model_id_of(document)
            # Until a recalibration reports held-out errors, the training errors stand in.
            self.activate(model, model_id, document, document.get('training'))
            self._logger.info(f'loaded model {model_id} from {path}')
            return True
        return False

    def activate(self, model, model_id, document, report=None) -> None:
        """
        Make ``model`` the active one: its checks start (or go on) from here.

        ``report`` (a recalibration's) gives the held-out errors that the corrected poses'
        covariance takes from now on.
        """
        if report is not None:
            self.position_variance = variance_of(report)
        reference = (document.get('validation') or {}).get('pose_errors_m')
        with self._lock:
            self.model, self.model_id, self.document = model, model_id, document
            self._loaded_at = time.monotonic()
            self._reference = None if not reference else np.asarray(reference, float)
            self.health = None
            self._session.activate(model_id)   # where the store cannot yet, check() will
        self.check()
        self._activated()

    def check(self) -> bool:
        """Check the model on the samples stored since; return whether any were new."""
        with self._lock:
            if self.model is None:
                return False
            before = None if self.health is None else self.health.checks
            try:
                self.health = self._session.check(self.model, self.model_id, self._reference,
                                                  self._health_config())
            except CalibRosError as err:
                # The checks wait in the store (StorageError): the next tick takes them up.
                self._logger.error(f'model health: the checks could not be stored: {err}',
                                   throttle_duration_sec=10.0)
                return False
            return self.health.checks != before

    @contextmanager
    def snapshot(self):
        """Yield (model, model id) with the activations held off (the markers' snapshot)."""
        with self._lock:
            yield self.model, self.model_id

    def identity(self) -> tuple:
        """Return (model id, model document) of the active model ('', None: none)."""
        with self._lock:
            return self.model_id, self.document

    def age(self):
        """Return the seconds since the model was activated, None without one."""
        return None if self._loaded_at is None else time.monotonic() - self._loaded_at

    def verdict(self) -> tuple:
        """Return (success, message) of ``calibrator/verify``: the health verdict as JSON."""
        self.check()
        health = self.health
        if health is None:
            return False, 'no model yet: recalibrate first'
        return True, json.dumps({'model_id': self.model_id, **health.to_dict()})


def variance_of(report) -> np.ndarray:
    """Return per-axis variances (3,) m^2 from a report's ``after.rmse`` (mm); else zeros."""
    try:
        rmse = np.asarray(report['after']['rmse'], dtype=float)
    except (KeyError, TypeError, ValueError):
        return np.zeros(3)
    return (rmse / 1000.0) ** 2 if rmse.shape == (3,) else np.zeros(3)
