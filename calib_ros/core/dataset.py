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

from calib_ros.core.errors import DatasetError
from calib_ros.core.kinematics import JOINT_NAMES, JOINT_TYPES
import numpy as np

POSITION_COLUMNS = ('x', 'y', 'z')

# Values beyond these cannot be SI for a machine of this size: they are millimetres or degrees.
MAX_POSITION_M = 100.0
MAX_EXTENSION_M = 20.0
MAX_ANGLE_RAD = 2.0 * np.pi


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


def check_sample_values(joints, positions, joint_names=JOINT_NAMES, joint_types=JOINT_TYPES,
                        where=None):
    """
    Raise :class:`DatasetError` if a value is not finite or cannot be SI.

    ``where(row, column)`` names a location for the message (a CSV line, a bag stamp).
    """
    where = where or (lambda row, column: f'sample {row}, column {column}')
    joints = np.asarray(joints, dtype=float)
    positions = np.asarray(positions, dtype=float)
    checks = [(positions, POSITION_COLUMNS, ['position'] * 3)]
    checks.append((joints, joint_names, joint_types))
    for values, names, kinds in checks:
        bad = ~np.isfinite(values)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            raise DatasetError(
                f'{where(row, names[col])}: value {float(values[row, col])!r} is not finite')
        for col, kind in enumerate(kinds):
            limit, unit = {'position': (MAX_POSITION_M, 'millimetres, expected metres'),
                           'prismatic': (MAX_EXTENSION_M, 'millimetres, expected metres'),
                           'revolute': (MAX_ANGLE_RAD, 'degrees, expected radians')}[kind]
            over = np.flatnonzero(np.abs(values[:, col]) > limit)
            if over.size:
                row = over[0]
                value = float(values[row, col])
                raise DatasetError(f'{where(row, names[col])}: value {value!r} looks '
                                   f'like {unit} (|value| > {limit:g})')


def read_csv(path, joint_names=JOINT_NAMES, joint_types=JOINT_TYPES) -> Dataset:
    """
    Read a dataset CSV; refuse a bad file with a message naming the line and the column.

    The whole file is parsed and checked before anything is returned: nothing half-read is
    ever used.
    """
    path = Path(path)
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
    check_sample_values(joints, positions, joint_names, joint_types, where)
    return Dataset(stamps, joints, positions, tuple(joint_names), tuple(joint_types))


def read_columns(path, columns=JOINT_NAMES, kinds=JOINT_TYPES, stamped=True,
                 scale=1.0) -> tuple:
    """
    Read some columns of a CSV: (stamps or None, values (N, len(columns)) * scale).

    The header must hold ``stamp`` (when ``stamped``) and every name in ``columns``; other
    columns (``x,y,z`` of a dataset, say) are ignored. ``kinds`` ('revolute', 'prismatic',
    'position') say how each column is checked, as in :func:`read_csv`, after ``scale``.
    Joint columns of a dataset, a pose plan (no stamps) and tracker points are read so.
    """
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
    data = (table[:, 1:] if stamped else table) * scale
    stamps = table[:, 0] if stamped else None
    if stamped and not np.all(np.isfinite(stamps)):
        row = int(np.flatnonzero(~np.isfinite(stamps))[0])
        raise DatasetError(f'{path}:{lines[row]}, column stamp: value is not finite')
    check_sample_values(data, np.zeros((len(data), 3)), columns, kinds,
                        lambda row, column: f'{path}:{lines[row]}, column {column}')
    return stamps, data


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


def group_poses(joints, tolerance: float = 0.02) -> np.ndarray:
    """
    Label samples by pose: readings within ``tolerance`` (rad or m, every joint) of a pose.

    Repeated visits of one commanded pose differ by the arm's positioning repeatability
    (mrad); distinct poses differ by far more. Labels are in order of first appearance.
    """
    joints = np.asarray(joints, dtype=float)
    labels = np.full(len(joints), -1)
    representatives = []
    for row, reading in enumerate(joints):
        for label, representative in enumerate(representatives):
            if np.max(np.abs(reading - representative)) <= tolerance:
                labels[row] = label
                break
        else:
            labels[row] = len(representatives)
            representatives.append(reading)
    return labels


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
