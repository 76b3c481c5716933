# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The sample store: every paired sample, durable once :meth:`SampleStore.append` returns.

SQLite in WAL mode with ``synchronous=FULL``: a sample whose append returned survives a crash
or a SIGKILL of the process. The store keeps the raw window stamps, the counts and the source
of each sample and exports to the dataset CSV contract.

It also keeps the model-health history (:mod:`calib_ros.workflow.health`): which model was
activated after which sample, each later sample's check error against that model, and each
heal (:mod:`calib_ros.workflow.heal`: which model was healed into which, on which check
dwells), so that the history survives a restart. The three tables came after schema version 1
and are created where missing: a store written before them opens as it is.

It fails soft on the machine's own faults (:mod:`calib_ros.workflow.storage`): a store that
cannot be written (the disk full, the file system read-only) is opened read-only where it
exists, or not at all, and each write raises a :class:`~calib_ros.errors.StorageError` naming
the cause; each write tries again to open it (samples come a dwell at a time: a try costs
nothing next to one), so storing resumes by itself with the first sample once the disk has
room again. A store held by another calibrator
(``exclusive``) or a file that is not a store is refused when it is opened.
"""

import fcntl
import os
from pathlib import Path
import sqlite3
import threading

from calib_ros.errors import DatasetError, StorageError
from calib_ros.kinematics.roof_bolter import JOINT_NAMES, JOINT_TYPES
from calib_ros.workflow.dataset import Dataset
from calib_ros.workflow.pairing import Sample
from calib_ros.workflow.storage import storage_error
import numpy as np

SCHEMA_VERSION = 1
_TABLES = (
    'CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)',
    'CREATE TABLE IF NOT EXISTS samples ('
    ' id INTEGER PRIMARY KEY AUTOINCREMENT, stamp_start_ns INTEGER NOT NULL,'
    ' stamp_end_ns INTEGER NOT NULL, joints TEXT NOT NULL, x REAL NOT NULL,'
    ' y REAL NOT NULL, z REAL NOT NULL, n_joint_states INTEGER NOT NULL,'
    ' n_points INTEGER NOT NULL, source TEXT NOT NULL, point_spread REAL NOT NULL)',
    'CREATE TABLE IF NOT EXISTS activations (model_id TEXT PRIMARY KEY,'
    ' after_sample_id INTEGER NOT NULL)',
    'CREATE TABLE IF NOT EXISTS checks (model_id TEXT NOT NULL,'
    ' sample_id INTEGER NOT NULL, ex REAL NOT NULL, ey REAL NOT NULL, ez REAL NOT NULL,'
    ' verdict TEXT NOT NULL, PRIMARY KEY (model_id, sample_id))',
    'CREATE TABLE IF NOT EXISTS heals (model_id TEXT PRIMARY KEY, from_model_id TEXT NOT NULL,'
    ' first_sample_id INTEGER NOT NULL, last_sample_id INTEGER NOT NULL,'
    ' n_dwells INTEGER NOT NULL, change TEXT NOT NULL)')


class SampleStore:
    """
    Append-only store of samples for one robot's joints, in ``path`` (SQLite).

    ``exclusive``: this store's writer is the only one (the calibrator): its data directory
    is locked for the store's life, and a second writer is refused. ``failure`` is the
    StorageError that keeps it from being written (None: it is written), ``writable``
    whether a write can be tried at once.
    """

    def __init__(self, path, joint_names=JOINT_NAMES, joint_types=JOINT_TYPES,
                 exclusive=False):
        self.path = Path(path).resolve()
        self.joint_names = tuple(joint_names)
        self.joint_types = tuple(joint_types)
        self.exclusive = bool(exclusive)
        # The calibrator appends from its sensor callbacks and reads from its recalibration
        # thread: one connection, used under a lock.
        self._lock = threading.Lock()
        # What _grown has read, by query: {key: (the last id, the columns)}.
        self._grown_lock = threading.Lock()
        self._grown_rows = {}
        self._db, self.writable, self.failure = None, False, None
        self._holder = None
        self._open()

    def _open(self):
        """Open the store to write; else to read, as it is; else not (``failure`` says why)."""
        try:
            self._connect(writable=True)
            self.failure = None
            return
        except StorageError as err:
            if err.cause in ('locked', 'not_a_database'):
                self.close()
                raise
            self.failure = err
        if self._db is None and self.path.exists():
            try:
                self._connect(writable=False)
            except StorageError as err:
                if err.cause == 'not_a_database':
                    raise
                # Unreadable as well: it stays unopened, and a write tries again.

    def _connect(self, writable):
        """Connect to the store to write (creating it) or to read; StorageError if not."""
        if self._db is not None:
            self._db.close()
            self._db, self.writable = None, False
        try:
            if writable:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._hold_directory()
                db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
            else:
                # A WAL store on a read-only file system: its journal cannot be made there, and
                # nobody can write it meanwhile, so it is read as the immutable file it is.
                db = sqlite3.connect(f'file:{self.path}?immutable=1', uri=True,
                                     isolation_level=None, check_same_thread=False)
        except StorageError:
            raise
        except (sqlite3.Error, OSError) as err:
            raise storage_error(err, self.path, 'open the sample store') from err
        try:
            if writable:
                db.execute('PRAGMA journal_mode=WAL')
                db.execute('PRAGMA synchronous=FULL')
                for table in _TABLES:
                    db.execute(table)
            self._check_meta(db, writable)
        except (sqlite3.Error, OSError) as err:
            db.close()
            raise storage_error(err, self.path, 'open the sample store') from err
        except DatasetError:
            db.close()
            raise
        self._db, self.writable = db, writable

    def _hold_directory(self):
        """Lock the data directory for this writer (``exclusive``): another one is refused."""
        if not self.exclusive or self._holder is not None:
            return
        holder = os.open(self.path.parent, os.O_RDONLY)
        try:
            fcntl.flock(holder, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as err:
            os.close(holder)
            raise StorageError('locked', f'{self.path}: another calibrator writes to this data '
                               f'directory ({self.path.parent}); give each its own data_dir'
                               ) from err
        self._holder = holder

    def _check_meta(self, db, writable):
        meta = dict(db.execute('SELECT key, value FROM meta'))
        expected = {'schema_version': str(SCHEMA_VERSION),
                    'joint_names': ','.join(self.joint_names)}
        if not meta:
            if writable:
                with db:
                    db.executemany('INSERT INTO meta VALUES (?, ?)', expected.items())
            return
        for key, value in expected.items():
            if meta.get(key) != value:
                raise DatasetError(f'{self.path}: sample store has {key} {meta.get(key)!r}, '
                                   f'expected {value!r}')

    def _writing(self):
        """Return the connection to write with, opening the store again if it was not."""
        if not self.writable:
            self._open()
        if not self.writable:
            raise self.failure
        return self._db

    def _write(self, what, operation):
        """Run ``operation(db)`` on the connection to write; StorageError naming the cause."""
        with self._lock:
            db = self._writing()
            try:
                result = operation(db)
            except sqlite3.Error as err:
                self.failure = storage_error(err, self.path, what)
                raise self.failure from err
            self.failure = None
            return result

    def _read(self, query, parameters=()) -> list:
        """Return the rows of ``query`` (none while the store cannot be opened)."""
        with self._lock:
            if self._db is None:
                return []
            try:
                return self._db.execute(query, parameters).fetchall()
            except sqlite3.Error as err:
                raise storage_error(err, self.path, 'read the sample store') from err

    def append(self, sample: Sample) -> int:
        """Store one sample durably; return its id (StorageError: it was not stored)."""
        joints = ','.join(repr(float(v)) for v in sample.joints)
        x, y, z = (float(v) for v in sample.position)
        values = (int(sample.stamp_start_ns), int(sample.stamp_end_ns), joints, x, y, z,
                  int(sample.n_joint_states), int(sample.n_points), sample.source,
                  float(sample.point_spread))
        return self._write('store a sample', lambda db: int(db.execute(
            'INSERT INTO samples (stamp_start_ns, stamp_end_ns, joints, x, y, z,'
            ' n_joint_states, n_points, source, point_spread) VALUES (?,?,?,?,?,?,?,?,?,?)',
            values).lastrowid))

    def __len__(self) -> int:
        rows = self._read('SELECT COUNT(*) FROM samples')
        return int(rows[0][0]) if rows else 0

    def dataset(self) -> Dataset:
        """Return every stored sample as a :class:`Dataset` (stamp: middle of the window)."""
        def parse(rows):
            ids, joints, positions = self._columns(rows)
            stamps = np.array([0.5 * (r[5] + r[6]) * 1e-9 for r in rows], dtype=float)
            return ids, stamps, joints, positions
        _, stamps, joints, positions = self._grown(
            'dataset', 'SELECT id, joints, x, y, z, stamp_start_ns, stamp_end_ns FROM samples'
            ' WHERE id > ? ORDER BY id', (), parse)
        return Dataset(stamps, joints, positions, self.joint_names, self.joint_types)

    def _grown(self, key, query, parameters, parse) -> tuple:
        """
        Return the columns of ``query``'s rows: those read before, and those after the last.

        Samples and checks are only ever appended, so the rows read before are kept and only
        those stored since are read (``query`` ends in ``id > ? ORDER BY id``, the last id
        read after ``parameters``): the guidance, the model checks and the markers read after
        every sample, and a campaign of 10,000 would otherwise parse them all each time.
        ``parse(rows)`` gives the columns, the ids first; the arrays are read-only, shared
        by what is returned until more rows come.
        """
        with self._grown_lock:
            last_id, columns = self._grown_rows.get(key, (0, None))
            rows = self._read(query, (*parameters, last_id))
            if rows or columns is None:
                new = parse(rows)
                if columns is not None:
                    new = tuple(old + fresh if isinstance(old, list) else
                                np.concatenate([old, fresh]) for old, fresh in zip(columns, new))
                for column in new:
                    if isinstance(column, np.ndarray):
                        column.flags.writeable = False
                columns = new
                self._grown_rows[key] = (int(columns[0][-1]) if len(columns[0]) else 0,
                                         columns)
            return columns

    def activate(self, model_id: str) -> int:
        """
        Note that ``model_id`` is active from now on; return the last sample id before it.

        The samples stored after that id are the model's checks. A model activated before
        (a restart that loads it) keeps the history it has.
        """
        def record(db):
            db.execute('INSERT OR IGNORE INTO activations (model_id, after_sample_id)'
                       ' SELECT ?, COALESCE(MAX(id), 0) FROM samples', (model_id,))
            return int(db.execute('SELECT after_sample_id FROM activations WHERE'
                                  ' model_id = ?', (model_id,)).fetchone()[0])
        return self._write('record the model activation', record)

    def unchecked(self, model_id: str) -> tuple:
        """Return (ids, joints, positions) of the active ``model_id``'s samples not checked."""
        rows = self._read(
            'SELECT s.id, s.joints, s.x, s.y, s.z FROM samples s JOIN activations a'
            ' ON a.model_id = ? WHERE s.id > a.after_sample_id AND s.id > COALESCE('
            ' (SELECT MAX(sample_id) FROM checks WHERE model_id = ?), 0) ORDER BY s.id',
            (model_id, model_id))
        return self._columns(rows)

    def add_checks(self, model_id: str, sample_ids, errors, verdicts) -> None:
        """Store the check errors (M, 3) m of ``sample_ids`` and the verdict after each."""
        rows = [(model_id, int(i), *(float(v) for v in error), verdict)
                for i, error, verdict in zip(sample_ids, errors, verdicts)]

        def insert(db):
            # One transaction: a crash (or a full disk at the commit) leaves all of the batch
            # or none (autocommit otherwise).
            db.execute('BEGIN')
            try:
                db.executemany('INSERT INTO checks VALUES (?, ?, ?, ?, ?, ?)', rows)
                db.execute('COMMIT')
            except sqlite3.Error:
                db.execute('ROLLBACK')
                raise
        self._write('store the model checks', insert)

    def checks(self, model_id: str) -> tuple:
        """Return (ids, joints, positions, errors, verdicts) of ``model_id``'s checks, in order."""
        def parse(rows):
            ids, joints, positions = self._columns(rows)
            errors = np.array([r[5:8] for r in rows], dtype=float).reshape(-1, 3)
            return ids, joints, positions, errors, [r[8] for r in rows]
        ids, joints, positions, errors, verdicts = self._grown(
            ('checks', model_id),
            'SELECT s.id, s.joints, s.x, s.y, s.z, c.ex, c.ey, c.ez, c.verdict FROM checks c'
            ' JOIN samples s ON s.id = c.sample_id WHERE c.model_id = ? AND s.id > ?'
            ' ORDER BY s.id', (model_id,), parse)
        return ids, joints, positions, errors, list(verdicts)

    def record_heal(self, model_id, from_model_id, sample_ids, change) -> None:
        """Record that ``model_id`` is ``from_model_id`` healed on the checks ``sample_ids``."""
        ids = [int(i) for i in sample_ids]
        self._write('record the heal', lambda db: db.execute(
            'INSERT OR REPLACE INTO heals VALUES (?, ?, ?, ?, ?, ?)',
            (model_id, from_model_id, min(ids), max(ids), len(ids), change)))

    def heal_of(self, model_id: str):
        """Return the heal that made ``model_id`` as a dict, or None (not a healed model)."""
        rows = self._read('SELECT from_model_id, first_sample_id, last_sample_id, n_dwells,'
                          ' change FROM heals WHERE model_id = ?', (model_id,))
        if not rows:
            return None
        source, first, last, count, change = rows[0]
        return {'model_id': model_id, 'from_model_id': source, 'first_sample_id': first,
                'last_sample_id': last, 'n_dwells': count, 'change': change}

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
        """Close the database and let the data directory go."""
        with self._lock:
            if self._db is not None:
                self._db.close()
                self._db, self.writable = None, False
            if self._holder is not None:
                os.close(self._holder)   # the lock goes with the descriptor
                self._holder = None
