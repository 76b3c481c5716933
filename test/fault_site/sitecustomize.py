# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""In a process the tests start on a fake faulty disk: install test/disk_faults.py's fake."""

import os
import sys

if os.environ.get('CALIB_ROS_DISK_FAULT'):
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    import disk_faults
    disk_faults.install(disk_faults.fault_from_file(os.environ['CALIB_ROS_DISK_FAULT']))
