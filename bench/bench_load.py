# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Load bench: the calibrator executable under sustained joint-state and tracker streams.

A publisher process of its own sends the twin's plan in real time, joint states at
``--joint-rate`` and tracker points at ``--point-rate`` during dwells, to a ``calibrator``
process over Fast DDS (the localhost profile, as the demo and the tests), and the bench calls
``calibrator/recalibrate`` half-way. It measures:

* dwells in the plan against samples stored (none may be missed), from the diagnostics;
* the calibrator's CPU share of one core and its resident memory (start, end, peak), /proc;
* the latency joint state -> ``calibrator/corrected_pose`` (the joint state's stamp, taken
  when it was published, to the middleware's reception time of the pose here: one clock), and
  the baseline in the same run: the same joint states' bare DDS hop to this process's own
  subscriber, measured alike; their ratio;
* the longest gap between corrected poses, and the recalibration's answer time beside it;
* with ``--stages`` (inputs on the input thread), where each corrected pose's time goes:
  bench/stage_times.py runs as the calibrator and clocks each stage;
* with ``--floor``, the floor under that latency: bench/floor_calibrator.py runs as the
  calibrator, the same node with a fixed pose instead of its kinematics and model.

The calibrator starts with 480 stored twin samples and a model fitted on them (``--method``,
ELGA-RELM by default), so that corrected poses flow from the first joint state and the
mid-run recalibration has work. Targets at 1 kHz + 1 kHz: every dwell stored, the
calibrator under 70 % of one core, ``latency_p99_ms`` <= 3x ``hop_p99_ms``.
"""

import argparse
import json
import multiprocessing
import os
from pathlib import Path
import random
import shutil
import subprocess
import sys
import tempfile
import threading
import time

from calib_ros.methods.registry import method_names
from calib_ros.ros.framework.discovery import localhost_environment
from calib_ros.sim.protocol import MotionConfig, PlanRunner
from calib_ros.sim.twin import RoofBolterTwin
from calib_ros.workflow.pairing import Sample
from calib_ros.workflow.sample_store import SampleStore

localhost_environment()   # before rclpy: Fast DDS reads the profile at participant creation
# A domain of its own (unless one is set), so that no other graph on the host hears the load.
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(101, 200)))

from calib_ros.ros.wire import qos  # noqa: E402,I100 - after the environment, on purpose
from calib_ros.ros.wire.cdr import header_stamp_ns, stamp_into  # noqa: E402
from calib_ros.ros.wire.conversions import array_to_joint_state, array_to_point, NS  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import (  # noqa: E402
    PointStamped, PoseStamped, PoseWithCovarianceStamped)
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

CLOCK_TICKS = os.sysconf('SC_CLK_TCK')   # /proc/<pid>/stat counts CPU time in these
MOTION = MotionConfig(move_s=1.0, settle_s=0.5, dwell_s=1.5)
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
    """Listens to the joint states (the bare DDS hop), the corrected poses, the diagnostics."""

    def __init__(self):
        super().__init__('load_bench_probe')
        self.recalibrate = self.create_client(Trigger, 'calibrator/recalibrate')
        self.lock = threading.Lock()
        self.corrected = []     # (arrival ns, stamp ns)
        self.echo = []
        self.stored = None
        self.create_subscription(PoseStamped, 'calibrator/corrected_pose',
                                 lambda data, info: self._arrived(self.corrected, data, info),
                                 qos.SENSOR_INPUT, raw=True)
        # The other two outputs are subscribed too, as a recording of the graph would: their
        # deliveries are part of the calibrator's work.
        self.other_poses = {'covariance': 0, 'nominal': 0}
        for kind, topic, msg_type in (
                ('covariance', 'calibrator/corrected_pose_cov', PoseWithCovarianceStamped),
                ('nominal', 'calibrator/nominal_pose', PoseStamped)):
            self.create_subscription(msg_type, topic, lambda data, kind=kind: self._count(kind),
                                     qos.SENSOR_INPUT, raw=True)
        # The joint states' hop, polled: woken by each of 1000 messages a second, this process
        # would take a core from the calibrator; their reception times come with them anyway.
        self.inbox = Node('load_bench_inbox', context=self.context)
        self._echo_sub = self.inbox.create_subscription(JointState, 'joint_states',
                                                        lambda data: None, qos.SENSOR_INPUT,
                                                        raw=True)
        self.create_timer(0.05, self._drain_echo)
        self.create_subscription(DiagnosticArray, 'diagnostics', self._on_diagnostics,
                                 qos.DIAGNOSTICS)

    def _drain_echo(self):
        sub = self._echo_sub
        with sub.handle:
            while (taken := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
                self._arrived(self.echo, *taken)

    def _count(self, kind):
        with self.lock:
            self.other_poses[kind] += 1

    def _arrived(self, log, data, info):
        # The middleware's reception time, not this callback's: the probe's own executor
        # may fall behind at 1 kHz, and its lag is not the calibrator's or the hop's.
        with self.lock:
            log.append((info['received_timestamp'], header_stamp_ns(data)))

    def _on_diagnostics(self, msg):
        values = {kv.key: kv.value for kv in msg.status[0].values}
        self.stored = int(values['samples_stored'])


def twin_plan(n_poses) -> tuple:
    """Return the twin and the plan runner of ``n_poses`` poses (seeded by the count)."""
    twin = RoofBolterTwin()
    rng = np.random.default_rng(n_poses)
    return twin, PlanRunner(twin, twin.plan_poses(n_poses, rng), 1, MOTION, rng)


def plan_stream(n_poses, joint_rate, point_rate, duration_s) -> tuple:
    """
    Return the stream to publish: (send times (s), kind 0 joints / 1 point, serialized bytes).

    Computed before the clock starts, so that the publisher spends its time publishing: the
    bench must not be what cannot keep up.
    """
    twin, runner = twin_plan(n_poses)
    joint_times = np.arange(0.0, duration_s, 1.0 / joint_rate)
    states = [runner.state_at(t) for t in joint_times]
    readings = twin.read_sensors(np.array([state[0] for state in states]))
    point_times = np.arange(0.0, duration_s, 1.0 / point_rate)
    # The readings a point is measured at: the newest joint state's, if the arm dwells there.
    latest = np.searchsorted(joint_times, point_times, side='right') - 1
    dwelling = np.array([states[i][1] == 'dwell' for i in latest], dtype=bool)
    point_times, latest = point_times[dwelling], latest[dwelling]
    measured = twin.tracker().measure_sequence(readings[latest])
    names = twin.kinematics.joint_names
    joints = [serialize_message(array_to_joint_state(1, row, names)) for row in readings]
    points = [serialize_message(array_to_point(1, point, 'base_link')) for point in measured]
    times = np.concatenate([joint_times, point_times])
    order = np.argsort(times, kind='stable')
    kinds = np.concatenate([np.zeros(len(joints), int), np.ones(len(points), int)])[order]
    messages = joints + points
    return times[order], kinds, [messages[i] for i in order]


def publish_plan(n_poses, joint_rate, point_rate, duration_s, subscribers):
    """
    In a process of its own: publish the plan's joint states and dwell points in real time.

    Paced by the wall clock, each message stamped as it is sent; waits until ``subscribers``
    match joint_states first. A process of its own, so that neither the probe's callbacks nor
    this loop wait for the other's GIL.
    """
    times, kinds, messages = plan_stream(n_poses, joint_rate, point_rate, duration_s)
    localhost_environment()
    rclpy.init()
    node = Node('load_bench_publisher')
    publishers = (node.create_publisher(JointState, 'joint_states', qos.SENSOR_OUTPUT),
                  node.create_publisher(PointStamped, 'tracker/points', qos.SENSOR_OUTPUT))
    while publishers[0].get_subscription_count() < subscribers or \
            publishers[1].get_subscription_count() < 1:
        time.sleep(0.01)
    time.sleep(0.5)   # the subscribers' side of the match, as ros2 bag play --delay
    start = time.monotonic()
    for due, kind, data in zip(times, kinds, messages):
        pause = due - (time.monotonic() - start)
        if pause > 0:
            time.sleep(pause)
        message = bytearray(data)
        stamp_into(message, time.time_ns())
        publishers[kind].publish(bytes(message))
    node.destroy_node()
    rclpy.try_shutdown()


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


def _percentile(values, q) -> float:
    return float(np.percentile(values, q)) if len(values) else float('nan')


def _wait_for(condition, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise RuntimeError(f'{what} within {timeout_s:g} s')
        time.sleep(0.05)


def run(args) -> dict:
    """Run the bench; return the figures of the JSON line."""
    twin = RoofBolterTwin()
    scratch = Path(tempfile.mkdtemp(prefix='calib_ros_load_'))
    preload(scratch / 'data', twin)
    log = open(scratch / 'calibrator.log', 'w', encoding='utf-8')
    wrapper = 'stage_times.py' if args.stages else 'floor_calibrator.py' if args.floor else None
    executable = [sys.executable, str(Path(__file__).with_name(wrapper))] if wrapper \
        else [str(Path(sys.executable).parent / 'calibrator')]
    stages_file = scratch / 'stages.json'
    calibrator = subprocess.Popen(
        [*executable, '--ros-args', '-p', f'data_dir:={scratch / "data"}', '-p',
         f'dwell_s:={CALIBRATOR_DWELL_S}', '-p',
         f'method:={args.method}', '-p', f'publish_rate_hz:={args.publish_rate}', '-p',
         f'input_poll_hz:={args.poll}', '-p',
         f'input_thread:={str(not args.executor_inputs).lower()}'],
        stdout=log, stderr=subprocess.STDOUT,
        env={**os.environ, 'CALIB_ROS_STAGE_TIMES': str(stages_file)})
    rclpy.init()
    probe = Probe()
    executor = SingleThreadedExecutor()
    executor.add_node(probe)
    threading.Thread(target=executor.spin, daemon=True).start()
    n_poses = int(args.duration / MOTION.visit_s) + 2
    try:
        _wait_for(probe.recalibrate.service_is_ready, 60.0, 'the calibrator did not come up')
        first = _call(probe.recalibrate)
        assert first[0], first[1]
        _wait_for(lambda: probe.stored is not None, 10.0, 'no diagnostics')
        stored_before = probe.stored
        rss_start, cpu_start = process_stats(calibrator.pid)
        rss = []
        load_start_ns = time.time_ns()
        publisher = multiprocessing.get_context('spawn').Process(
            target=publish_plan, args=(n_poses, args.joint_rate, args.point_rate,
                                       args.duration, 2))
        publisher.start()
        wall = time.monotonic()
        recalibration = {}
        while publisher.is_alive():
            rss.append(process_stats(calibrator.pid)[0])
            if not recalibration and time.monotonic() - wall > args.duration / 2:
                called = time.monotonic()
                success, message = _call(probe.recalibrate)
                recalibration = {'answer_s': time.monotonic() - called, 'success': success,
                                 'message': message[:160]}
            publisher.join(timeout=1.0)
        wall = time.monotonic() - wall
        rss_end, cpu_end = process_stats(calibrator.pid)
        time.sleep(2.5)   # the last dwell settles, its sample is stored, diagnostics follow
        with probe.lock:
            corrected = [row for row in probe.corrected if row[1] >= load_start_ns]
            echo = [row for row in probe.echo if row[1] >= load_start_ns]
        latency = np.array([(arrival - stamp) / 1e6 for arrival, stamp in corrected])
        hop = np.array([(arrival - stamp) / 1e6 for arrival, stamp in echo])
        arrivals = np.sort([arrival for arrival, _ in corrected])
        result = {
            'joint_rate_hz': args.joint_rate, 'point_rate_hz': args.point_rate,
            'duration_s': args.duration, 'method': args.method,
            'publish_rate_hz': args.publish_rate, 'input_poll_hz': args.poll,
            'input_thread': not args.executor_inputs, 'pose_work': not args.floor,
            'dwells_planned': count_dwells(n_poses, args.duration),
            'dwells_stored': probe.stored - stored_before,
            'calibrator_cpu_pct': 100.0 * (cpu_end - cpu_start) / wall,
            'latency_p50_ms': _percentile(latency, 50), 'latency_p99_ms': _percentile(latency, 99),
            'hop_p50_ms': _percentile(hop, 50), 'hop_p99_ms': _percentile(hop, 99),
            'latency_to_hop_p99': _percentile(latency, 99) / _percentile(hop, 99),
            'corrected_poses': len(corrected), 'joint_states_received_here': len(echo),
            'covariance_poses': probe.other_poses['covariance'],
            'nominal_poses': probe.other_poses['nominal'],
            'longest_gap_ms': float(np.max(np.diff(arrivals)) / 1e6) if len(arrivals) > 1
            else float('nan'),
            'recalibration': recalibration,
            'rss_mib': {'start': rss_start, 'end': rss_end, 'peak': max(rss + [rss_end])},
        }
    except BaseException:
        print(f"bench_load: the calibrator's log and data are kept in {scratch}", file=sys.stderr)
        raise
    finally:
        executor.shutdown()
        probe.destroy_node()
        rclpy.try_shutdown()
        calibrator.send_signal(2)
        calibrator.wait(timeout=20)
        log.close()
    if args.stages:   # written by the calibrator at its exit
        result['stages_ms'] = stage_table(json.loads(stages_file.read_text(encoding='utf-8')),
                                          {stamp: arrival for arrival, stamp in corrected})
    shutil.rmtree(scratch)   # its store and reports: 480 samples and a model per run
    return result


#: The stages of a corrected pose, as (name, from, to) fields of bench/stage_times.py's rows
#: ('arrived': the bench's reception of the pose).
STAGES = (('hop to the calibrator', 'stamp', 'received'),
          ('input thread wakes', 'received', 'woken'),
          ('take and read', 'woken', 'checking'),
          ('check', 'checking', 'computing'),
          ('kinematics and model', 'computing', 'publishing'),
          ('publish call', 'publishing', 'published'),
          ('delivery to the bench', 'published', 'arrived'),
          ('total', 'stamp', 'arrived'),
          ('covariance and nominal poses (after)', 'published', 'others_done'))


def stage_table(times, arrivals) -> dict:
    """
    Return {stage: {p50, p90, p99, tail}} ms over the poses that the bench received.

    ``tail`` is the stage's mean over the slowest poses (total at or above its p99): where the
    latency's p99 comes from.
    """
    index = {name: i for i, name in enumerate(times['fields'])}
    index['arrived'] = len(times['fields'])
    rows = np.array([row + [arrivals[row[0]]] for row in times['rows']
                     if row[0] in arrivals and all(row)], dtype=np.int64).reshape(-1, len(index))
    spans = {name: (rows[:, index[end]] - rows[:, index[start]]) / 1e6
             for name, start, end in STAGES}
    slowest = spans['total'] >= _percentile(spans['total'], 99)
    table = {'poses': len(rows)}
    for name, _, _ in STAGES:
        table[name] = {f'p{q}': _percentile(spans[name], q) for q in (50, 90, 99)}
        table[name]['tail'] = float(spans[name][slowest].mean()) if slowest.any() \
            else float('nan')
    return table


def _call(client) -> tuple:
    """Call a Trigger service and wait; return (success, message)."""
    future = client.call_async(Trigger.Request())
    while not future.done():
        time.sleep(0.01)
    return future.result().success, future.result().message


def _pose_mode(args) -> str:
    """Return what the calibrator computes for a pose under ``args``."""
    return f'a fixed pose, not {args.method}: the floor' if args.floor else args.method


def _inputs_mode(args) -> str:
    """Return how the calibrator takes its inputs under ``args``."""
    if args.poll:
        return f'inputs polled at {args.poll:g} Hz'
    return 'inputs through its executor' if args.executor_inputs else 'an input thread'


def main(argv=None) -> int:
    """Run the bench and print its figures and verdicts (or one JSON line)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--joint-rate', type=float, default=1000.0, help='Hz')
    parser.add_argument('--point-rate', type=float, default=1000.0, help='Hz, during dwells')
    parser.add_argument('--duration', type=float, default=60.0, help='s of sustained load')
    parser.add_argument('--publish-rate', type=float, default=50.0,
                        help="the calibrator's publish_rate_hz (0: every joint state)")
    parser.add_argument('--poll', type=float, default=0.0,
                        help="the calibrator's input_poll_hz (0: a wake-up per message)")
    parser.add_argument('--executor-inputs', action='store_true',
                        help="the calibrator's input_thread false: inputs through its executor")
    parser.add_argument('--method', default='elga-relm', choices=method_names(),
                        help="the calibrator's method (lm*: a covariance per pose)")
    calibrator = parser.add_mutually_exclusive_group()
    calibrator.add_argument('--stages', action='store_true', help='time each stage of a pose '
                            '(bench/stage_times.py as the calibrator)')
    calibrator.add_argument('--floor', action='store_true', help='a fixed pose instead of the '
                            "kinematics and the model: the latency's floor "
                            '(bench/floor_calibrator.py as the calibrator)')
    parser.add_argument('--json', action='store_true', help='print one JSON line')
    args = parser.parse_args(argv)
    result = run(args)
    if args.json:
        print(json.dumps(result))
        return 0
    print(f'load: joint states {result["joint_rate_hz"]:g} Hz, tracker points '
          f'{result["point_rate_hz"]:g} Hz in dwells, {result["duration_s"]:g} s through the '
          f'calibrator executable ({_pose_mode(args)}, publish_rate_hz {args.publish_rate:g}, '
          f'{_inputs_mode(args)})')
    print(f'  dwells            {result["dwells_stored"]} stored of {result["dwells_planned"]} '
          'in the plan (target: all)')
    print(f'  CPU               {result["calibrator_cpu_pct"]:.0f} % of one core (target < 70)')
    print(f'  latency           joint state -> corrected pose p50 {result["latency_p50_ms"]:.2f}'
          f' ms, p99 {result["latency_p99_ms"]:.2f} ms; bare DDS hop p50 '
          f'{result["hop_p50_ms"]:.2f}, p99 {result["hop_p99_ms"]:.2f} ms; p99 ratio '
          f'{result["latency_to_hop_p99"]:.2f}x (target <= 3)')
    recal = result['recalibration']
    print(f'  recalibration     answered in {recal.get("answer_s", float("nan")):.2f} s, '
          f'success {recal.get("success")}; longest corrected_pose gap '
          f'{result["longest_gap_ms"]:.1f} ms')
    memory = result['rss_mib']
    print(f'  memory (RSS)      start {memory["start"]:.1f} MiB, end {memory["end"]:.1f}, peak '
          f'{memory["peak"]:.1f}')
    if args.stages:
        stages = result['stages_ms']
        print(f'  stages of a corrected pose (ms, {stages["poses"]} poses; tail: the mean '
              'over the poses whose total is at or above its p99):')
        for name, _, _ in STAGES:
            row = stages[name]
            print(f'    {name:38s} p50 {row["p50"]:6.3f}  p90 {row["p90"]:6.3f}  p99 '
                  f'{row["p99"]:6.3f}  tail {row["tail"]:6.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
