# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The executables, one module each, named as ``ros2 run calib_ros <name>`` runs them."""
