# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Joint sensors on a CAN bus, as the machine describes them; no ROS here.

A **CAN description** (a YAML file, ``joint_state_node``'s ``can_map``) says how the machine's
frames carry its joints' readings, in one of three forms, told apart by their keys
(:func:`~calib_ros.can.description.load_can_description`):

* a **byte map** (``joints:`` alone): frame id, bytes, scale and offset per joint, decoded
  here (:mod:`calib_ros.can.byte_map`), the minimal form;
* a **DBC file** (``dbc:`` and ``joints:``): the machine's own frame descriptions, decoded by
  cantools (:mod:`calib_ros.can.dbc`);
* **CANopen devices** (``canopen:``): encoders and inclinometers described by their EDS or DCF
  files, their transmit PDOs decoded by the canopen library
  (:mod:`calib_ros.can.canopen_devices`).

Each is a :class:`~calib_ros.can.frames.JointDecoder`: frames in, joint readings in SI units
out, and why a joint's readings cannot be used now.
"""
