# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Messages and the middleware.

Conversions (SI units, REP 103), QoS, CDR, markers, batched reading, the CAN source.
"""
