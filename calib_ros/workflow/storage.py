# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
What the machine's storage did: SQLite's and the file system's errors, by their cause.

A full disk and a file system remounted read-only are ordinary events on a machine
controller. :func:`storage_error` turns what SQLite or the operating system raised into a
:class:`~calib_ros.errors.StorageError` that names its cause, so that the sample store and
the model writer fail soft and say why in one word (``diagnostics``' ``store_failed:<cause>``).
"""

import errno
import os
from pathlib import Path

from calib_ros.errors import StorageError

#: SQLite's primary result codes of each cause (the low byte of an extended code).
_SQLITE_CAUSES = {13: 'full', 8: 'read_only', 5: 'locked', 6: 'locked', 26: 'not_a_database',
                  11: 'not_a_database'}
#: Before Python 3.11 sqlite3's errors carry no code: their messages tell.
_SQLITE_MESSAGES = (('disk is full', 'full'), ('readonly database', 'read_only'),
                    ('database is locked', 'locked'), ('not a database', 'not_a_database'),
                    ('malformed', 'not_a_database'))
_OS_CAUSES = {errno.ENOSPC: 'full', errno.EDQUOT: 'full', errno.EROFS: 'read_only',
              errno.EACCES: 'read_only', errno.EPERM: 'read_only'}
#: How each cause reads in a message.
WORDS = {'full': 'the disk is full', 'read_only': 'the file system is read-only',
         'locked': 'another calibrator holds the store', 'not_a_database':
         'the file is not a calib_ros sample store', 'io': 'the disk failed'}


def storage_cause(err, path=None) -> str:
    """Return the cause of ``err`` (sqlite3.Error or OSError) at ``path``: see WORDS."""
    if isinstance(err, StorageError):
        return err.cause
    if isinstance(err, OSError):
        return _OS_CAUSES.get(err.errno, 'io')
    code = getattr(err, 'sqlite_errorcode', None)
    if code is not None and code & 0xff in _SQLITE_CAUSES:
        return _SQLITE_CAUSES[code & 0xff]
    text = str(err).lower()
    for fragment, cause in _SQLITE_MESSAGES:
        if fragment in text:
            return cause
    # SQLite cannot open or create a file where it may not write (its journal included).
    if path is not None and not os.access(Path(path).parent, os.W_OK):
        return 'read_only'
    return 'io'


def storage_error(err, path, what) -> StorageError:
    """Return a StorageError for ``err`` met while doing ``what`` at ``path``."""
    cause = storage_cause(err, path)
    return StorageError(cause, f'{path}: cannot {what}: {WORDS[cause]} ({err})')
