# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
What calib_ros shows people.

The HTML report and its figures (the only layer that imports matplotlib), the model summary
and text tables.
"""
