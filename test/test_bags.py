# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The bags in bags/, the bag reader's robustness, live replay and the round trip of record."""

from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import time

from calib_ros.bags.rosbag2 import BagError, BagReader, deserialize
from calib_ros.ros.tools.headless_replay import replay_headless
from calib_ros.ros.tools.recording import Faults, record_twin
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / 'bags'
BIN = Path(sys.executable).parent


@pytest.fixture(scope='module')
def reports():
    return {name: replay_headless(BAGS / name) for name in ('default', 'short', 'faulty')}


def test_every_bag_is_documented():
    bags = sorted(p.name for p in BAGS.iterdir() if p.is_dir())
    assert bags == ['default', 'faulty', 'short']
    readme = (BAGS / 'README.md').read_text(encoding='utf-8')
    assert all(f'`{name}`' in readme for name in bags)


def test_default_bag_calibrates_to_the_papers_standard(reports):
    report = reports['default']
    assert report['samples_stored'] == 480 and report['n_poses'] == 80
    assert report['rejected'] == {} and report['pairing'] == {}
    assert min(report['reduction_pct']['rmse']) >= 78.0
    assert max(report['after']['maxe']) < 30.0
    # A 24-minute session replays in a few seconds.
    assert report['received'] == {'joint_states': 72001, 'tracker/points': 18240}


def test_short_bag_pairs_every_dwell(reports):
    report = reports['short']
    assert report['samples_stored'] == 60 and report['rejected'] == {}
    assert report['after']['rmse_total'] < 0.2 * report['before']['rmse_total']


def test_faulty_bag_counts_the_bad_parts_and_pairs_every_good_dwell(reports):
    report = reports['faulty']
    # 40 dwells; the one without tracker points is the only one lost.
    assert report['samples_stored'] == 39
    # Counted under the topics' names in the bag, as ros2 bag record wrote them.
    assert report['rejected'] == {'/joint_states:not_finite': 10,
                                  '/joint_states:unknown_joint': 5}
    # The 50 mm tracker spike at visit 7 is dropped from its dwell, which is kept.
    assert report['pairing'] == {'joint_stream_gap': 1, 'dwell_missed_too_few_points': 1,
                                 'tracker_outliers_dropped': 1}


def test_bare_mcap_and_reordered_metadata_read_the_same(tmp_path):
    source = BAGS / 'short'
    expected = sum(1 for _ in BagReader(source).messages())
    mcap = next(source.glob('*.mcap'))
    assert sum(1 for _ in BagReader(mcap).messages()) == expected
    copy = tmp_path / 'reordered'
    shutil.copytree(source, copy)
    metadata = yaml.safe_load((copy / 'metadata.yaml').read_text(encoding='utf-8'))
    info = metadata['rosbag2_bagfile_information']
    info['topics_with_message_count'].reverse()
    (copy / 'metadata.yaml').write_text(yaml.safe_dump(metadata), encoding='utf-8')
    assert sum(1 for _ in BagReader(copy).messages()) == expected


def test_sqlite3_bags_read(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from calib_ros.bags.rosbag2 import serialize, typestore
    from calib_ros.kinematics.roof_bolter import JOINT_NAMES
    from calib_ros.ros.wire.conversions import array_to_joint_state
    path = tmp_path / 'old_bag'
    with Writer(path, version=8, storage_plugin=StoragePlugin.SQLITE3) as writer:
        connection = writer.add_connection('joint_states', 'sensor_msgs/msg/JointState',
                                           typestore=typestore())
        for i in range(5):
            writer.write(connection, i * 10**8, serialize(array_to_joint_state(
                i * 10**8, [0.01 * i] * 6, JOINT_NAMES), 'sensor_msgs/msg/JointState'))
    db3 = next(path.glob('*.db3'))
    for bag in (path, db3):
        messages = list(BagReader(bag).messages())
        assert [m.log_time_ns for m in messages] == [i * 10**8 for i in range(5)]
        assert list(deserialize(messages[3]).position) == [0.03] * 6


def test_truncated_and_corrupt_bags_give_a_bag_error(tmp_path):
    mcap = next((BAGS / 'short').glob('*.mcap'))
    data = mcap.read_bytes()
    truncated = tmp_path / 'truncated.mcap'
    truncated.write_bytes(data[:len(data) // 2])
    with pytest.raises(BagError):
        list(BagReader(truncated).messages())
    corrupt = tmp_path / 'corrupt.mcap'
    corrupt.write_bytes(data[:4096] + bytes(range(256)) * 64 + data[4096 + 256 * 64:])
    with pytest.raises(BagError):
        list(BagReader(corrupt).messages())
    with pytest.raises(BagError, match='no such bag'):
        BagReader(tmp_path / 'absent')
    with pytest.raises(BagError, match='expected a .mcap or .db3 file'):
        BagReader(Path(__file__))


def _spawn(tmp_path, name, *arguments):
    log = open(tmp_path / f'{name}.log', 'w', encoding='utf-8')
    return subprocess.Popen([str(BIN / name), *arguments], stdout=log,
                            stderr=subprocess.STDOUT), log


def test_bag_replay_feeds_the_live_calibrator(tmp_path, reports):
    import json
    import rclpy
    from ros_harness import Graph
    from std_srvs.srv import Trigger
    calibrator, log = _spawn(tmp_path, 'calibrator', '--ros-args', '-p',
                             f'data_dir:={tmp_path / "data"}', '-p', 'plan_learning_curve:=false')
    rclpy.init()
    graph = Graph()
    try:
        client = graph.helper.create_client(Trigger, 'calibrator/recalibrate')
        assert client.wait_for_service(timeout_sec=20.0)
        player = subprocess.run(
            [str(BIN / 'bag_replay'), '--ros-args', '-p', f'bag:={BAGS / "short"}', '-p',
             'rate:=20.0', '-p', 'wait_for_subscribers:=1', '-p', 'delay:=0.5'],
            capture_output=True, text=True, timeout=120)
        assert player.returncode == 0, player.stdout + player.stderr
        assert 'done: 11281 messages published' in player.stdout + player.stderr
        graph.spin_until(lambda: False, 1.0)
        answer = graph.call(client, Trigger.Request(), timeout_s=60.0)
        assert answer.success, answer.message
        live = json.loads(answer.message)
        headless = reports['short']
        assert live['n_samples'] == headless['samples_stored'] == 60
        for axis in range(3):
            assert abs(live['after']['rmse'][axis] - headless['after']['rmse'][axis]) < 0.5
    finally:
        graph.close()
        rclpy.shutdown()
        calibrator.send_signal(signal.SIGINT)
        calibrator.wait(timeout=10)
        log.close()


def test_record_round_trip_replays_identical_messages(tmp_path):
    source = tmp_path / 'source'
    record_twin(source, seed=3, n_poses=2, repeats=1, faults=Faults())
    recorded = tmp_path / 'recorded'
    recorder = subprocess.Popen(
        [sys.executable, '-m', 'calib_ros', 'record', '--out', str(recorded), '--topics',
         'joint_states', 'tracker/points', '--duration', '12'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    # The player starts once the recorder has subscribed to both topics (a fixed delay lost
    # the first joint state on a loaded machine), and a second later: the recorder's side of
    # the match may still be under way when the player sees its subscription.
    player = subprocess.run(
        [str(BIN / 'bag_replay'), '--ros-args', '-p', f'bag:={source}', '-p', 'rate:=2.0',
         '-p', 'wait_for_subscribers:=1', '-p', 'delay:=1.0'], capture_output=True, text=True,
        timeout=60)
    assert player.returncode == 0, player.stdout + player.stderr
    out, _ = recorder.communicate(timeout=60)
    assert recorder.returncode == 0, out

    def by_topic(bag):
        topics = {}
        for message in BagReader(bag).messages():
            topics.setdefault(message.topic.name, []).append(message.data)
        return topics
    original, again = by_topic(source), by_topic(recorded)
    # Under the names ros2 bag record writes: fully qualified.
    assert set(again) == {'/joint_states', '/tracker/points'}
    for topic, messages in original.items():
        assert again[topic] == messages, topic


@pytest.mark.parametrize('profiles, reliability, durability', [
    ('- {reliability: best_effort, durability: transient_local, history: keep_last, depth: 5}',
     'BEST_EFFORT', 'TRANSIENT_LOCAL'),
    ('- {reliability: 2, durability: 1, history: 1, depth: 5}', 'BEST_EFFORT',
     'TRANSIENT_LOCAL'),
    ('', 'RELIABLE', 'VOLATILE'),
])
def test_offered_qos_of_jazzy_and_older_bags(profiles, reliability, durability):
    from calib_ros.ros.nodes.bag_replay import offered_qos
    profile = offered_qos(profiles)
    assert profile.reliability.name == reliability and profile.durability.name == durability
    assert profile.depth == (5 if profiles else 100)


def test_bag_replay_filters_remaps_offsets_and_publishes_clock(tmp_path):
    import rclpy
    from geometry_msgs.msg import PointStamped
    from rosgraph_msgs.msg import Clock
    from ros_harness import Graph
    from sensor_msgs.msg import JointState
    from rclpy.qos import HistoryPolicy, QoSProfile
    rclpy.init()
    graph = Graph()
    try:
        received = {'points': [], 'clock': [], 'joints': []}
        # Reliable and keep-all: a slow machine delays what the player sends, never drops it.
        every = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1)
        graph.helper.create_subscription(PointStamped, 'pts', received['points'].append, every)
        graph.helper.create_subscription(Clock, '/clock', received['clock'].append, every)
        graph.helper.create_subscription(JointState, 'joint_states', received['joints'].append,
                                         every)
        player = subprocess.Popen(
            [str(BIN / 'bag_replay'), '--ros-args', '-p', f'bag:={BAGS / "short"}', '-p',
             'rate:=20.0', '-p', 'topics:=[tracker/points]', '-r', 'tracker/points:=pts',
             '-p', 'clock:=true', '-p', 'start_offset:=90.0', '-p', 'wait_for_subscribers:=1'],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True)
        assert graph.spin_until(lambda: player.poll() is not None, 300.0)
        output = player.stdout.read()
        assert player.returncode == 0, output
        published = int(re.search(r'done: (\d+) messages published', output).group(1))
        # 90 s into the 180 s bag: about half of the 2280 points, and no joint state at all.
        assert 1000 < published < 1300
        points = received['points']
        assert graph.spin_until(lambda: len(points) >= published, 60.0), (len(points),
                                                                          published)
        assert len(points) == published and received['joints'] == []
        first = points[0].header.stamp.sec + points[0].header.stamp.nanosec * 1e-9
        assert first >= 1_767_225_600 + 90.0
        # One /clock per message, the recorded stamps.
        assert graph.spin_until(lambda: len(received['clock']) >= published, 60.0)
        assert [c.clock for c in received['clock']] == [p.header.stamp for p in points]
    finally:
        graph.close()
        rclpy.shutdown()


#: A reliable subscriber of ``acked_points`` that says when its first message came.
_SUBSCRIBER = """
import rclpy
from geometry_msgs.msg import PointStamped
rclpy.init()
node = rclpy.create_node('stopped_subscriber')
node.create_subscription(PointStamped, 'acked_points',
                         lambda message: print('received', flush=True), 100)
rclpy.spin_once(node)
while True:
    rclpy.spin_once(node)
"""


@pytest.mark.parametrize('acked_s', [0.0, 3.0])
def test_bag_replay_waits_for_its_subscribers_acknowledgements_then_says_who_did_not(acked_s):
    # A subscriber that stops acknowledging (stopped by SIGSTOP after its first message, as
    # a frozen process would be) holds the player's exit by wait_for_all_acked at most, and
    # the player says which topic it left unacknowledged; 0 exits at once, saying nothing.
    subscriber = subprocess.Popen([sys.executable, '-c', _SUBSCRIBER], stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True)
    # The bag's 2280 points over 3.6 s: most of them come after the subscriber stopped.
    player = subprocess.Popen(
        [str(BIN / 'bag_replay'), '--ros-args', '-p', f'bag:={BAGS / "short"}', '-p',
         'rate:=50.0', '-p', 'topics:=[tracker/points]', '-r', 'tracker/points:=acked_points',
         '-p', 'wait_for_subscribers:=1', '-p', f'wait_for_all_acked:={acked_s}'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert subscriber.stdout.readline().strip() == 'received'
        subscriber.send_signal(signal.SIGSTOP)
        started = time.monotonic()
        output, _ = player.communicate(timeout=120)
        waited = time.monotonic() - started
    finally:
        for process in (player, subscriber):
            process.kill()
            process.wait()
    assert player.returncode == 0, output
    assert re.search(r'done: 2280 messages published', output), output
    said = "['/acked_points']: not every subscriber acknowledged every message within"
    assert (said in output) == bool(acked_s), output
    assert waited >= acked_s, (waited, output)


def test_bags_carry_the_jazzy_type_hashes(graph):
    from calib_ros.bags.rosbag2 import message_class
    for name in ('default', 'short', 'faulty'):
        metadata = yaml.safe_load((BAGS / name / 'metadata.yaml').read_text(encoding='utf-8'))
        for entry in metadata['rosbag2_bagfile_information']['topics_with_message_count']:
            topic = entry['topic_metadata']
            probe = f'hash_{name}_{topic["name"].replace("/", "_")}'
            graph.helper.create_publisher(message_class(topic['type']), probe, 1)
            info = graph.helper.get_publishers_info_by_topic(probe)
            installed = {str(i.topic_type_hash) for i in info
                         if i.topic_type == topic['type']}
            assert installed == {topic['type_description_hash']}, (name, topic['name'])
