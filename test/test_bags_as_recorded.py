# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Bags as ``ros2 bag record`` writes them, made with rosbags' own Writer (not calib_ros's).

The messages of ``bags/short`` are decoded and encoded again by rosbags' typestore and written
under the names a machine's recording has: fully qualified (``/joint_states``), under a
namespace (``/bolter1/...``) beside other topics, or relative (what older tools wrote). Each
replays headless into every dwell with the same metrics.
"""

from pathlib import Path

from calib_ros.bags.rosbag2 import BagError
from calib_ros.ros.tools.headless_replay import replay_headless
import pytest
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

ROOT = Path(__file__).resolve().parents[1]
SHORT = ROOT / 'bags' / 'short'
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def rewrite(source, out, prefix, extra_topic=False):
    """Copy ``source`` to ``out`` with rosbags, its two topics renamed ``<prefix>joint_states``."""
    names = {'joint_states': f'{prefix}joint_states', 'tracker/points': f'{prefix}tracker/points'}
    with Reader(source) as reader, Writer(out, version=9,
                                          storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {}
        for connection in reader.connections:
            topic = names[connection.topic.lstrip('/')]
            connections[connection.id] = writer.add_connection(topic, connection.msgtype,
                                                               typestore=TYPESTORE)
        if extra_topic:
            # What else a machine's recording holds: the log, here one message per second.
            rosout = writer.add_connection('/rosout', 'rcl_interfaces/msg/Log',
                                           typestore=TYPESTORE)
        last_second = None
        for connection, stamp, data in reader.messages():
            message = TYPESTORE.deserialize_cdr(data, connection.msgtype)
            writer.write(connections[connection.id], stamp,
                         TYPESTORE.serialize_cdr(message, connection.msgtype))
            if extra_topic and stamp // 10**9 != last_second:
                last_second = stamp // 10**9
                log = TYPESTORE.types['rcl_interfaces/msg/Log'](
                    stamp=message.header.stamp, level=20, name='controller', msg='ok',
                    file='', function='', line=0)
                writer.write(rosout, stamp,
                             TYPESTORE.serialize_cdr(log, 'rcl_interfaces/msg/Log'))
    return out


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    folder = tmp_path_factory.mktemp('recorded')
    return {'qualified': rewrite(SHORT, folder / 'qualified', '/'),
            'relative': rewrite(SHORT, folder / 'relative', ''),
            'namespaced': rewrite(SHORT, folder / 'namespaced', '/bolter1/', extra_topic=True)}


def _outcome(report):
    return (report['samples_stored'], report['received'], report['rejected'],
            report['pairing'], report['after'])


def test_recorded_names_replay_into_every_dwell_with_the_same_metrics(bags):
    reference = replay_headless(SHORT)
    assert reference['samples_stored'] == 60
    assert _outcome(replay_headless(bags['qualified'])) == _outcome(reference)
    # A relative name means the root namespace, on the command line and in a bag alike.
    assert _outcome(replay_headless(bags['relative'])) == _outcome(reference)
    assert _outcome(replay_headless(bags['relative'], joint_topic='joint_states',
                                    point_topic='tracker/points')) == _outcome(reference)
    namespaced = replay_headless(bags['namespaced'], joint_topic='/bolter1/joint_states',
                                 point_topic='bolter1/tracker/points')
    assert _outcome(namespaced) == _outcome(reference)


def test_a_bag_without_the_topics_names_what_it_has(bags):
    has = r"\['/bolter1/joint_states', '/bolter1/tracker/points', '/rosout'\]"
    with pytest.raises(BagError, match=r'no topic /joint_states or /tracker/points in the '
                                       r'bag; it has ' + has):
        replay_headless(bags['namespaced'])
    # Fully qualified names match exactly: another namespace is another topic.
    with pytest.raises(BagError, match='no topic /bolter2/joint_states'):
        replay_headless(bags['namespaced'], joint_topic='/bolter2/joint_states',
                        point_topic='/bolter1/tracker/points')


def test_the_cli_replays_a_namespaced_bag(bags, capsys):
    from calib_ros.cli import main
    assert main(['replay', '--headless', str(bags['namespaced']), '--joint-topic',
                 '/bolter1/joint_states', '--point-topic', '/bolter1/tracker/points']) == 0
    assert ': 60 samples;' in capsys.readouterr().out
    assert main(['replay', '--headless', str(bags['namespaced'])]) == 2
    assert 'name them with --joint-topic and --point-topic' in capsys.readouterr().err
