# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

r"""
Convert the ABB IRB120 + FARO measurements to the calib_ros dataset CSV.

The source (``shared/data/abb-irb120-faro``, README there) has the joint angles in degrees and
each SMR's position in millimetres in the tracker frame, one whitespace-separated row per pose.
The CSV is ``stamp,joint_1..joint_6,x,y,z`` in s, rad and m (stamp: the row number, the data
has no time), points still in the tracker frame: calibrate with ``--estimate-base
--estimate-tool``.

    python examples/abb_irb120/convert.py --data ../shared/data/abb-irb120-faro --smr 1 \\
        --out irb120_smr1.csv
"""

import argparse
from pathlib import Path
import sys

from calib_ros.errors import CalibRosError, DatasetError
from calib_ros.kinematics.robot import load_robot
from calib_ros.workflow.dataset import check_sample_values, Dataset
import numpy as np

ROBOT = Path(__file__).resolve().with_name('irb120.yaml')
SETS = {'processed': ('processed_joints.txt', 'processed_SMR_{}.txt'),
        'full': ('measured_joints.txt', 'measured_SMR_{}.txt'),
        'basic': ('joints_SMR_tool.txt', 'position_SMR_{}.txt')}


def _table(path, columns) -> np.ndarray:
    try:
        table = np.loadtxt(path, ndmin=2)
    except (OSError, ValueError) as err:
        raise DatasetError(f'{path}: cannot read: {err}') from err
    if table.shape[1] != columns:
        raise DatasetError(f'{path}: expected {columns} columns, got {table.shape[1]}')
    return table


def convert(data_dir, smr=1, subset='processed') -> Dataset:
    """Return the poses of SMR ``smr`` (1-3) of ``subset``; lost targets (0 0 0) dropped."""
    joints_name, points_name = SETS[subset]
    folder = Path(data_dir) / subset
    joints = np.radians(_table(folder / joints_name, 6))
    points = _table(folder / points_name.format(smr), 3) / 1000.0
    if len(joints) != len(points):
        raise DatasetError(f'{folder}: {len(joints)} joint rows but {len(points)} SMR rows')
    seen = np.any(points != 0.0, axis=1)
    arm = load_robot(ROBOT)
    check_sample_values(joints[seen], points[seen], arm)
    return Dataset(np.flatnonzero(seen).astype(float), joints[seen], points[seen],
                   arm.joint_names, arm.joint_types)


def main(argv=None) -> int:
    """Run the converter; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--data', required=True, help='the abb-irb120-faro directory')
    parser.add_argument('--smr', type=int, choices=(1, 2, 3), default=1)
    parser.add_argument('--subset', choices=sorted(SETS), default='processed')
    parser.add_argument('--out', required=True, help='CSV to write')
    args = parser.parse_args(argv)
    try:
        dataset = convert(args.data, args.smr, args.subset)
    except CalibRosError as err:
        print(f'convert: error: {err}', file=sys.stderr)
        return 2
    dataset.to_csv(args.out)
    print(f'wrote {args.out}: {len(dataset)} poses of SMR {args.smr} ({args.subset})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
