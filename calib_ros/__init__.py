# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
calib_ros: laser-tracker calibration of heavy-duty hydraulic arms, for ROS 2 Jazzy.

The numerical core imports no ROS (numpy, scipy and scikit-learn only): the arms in
:mod:`calib_ros.kinematics`, the calibration methods in :mod:`calib_ros.methods`, the twins
in :mod:`calib_ros.sim`, datasets, storage and recalibration in :mod:`calib_ros.workflow`,
the machine's CAN descriptions in :mod:`calib_ros.can`. The nodes are in
:mod:`calib_ros.ros`, the command line in :mod:`calib_ros.cli`.
"""

__version__ = '0.1.0'
