# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The papers' experiments on the twins.

Method A's tables and figures (:mod:`.elga_relm`) and the Adjoint paper's (:mod:`.adjoint`).
"""
