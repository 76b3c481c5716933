# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The dataset contract: paired samples of joint readings and measured mast-end points.

CSV header ``stamp,<joint names in robot order>,x,y,z``; stamp in seconds, joints in rad and m,
``x y z`` the measured point in the base frame in metres; one row per paired sample. Every
reader of samples in calib_ros (CLI, nodes, bag replay, tests) goes through this module, so the
format is parsed and checked in one place.
"""

import csv
from dataclasses import dataclass
import io
import os
from pathlib import Path

from calib_ros.errors import DatasetError
from calib_ros.kinematics.limits import first_limit_problem
from calib_ros.kinematics.roof_bolter import JOINT_NAMES, JOINT_TYPES, RoofBolterKinematics
import numpy as np

POSITION_COLUMNS = ('x', 'y', 'z')

#: Largest |coordinate| (m) taken as metres: a tracker point beyond it is millimetres.
MAX_POSITION_M = 100.0


@dataclass
class Dataset:
    """N paired samples: stamps (N,) s, joints (N, n_joints) rad/m, positions (N, 3) m."""

    stamps: np.ndarray
    joints: np.ndarray
    positions: np.ndarray
    joint_names: tuple = JOINT_NAMES
    joint_types: tuple = JOINT_TYPES

    def __post_init__(self):
        self.stamps = np.asarray(self.stamps, dtype=float).reshape(-1)
        self.joints = np.asarray(self.joints, dtype=float)
        self.positions = np.asarray(self.positions, dtype=float)
        n = self.stamps.shape[0]
        expected = {'joints': (n, len(self.joint_names)), 'positions': (n, 3)}
        for name, shape in expected.items():
            if getattr(self, name).shape != shape:
                raise DatasetError(
                    f'{name}: expected shape {shape}, got {getattr(self, name).shape}')
        if len(self.joint_types) != len(self.joint_names):
            raise DatasetError('joint_types and joint_names differ in length')

    def __len__(self) -> int:
        return self.stamps.shape[0]

    def subset(self, rows) -> 'Dataset':
        """Return the samples at ``rows`` (indices or a boolean mask)."""
        return Dataset(self.stamps[rows], self.joints[rows], self.positions[rows],
                       self.joint_names, self.joint_types)

    def header(self) -> list:
        """Return the CSV header of this dataset's robot."""
        return ['stamp', *self.joint_names, *POSITION_COLUMNS]

    def to_csv(self, path) -> None:
        """Write the dataset; every float is written with ``repr`` precision (round-trips)."""
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator='\n')
        writer.writerow(self.header())
        for stamp, joints, position in zip(self.stamps, self.joints, self.positions):
            writer.writerow([repr(float(v)) for v in (stamp, *joints, *position)])
        atomic_write_text(path, buffer.getvalue())

    def fingerprint(self) -> str:
        """SHA-256 of the sample values (little-endian float64): names the training data."""
        import hashlib
        digest = hashlib.sha256()
        for array in (self.stamps, self.joints, self.positions):
            digest.update(np.ascontiguousarray(array, dtype='<f8').tobytes())
        return digest.hexdigest()


def _robot(robot):
    """Return ``robot``, or the built-in roof bolter for None."""
    return robot if robot is not None else RoofBolterKinematics()


def _check_finite(values, names, where):
    bad = ~np.isfinite(values)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise DatasetError(
            f'{where(row, names[col])}: value {float(values[row, col])!r} is not finite')


def check_positions(positions, where=None) -> None:
    """Raise :class:`DatasetError` for a point that is not finite or looks like millimetres."""
    where = where or _sample_where
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    _check_finite(positions, POSITION_COLUMNS, where)
    over = np.argwhere(np.abs(positions) > MAX_POSITION_M)
    if over.size:
        row, col = over[0]
        raise DatasetError(f'{where(row, POSITION_COLUMNS[col])}: value '
                           f'{float(positions[row, col])!r} looks like millimetres, expected '
                           f'metres (|value| > {MAX_POSITION_M:g})')


def check_joint_values(joints, robot=None, where=None) -> None:
    """Raise :class:`DatasetError` for a joint value that is not finite or out of limits."""
    robot = _robot(robot)
    where = where or _sample_where
    joints = np.asarray(joints, dtype=float).reshape(-1, robot.n_joints)
    _check_finite(joints, robot.joint_names, where)
    problem = first_limit_problem(joints, robot.joint_names, robot.joint_types,
                                  robot.joint_limits)
    if problem is not None:
        row, col, message = problem
        raise DatasetError(f'{where(row, robot.joint_names[col])}: {message}')


def check_sample_values(joints, positions, robot=None, where=None) -> None:
    """
    Raise :class:`DatasetError` if a value is not finite, or a joint is outside its limits.

    Joints go by the one rule of :mod:`calib_ros.kinematics.limits` against ``robot``'s limits (the
    roof bolter's by default); positions beyond :data:`MAX_POSITION_M` look like millimetres.
    ``where(row, column)`` names a location for the message (a CSV line, a bag stamp).
    """
    check_positions(positions, where)
    check_joint_values(joints, robot, where)


def _sample_where(row, column) -> str:
    return f'sample {row}, column {column}'


def read_csv(path, robot=None) -> Dataset:
    """
    Read a dataset CSV of ``robot`` (default: the roof bolter); refuse a bad file.

    The message names the line and the column. The whole file is parsed and checked before
    anything is returned: nothing half-read is ever used.
    """
    robot = _robot(robot)
    path = Path(path)
    joint_names = robot.joint_names
    expected = ['stamp', *joint_names, *POSITION_COLUMNS]
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        raise DatasetError(f'{path}: cannot read: {err}') from err
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        raise DatasetError(f'{path}: empty file, expected the header {",".join(expected)}')
    header = [name.strip() for name in rows[0]]
    if header != expected:
        missing = [name for name in expected if name not in header]
        extra = [name for name in header if name not in expected]
        detail = []
        if missing:
            detail.append(f'missing {missing}')
        if extra:
            detail.append(f'unexpected {extra}')
        if not detail:
            detail.append('columns out of order')
        raise DatasetError(f'{path}:1: bad header ({"; ".join(detail)}); expected '
                           f'{",".join(expected)}, got {",".join(header)}')
    table, lines = _parse_rows(path, rows, len(expected), expected, range(len(expected)))
    n_joints = len(joint_names)

    def where(row, column):
        return f'{path}:{lines[row]}, column {column}'

    stamps = table[:, 0]
    if not np.all(np.isfinite(stamps)):
        row = int(np.flatnonzero(~np.isfinite(stamps))[0])
        raise DatasetError(f'{where(row, "stamp")}: value {float(stamps[row])!r} is not finite')
    joints, positions = table[:, 1:1 + n_joints], table[:, 1 + n_joints:]
    check_sample_values(joints, positions, robot, where)
    return Dataset(stamps, joints, positions, tuple(joint_names), tuple(robot.joint_types))


def _read_columns(path, columns, stamped) -> tuple:
    """Read the columns of a CSV by name: (stamps or None, values, where(row, column))."""
    path = Path(path)
    try:
        rows = list(csv.reader(io.StringIO(path.read_text(encoding='utf-8'))))
    except (OSError, UnicodeDecodeError) as err:
        raise DatasetError(f'{path}: cannot read: {err}') from err
    needed = (['stamp'] if stamped else []) + list(columns)
    header = [name.strip() for name in rows[0]] if rows else []
    missing = [name for name in needed if name not in header]
    if missing:
        raise DatasetError(f'{path}:1: bad header: missing {missing}; needs {",".join(needed)}')
    table, lines = _parse_rows(path, rows, len(header), needed,
                               [header.index(name) for name in needed])
    stamps = table[:, 0] if stamped else None
    if stamped and not np.all(np.isfinite(stamps)):
        row = int(np.flatnonzero(~np.isfinite(stamps))[0])
        raise DatasetError(f'{path}:{lines[row]}, column stamp: value is not finite')
    return stamps, (table[:, 1:] if stamped else table), \
        lambda row, column: f'{path}:{lines[row]}, column {column}'


def read_joint_columns(path, robot=None, stamped=True) -> tuple:
    """
    Read the joint columns of ``robot`` from a CSV: (stamps or None, joints (N, n)).

    The header must hold ``stamp`` (when ``stamped``) and every joint name; other columns
    (``x,y,z`` of a dataset, say) are ignored. Values are checked as :func:`read_csv` does.
    A dataset's joints, a pose plan (no stamps) and a joint-state source file are read so.
    """
    robot = _robot(robot)
    stamps, joints, where = _read_columns(path, robot.joint_names, stamped)
    check_joint_values(joints, robot, where)
    return stamps, joints


def read_point_columns(path, stamped=True, scale=1.0) -> tuple:
    """Read ``x,y,z`` (times ``scale``, to metres) from a CSV: (stamps or None, (N, 3))."""
    stamps, points, where = _read_columns(path, POSITION_COLUMNS, stamped)
    points = points * scale
    check_positions(points, where)
    return stamps, points


def _parse_rows(path, rows, n_columns, names, indices):
    """Parse the data rows (after the header) into floats: (table, line numbers)."""
    values, lines = [], []
    for line_number, row in enumerate(rows[1:], start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != n_columns:
            raise DatasetError(f'{path}:{line_number}: expected {n_columns} columns, '
                               f'got {len(row)}')
        parsed = []
        for name, index in zip(names, indices):
            try:
                parsed.append(float(row[index]))
            except ValueError:
                raise DatasetError(f'{path}:{line_number}, column {name}: '
                                   f'{row[index]!r} is not a number') from None
        values.append(parsed)
        lines.append(line_number)
    if not values:
        raise DatasetError(f'{path}: no samples after the header')
    return np.array(values), lines


#: A joint whose training readings span less than this share of its range is flagged.
MIN_COVERAGE = 0.05


def coverage_warnings(joints, joint_names, joint_types, joint_limits,
                      min_coverage=MIN_COVERAGE) -> list:
    """
    Return a warning per joint whose readings span less than ``min_coverage`` of its range.

    Whatever the method, errors that depend on such a joint (its zero, a scale, a link along
    it) cannot be told from constant ones: all poses at one boom extension, say.
    """
    joints = np.asarray(joints, dtype=float)
    limits = np.asarray(joint_limits, dtype=float)
    span, full = np.ptp(joints, axis=0), limits[:, 1] - limits[:, 0]
    warnings = []
    for name, kind, covered, whole in zip(joint_names, joint_types, span, full):
        if covered < min_coverage * whole:
            unit = 'mm' if kind == 'prismatic' else 'mrad'
            warnings.append(f'the poses hold {name} within {covered * 1e3:.3g} {unit} of its '
                            f'{whole * 1e3:.4g} {unit} range ({100 * covered / whole:.1f} %): '
                            'errors that depend on it cannot be identified; spread the poses '
                            'over its range')
    return warnings


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` so that a reader sees the old file or the whole new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    try:
        with open(temporary, 'w', encoding='utf-8') as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    finally:
        if temporary.exists():
            temporary.unlink()
    directory = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)
