# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The digital twins and the pose plans they run.

The roof bolter's twin (:mod:`.twin`), serial arms' twins (:mod:`.arm_twin`), the plan runner
and twin tracker (:mod:`.protocol`), and the two papers' experiments on them
(:mod:`calib_ros.sim.paper`).
"""
