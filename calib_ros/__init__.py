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
calib_ros: laser-tracker calibration of heavy-duty hydraulic arms, for ROS 2 Jazzy.

The numerical core imports no ROS (numpy, scipy and scikit-learn only): the arms in
:mod:`calib_ros.kinematics`, the calibration methods in :mod:`calib_ros.methods`, the twins
in :mod:`calib_ros.sim`, datasets, storage and recalibration in :mod:`calib_ros.workflow`,
the machine's CAN descriptions in :mod:`calib_ros.can`. The nodes are in
:mod:`calib_ros.ros`, the command line in :mod:`calib_ros.cli`.
"""

__version__ = '0.1.0'
