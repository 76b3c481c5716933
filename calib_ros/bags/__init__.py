# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""rosbag2 files, read and written without ROS (MCAP and sqlite3)."""
