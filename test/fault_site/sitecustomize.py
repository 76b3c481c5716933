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

"""In a process the tests start on a fake faulty disk: install test/disk_faults.py's fake."""

import os
import sys

if os.environ.get('CALIB_ROS_DISK_FAULT'):
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    import disk_faults
    disk_faults.install(disk_faults.fault_from_file(os.environ['CALIB_ROS_DISK_FAULT']))
