# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The tracker bridge: publishes measured mast-end points on ``tracker/points``, base frame, m.

Every point goes through the tracker-to-base transform of Eq. 12 (parameters
``tracker_to_base_translation`` and ``tracker_to_base_rotation``, a quaternion x, y, z, w;
``python -m calib_ros register`` writes them). Sources (parameter ``source``):

* ``twin`` (default): a laser tracker on the digital twin of ``robot`` (the roof bolter's, or a
  serial arm's), measuring its true end point for the joint states it hears on
  ``joint_states`` (backlash and tracker noise included), at most ``rate_hz`` points per
  second of machine time; ``twin_knock`` changes the twin's true arm while it runs (a joint
  sensor re-mounted, a link bent), which no other node is told of;
* ``tcp``: a tracker application's line stream (``x,y,z`` or ``t,x,y,z``, ``units`` m or mm),
  reconnecting after a drop;
* ``csv``: a file with the columns ``stamp,x,y,z`` (tracker frame), at its recorded spacing.
"""

from collections import Counter
from pathlib import Path
import socket
import threading
import time

from calib_ros.kinematics.registration import RigidTransform
from calib_ros.ros.framework.executable import run_node
from calib_ros.ros.framework.lifecycle import ManagedNode
from calib_ros.ros.wire import qos
from calib_ros.ros.wire.batching import MAX_BATCH, read_views, take_queued
from calib_ros.ros.wire.cdr import JointStateReader
from calib_ros.ros.wire.conversions import array_to_point, joint_states_to_arrays
from calib_ros.sim.protocol import make_twin
from calib_ros.workflow.dataset import read_point_columns
from calib_ros.workflow.playback import RowPlayer
from geometry_msgs.msg import PointStamped
import numpy as np
from sensor_msgs.msg import JointState

NS = 1_000_000_000
UNITS = {'m': 1.0, 'mm': 1e-3}


def parse_tracker_line(line: str, line_format: str, scale: float):
    """Return (stamp_s or None, xyz in m) of one tracker line; ValueError if malformed."""
    fields = [field for field in line.replace(',', ' ').split() if field]
    expected = len(line_format)
    if len(fields) != expected:
        raise ValueError(f'expected {expected} fields ({",".join(line_format)}), '
                         f'got {len(fields)} in {line!r}')
    values = [float(field) for field in fields]
    if not all(np.isfinite(values)):
        raise ValueError(f'values not finite in {line!r}')
    stamp = values[0] if line_format == 'txyz' else None
    return stamp, np.array(values[-3:]) * scale


class TrackerBridge(ManagedNode):
    """
    Publishes ``geometry_msgs/PointStamped`` from the twin, a TCP stream or a CSV file.

    A managed node (:mod:`calib_ros.ros.framework.lifecycle`): configure reads the
    parameters and the source's file (or builds the twin); activate listens to the joint
    states, connects to the tracker or plays the file on from where it stopped.
    """

    def __init__(self, **kwargs):
        super().__init__('tracker_bridge', **kwargs)

    def configure(self):
        params = self.params
        declare = params.declare
        self._source = declare('source', 'twin', 'Where the points come from.',
                               choices=['twin', 'tcp', 'csv'], read_only=True)
        self._robot = params.declare_robot()
        self._frame_id = declare('frame_id', 'base_link', 'Frame of the published points.',
                                 read_only=True)
        translation = declare('tracker_to_base_translation', [0.0, 0.0, 0.0],
                              'Eq. 12: position of the tracker frame in the base frame, m.',
                              read_only=True)
        rotation = declare('tracker_to_base_rotation', [0.0, 0.0, 0.0, 1.0],
                           'Eq. 12: orientation of the tracker frame, quaternion x y z w.',
                           read_only=True)
        self._tracker_to_base = RigidTransform.from_quaternion(translation, rotation)
        declare('seed', 0, 'Seed of the twin (must match the joint-state node).', low=0,
                read_only=True)
        declare('twin_config', '', 'Twin YAML file (empty: the default twin of the robot).',
                read_only=True)
        declare('twin_knock', [0.0] * self._robot.n_joints, 'Twin: added to each joint '
                'reading (rad or m, in joint order) before the twin moves to it: a sensor '
                're-mounted or a link knocked since the calibration; settable at run time.',
                check=self._knock_refusal)
        self._rate_hz = declare('rate_hz', 20.0, 'Twin: points per second of machine time.',
                                low=0.1, high=100000.0, read_only=True)
        declare('wait_for_subscribers', 0, 'Twin: listen to joint_states only once '
                'tracker/points has this many subscribers (so they miss no point).', low=0,
                read_only=True)
        declare('tcp_host', '127.0.0.1', 'Tracker application host (source tcp).',
                read_only=True)
        declare('tcp_port', 5000, 'Tracker application port (source tcp).', low=1,
                high=65535, read_only=True)
        declare('line_format', 'xyz', 'Fields of a tracker line.', choices=['xyz', 'txyz'],
                read_only=True)
        declare('units', 'm', 'Length unit of tracker lines and files.', choices=list(UNITS),
                read_only=True)
        declare('reconnect_s', 1.0, 'Seconds between reconnection attempts.', low=0.01,
                read_only=True)
        declare('csv_path', '', 'CSV file stamp,x,y,z in the tracker frame (source csv).',
                read_only=True)
        declare('real_time_factor', 1.0, 'csv: how much faster than recorded to publish.',
                low=0.01, high=1000.0, read_only=True)
        self.counts = Counter()
        self._publisher = self.create_publisher(PointStamped, 'tracker/points',
                                                qos.SENSOR_OUTPUT)
        {'twin': self._configure_twin, 'tcp': self._configure_tcp,
         'csv': self._configure_csv}[self._source]()

    def activate(self):
        {'twin': self._start_twin, 'tcp': self._start_tcp,
         'csv': self._start_csv}[self._source]()

    def deactivate(self):
        """Stop the TCP thread, if any: the connection closes, and opens again at activate."""
        thread = getattr(self, '_thread', None)
        if thread is not None:
            self._stop.set()
            thread.join(timeout=2.0)
            self._thread = None

    def _knock_refusal(self, offsets):
        """Return why ``offsets`` cannot be the twin's knock, or None."""
        values = np.asarray(offsets, dtype=float)
        if values.shape != (self._robot.n_joints,) or not np.all(np.isfinite(values)):
            return (f'twin_knock: expected {self._robot.n_joints} finite offsets (joints '
                    f'{", ".join(self._robot.joint_names)}), got {list(offsets)}')
        return None

    def _get(self, name):
        return self.get_parameter(name).value

    def publish_tracker_point(self, stamp_ns: int, point_tracker) -> None:
        """Publish a point measured in the tracker frame, transformed to the base frame."""
        point = self._tracker_to_base.apply(point_tracker)
        self._publisher.publish(array_to_point(stamp_ns, point, self._frame_id))
        self.counts['published'] += 1

    # -- twin ------------------------------------------------------------------------------------
    def _configure_twin(self):
        twin = make_twin(self._robot, self._get('seed'), self._get('twin_config'))
        self._tracker = twin.tracker()
        self._base_to_tracker = self._tracker_to_base.inverse()
        self._last_point_ns = None

    def _start_twin(self):
        self.get_logger().info(f'twin source: measuring the twin at up to {self._rate_hz:g} Hz')
        if self._get('wait_for_subscribers') > 0:
            self._wait_timer = self.create_timer(0.02, self._subscribe_when_heard)
        else:
            self._subscribe_joint_states()

    def _subscribe_when_heard(self):
        wanted = self._get('wait_for_subscribers')
        if self._publisher.get_subscription_count() >= wanted:
            self._wait_timer.cancel()
            self.get_logger().info(f'{wanted} subscribers matched: measuring')
            self._subscribe_joint_states()

    def _subscribe_joint_states(self):
        self._joint_reader = JointStateReader()
        self._joint_sub = self.create_subscription(
            JointState, 'joint_states', self._on_joint_states, qos.SENSOR_INPUT, raw=True)

    def _on_joint_states(self, data):
        """Measure the twin for what has queued: every reading moves it, some give a point."""
        messages, undecodable = read_views([data, *take_queued(self._joint_sub, MAX_BATCH)],
                                           self._joint_reader.read, JointState)
        self.counts['rejected:undecodable'] += undecodable
        _, stamps, readings, rejected = joint_states_to_arrays(messages, self._robot.joint_names)
        for _, err in rejected:
            self.counts[f'rejected:{err.reason}'] += 1
            self.get_logger().warning(f'dropped a joint state: {err}', throttle_duration_sec=5.0)
        if not len(stamps):
            return
        # The tracker follows the arm even between points, for the backlash it has seen.
        measured = self._tracker.measure_sequence(
            readings + np.asarray(self._get('twin_knock'), dtype=float))
        for stamp_ns, point in zip(stamps, measured):
            if self._last_point_ns is not None and \
                    stamp_ns - self._last_point_ns < NS / self._rate_hz - 1:
                continue
            self._last_point_ns = int(stamp_ns)
            self.publish_tracker_point(int(stamp_ns), self._base_to_tracker.apply(point))

    # -- tcp -------------------------------------------------------------------------------------
    def _configure_tcp(self):
        self._scale = UNITS[self._get('units')]

    def _start_tcp(self):
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._tcp_loop, name='tracker_tcp', daemon=True)
        self._thread.start()

    def _tcp_loop(self):
        address = (self._get('tcp_host'), self._get('tcp_port'))
        line_format, retry = self._get('line_format'), self._get('reconnect_s')
        while not self._stop.is_set():
            try:
                with socket.create_connection(address, timeout=retry) as connection:
                    self.counts['tcp_connects'] += 1
                    self.get_logger().info(f'connected to the tracker at {address[0]}:'
                                           f'{address[1]}')
                    connection.settimeout(0.5)
                    self._read_lines(connection, line_format)
            except OSError as err:
                self.get_logger().warning(f'tracker {address[0]}:{address[1]}: {err}; '
                                          f'retrying every {retry:g} s',
                                          throttle_duration_sec=10.0)
            if not self._stop.is_set():
                self.counts['tcp_disconnects'] += 1
                self._stop.wait(retry)

    def _read_lines(self, connection, line_format):
        buffer = b''
        while not self._stop.is_set():
            try:
                chunk = connection.recv(65536)
            except socket.timeout:
                continue
            if not chunk:
                return
            buffer += chunk
            *lines, buffer = buffer.split(b'\n')
            for raw in lines:
                line = raw.decode('utf-8', errors='replace').strip()
                if not line or line.startswith('#'):
                    continue
                try:
                    stamp_s, point = parse_tracker_line(line, line_format, self._scale)
                except ValueError as err:
                    self.counts['bad_line'] += 1
                    self.get_logger().warning(f'bad tracker line: {err}',
                                              throttle_duration_sec=5.0)
                    continue
                stamp_ns = self.get_clock().now().nanoseconds if stamp_s is None else \
                    int(round(stamp_s * NS))
                self.publish_tracker_point(stamp_ns, point)

    # -- csv -------------------------------------------------------------------------------------
    def _configure_csv(self):
        path = Path(self._get('csv_path')).expanduser().resolve()
        stamps, points = read_point_columns(path, scale=UNITS[self._get('units')])
        self._player = RowPlayer(stamps, points, self._get('real_time_factor'))
        self._start_ns = self.get_clock().now().nanoseconds
        self.get_logger().info(f'csv source: {len(stamps)} points from {path}')

    def _start_csv(self):
        self._player.resume(time.monotonic())
        self.create_timer(0.005, self._tick_csv)

    def _tick_csv(self):
        for offset_s, point in self._player.due(time.monotonic()):
            self.publish_tracker_point(self._start_ns + int(round(offset_s * NS)), point)


def main(args=None):
    """Run the tracker bridge (``ros2 run calib_ros tracker_bridge``)."""
    run_node(TrackerBridge, args)


if __name__ == '__main__':
    main()
