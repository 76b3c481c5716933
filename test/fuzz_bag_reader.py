# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Fuzz the bag reader and the message path with mutated copies of an MCAP file.

``python fuzz_bag_reader.py SOURCE.mcap WORKDIR CASES SEED`` runs CASES mutated files
through the headless replay's feed (each reads or fails with a BagError), then CASES mutated
messages through :func:`calib_ros.ros.tools.headless_replay.feed_message` (each is fed or counted
rejected) and through the calibrator's own CDR readers and conversions (each is a view the
conversions accept or reject, or a CdrError), and prints one JSON line: the outcomes and the
slowest case. Anything else (another exception, a crash, a hang, unbounded memory) is a bug.
The caller bounds time and memory from outside (timeout, RLIMIT_AS).
"""

from dataclasses import replace
import json
from pathlib import Path
import sys
import time

from calib_ros.bags.rosbag2 import BagError, BagReader
from calib_ros.kinematics.roof_bolter import RoofBolterKinematics
from calib_ros.ros.tools.headless_replay import feed_bag, feed_message
from calib_ros.ros.wire.cdr import CdrError, JointStateReader, read_point_stamped
from calib_ros.ros.wire.conversions import joint_states_to_arrays, points_to_arrays
from calib_ros.workflow.session import CalibrationSession
import numpy as np


def mutate(data: bytes, rng) -> bytes:
    """Return one random corruption of ``data``: flips, a cut, a zeroed or repeated span."""
    array = bytearray(data)
    kind = rng.integers(4)
    start = int(rng.integers(0, len(array)))
    if kind == 0:
        for position in rng.integers(0, len(array), rng.integers(1, 32)):
            array[position] ^= int(rng.integers(1, 256))
    elif kind == 1:
        del array[start:]
    elif kind == 2:
        end = min(len(array), start + int(rng.integers(1, 512)))
        array[start:end] = bytes(end - start)
    else:
        array[start:start] = array[start:start + int(rng.integers(1, 4096))]
    return bytes(array)


def main(argv) -> int:
    source, workdir, cases, seed = Path(argv[1]), Path(argv[2]), int(argv[3]), int(argv[4])
    data = source.read_bytes()
    rng = np.random.default_rng(seed)
    outcomes = {'read': 0, 'bag_error': 0}
    slowest = 0.0
    for case in range(cases):
        path = workdir / f'case{case}.mcap'
        path.write_bytes(mutate(data, rng))
        session = CalibrationSession(workdir / f'store{case}')
        started = time.monotonic()
        try:
            feed_bag(session, path)
            outcomes['read'] += 1
        except BagError:
            outcomes['bag_error'] += 1
        finally:
            session.close()
        slowest = max(slowest, time.monotonic() - started)
        path.unlink()
    messages = list(BagReader(source).messages())
    session = CalibrationSession(workdir / 'messages')
    robot = RoofBolterKinematics()
    outcomes.update(cdr_read=0, cdr_error=0)
    for case in range(cases):
        raw = messages[int(rng.integers(len(messages)))]
        mutated = mutate(raw.data, rng)
        joints = raw.topic.msgtype == 'sensor_msgs/msg/JointState'
        started = time.monotonic()
        feed_message(session, replace(raw, data=mutated), 'joints' if joints else 'points')
        try:
            view = JointStateReader().read(mutated) if joints else read_point_stamped(mutated)
        except CdrError:
            outcomes['cdr_error'] += 1
        else:
            outcomes['cdr_read'] += 1
            if joints:
                joint_states_to_arrays([view], robot.joint_names, robot.joint_limits,
                                       robot.joint_types)
            else:
                points_to_arrays([view], 'base_link')
        slowest = max(slowest, time.monotonic() - started)
    statistics = session.statistics()
    session.close()
    outcomes['messages_rejected'] = sum(statistics['rejected'].values())
    outcomes['messages_fed'] = sum(statistics['received'].values())
    print(json.dumps({'outcomes': outcomes, 'rejected': statistics['rejected'],
                      'slowest_s': slowest}))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
