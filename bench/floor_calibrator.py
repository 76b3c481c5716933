# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibrator executable without a pose's kinematics and model (``bench_load.py --floor``).

The rest of the node runs as it is: the input thread's wake-ups, the takes and reads, the
check of the newest joint state, ``publish_rate_hz``, the pairing and the store. Only
``_publish_poses`` is replaced: it sends one fixed corrected pose per due joint state, with
that joint state's stamp, and no covariance or nominal pose. Its latency is the floor under
the calibrator's: two DDS hops and the path of a Python node, with no work for the pose.
"""

import calib_ros.ros.calibrator.inputs as calibrator_inputs
import calib_ros.ros.nodes.calibrator as calibrator_node
import numpy as np

POSITION = np.zeros(3)
QUATERNION = np.array([0.0, 0.0, 0.0, 1.0])   # x, y, z, w


def _publish_fixed_poses(path, stamps_ns, _joints):
    for stamp_ns in stamps_ns:
        path._corrected_pub.publish(path._pose_writer.pose(stamp_ns, POSITION, QUATERNION))


calibrator_inputs.InputPath._publish_poses = _publish_fixed_poses

if __name__ == '__main__':
    calibrator_node.main()
