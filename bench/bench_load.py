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
Load bench: the calibrator executable under sustained joint-state and tracker streams.

The bench publishes the twin's plan in real time (joint states at ``--joint-rate``, tracker
points at ``--tracker-rate`` during dwells) to a ``calibrator`` process over Fast DDS, calls
``calibrator/recalibrate`` half-way, and measures:

* the calibrator's resident memory (start, end, peak) and CPU share, from /proc;
* dwells in the plan against samples stored (none may be missed);
* the longest gap between ``calibrator/corrected_pose`` messages (target <= 50 ms), and the
  recalibration's own duration beside it;
* the end-to-end latency joint state -> corrected pose (stamp to arrival, one clock), and
  the baseline in the same run: joint state -> this process's own subscriber, the bare DDS
  hop. A second phase at ``--latency-rate`` (100 Hz) checks the target p99 <= 5 ms.

The calibrator starts with 480 stored twin samples and a model fitted on them (``--method``,
ELGA-RELM by default), so that corrected poses flow from the first joint state and the
mid-run recalibration has work.
"""

import argparse
import json
import multiprocessing
from pathlib import Path
import subprocess
import sys
import tempfile
import threading
import time

from calib_ros.core.kinematics import JOINT_NAMES
from calib_ros.core.methods import METHODS
from calib_ros.core.pairing import Sample
from calib_ros.core.protocol import MotionConfig, PlanRunner, TwinTracker
from calib_ros.core.sample_store import SampleStore
from calib_ros.core.twin import RoofBolterTwin
from calib_ros.ros import qos
from calib_ros.ros.conversions import array_to_joint_state, array_to_point, NS, stamp_to_ns
from geometry_msgs.msg import PointStamped, PoseStamped
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

CLOCK_TICKS = 100   # /proc/<pid>/stat counts CPU time in these per second (USER_HZ)
MOTION = MotionConfig(move_s=1.0, settle_s=0.5, dwell_s=1.5)
LOAD_POSES, LATENCY_POSES = 400, 100
CALIBRATOR_DWELL_S = 1.0


def preload(data_dir: Path, twin: RoofBolterTwin) -> None:
    """Store the twin's 480 protocol samples, as a finished campaign would have."""
    samples = twin.acquire()
    store = SampleStore(data_dir / 'samples.sqlite3')
    for i, (reading, measured) in enumerate(zip(samples.readings, samples.measured)):
        store.append(Sample(i * NS, i * NS + NS, reading, measured, 11, 10, 'auto', 1e-4))
    store.close()


def process_stats(pid: int) -> tuple:
    """Return (resident memory in MiB, CPU seconds) of process ``pid``."""
    status = Path(f'/proc/{pid}/status').read_text(encoding='ascii')
    rss_kib = int(next(line for line in status.splitlines() if line.startswith('VmRSS'))
                  .split()[1])
    fields = Path(f'/proc/{pid}/stat').read_text(encoding='ascii').rsplit(')', 1)[1].split()
    return rss_kib / 1024.0, (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


class Probe(Node):
    """Listens to the joint states (the bare DDS hop) and to the corrected poses."""

    def __init__(self):
        super().__init__('load_bench_probe')
        self.recalibrate = self.create_client(Trigger, 'calibrator/recalibrate')
        self.lock = threading.Lock()
        self.corrected = []     # (arrival ns, stamp ns)
        self.echo = []
        self.create_subscription(PoseStamped, 'calibrator/corrected_pose',
                                 lambda msg: self._arrived(self.corrected, msg),
                                 qos.SENSOR_INPUT)
        self.create_subscription(JointState, 'joint_states',
                                 lambda msg: self._arrived(self.echo, msg), qos.SENSOR_INPUT)

    def _arrived(self, log, msg):
        arrival = time.time_ns()
        with self.lock:
            log.append((arrival, stamp_to_ns(msg.header.stamp)))


def twin_plan(n_poses) -> tuple:
    """Return the twin and the plan runner of ``n_poses`` poses (seeded by the count)."""
    twin = RoofBolterTwin()
    rng = np.random.default_rng(n_poses)
    return twin, PlanRunner(twin, twin.plan_poses(n_poses, rng), 1, MOTION, rng)


def publish_plan(n_poses, joint_rate, tracker_rate, duration_s, subscribers):
    """
    In a process of its own: publish the plan's joint states and dwell points in real time.

    Paced by the wall clock; waits until ``subscribers`` match joint_states first. A process
    of its own, so that neither the probe's callbacks nor this loop wait for the other's GIL.
    """
    rclpy.init()
    node = Node('load_bench_publisher')
    joints = node.create_publisher(JointState, 'joint_states', qos.SENSOR_OUTPUT)
    points = node.create_publisher(PointStamped, 'tracker/points', qos.SENSOR_OUTPUT)
    while joints.get_subscription_count() < subscribers:
        time.sleep(0.01)
    twin, runner = twin_plan(n_poses)
    tracker = TwinTracker(twin)
    joint_period, point_period = 1.0 / joint_rate, 1.0 / tracker_rate
    start = time.monotonic()
    next_joint = next_point = 0.0
    readings = twin.read_sensors(runner.state_at(0.0)[0])
    phase = 'move'
    while (now := time.monotonic() - start) < duration_s:
        if now >= next_joint:
            actual, phase, _ = runner.state_at(now)
            readings = twin.read_sensors(actual)
            joints.publish(array_to_joint_state(time.time_ns(), readings, JOINT_NAMES))
            next_joint += joint_period
        if now >= next_point:
            if phase == 'dwell':
                points.publish(array_to_point(time.time_ns(), tracker.measure(readings),
                                              'base_link'))
            next_point += point_period
        time.sleep(max(0.0, min(next_joint, next_point) - (time.monotonic() - start)))
    node.destroy_node()
    rclpy.try_shutdown()


def start_publisher(*args) -> multiprocessing.Process:
    process = multiprocessing.get_context('spawn').Process(target=publish_plan, args=args)
    process.start()
    return process


def latency_ms(log, since_ns=0) -> np.ndarray:
    return np.array([(arrival - stamp) / 1e6 for arrival, stamp in log if stamp >= since_ns])


def longest_gap_ms(log, since_ns) -> float:
    arrivals = np.array(sorted(arrival for arrival, stamp in log if stamp >= since_ns))
    return float(np.max(np.diff(arrivals)) / 1e6) if arrivals.size > 1 else float('nan')


def count_dwells(n_poses, duration_s, dwell_s=CALIBRATOR_DWELL_S) -> int:
    """Return the plan's dwells within ``duration_s`` that last ``dwell_s``: one sample each."""
    _, runner = twin_plan(n_poses)
    step = 0.01
    dwelling = [runner.state_at(t)[1] == 'dwell' for t in np.arange(0.0, duration_s, step)]
    runs, length = [], 0
    for flag in dwelling + [False]:
        if flag:
            length += 1
        elif length:
            runs.append(length * step)
            length = 0
    return sum(1 for seconds in runs if seconds >= dwell_s + 0.05)


def run(args) -> dict:
    twin = RoofBolterTwin()
    scratch = Path(tempfile.mkdtemp(prefix='calib_ros_load_'))
    preload(scratch / 'data', twin)
    log = open(scratch / 'calibrator.log', 'w', encoding='utf-8')
    calibrator = subprocess.Popen(
        [str(Path(sys.executable).parent / 'calibrator'), '--ros-args', '-p',
         f'data_dir:={scratch / "data"}', '-p', f'dwell_s:={CALIBRATOR_DWELL_S}', '-p',
         f'method:={args.method}'],
        stdout=log, stderr=subprocess.STDOUT)
    rclpy.init()
    probe = Probe()
    executor = SingleThreadedExecutor()
    executor.add_node(probe)
    threading.Thread(target=executor.spin, daemon=True).start()
    result = {}
    try:
        deadline = time.monotonic() + 30.0
        while not probe.recalibrate.service_is_ready():
            if time.monotonic() > deadline:
                raise RuntimeError('the calibrator did not come up in 30 s')
            time.sleep(0.05)
        first = _call(probe.recalibrate)
        assert first[0], first[1]
        stored_before = _stored(scratch / 'calibrator.log')
        rss_start, cpu_start = process_stats(calibrator.pid)
        rss = []
        load_start_ns = time.time_ns()
        publisher = start_publisher(LOAD_POSES, args.joint_rate, args.tracker_rate,
                                    args.duration, 2)
        wall = time.monotonic()
        recalibration = {}
        while publisher.is_alive():
            rss.append(process_stats(calibrator.pid)[0])
            if not recalibration and time.monotonic() - wall > args.duration / 2:
                started = time.monotonic()
                success, message = _call(probe.recalibrate)
                recalibration = {'seconds': time.monotonic() - started, 'success': success,
                                 'message': message[:160]}
            publisher.join(timeout=1.0)
        wall = time.monotonic() - wall
        time.sleep(2.0)   # the last dwell settles and its sample is stored
        rss_end, cpu_end = process_stats(calibrator.pid)
        with probe.lock:
            corrected, echo = list(probe.corrected), list(probe.echo)
        quarter = max(1, len(rss) // 4)
        result['load'] = {
            'joint_rate_hz': args.joint_rate, 'tracker_rate_hz': args.tracker_rate,
            'duration_s': args.duration, 'rss_mib': [rss_start, rss_end, max(rss + [rss_end])],
            'rss_first_last_quarter_mib': [float(np.mean(rss[:quarter])),
                                           float(np.mean(rss[-quarter:]))],
            'cpu_share': (cpu_end - cpu_start) / wall,
            'dwells': count_dwells(LOAD_POSES, args.duration),
            'stored': _stored(scratch / 'calibrator.log') - stored_before,
            'corrected_poses': sum(1 for _, stamp in corrected if stamp >= load_start_ns),
            'longest_gap_ms': longest_gap_ms(corrected, load_start_ns),
            'joint_states_longest_gap_ms': longest_gap_ms(echo, load_start_ns),
            'recalibration': recalibration,
            'latency_ms': _percentiles(latency_ms(corrected, load_start_ns)),
            'dds_hop_ms': _percentiles(latency_ms(echo, load_start_ns))}
        # Phase 2: the latency target at the rate it is stated for.
        phase2_ns = time.time_ns()
        start_publisher(LATENCY_POSES, args.latency_rate, args.tracker_rate,
                        args.latency_duration, 2).join()
        time.sleep(0.5)
        with probe.lock:
            corrected, echo = list(probe.corrected), list(probe.echo)
        result['latency'] = {'joint_rate_hz': args.latency_rate,
                             'latency_ms': _percentiles(latency_ms(corrected, phase2_ns)),
                             'dds_hop_ms': _percentiles(latency_ms(echo, phase2_ns))}
    finally:
        executor.shutdown()
        probe.destroy_node()
        rclpy.try_shutdown()
        calibrator.send_signal(2)
        calibrator.wait(timeout=20)
        log.close()
    return result


def _call(client) -> tuple:
    """Call a Trigger service and wait; return (success, message)."""
    future = client.call_async(Trigger.Request())
    while not future.done():
        time.sleep(0.01)
    return future.result().success, future.result().message


def _percentiles(values) -> dict:
    if not len(values):
        return {'n': 0}
    return {'n': int(len(values)), 'p50': float(np.percentile(values, 50)),
            'p99': float(np.percentile(values, 99)), 'max': float(np.max(values))}


def _stored(log_path) -> int:
    return Path(log_path).read_text(encoding='utf-8').count(' stored (auto)')


def main(argv=None) -> int:
    """Run the bench and print its figures and verdicts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--joint-rate', type=float, default=200.0, help='Hz')
    parser.add_argument('--tracker-rate', type=float, default=1000.0, help='Hz')
    parser.add_argument('--duration', type=float, default=120.0, help='s of sustained load')
    parser.add_argument('--latency-rate', type=float, default=100.0, help='Hz, phase 2')
    parser.add_argument('--latency-duration', type=float, default=20.0, help='s, phase 2')
    parser.add_argument('--method', default='elga-relm', choices=sorted(METHODS),
                        help="the calibrator's method (lm*: a covariance per joint state)")
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    args = parser.parse_args(argv)
    result = run(args)
    if args.json:
        print(json.dumps(result))
        return 0
    load, latency = result['load'], result['latency']
    start, end, peak = load['rss_mib']
    first, last = load['rss_first_last_quarter_mib']
    print(f'load: joint states {load["joint_rate_hz"]:g} Hz, tracker {load["tracker_rate_hz"]:g} '
          f'Hz, {load["duration_s"]:g} s through the calibrator executable ({args.method})')
    print(f'  memory (RSS)      start {start:.1f} MiB, end {end:.1f}, peak {peak:.1f}; first '
          f'quarter {first:.1f}, last quarter {last:.1f} ({last - first:+.1f} MiB)')
    print(f'  CPU               {100 * load["cpu_share"]:.0f} % of one core')
    print(f'  dwells            {load["stored"]} stored of {load["dwells"]} in the plan '
          f'(target: none missed)')
    recal = load['recalibration']
    print(f'  recalibration     {recal.get("seconds", float("nan")):.2f} s, success '
          f'{recal.get("success")}: {recal.get("message", "")[:90]}')
    print(f'  corrected_pose    {load["corrected_poses"]} messages, longest gap '
          f'{load["longest_gap_ms"]:.1f} ms (target <= 50 ms); joint_states themselves, as '
          f'received here: {load["joint_states_longest_gap_ms"]:.1f} ms')
    for label, block in (('load', load), (f'{latency["joint_rate_hz"]:g} Hz', latency)):
        ours, hop = block['latency_ms'], block['dds_hop_ms']
        print(f'  latency at {label:8s} joint state -> corrected pose p50 {ours["p50"]:.2f} '
              f'ms, p99 {ours["p99"]:.2f} ms; bare DDS hop p50 {hop["p50"]:.2f}, p99 '
              f'{hop["p99"]:.2f} ms; ratio p99 {ours["p99"] / hop["p99"]:.1f}x')
    print(f'  target: p99 <= 5 ms at {latency["joint_rate_hz"]:g} Hz: '
          f'{"met" if latency["latency_ms"]["p99"] <= 5.0 else "NOT met"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
