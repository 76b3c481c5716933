# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The ROS 2 layer of calib_ros: thin nodes that convert messages and call the core."""
