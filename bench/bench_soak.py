# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Soak bench: the calibrator executable over a long campaign, its memory, store and latency.

A publisher process of its own sends the roof-bolter twin's joint states at ``--joint-rate``
and its tracker points at ``--point-rate`` during dwells, in real time, for ``--minutes``:
short visits (``--move-s`` of motion, ``--dwell-s`` still), so that a campaign of
``--samples`` dwells fits the time. The calibrator stores each dwell and is recalibrated
(``--method``) each time its store grows by ``--every`` samples. It measures:

* the dwells sent against the samples stored (none may be lost), and for each one lost, when
  and whether the publisher had fallen behind its schedule then (its stall, not the
  calibrator's, then broke the dwell's joint stream, as a stalled sensor would);
* the calibrator's resident memory, from /proc, once warm (after the first recalibration)
  and at the end, and the store's size on disk;
* each dwell's latency from the last joint state of its window (its stamp, the wall clock
  when it was sent) to the calibrator's "sample N stored" (the log's wall clock), at the
  start and at the end (the first and the last tenth);
* each recalibration's answer time against the store's size.

The baseline is the campaign's own start, in the same run. Targets (issue 43): RSS growth
under 10 % once warm; the p99 latency at the end within 1.5x of the start; no dwell lost.
``--json FILE`` writes the figures with the commit, the date and the machine.
"""

import argparse
import json
import multiprocessing
import os
from pathlib import Path
from queue import Queue
import random
import re
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time

from bench_load import process_stats
from calib_ros.ros.framework.discovery import localhost_environment
from calib_ros.sim.protocol import MotionConfig, PlanRunner
from calib_ros.sim.twin import RoofBolterTwin
from common import markdown_table, run_record

localhost_environment()
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(101, 200)))

from calib_ros.ros.wire import qos  # noqa: E402,I100 - after the environment, on purpose
from calib_ros.ros.wire.cdr import stamp_into  # noqa: E402
from calib_ros.ros.wire.conversions import array_to_joint_state, array_to_point  # noqa: E402
from geometry_msgs.msg import PointStamped  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

#: The publisher notes where it falls this far (s) behind its schedule.
LATE_S = 0.02
STORED = re.compile(r'\[(\d+)\.(\d+)\] \[calibrator\]: sample (\d+) stored')


def publish_campaign(args, queue):
    """
    In a process of its own: send the campaign in real time; put each dwell's end on ``queue``.

    ``queue`` gets ('dwell_end', wall time s, None) at the first moving joint state after each
    dwell, ('late', wall time s, how late) where this process fell more than ``LATE_S``
    behind its schedule, and None at the end.

    The messages of each second are made by a thread of their own a second or two ahead (a
    campaign of an hour at 2 kHz would not fit in memory made at once; made just before its
    second, the second's first messages would go late, in a burst), each stamped as it is
    sent.
    """
    twin = RoofBolterTwin()
    rng = np.random.default_rng(0)
    motion = MotionConfig(move_s=args.move_s, settle_s=0.0, dwell_s=args.dwell_s,
                          overshoot=0.0)
    n_poses = int(args.minutes * 60 / motion.visit_s) + 1
    runner = PlanRunner(twin, twin.plan_poses(n_poses, rng), 1, motion, rng)
    tracker, names = twin.tracker(rng), twin.kinematics.joint_names
    rclpy.init()
    node = Node('soak_bench_publisher')
    joints_pub = node.create_publisher(JointState, 'joint_states', qos.SENSOR_OUTPUT)
    points_pub = node.create_publisher(PointStamped, 'tracker/points', qos.SENSOR_OUTPUT)
    while joints_pub.get_subscription_count() < 1 or points_pub.get_subscription_count() < 1:
        time.sleep(0.01)
    time.sleep(0.5)
    batches = Queue(maxsize=2)

    def build():
        """Make each second's messages ahead of it, so that no second waits for its own."""
        for second in range(int(args.minutes * 60)):
            joint_times = second + np.arange(0.0, 1.0, 1.0 / args.joint_rate)
            states = [runner.state_at(t) for t in joint_times]
            readings = twin.read_sensors(np.array([state[0] for state in states]))
            still = np.array([state[1] == 'dwell' for state in states])
            point_times = second + np.arange(0.0, 1.0, 1.0 / args.point_rate)
            latest = np.searchsorted(joint_times, point_times, side='right') - 1
            with_point = still[latest]
            measured = tracker.measure_sequence(readings[latest[with_point]])
            batches.put(sorted(
                [(t, 0, serialize_message(array_to_joint_state(1, r, names)), s)
                 for t, r, s in zip(joint_times, readings, still)] +
                [(t, 1, serialize_message(array_to_point(1, p, 'base_link')), True)
                 for t, p in zip(point_times[with_point], measured)],
                key=lambda item: (item[0], item[1])))
        batches.put(None)
    # The builder gets the interpreter between two sends, in turns short beside a dwell.
    sys.setswitchinterval(0.0005)
    threading.Thread(target=build, daemon=True).start()
    stream = batches.get()
    start, dwelling, late_at = time.monotonic(), False, -1.0
    while stream is not None:
        for due, kind, data, is_still in stream:
            pause = due - (time.monotonic() - start)
            if pause > 0:
                time.sleep(pause)
            elif pause < -LATE_S and time.monotonic() - late_at > LATE_S:
                # This process fell behind its schedule: its stamps have a gap that the
                # calibrator sees as a stalled joint stream, as it would a stalled sensor.
                late_at = time.monotonic()
                queue.put(('late', time.time(), -pause))
            message = bytearray(data)
            stamp_into(message, time.time_ns())
            (joints_pub if kind == 0 else points_pub).publish(bytes(message))
            if kind == 0:
                if dwelling and not is_still:
                    # The motion that ends a dwell: it pairs now.
                    queue.put(('dwell_end', time.time(), None))
                dwelling = is_still
        stream = batches.get()
    if dwelling:   # the last dwell ends with the campaign, not with a motion
        queue.put(('dwell_end', time.time(), None))
    queue.put(None)
    node.destroy_node()
    rclpy.try_shutdown()


def window_ends(store_path) -> dict:
    """Return {sample id: the stamp (s) of the last joint state of its window}."""
    with sqlite3.connect(f'file:{store_path}?mode=ro', uri=True) as db:
        return {sample_id: end * 1e-9 for sample_id, end in
                db.execute('SELECT id, stamp_end_ns FROM samples')}


def stored_times(log_path) -> dict:
    """Return {sample id: the log's wall time (s) of its "stored"} from the calibrator's log."""
    text = Path(log_path).read_text(encoding='utf-8', errors='replace')
    return {int(match[3]): int(match[1]) + int(match[2]) * 1e-9
            for match in STORED.finditer(text)}


def run(args) -> dict:
    """Run the soak; return its figures."""
    scratch = Path(tempfile.mkdtemp(prefix='calib_ros_soak_'))
    log = open(scratch / 'calibrator.log', 'w', encoding='utf-8')
    calibrator = subprocess.Popen(
        [str(Path(sys.executable).parent / 'calibrator'), '--ros-args',
         '-p', f'data_dir:={scratch / "data"}', '-p', f'method:={args.method}',
         '-p', f'dwell_s:={0.6 * args.dwell_s}', '-p', 'plan_learning_curve:=false',
         '-p', 'max_stamp_future_s:=0.0'], stdout=log, stderr=subprocess.STDOUT)
    rclpy.init()
    node = Node('soak_bench_probe')
    client = node.create_client(Trigger, 'calibrator/recalibrate')
    queue = multiprocessing.get_context('spawn').Queue()
    publisher = multiprocessing.get_context('spawn').Process(target=publish_campaign,
                                                             args=(args, queue))
    publisher.start()
    dwell_ends, late, memory, recalibrations = [], [], [], []
    done = threading.Event()

    def collect():
        while (event := queue.get()) is not None:
            kind, when, how_late = event
            (dwell_ends.append(when) if kind == 'dwell_end' else late.append((when, how_late)))
        done.set()
    threading.Thread(target=collect, daemon=True).start()
    next_recalibration = args.every
    try:
        while not done.is_set():
            time.sleep(1.0)
            rss, _ = process_stats(calibrator.pid)
            stored = len(stored_times(log.name))
            memory.append((time.monotonic(), stored, rss))
            if stored >= next_recalibration:
                size = _store_bytes(scratch / 'data')
                future, started = client.call_async(Trigger.Request()), time.monotonic()
                rclpy.spin_until_future_complete(node, future, timeout_sec=600.0)
                answer = future.result()
                recalibrations.append({'samples': stored, 'store_bytes': size,
                                       'answer_s': time.monotonic() - started,
                                       'success': bool(answer and answer.success),
                                       'wall_s': (time.time() - (time.monotonic() - started),
                                                  time.time())})
                print(f'recalibration at {stored} samples ({size / 1e6:.1f} MB): '
                      f'{recalibrations[-1]["answer_s"]:.1f} s; '
                      + ('' if answer is None else answer.message[:120]), flush=True)
                next_recalibration += args.every
        publisher.join(timeout=30)
        time.sleep(3.0)   # the last dwell's sample
        store_bytes = _store_bytes(scratch / 'data')
        ends = window_ends(scratch / 'data' / 'samples.sqlite3')
    finally:
        calibrator.send_signal(2)
        calibrator.wait(timeout=60)
        log.close()
        node.destroy_node()
        rclpy.try_shutdown()
    stored = stored_times(log.name)
    ids = sorted(stored)
    latency = np.array([stored[i] - ends[i] for i in ids])
    tenth = max(len(latency) // 10, 1)
    warm = next((rss for t, n, rss in memory if n >= args.every), memory[0][2])
    lost = lost_dwells(dwell_ends, sorted(ends.values()), args.move_s + args.dwell_s, late,
                       recalibrations)
    for row in recalibrations:
        row.pop('wall_s')
    return {'minutes': args.minutes, 'joint_rate_hz': args.joint_rate,
            'point_rate_hz': args.point_rate, 'method': args.method,
            'dwells_sent': len(dwell_ends), 'samples_stored': len(ids),
            'rss_mib': {'start': memory[0][2], 'warm': warm, 'end': memory[-1][2],
                        'peak': max(rss for _, _, rss in memory)},
            'store_bytes': store_bytes,
            'latency_ms': {'start_p99': float(np.percentile(latency[:tenth], 99)) * 1e3,
                           'end_p99': float(np.percentile(latency[-tenth:], 99)) * 1e3,
                           'start_p50': float(np.percentile(latency[:tenth], 50)) * 1e3,
                           'end_p50': float(np.percentile(latency[-tenth:], 50)) * 1e3},
            'recalibrations': recalibrations, 'lost': lost,
            'publisher_late': {'events': len(late),
                               'worst_s': max((how for _, how in late), default=0.0)}}


def lost_dwells(dwell_ends, window_ends_s, visit_s, late, recalibrations) -> list:
    """
    Return the dwells that have no stored sample: when, and what else was happening then.

    A dwell's sample is the one whose window ends within the visit before the dwell's end.
    ``at_s`` is from the first dwell's end; ``publisher_late_s`` how far the publisher was
    behind its schedule during the visit (0: on time, so the loss is the calibrator's);
    ``during_recalibration`` whether a recalibration was being answered.
    """
    windows = np.asarray(window_ends_s)
    lost = []
    for end in dwell_ends:
        index = np.searchsorted(windows, end, side='right') - 1
        if index >= 0 and end - windows[index] <= visit_s:
            continue
        lost.append({'at_s': end - dwell_ends[0],
                     'publisher_late_s': max((how for when, how in late
                                              if end - visit_s <= when <= end), default=0.0),
                     'during_recalibration': any(first <= end <= last for first, last in
                                                 (row['wall_s'] for row in recalibrations))})
    return lost


def _store_bytes(data_dir) -> int:
    return sum(path.stat().st_size for path in Path(data_dir).glob('samples.sqlite3*'))


def render(results) -> str:
    """Return the results file's tables in Markdown (bench/render_results.py)."""
    rss, latency = results['rss_mib'], results['latency_ms']
    rows = [[row['samples'], f'{row["store_bytes"] / 1e6:.1f}', f'{row["answer_s"]:.1f}',
             'yes' if row['success'] else 'no'] for row in results['recalibrations']]
    return (f'{results["minutes"]:g} min at {results["joint_rate_hz"]:g} Hz joints + '
            f'{results["point_rate_hz"]:g} Hz points, {results["method"]}: '
            f'{results["samples_stored"]} of {results["dwells_sent"]} dwells stored '
            f'({results["dwells_sent"] - results["samples_stored"]} lost, '
            f'{sum(not row["publisher_late_s"] for row in results["lost"])} of them while the '
            'publisher kept its schedule); store '
            f'{results["store_bytes"] / 1e6:.1f} MB. RSS {rss["start"]:.1f} MiB at the start, '
            f'{rss["warm"]:.1f} warm, {rss["end"]:.1f} at the end (growth once warm '
            f'{100 * (rss["end"] / rss["warm"] - 1):+.1f} %, target < 10 %). Dwell -> stored '
            f'p99 {latency["start_p99"]:.1f} ms at the start, {latency["end_p99"]:.1f} ms at the '
            f'end (end / start {latency["end_p99"] / latency["start_p99"]:.2f}, target <= '
            '1.5).\n\n'
            + ''.join(f'Lost: the dwell ending at {row["at_s"]:.0f} s (publisher '
                      f'{row["publisher_late_s"]:.2f} s behind its schedule; '
                      f'{"during" if row["during_recalibration"] else "not during"} a '
                      'recalibration).\n' for row in results['lost'])
            + '\n' + markdown_table(
                ['recalibration at (samples)', 'store (MB)', 'answered in (s)', 'success'],
                rows))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=float, default=30.0)
    parser.add_argument('--joint-rate', type=float, default=1000.0)
    parser.add_argument('--point-rate', type=float, default=1000.0)
    parser.add_argument('--move-s', type=float, default=0.06)
    parser.add_argument('--dwell-s', type=float, default=0.12)
    parser.add_argument('--every', type=int, default=1000, help='samples between recalibrations')
    parser.add_argument('--method', default='elga-relm')
    parser.add_argument('--json', type=Path, help='write the figures to this file')
    args = parser.parse_args(argv)
    result = {**run_record(), **run(args)}
    print(render(result), end='')
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + '\n', encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
