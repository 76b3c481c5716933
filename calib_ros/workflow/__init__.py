# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The application's data path, from samples to a model in use.

Datasets, pairing of joint states and points, the sample store, sessions, recalibration, model
files, pose planning and the campaign's guidance, model health, pre-compensation of targets and
URDF export.
"""
