# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The QoS profiles of calib_ros, named in one place (documented in msg_docs/).

Inputs from sensors subscribe best effort, which matches both reliable and best-effort
publishers; what calib_ros publishes itself is reliable. Results that a late joiner must still
get (the calibration report) are transient local with depth 1.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Subscriptions to joint states and tracker points: never refuses a publisher. 1000 messages
#: (3 s at 300 Hz) ride out a stall of the process: with 100, the graph test lost dwells.
SENSOR_INPUT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                          reliability=ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.VOLATILE)

#: Joint states and tracker points published by calib_ros's sources.
SENSOR_OUTPUT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)

#: Corrected and nominal poses, one per joint state.
POSE_OUTPUT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)

#: The calibration report: the last one reaches subscribers that join later.
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Diagnostics, as diagnostic_updater publishes them.
DIAGNOSTICS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)

#: Commands to an arm's controller (ros2_control's trajectory topic): reliable, as its
#: subscription is, and none queued for a late controller.
COMMAND = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
