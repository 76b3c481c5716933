# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
bag_replay: publishes every message of a bag on its topic, with its recorded timing.

``ros2 run calib_ros bag_replay --ros-args -p bag:=bags/short``. Any bag of installed message
types: rosbag2 directories (MCAP or sqlite3, Jazzy and older), bare ``.mcap`` and ``.db3``
files. Messages go out as recorded bytes, with the QoS the bag says they were offered with.
Parameters: ``rate`` (timing scale), ``loop``, ``wait_for_subscribers`` (start once every topic
has that many), ``delay`` (seconds to wait then, as ``ros2 bag play --delay``), ``topics``
(only these), ``start_offset`` (seconds into the bag), ``clock`` (publish ``/clock`` for
``use_sim_time``), ``wait_for_all_acked`` (seconds to wait at the end for the reliable
topics' subscribers to acknowledge every message, as ``ros2 bag play --wait-for-all-acked``).
Topics go out under their recorded names, as ``ros2 bag play`` does: a
fully qualified name (``/bolter1/joint_states``, what ``ros2 bag record`` writes) as it is, a
relative one in the node's namespace. They are remapped the ROS way:
``--ros-args -r /tracker/points:=/points``.
The node exits when the bag is done (unless ``loop``).
"""

import threading
import time

from builtin_interfaces.msg import Time
from calib_ros.bags.rosbag2 import BagReader, message_class, qualified
from calib_ros.errors import ConfigError
from calib_ros.ros.framework.executable import run_node
from calib_ros.ros.framework.params import ParameterDeclarations
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
import yaml

NS = 1_000_000_000


def offered_qos(profiles_yaml: str) -> QoSProfile:
    """Return the QoS a bag recorded for a topic (its first offered profile), else reliable."""
    try:
        profiles = yaml.safe_load(profiles_yaml) if profiles_yaml else None
    except yaml.YAMLError:
        profiles = None
    if not profiles or not isinstance(profiles, list) or not isinstance(profiles[0], dict):
        return QoSProfile(depth=100)
    first = profiles[0]
    # Jazzy writes the policies as names, older rosbag2 as the enum numbers.
    reliability = {1: ReliabilityPolicy.RELIABLE, 'reliable': ReliabilityPolicy.RELIABLE,
                   2: ReliabilityPolicy.BEST_EFFORT,
                   'best_effort': ReliabilityPolicy.BEST_EFFORT}.get(
        first.get('reliability'), ReliabilityPolicy.RELIABLE)
    durability = {1: DurabilityPolicy.TRANSIENT_LOCAL,
                  'transient_local': DurabilityPolicy.TRANSIENT_LOCAL,
                  2: DurabilityPolicy.VOLATILE, 'volatile': DurabilityPolicy.VOLATILE}.get(
        first.get('durability'), DurabilityPolicy.VOLATILE)
    history = {2: HistoryPolicy.KEEP_ALL, 'keep_all': HistoryPolicy.KEEP_ALL}.get(
        first.get('history'), HistoryPolicy.KEEP_LAST)
    depth = first.get('depth') or 100
    return QoSProfile(history=history, depth=max(int(depth), 1), reliability=reliability,
                      durability=durability)


class BagReplay(Node):
    """Publishes a bag's messages with their recorded spacing scaled by ``rate``."""

    def __init__(self, **kwargs):
        super().__init__('bag_replay', **kwargs)
        params = ParameterDeclarations(self)
        declare = params.declare
        bag = declare('bag', '', 'The bag: a rosbag2 directory, a .mcap or a .db3 file.',
                      read_only=True, check=lambda v: None if v else 'bag: a path is required')
        self._rate = declare('rate', 1.0, 'Playback speed (2: twice as fast).', low=0.001,
                             high=1000.0, read_only=True)
        self._loop = declare('loop', False, 'Start over at the end.', read_only=True)
        self._delay = declare('delay', 0.0, 'Seconds to wait after creating the publishers '
                              '(after wait_for_subscribers).', low=0.0, read_only=True)
        self._wait_for = declare('wait_for_subscribers', 0, 'Start once every topic has this '
                                 'many subscribers.', low=0, read_only=True)
        wanted = declare('topics', [''], 'Topics to play (empty: all).', read_only=True)
        self._offset_ns = int(declare('start_offset', 0.0, 'Seconds into the bag to start.',
                                      low=0.0, read_only=True) * NS)
        self._publish_clock = declare('clock', False, 'Publish /clock from the recorded '
                                      'times.', read_only=True)
        self._acked_s = declare('wait_for_all_acked', 10.0, 'At the end, seconds to wait for '
                                'every subscriber to acknowledge what went out on reliable '
                                'topics before exiting (0: exit at once, as ros2 bag play '
                                'without --wait-for-all-acked).', low=0.0, high=3600.0,
                                read_only=True)
        self.add_on_set_parameters_callback(params.validate)

        self._reader = BagReader(bag)
        recorded = {qualified(name): name for name in self._reader.topics}
        unknown = [t for t in wanted if t and qualified(t) not in recorded]
        if unknown:
            raise ConfigError(f'topics: {unknown} are not in {self._reader.path}; it has '
                              f'{sorted(self._reader.topics)}')
        names = [recorded[qualified(t)] for t in wanted if t] or list(self._reader.topics)
        self._topic_publishers = {}
        for name in names:
            topic = self._reader.topics[name]
            try:
                cls = message_class(topic.msgtype)
            except (ImportError, AttributeError, ValueError):
                self.get_logger().warning(f'{name}: type {topic.msgtype!r} is not installed; '
                                          'skipped')
                continue
            # The recorded name; ROS remapping (--ros-args -r from:=to) applies to it.
            self._topic_publishers[name] = self.create_publisher(
                cls, name, offered_qos(topic.offered_qos_profiles))
        self._clock_publisher = self.create_publisher(Clock, '/clock', 10) \
            if self._publish_clock else None
        self.published = 0
        self.failure = None
        self.get_logger().info(f'{self._reader.path}: playing {sorted(self._topic_publishers)} at '
                               f'{self._rate:g}x after {self._delay:g} s')
        self._thread = threading.Thread(target=self._play, name='bag_replay', daemon=True)
        self._thread.start()

    def _play(self):
        try:
            self._play_bag()
        except Exception as err:  # noqa: B902 - whatever stops playback must be reported
            self.failure = err
            self.get_logger().fatal(f'playback failed: {err!r}')
        # Like ros2 bag play, the player exits at the end of the bag.
        self.context.try_shutdown()

    def _play_bag(self):
        while self.context.ok() and any(publisher.get_subscription_count() < self._wait_for
                                        for publisher in self._topic_publishers.values()):
            time.sleep(0.02)
        time.sleep(self._delay)
        while self.context.ok():
            first_ns, wall_start = None, time.monotonic()
            for message in self._reader.messages(set(self._topic_publishers)):
                if first_ns is None:
                    first_ns = message.log_time_ns + self._offset_ns
                if message.log_time_ns < first_ns:
                    continue
                due = wall_start + (message.log_time_ns - first_ns) / NS / self._rate
                pause = due - time.monotonic()
                if pause > 0:
                    time.sleep(pause)
                if not self.context.ok():
                    return
                if self._clock_publisher is not None:
                    stamp = Time(sec=message.log_time_ns // NS, nanosec=message.log_time_ns % NS)
                    self._clock_publisher.publish(Clock(clock=stamp))
                self._topic_publishers[message.topic.name].publish(message.data)
                self.published += 1
            if not self._loop:
                break
        self._wait_for_acknowledgements()
        self.get_logger().info(f'done: {self.published} messages published')

    def _wait_for_acknowledgements(self):
        """Wait up to ``wait_for_all_acked`` s for the reliable topics' subscribers."""
        # A node that exits as soon as it has sent its last messages takes the ones still
        # unacknowledged with it (on a busy machine a reliable subscriber got 1139 of 1140).
        if not self._acked_s:
            return
        deadline = time.monotonic() + self._acked_s
        unacknowledged = []
        for publisher in [*self._topic_publishers.values(), self._clock_publisher]:
            if publisher is None or not self.context.ok():
                continue
            left = max(deadline - time.monotonic(), 0.0)
            if not publisher.wait_for_all_acked(Duration(seconds=left)):
                unacknowledged.append(publisher.topic_name)   # as remapped
        if unacknowledged:
            self.get_logger().warning(f'{sorted(unacknowledged)}: not every subscriber '
                                      f'acknowledged every message within {self._acked_s:g} s')


def main(args=None):
    """Run the bag player (``ros2 run calib_ros bag_replay --ros-args -p bag:=...``)."""
    run_node(BagReplay, args)


if __name__ == '__main__':
    main()
