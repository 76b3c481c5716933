# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The tools around the nodes.

The demo, the launch actions, recording and headless replay of bags, the graph picture.
"""
