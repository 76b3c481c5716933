# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The arms as calibration sees them.

The roof bolter of Appendix A (:mod:`.roof_bolter`), serial arms in product-of-exponentials
form (:mod:`.poe`), robot descriptions from YAML or URDF (:mod:`.robot`), joint limits,
tracker registration and joint compliance under gravity.
"""
