# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibrator node's parts.

Its inputs, campaign, model, recalibration, heal, markers, diagnostics and parameters; the
node itself is :mod:`calib_ros.ros.nodes.calibrator`.
"""
