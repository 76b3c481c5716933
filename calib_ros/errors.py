# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The exceptions of calib_ros: each says what was expected and what came.

A model asked for what only a fit gives raises
:class:`calib_ros.methods.contract.NotFittedError`, kept with the methods: it is also
scikit-learn's, and importing scikit-learn here would cost every process that reports an
error (the tracker bridge, the joint-state node) a second of start-up.
"""


class CalibRosError(Exception):
    """Base class of every error calib_ros raises on purpose."""


class ShapeError(CalibRosError, ValueError):
    """An array does not have the expected shape."""


class DatasetError(CalibRosError, ValueError):
    """A dataset file or array is malformed; the message names the line and column."""


class ModelFileError(CalibRosError, ValueError):
    """A model file is malformed, of an unknown version, or for another robot."""


class ConfigError(CalibRosError, ValueError):
    """A configuration file or setting is invalid."""


class CalibrationError(CalibRosError, RuntimeError):
    """A calibration could not be carried out (too few samples, degenerate data)."""


class StorageError(CalibRosError, OSError):
    """
    The machine's storage failed a read or a write: the sample store or a file.

    ``cause`` names what the machine did, one of :data:`STORAGE_CAUSES`: ``full`` (no space
    left), ``read_only`` (a read-only file system or directory), ``locked`` (another
    calibrator holds the store), ``not_a_database`` (the file is not a sample store) or
    ``io`` (any other failure of the disk).
    """

    def __init__(self, cause, message):
        super().__init__(message)
        self.cause = cause


#: What :class:`StorageError` says the machine did.
STORAGE_CAUSES = ('full', 'read_only', 'locked', 'not_a_database', 'io')
