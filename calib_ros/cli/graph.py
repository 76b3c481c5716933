# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The commands that run the ROS graph or its bags: record-twin, record, replay, demo.

They import ROS only when run: every other command works without ROS installed.
"""

import json
import sys

from calib_ros.cli.common import method_settings_of, metric_headers, metric_row, robot_of
from calib_ros.errors import CalibRosError
from calib_ros.reporting.tables import format_table


def cmd_record_twin(args) -> int:
    from calib_ros.ros.tools.recording import FAULTS, Faults, record_twin
    counts = record_twin(args.out, seed=args.seed, n_poses=args.poses, repeats=args.repeats,
                         joint_rate_hz=args.joint_rate, tracker_rate_hz=args.tracker_rate,
                         faults=FAULTS if args.faulty else Faults(), robot=robot_of(args),
                         twin_config=args.config, namespace=args.namespace)
    print(f'wrote {args.out}: {counts["visits"]} visits, {counts["joint_states"]} joint states '
          f'on {counts["topics"][0]}, {counts["tracker/points"]} tracker points on '
          f'{counts["topics"][1]}' + (' (with faults)' if args.faulty else ''))
    return 0


def cmd_record(args) -> int:
    from calib_ros.ros.tools.recorder import record
    counts = record(args.out, args.topics, args.duration, stream=sys.stdout)
    print(f'wrote {args.out}: ' + ', '.join(f'{topic} {n}' for topic, n in counts.items()))
    return 0


def cmd_replay(args) -> int:
    if not args.headless:
        raise CalibRosError('replay without --headless is the live player: '
                            'ros2 run calib_ros bag_replay --ros-args -p bag:=BAG')
    from calib_ros.ros.tools.headless_replay import replay_headless
    settings = method_settings_of(args)
    settings.pop('seed', None)
    report = replay_headless(args.bag, args.method, settings, args.data_dir,
                             frame_id=args.frame_id, seed=args.seed or 0, robot=robot_of(args),
                             joint_topic=args.joint_topic, point_topic=args.point_topic)
    if args.json:
        print(json.dumps(report))
        return 0 if 'error' not in report else 1
    print(f'replayed {report["messages"]} messages of {report["bag"]} in '
          f'{report["replay_s"]:.2f} s: {report["samples_stored"]} samples; rejected '
          f'{report["rejected"] or "none"}; pairing events {report["pairing"] or "none"}')
    if 'error' in report:
        print(f'no calibration: {report["error"]}')
        return 1
    print(f'{report["method"]}: {report["n_train"]} training samples, {report["n_test"]} '
          f'held-out samples at {report["n_test_poses"]} poses (split by pose)')
    print(format_table(metric_headers(), [
        metric_row('before (design model, mm)', report['before']),
        metric_row('after (calibrated, mm)', report['after'])]))
    return 0


def cmd_demo(args) -> int:
    # Imported here: every other command runs without ROS installed.
    from calib_ros.ros.tools.demo import run_demo
    return run_demo(args.real_time_factor, args.poses, args.repeats, args.fresh, args.out,
                    robot=args.robot, method=args.method, guided=args.guided)
