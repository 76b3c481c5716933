# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
What every node is built on.

The managed lifecycle, parameters with descriptors, the executables' run, the discovery
profile.
"""
