# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibrator executable with a clock on each stage of a pose (``bench_load.py --stages``).

The node's own code runs: its sensor path's methods are wrapped at import, each wrapper notes
the time (``time.time_ns``, the clock of the stamps and of the middleware's reception times)
and calls the original. At exit one row per published pose goes to the JSON file that
``CALIB_ROS_STAGE_TIMES`` names: :data:`FIELDS`.
"""

import atexit
import json
import os
import time

import calib_ros.ros.calibrator.inputs as calibrator_inputs
import calib_ros.ros.nodes.calibrator as calibrator_node
import calib_ros.ros.wire.batching as batching
from calib_ros.ros.wire.batching import take_queued
from calib_ros.ros.wire.cdr import header_stamp_ns
import rclpy.publisher

#: Per pose: the joint state's stamp; its reception by this process's middleware; the input
#: thread's wake-up; the start of the pose (the check of the joint state); the start of the
#: kinematics and the model; the corrected pose's publish call and its return; the end of the
#: covariance and nominal poses. All ns.
FIELDS = ('stamp', 'received', 'woken', 'checking', 'computing', 'publishing', 'published',
          'others_done')
ROWS = []
_now = {}
_received = {}    # joint-state stamp -> reception time, for the newest few thousand


def _wrap(owner, name, before=None, after=None):
    original = getattr(owner, name)

    def wrapper(*args, **kwargs):
        if before:
            before(*args)
        result = original(*args, **kwargs)
        if after:
            after(result, *args)
        return result
    setattr(owner, name, wrapper)


def _take_queued(subscription, limit):
    """:func:`batching.take_queued` that keeps the joint states' reception times."""
    if not subscription.topic_name.endswith('joint_states'):
        return take_queued(subscription, limit)
    received = []
    taken = take_queued(subscription, limit, received)
    if len(_received) > 5000:
        _received.clear()
    _received.update(zip(map(header_stamp_ns, taken), received))
    return taken


def _mark(key):
    return lambda *_: _now.__setitem__(key, time.time_ns())


def _publish_before(publisher, _message):
    if publisher.topic_name.endswith('/corrected_pose'):
        _now['publishing'] = time.time_ns()


def _publish_after(_result, publisher, _message):
    if publisher.topic_name.endswith('/corrected_pose'):
        _now['published'] = time.time_ns()


def _pose_done(_result, _node, stamps_ns, _joints):
    stamp = int(stamps_ns[-1])
    ROWS.append([stamp, _received.get(stamp, 0), _now.get('woken', 0), _now.get('checking', 0),
                 _now.get('computing', 0), _now.get('publishing', 0), _now.get('published', 0),
                 time.time_ns()])


def _write():
    with open(os.environ['CALIB_ROS_STAGE_TIMES'], 'w', encoding='utf-8') as out:
        json.dump({'fields': FIELDS, 'rows': ROWS}, out)


_wrap(batching.WaitThread, '_wait', after=_mark('woken'))
calibrator_inputs.take_queued = _take_queued
_wrap(calibrator_inputs.InputPath, '_publish_newest', before=_mark('checking'))
_wrap(calibrator_inputs.InputPath, '_publish_poses', before=_mark('computing'),
      after=_pose_done)
_wrap(rclpy.publisher.Publisher, 'publish', before=_publish_before, after=_publish_after)
atexit.register(_write)

if __name__ == '__main__':
    calibrator_node.main()
