# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Helpers of the ROS tests: an rclpy context, spinning until a condition holds, workers."""

from pathlib import Path
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient


#: How long a test waits for a node of another process to be discovered.
DISCOVERY_S = 60.0


def worker_pids(pid, preload=None) -> list:
    """
    Return the calib_ros.worker processes among ``pid``'s children (Linux /proc).

    ``preload``: only the workers started to import these modules (``Worker(preload)``), which
    tells the solver's worker from the learning curve's whatever their niceness: the parent
    sets that just after the start, so a worker read at once may still be at 0.
    """
    workers = []
    for task in Path(f'/proc/{pid}/task').iterdir():
        try:   # a thread or a child may end while it is read
            for child in (task / 'children').read_text().split():
                command = Path(f'/proc/{child}/cmdline').read_bytes().split(b'\0')[:-1]
                if len(command) < 5 or b'calib_ros.worker' not in command[2]:
                    continue
                # python -c <serve> <pipe fd> <parent pid> <preload...>
                if preload is None or command[5:] == [name.encode() for name in preload]:
                    workers.append(int(child))
        except (FileNotFoundError, ProcessLookupError):
            continue
    return workers


class Graph:
    """Nodes under test and a helper node in one executor, spun until conditions hold."""

    def __init__(self):
        self.executor = SingleThreadedExecutor()
        self.helper = rclpy.create_node('test_helper')
        self.executor.add_node(self.helper)
        self.nodes = []

    def add(self, node):
        """Add ``node`` to the executor (its companion nodes spin on their own); return it."""
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def remove(self, node):
        """Stop and destroy ``node`` (and its companion nodes), as a process exit would."""
        self.nodes.remove(node)
        self.executor.remove_node(node)
        node.destroy_node()

    def spin_until(self, condition, timeout_s=30.0):
        """Spin until ``condition()`` is true; return whether it became true in time."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.02)
        return True

    def call(self, client, request, timeout_s=60.0):
        """
        Call a service and return its response (None on time-out).

        The waits are generous: they end as soon as the service answers, and a slow, busy
        machine only makes them longer.
        """
        assert client.wait_for_service(timeout_sec=DISCOVERY_S), \
            f'{client.srv_name} not available within {DISCOVERY_S:g} s'
        future = client.call_async(request)
        self.spin_until(future.done, timeout_s)
        return future.result()

    def set_parameters(self, node_name, **values):
        """Set parameters of another process's node, as ``ros2 param set`` does; assert each."""
        client = AsyncParameterClient(self.helper, node_name)
        assert client.wait_for_services(timeout_sec=DISCOVERY_S), f'{node_name}: no services'
        future = client.set_parameters([Parameter(name, value=value)
                                        for name, value in values.items()])
        assert self.spin_until(future.done, 30.0), f'{node_name}: set_parameters unanswered'
        for name, result in zip(values, future.result().results):
            assert result.successful, (name, result.reason)

    def close(self):
        """Destroy every node and the executor."""
        # Each node leaves the executor first: rclpy defers the destruction of a node that
        # an executor still holds, and with it the end of the context's DDS participant.
        # The in-process calibrator's participant lived on so, announcing its nodes and
        # services (change_state among them) to the next test's launch on the worker.
        for node in (*self.nodes, self.helper):
            self.executor.remove_node(node)
            node.destroy_node()
        self.nodes = []
        self.executor.shutdown()


class CalibratorWatch:
    """The calibrator's diagnostics and the plan's progress, as a test's helper node sees them."""

    def __init__(self, graph):
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import String
        from calib_ros.ros.wire import qos
        self.diagnostics, self.progress = [], []
        graph.helper.create_subscription(DiagnosticArray, 'diagnostics',
                                         self.diagnostics.append, qos.DIAGNOSTICS)
        graph.helper.create_subscription(String, 'joint_state_node/progress',
                                         self.progress.append, qos.LATCHED)

    def values(self) -> dict:
        """Return the newest diagnostics' key-value pairs (empty before any)."""
        if not self.diagnostics:
            return {}
        return {kv.key: kv.value for kv in self.diagnostics[-1].status[0].values}

    def stored(self) -> int:
        """Return the samples stored, as the newest diagnostics say."""
        return int(self.values().get('samples_stored', 0))

    def window(self) -> int:
        """Return the health test's window, as the newest diagnostics say."""
        return int(self.values().get('health/window', 0))

    def plan_done(self) -> bool:
        """Return whether joint_state_node has said its plan is done."""
        import json
        return bool(self.progress) and json.loads(self.progress[-1].data)['done']


class KnockedRun:
    """
    A live twin calibrated, then checked as calibrated and after a knock (model health).

    ``start(name, **parameters)`` starts an installed executable (the ``processes`` fixture,
    or the health bench's own). The calibrator pairs and stores ``poses`` x ``repeats`` dwells
    of the twin's plan and recalibrates with ``method``; then the arm visits fresh poses, and
    after ``checks`` checks of the model the tracker bridge's twin is knocked (``knock``, added
    to the joint readings it moves to: no other node is told) for ``checks`` more. Which
    checks came after the knock is read from the stored points: each is nearer the knocked
    twin's position or the unchanged one's, by far more than the noise.
    """

    def __init__(self, graph, start, data_dir, robot, method, seed, knock, poses=40,
                 repeats=2, checks=30, **calibrator_parameters):
        from calib_ros.sim.protocol import make_twin
        from calib_ros.kinematics.robot import load_robot
        self.graph, self.data_dir, self.checks_each = graph, data_dir, checks
        self.knock = np.asarray(knock, dtype=float)
        self.robot = load_robot(robot)
        self.twin = make_twin(self.robot, seed)
        self.watch = CalibratorWatch(graph)
        # At 30x the default half second of stamps that points may lag is 17 ms of wall
        # time: the lag in wall time, as on the machine.
        self.calibrator = start('calibrator', data_dir=data_dir, method=method, robot=robot,
                                seed=seed, max_stamp_future_s=0.0, max_point_lag_s=15.0,
                                **calibrator_parameters)
        start('tracker_bridge', wait_for_subscribers=1, robot=robot, seed=seed)
        start('joint_state_node', n_poses=poses, repeats=repeats, real_time_factor=30.0,
              rate_hz=10.0, wait_for_subscribers=2, start_delay_s=0.5, after_plan='hold',
              robot=robot, seed=seed)
        self.visits = poses * repeats

    def calibrate(self):
        """Wait for every dwell of the plan to be stored; recalibrate; return the answer."""
        from std_srvs.srv import Trigger
        graph, watch = self.graph, self.watch
        assert graph.spin_until(watch.plan_done, 180.0), 'the plan did not finish'
        assert graph.spin_until(lambda: watch.stored() >= self.visits, 60.0), watch.values()
        client = graph.helper.create_client(Trigger, 'calibrator/recalibrate')
        answer = graph.call(client, Trigger.Request(), timeout_s=300.0)
        assert answer is not None, 'calibrator/recalibrate did not answer'
        return answer

    def check_and_knock(self, model_id):
        """Dwell at fresh poses: ``checks`` checks, the knock, ``checks`` knocked checks."""
        from calib_ros.workflow.sample_store import SampleStore
        store = SampleStore(self.data_dir / 'samples.sqlite3', self.robot.joint_names,
                            self.robot.joint_types)
        try:
            def checked(count):
                return lambda: len(store.checks(model_id)[0]) >= count
            self.graph.set_parameters('joint_state_node', after_plan='fresh')
            assert self.graph.spin_until(checked(self.checks_each), 180.0), 'no checks'
            self.graph.set_parameters('tracker_bridge', twin_knock=self.knock.tolist())
            # A dwell under way at the knock may be stored as it was: a few more than asked.
            at_knock = len(store.checks(model_id)[0])
            assert self.graph.spin_until(checked(at_knock + self.checks_each + 2), 180.0)
            self.graph.set_parameters('joint_state_node', after_plan='hold')
            ids, joints, positions, errors, verdicts = store.checks(model_id)
        finally:
            store.close()
        unchanged = self.twin.expected_from_readings(joints)
        knocked = self.twin.expected_from_readings(joints + self.knock)
        after = np.linalg.norm(positions - knocked, axis=1) < \
            np.linalg.norm(positions - unchanged, axis=1)
        return KnockedChecks(ids, errors, verdicts, after)


class KnockedChecks:
    """The checks of a :class:`KnockedRun`: which came after the knock, and the verdicts."""

    def __init__(self, ids, errors, verdicts, after):
        self.ids, self.errors, self.verdicts, self.after = ids, errors, list(verdicts), after
        # The knock is set once: every check after the first knocked one is knocked too.
        self.first_knocked = int(np.argmax(after)) if after.any() else len(after)

    def before(self) -> list:
        """Return the verdicts of the checks before the knock."""
        return self.verdicts[:self.first_knocked]

    def since(self) -> list:
        """Return the verdicts of the checks since the knock."""
        return self.verdicts[self.first_knocked:]

    def dwells_to(self, verdicts) -> int:
        """Return how many knocked checks it took to the first of ``verdicts`` (0: never)."""
        for count, verdict in enumerate(self.since(), start=1):
            if verdict in verdicts:
                return count
        return 0


def stored_campaign(data_dir, robot='roof_bolter', seed=0, poses=120, method='elga-relm'):
    """
    Put a campaign of the twin in ``data_dir`` as the calibrator leaves it; return the twin.

    ``poses`` dwells of the twin's plan, one visit each, 12 s apart, in the sample store; and
    the ``method`` fitted on them as the active model (``model.json``), so that a calibrator
    started on ``data_dir`` compensates targets at once.
    """
    from calib_ros.kinematics.robot import load_robot
    from calib_ros.methods.registry import evaluate_model, make_method
    from calib_ros.sim.protocol import make_twin
    from calib_ros.workflow.model_io import model_document, save_model
    from calib_ros.workflow.pairing import Sample
    from calib_ros.workflow.sample_store import SampleStore
    kinematics = load_robot(robot)
    twin = make_twin(kinematics, seed)
    rng = np.random.default_rng(seed)
    joints = twin.read_sensors(twin.plan_poses(poses, rng))
    measured = twin.tracker(rng).measure_sequence(joints)
    store = SampleStore(Path(data_dir) / 'samples.sqlite3', kinematics.joint_names,
                        kinematics.joint_types)
    try:
        for index, (reading, point) in enumerate(zip(joints, measured)):
            start_ns = int((index + 1) * 12e9)
            store.append(Sample(start_ns, start_ns + int(2e9), reading, point, 200, 200,
                                'auto', 5e-5))
        dataset = store.dataset()
    finally:
        store.close()
    model = make_method(method, kinematics, seed=seed).fit(dataset.joints, dataset.positions)
    save_model(model_document(model, dataset, evaluate_model(model, dataset)),
               Path(data_dir) / 'model.json')
    return twin


class TargetStream:
    """
    Targets sent to ``calibrator/target`` at ``rate_hz``, and the commands they were answered by.

    The targets are the twin's mast end at random poses of its plan; each is stamped with the
    helper node's clock, which the compensated command carries back. ``sent`` and ``answered``
    map a target's stamp (ns) to when it went out and when its command came (monotonic s).
    """

    def __init__(self, graph, twin, rate_hz=20.0, frame_id='base_link', seed=0):
        from calib_ros.ros.wire import qos
        from geometry_msgs.msg import PointStamped
        from sensor_msgs.msg import JointState
        self.node, self.frame_id = graph.helper, frame_id
        self.points = twin.expected_from_readings(
            twin.plan_poses(200, np.random.default_rng(seed + 7)))
        self.sent, self.answered = {}, {}
        self.sending = True
        self._publisher = self.node.create_publisher(PointStamped, 'calibrator/target',
                                                     qos.SENSOR_OUTPUT)
        self.node.create_subscription(JointState, 'calibrator/compensated_command',
                                      self._on_command, qos.POSE_OUTPUT)
        self._message = PointStamped
        self.node.create_timer(1.0 / rate_hz, self._send)

    def _send(self):
        if not self.sending or self._publisher.get_subscription_count() == 0:
            return
        message = self._message()
        message.header.frame_id = self.frame_id
        message.header.stamp = self.node.get_clock().now().to_msg()
        point = self.points[len(self.sent) % len(self.points)]
        message.point.x, message.point.y, message.point.z = (float(v) for v in point)
        self.sent[_stamp_ns(message.header.stamp)] = time.monotonic()
        self._publisher.publish(message)

    def _on_command(self, message):
        self.answered.setdefault(_stamp_ns(message.header.stamp), time.monotonic())

    def unanswered(self) -> list:
        """
        Return the stamps of the targets not answered, from the first one answered on.

        The publisher sees the calibrator's subscription before that one has matched it
        back: what goes out before the first answer may reach no one.
        """
        if not self.answered:
            return sorted(self.sent)
        first = min(self.answered)
        return sorted(stamp for stamp in self.sent
                      if stamp >= first and stamp not in self.answered)

    def between(self, start, end) -> list:
        """Return the stamps of the targets sent between monotonic ``start`` and ``end``."""
        return [stamp for stamp, sent in self.sent.items() if start <= sent < end]

    def latencies_s(self, stamps) -> np.ndarray:
        """Return the answer latencies (s) of the targets ``stamps`` answered."""
        return np.array([self.answered[stamp] - self.sent[stamp] for stamp in stamps
                         if stamp in self.answered])

    def longest_gap_s(self, start, end) -> float:
        """Return the longest time (s) between two commands received in [start, end]."""
        times = np.sort([t for t in self.answered.values() if start <= t <= end])
        return float(np.max(np.diff(np.concatenate([[start], times, [end]]))))


def _stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class Dwells:
    """
    Dwells sent to the calibrator as a recorded campaign brings them, from the test's node.

    Each is 30 joint states and 30 tracker points with 1.5 s of stamps (20 Hz), all at one
    pose: without a ``twin``, the ``n``-th at every joint reading 0.01 n with its point 10 mm
    further along x than the last; with one, at the twin's planned poses, its points the
    twin's tracker's. ``sent`` counts them; :meth:`of_samples` says which dwell each stored
    sample was.
    """

    def __init__(self, graph, joint_names, twin=None, seed=0):
        from calib_ros.ros.wire import qos
        from geometry_msgs.msg import PointStamped
        from sensor_msgs.msg import JointState
        self.graph, self.joint_names, self.sent = graph, tuple(joint_names), 0
        rng = np.random.default_rng(seed)
        self.readings = np.outer(0.01 * np.arange(200), np.ones(len(self.joint_names))) \
            if twin is None else twin.read_sensors(twin.plan_poses(200, rng))
        tracker = None if twin is None else twin.tracker(rng)
        self._point = (lambda pose: [3.0 + 0.01 * pose, 0.0, 1.5]) if twin is None else \
            (lambda pose: tracker.measure(self.readings[pose]).tolist())
        self.joints = graph.helper.create_publisher(JointState, 'joint_states',
                                                    qos.SENSOR_OUTPUT)
        self.points = graph.helper.create_publisher(PointStamped, 'tracker/points',
                                                    qos.SENSOR_OUTPUT)

    def wait_for_calibrator(self, timeout_s=DISCOVERY_S):
        """Wait until the calibrator subscribes to both inputs (and a little more)."""
        assert self.graph.spin_until(lambda: self.joints.get_subscription_count() > 0 and
                                     self.points.get_subscription_count() > 0, timeout_s)
        self.graph.spin_until(lambda: False, 0.5)

    def send(self, count=1):
        """Send ``count`` more dwells."""
        from calib_ros.ros.wire.conversions import array_to_joint_state, array_to_point
        for _ in range(count):
            pose = self.sent
            for step in range(30):
                stamp = int((3 * pose + step * 0.05) * 1e9)
                self.points.publish(array_to_point(stamp, self._point(pose), 'base_link'))
                self.joints.publish(array_to_joint_state(stamp, self.readings[pose],
                                                         self.joint_names))
            self.graph.spin_until(lambda: False, 0.02)
            self.sent += 1

    def of_samples(self, joints) -> list:
        """Return the dwell each stored sample was, by its joint readings."""
        joints = np.asarray(joints, dtype=float)
        return [int(np.argmin(np.max(np.abs(self.readings - reading), axis=1)))
                for reading in joints]


def acknowledged(log_path) -> list:
    """Return the ids of the samples the calibrator's log says it stored, in order."""
    import re
    text = Path(log_path).read_text(encoding='utf-8')
    return [int(n) for n in re.findall(r'sample (\d+) stored', text)]
