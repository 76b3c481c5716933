# Copyright 2026 The calib_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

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
