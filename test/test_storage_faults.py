# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The machine's own faults at the store and the model writer: a full disk, a read-only one.

These run in one process, where the disk's faults come from a fake at the store's and the
writer's own calls: SQLite's real ``sqlite3.OperationalError`` and the operating system's
``OSError(ENOSPC)``, raised where a full or read-only disk raises them (no LD_PRELOAD).
test_ros_storage.py makes the same faults on a real small file system, live.
"""

import errno
import sqlite3

from calib_ros.errors import StorageError
from calib_ros.workflow.health import HealthConfig
from calib_ros.workflow.model_io import save_model
from calib_ros.workflow.pairing import Sample
from calib_ros.workflow.sample_store import SampleStore
from calib_ros.workflow.session import CalibrationSession
from calib_ros.workflow.storage import storage_cause
from disk_faults import install
import numpy as np
import pytest


class Disk:
    """The disk that the store's calls meet (:mod:`disk_faults`): ``fault`` None or a cause."""

    def __init__(self, monkeypatch):
        self.fault = None
        install(lambda: self.fault, monkeypatch.setattr)


@pytest.fixture
def disk(monkeypatch):
    return Disk(monkeypatch)


def _sample(index) -> Sample:
    start = int((index + 1) * 12e9)
    return Sample(start, start + int(2e9), np.full(6, 0.01 * index), np.array([1.0, 0.0, index]),
                  200, 200, 'auto', 5e-5)


def test_a_full_disk_leaves_samples_unacknowledged_and_storing_resumes(disk, tmp_path):
    session = CalibrationSession(tmp_path)
    acknowledged = [session._stored(_sample(i)) for i in range(3)]
    disk.fault = 'full'
    refused = [session._stored(_sample(i)) for i in range(3, 7)]
    assert refused == [None] * 4 and session.store_failed == {'full': 4}
    assert session.statistics()['store_failure'] == 'full'
    with pytest.raises(StorageError, match='the disk is full') as raised:
        session.store.append(_sample(7))
    assert raised.value.cause == 'full' and isinstance(raised.value, OSError)
    disk.fault = None
    acknowledged += [session._stored(_sample(i)) for i in range(8, 10)]
    assert session.statistics()['store_failure'] is None
    # Every sample acknowledged, before and after, is in the store; nothing else is.
    assert [row[0] for row in acknowledged] == [1, 2, 3, 4, 5]
    np.testing.assert_array_equal(session.store.dataset().positions[:, 2], [0, 1, 2, 8, 9])
    session.close()


def test_a_full_disk_at_start_opens_no_store_and_storing_starts_with_room(disk, tmp_path):
    disk.fault = 'full'
    store = SampleStore(tmp_path / 'data' / 'samples.sqlite3')
    assert store.failure.cause == 'full' and not store.writable
    assert len(store) == 0 and len(store.dataset()) == 0   # nothing to read, and no error
    with pytest.raises(StorageError) as raised:
        store.append(_sample(0))
    assert raised.value.cause == 'full'
    disk.fault = None
    assert store.append(_sample(1)) == 1 and store.failure is None and len(store) == 1
    store.close()


def test_a_read_only_store_is_read_as_it_is_and_refuses_each_sample(disk, tmp_path):
    path = tmp_path / 'samples.sqlite3'
    store = SampleStore(path)
    for index in range(4):
        store.append(_sample(index))
    store.close()
    disk.fault = 'read_only'
    store = SampleStore(path, exclusive=True)
    assert store.failure.cause == 'read_only' and not store.writable
    assert len(store) == 4 and store.dataset().positions[-1, 2] == 3
    with pytest.raises(StorageError, match='read-only'):
        store.append(_sample(4))
    assert len(store) == 4
    store.close()


def test_the_model_health_goes_on_from_the_stored_checks_while_the_disk_is_full(disk,
                                                                                tmp_path):
    session = CalibrationSession(tmp_path)

    class Truth:

        def predict(self, joints):
            return np.column_stack([np.ones(len(joints)), np.zeros(len(joints)),
                                    np.round(joints[:, 0] / 0.01)])

    reference = np.zeros((5, 3)) + 1e-4
    disk.fault = 'full'
    assert not session.activate('m')   # recorded later, by the check
    disk.fault = None
    for index in range(3):
        session._stored(_sample(index))
    first = session.check(Truth(), 'm', reference, HealthConfig())
    assert first.checks == 3
    for index in range(3, 6):
        session._stored(_sample(index))
    disk.fault = 'full'
    meanwhile = session.check(Truth(), 'm', reference, HealthConfig())
    assert meanwhile.checks == 3   # the new checks wait in the store
    disk.fault = None
    assert session.check(Truth(), 'm', reference, HealthConfig()).checks == 6
    session.close()


def test_a_second_writer_is_refused_and_a_file_that_is_no_store_is_not_touched(tmp_path):
    first = SampleStore(tmp_path / 'samples.sqlite3', exclusive=True)
    with pytest.raises(StorageError, match='another calibrator writes to this data directory'
                       ) as raised:
        SampleStore(tmp_path / 'samples.sqlite3', exclusive=True)
    assert raised.value.cause == 'locked'
    reader = SampleStore(tmp_path / 'samples.sqlite3')   # a reader (the CLI, a test) may
    reader.close()
    first.close()
    SampleStore(tmp_path / 'samples.sqlite3', exclusive=True).close()   # let go at close
    garbage = tmp_path / 'other' / 'samples.sqlite3'
    garbage.parent.mkdir()
    garbage.write_bytes(b'a spreadsheet, not a sample store' * 200)
    with pytest.raises(StorageError, match='not a calib_ros sample store') as raised:
        SampleStore(garbage, exclusive=True)
    assert raised.value.cause == 'not_a_database'
    assert garbage.read_bytes().startswith(b'a spreadsheet')
    # The data directory was let go with the refusal.
    SampleStore(garbage.parent / 'new.sqlite3', exclusive=True).close()


@pytest.mark.parametrize('cause', ['full', 'read_only'])
def test_a_model_write_that_fails_leaves_the_old_file_whole(disk, tmp_path, cause):
    path = tmp_path / 'model.json'
    save_model({'format': 'old'}, path)
    before = path.read_bytes()
    disk.fault = cause
    with pytest.raises(StorageError, match='cannot write the model file') as raised:
        save_model({'format': 'new', 'padding': 'x' * 10000}, path)
    assert raised.value.cause == cause
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ['model.json']   # no temporary left


def test_the_causes_of_real_errors():
    assert storage_cause(OSError(errno.ENOSPC, 'No space left on device')) == 'full'
    assert storage_cause(OSError(errno.EROFS, 'Read-only file system')) == 'read_only'
    assert storage_cause(OSError(errno.EIO, 'Input/output error')) == 'io'
    db = sqlite3.connect(':memory:')
    with pytest.raises(sqlite3.Error) as raised:
        db.execute('SELECT * FROM absent')
    assert storage_cause(raised.value) == 'io'
    for message, cause in (('database or disk is full', 'full'),
                           ('attempt to write a readonly database', 'read_only'),
                           ('database is locked', 'locked'),
                           ('file is not a database', 'not_a_database')):
        assert storage_cause(sqlite3.OperationalError(message)) == cause
