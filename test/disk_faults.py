# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
A full or read-only disk where the tests cannot make a real one: at the store's own calls.

:func:`install` wraps every SQLite connection and ``os.fsync``: while ``fault()`` says
'full' or 'read_only', a statement that writes raises the real ``sqlite3.OperationalError``
SQLite raises on such a disk, and an fsync the real ``OSError`` (ENOSPC, EROFS); creating a
table that exists writes nothing, as in SQLite. No LD_PRELOAD: the tests of one process
install it themselves, and a process the tests start does through ``fault_site/`` (its
``sitecustomize``), reading the fault from the file ``CALIB_ROS_DISK_FAULT`` names.
"""

import errno
import os
import sqlite3

#: What SQLite and the operating system say when a write meets the fault.
SQLITE_MESSAGES = {'full': 'database or disk is full',
                   'read_only': 'attempt to write a readonly database'}
OS_ERRORS = {'full': errno.ENOSPC, 'read_only': errno.EROFS}


def install(fault, patch=setattr):
    """Make SQLite's connections and ``os.fsync`` fail as ``fault()`` says (None: they do not)."""
    connect, fsync = sqlite3.connect, os.fsync

    class Connection:
        """A real SQLite connection whose writes fail on a faulty disk."""

        def __init__(self, connection):
            self._connection = connection

        def _refuse(self, sql):
            cause = fault()
            if cause is None:
                return
            words = sql.split()
            first = words[0].upper()
            writes = first in ('INSERT', 'COMMIT') or sql.startswith('PRAGMA journal_mode')
            if first == 'CREATE':
                table = words[5] if [w.upper() for w in words[2:5]] == ['IF', 'NOT', 'EXISTS'] \
                    else words[2]
                writes = not self._connection.execute(
                    'SELECT 1 FROM sqlite_master WHERE name = ?', (table,)).fetchone()
            if writes:
                raise sqlite3.OperationalError(SQLITE_MESSAGES[cause])

        def execute(self, sql, *args):
            self._refuse(sql)
            return self._connection.execute(sql, *args)

        def executemany(self, sql, rows):
            self._refuse(sql)
            return self._connection.executemany(sql, rows)

        def close(self):
            self._connection.close()

        def __enter__(self):
            return self._connection.__enter__()

        def __exit__(self, *exc):
            return self._connection.__exit__(*exc)

    def faulty_fsync(descriptor):
        cause = fault()
        if cause is not None:
            raise OSError(OS_ERRORS[cause], os.strerror(OS_ERRORS[cause]))
        return fsync(descriptor)

    patch(sqlite3, 'connect', lambda *args, **kwargs: Connection(connect(*args, **kwargs)))
    patch(os, 'fsync', faulty_fsync)


def fault_from_file(path):
    """Return a ``fault()`` that reads the fault from ``path`` (empty or absent: none)."""
    def fault():
        try:
            text = open(path, encoding='utf-8').read().strip()
        except FileNotFoundError:
            return None
        return text or None
    return fault
