# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
A calibration session: validated readings in, durable samples out, recalibration on demand.

The calibrator node and the headless bag replay both run one, so a bag replayed without DDS
goes through the same pairing, storage and calibration as the live graph. A sample that the
store cannot take (the disk full, the file system read-only) is not acknowledged: it is
counted by cause in ``store_failed``, and the session goes on.
"""

from collections import Counter
from pathlib import Path

from calib_ros.errors import StorageError
from calib_ros.kinematics.roof_bolter import RoofBolterKinematics
from calib_ros.workflow.health import assess, HealthConfig, verdicts_along
from calib_ros.workflow.pairing import PairingConfig, SamplePairer
from calib_ros.workflow.recalibration import recalibrate
from calib_ros.workflow.sample_store import SampleStore
import numpy as np


class CalibrationSession:
    """Pairs readings and points, stores each sample durably, recalibrates on the store."""

    def __init__(self, data_dir, kinematics=None, pairing: PairingConfig = None,
                 auto_capture: bool = True, exclusive: bool = False):
        self.kinematics = kinematics or RoofBolterKinematics()
        self.data_dir = Path(data_dir).expanduser().resolve()
        self.store = SampleStore(self.data_dir / 'samples.sqlite3', self.kinematics.joint_names,
                                 self.kinematics.joint_types, exclusive)
        self.pairer = SamplePairer(self.kinematics.n_joints, pairing)
        self.auto_capture = auto_capture
        self.rejected = Counter()
        self.received = Counter()
        self.store_failed = Counter()   # samples the store could not take, by cause
        self._recorded = set()          # the models whose activation the store holds
        self._pending = None            # a model activated while the store could not say so

    def _stored(self, sample):
        """Store ``sample``: return (sample id, sample), or None where it could not be."""
        if self._pending is not None:
            self.activate(self._pending)   # first, so that this sample is one of its checks
        try:
            return self.store.append(sample), sample
        except StorageError as err:
            self.store_failed[err.cause] += 1
            return None

    def joint_state(self, stamp_ns: int, joints):
        """Feed a valid joint reading; return (sample id, sample) if one was stored."""
        self.received['joint_states'] += 1
        sample = self.pairer.add_joint_state(stamp_ns, joints)
        if sample is None or not self.auto_capture:
            return None
        return self._stored(sample)

    def point(self, stamp_ns: int, point):
        """Feed a valid tracker measurement; return (sample id, sample) if one was stored."""
        self.received['tracker/points'] += 1
        sample = self.pairer.add_point(stamp_ns, point)
        if sample is None or not self.auto_capture:
            return None
        return self._stored(sample)

    def reject(self, topic: str, reason: str) -> None:
        """Count a message of ``topic`` dropped for ``reason``."""
        self.rejected[f'{topic}:{reason}'] += 1

    def capture(self):
        """Store a sample of the current static window now; CaptureError, StorageError: not."""
        sample = self.pairer.capture()
        try:
            return self.store.append(sample), sample
        except StorageError as err:
            self.store_failed[err.cause] += 1
            raise

    def feed(self, joint_stamps, joints, point_stamps, points) -> list:
        """
        Feed a batch of valid joint readings and tracker points, merged in stamp order.

        Readings and points with equal stamps go readings first, as a recording interleaves
        them. Return the (sample id, sample) pairs stored on the way.
        """
        joint_stamps = np.asarray(joint_stamps, dtype=np.int64)
        point_stamps = np.asarray(point_stamps, dtype=np.int64)
        order = np.argsort(np.concatenate([joint_stamps, point_stamps]), kind='stable')
        stored = []
        n_joints = len(joint_stamps)
        for index in order:
            if index < n_joints:
                result = self.joint_state(int(joint_stamps[index]), joints[index])
            else:
                result = self.point(int(point_stamps[index - n_joints]),
                                    points[index - n_joints])
            if result is not None:
                stored.append(result)
        return stored

    def recalibrate(self, **kwargs):
        """Recalibrate on every stored sample; the arguments are recalibration.recalibrate's."""
        return recalibrate(self.store.dataset(), robot=self.kinematics, **kwargs)

    def activate(self, model_id: str) -> bool:
        """
        Record in the store that ``model_id`` is active now; return whether it could.

        Where the store cannot take it yet, it is recorded before the next sample is stored
        (or the next check): the model's checks miss none.
        """
        try:
            self.store.activate(model_id)
        except StorageError:
            self._pending = model_id
            return False
        self._recorded.add(model_id)
        self._pending = None
        return True

    def check(self, model, model_id: str, reference, config: HealthConfig = HealthConfig()):
        """
        Check ``model`` on the samples stored since it was activated; return the verdict.

        Each sample not yet checked gets its error (measured - predicted) and the verdict
        after it, both stored; ``reference`` is the model's held-out pose errors (K, 3) m.
        Checks the store cannot take (the disk full) wait in it for the next call, and the
        verdict is the stored checks' meanwhile.
        """
        if model_id not in self._recorded and model_id == self._pending:
            self.activate(model_id)
        ids, joints, positions = self.store.unchecked(model_id)
        check_ids, check_joints, _, errors, verdicts = self.store.checks(model_id)
        if len(ids):
            new = positions - model.predict(joints)
            errors = np.concatenate([errors, new])
            added = verdicts_along(reference, errors, config, previous=verdicts)
            try:
                self.store.add_checks(model_id, ids, new, added)
            except StorageError:
                errors = errors[:len(check_ids)]
            else:
                check_ids, check_joints = np.concatenate([check_ids, ids]), np.concatenate(
                    [check_joints, joints])
                verdicts = [*verdicts, *added]
        return assess(reference, errors, check_ids, check_joints, config, verdicts[:-1])

    def statistics(self) -> dict:
        """
        Return what the session has seen: messages, rejections, pairing events, samples.

        ``store_failed`` counts the samples not stored by cause, and ``store_failure`` is
        the cause that keeps the store from being written now (None: it is written).
        """
        failure = self.store.failure
        return {'received': dict(self.received), 'rejected': dict(self.rejected),
                'pairing': dict(self.pairer.counts), 'samples_stored': len(self.store),
                'store_failed': dict(self.store_failed),
                'store_failure': None if failure is None else failure.cause}

    def close(self) -> None:
        """Close the sample store."""
        self.store.close()
