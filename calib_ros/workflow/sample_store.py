# Copyright 2026 The calib_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The sample store: every paired sample, durable once :meth:`SampleStore.append` returns.

SQLite in WAL mode with ``synchronous=FULL``: a sample whose append returned survives a crash
or a SIGKILL of the process. The store keeps the raw window stamps, the counts and the source
of each sample and exports to the dataset CSV contract.

It also keeps the model-health history (:mod:`calib_ros.workflow.health`): which model was
activated after which sample, and each later sample's check error against that model, so that
the history survives a restart. The two tables came after schema version 1 and are created
where missing: a store written before them opens as it is.
"""

from pathlib import Path
import sqlite3
import threading

from calib_ros.errors import DatasetError
from calib_ros.kinematics.roof_bolter import JOINT_NAMES, JOINT_TYPES
from calib_ros.workflow.dataset import Dataset
from calib_ros.workflow.pairing import Sample
import numpy as np

SCHEMA_VERSION = 1


class SampleStore:
    """Append-only store of samples for one robot's joints, in ``path`` (SQLite)."""

    def __init__(self, path, joint_names=JOINT_NAMES, joint_types=JOINT_TYPES):
        self.path = Path(path).resolve()
        self.joint_names = tuple(joint_names)
        self.joint_types = tuple(joint_types)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # The calibrator appends from its sensor callbacks and reads from its recalibration
        # thread: one connection, used under a lock.
        self._lock = threading.Lock()
        self._db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
        self._db.execute('PRAGMA journal_mode=WAL')
        self._db.execute('PRAGMA synchronous=FULL')
        self._db.execute('CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)')
        self._db.execute(
            'CREATE TABLE IF NOT EXISTS samples ('
            ' id INTEGER PRIMARY KEY AUTOINCREMENT, stamp_start_ns INTEGER NOT NULL,'
            ' stamp_end_ns INTEGER NOT NULL, joints TEXT NOT NULL, x REAL NOT NULL,'
            ' y REAL NOT NULL, z REAL NOT NULL, n_joint_states INTEGER NOT NULL,'
            ' n_points INTEGER NOT NULL, source TEXT NOT NULL, point_spread REAL NOT NULL)')
        self._db.execute(
            'CREATE TABLE IF NOT EXISTS activations (model_id TEXT PRIMARY KEY,'
            ' after_sample_id INTEGER NOT NULL)')
        self._db.execute(
            'CREATE TABLE IF NOT EXISTS checks (model_id TEXT NOT NULL,'
            ' sample_id INTEGER NOT NULL, ex REAL NOT NULL, ey REAL NOT NULL, ez REAL NOT NULL,'
            ' verdict TEXT NOT NULL, PRIMARY KEY (model_id, sample_id))')
        self._check_meta()

    def _check_meta(self):
        meta = dict(self._db.execute('SELECT key, value FROM meta'))
        expected = {'schema_version': str(SCHEMA_VERSION),
                    'joint_names': ','.join(self.joint_names)}
        if not meta:
            with self._db:
                self._db.executemany('INSERT INTO meta VALUES (?, ?)', expected.items())
            return
        for key, value in expected.items():
            if meta.get(key) != value:
                raise DatasetError(f'{self.path}: sample store has {key} {meta.get(key)!r}, '
                                   f'expected {value!r}')

    def append(self, sample: Sample) -> int:
        """Store one sample durably; return its id."""
        joints = ','.join(repr(float(v)) for v in sample.joints)
        x, y, z = (float(v) for v in sample.position)
        with self._lock:
            cursor = self._db.execute(
                'INSERT INTO samples (stamp_start_ns, stamp_end_ns, joints, x, y, z,'
                ' n_joint_states, n_points, source, point_spread) VALUES (?,?,?,?,?,?,?,?,?,?)',
                (int(sample.stamp_start_ns), int(sample.stamp_end_ns), joints, x, y, z,
                 int(sample.n_joint_states), int(sample.n_points), sample.source,
                 float(sample.point_spread)))
            return int(cursor.lastrowid)

    def __len__(self) -> int:
        with self._lock:
            return int(self._db.execute('SELECT COUNT(*) FROM samples').fetchone()[0])

    def dataset(self) -> Dataset:
        """Return every stored sample as a :class:`Dataset` (stamp: middle of the window)."""
        with self._lock:
            rows = self._db.execute(
                'SELECT id, joints, x, y, z, stamp_start_ns, stamp_end_ns FROM samples'
                ' ORDER BY id').fetchall()
        _, joints, positions = self._columns(rows)
        stamps = np.array([0.5 * (r[5] + r[6]) * 1e-9 for r in rows], dtype=float)
        return Dataset(stamps, joints, positions, self.joint_names, self.joint_types)

    def activate(self, model_id: str) -> int:
        """
        Note that ``model_id`` is active from now on; return the last sample id before it.

        The samples stored after that id are the model's checks. A model activated before
        (a restart that loads it) keeps the history it has.
        """
        with self._lock:
            self._db.execute(
                'INSERT OR IGNORE INTO activations (model_id, after_sample_id)'
                ' SELECT ?, COALESCE(MAX(id), 0) FROM samples', (model_id,))
            return int(self._db.execute('SELECT after_sample_id FROM activations WHERE'
                                        ' model_id = ?', (model_id,)).fetchone()[0])

    def unchecked(self, model_id: str) -> tuple:
        """Return (ids, joints, positions) of the active ``model_id``'s samples not checked."""
        with self._lock:
            rows = self._db.execute(
                'SELECT s.id, s.joints, s.x, s.y, s.z FROM samples s JOIN activations a'
                ' ON a.model_id = ? WHERE s.id > a.after_sample_id AND s.id > COALESCE('
                ' (SELECT MAX(sample_id) FROM checks WHERE model_id = ?), 0) ORDER BY s.id',
                (model_id, model_id)).fetchall()
        return self._columns(rows)

    def add_checks(self, model_id: str, sample_ids, errors, verdicts) -> None:
        """Store the check errors (M, 3) m of ``sample_ids`` and the verdict after each."""
        rows = [(model_id, int(i), *(float(v) for v in error), verdict)
                for i, error, verdict in zip(sample_ids, errors, verdicts)]
        with self._lock:
            # One transaction: a crash leaves all of the batch or none (autocommit otherwise).
            self._db.execute('BEGIN')
            try:
                self._db.executemany('INSERT INTO checks VALUES (?, ?, ?, ?, ?, ?)', rows)
            except sqlite3.Error:
                self._db.execute('ROLLBACK')
                raise
            self._db.execute('COMMIT')

    def checks(self, model_id: str) -> tuple:
        """Return (ids, joints, positions, errors, verdicts) of ``model_id``'s checks, in order."""
        with self._lock:
            rows = self._db.execute(
                'SELECT s.id, s.joints, s.x, s.y, s.z, c.ex, c.ey, c.ez, c.verdict FROM checks c'
                ' JOIN samples s ON s.id = c.sample_id WHERE c.model_id = ? ORDER BY s.id',
                (model_id,)).fetchall()
        ids, joints, positions = self._columns(rows)
        errors = np.array([r[5:8] for r in rows], dtype=float).reshape(-1, 3)
        return ids, joints, positions, errors, [r[8] for r in rows]

    def _columns(self, rows) -> tuple:
        """Return (ids, joints, positions) of rows that start (id, joints, x, y, z)."""
        ids = np.array([r[0] for r in rows], dtype=np.int64)
        joints = np.array([[float(v) for v in r[1].split(',')] for r in rows]).reshape(
            len(rows), len(self.joint_names))
        positions = np.array([r[2:5] for r in rows], dtype=float).reshape(-1, 3)
        return ids, joints, positions

    def export_csv(self, path) -> int:
        """Write the samples in the dataset CSV contract; return how many."""
        dataset = self.dataset()
        dataset.to_csv(path)
        return len(dataset)

    def close(self) -> None:
        """Close the database."""
        with self._lock:
            self._db.close()
