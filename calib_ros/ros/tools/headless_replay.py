# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Headless replay: a recorded session through the calibrator's pairing, storage and calibration.

No DDS: the bag's joint states and tracker points (topics ``/joint_states`` and
``/tracker/points`` by default, as ``ros2 bag record`` names them) are decoded, checked by the
same conversions as the nodes, fed to a :class:`~calib_ros.workflow.session.CalibrationSession` in
stamp order, and the stored samples are recalibrated. The report is the ``evaluate --json``
schema of the held-out poses plus the pairing statistics.

Topic names match as ROS resolves them in the root namespace: a relative name (``joint_states``,
on either side) means ``/joint_states``, and fully qualified names (``/bolter1/joint_states``)
match exactly.
"""

from pathlib import Path
import tempfile
import time

from calib_ros.bags.rosbag2 import BagError, BagReader, deserialize, qualified
from calib_ros.errors import CalibRosError
from calib_ros.ros.wire.cdr import CdrError, JointStateReader, read_point_stamped
from calib_ros.ros.wire.conversions import joint_states_to_arrays, points_to_arrays
from calib_ros.workflow.pairing import PairingConfig
from calib_ros.workflow.session import CalibrationSession

JOINT_TOPIC, POINT_TOPIC = '/joint_states', '/tracker/points'
#: Recorded messages checked and fed at once: a fraction of a second of a session.
BATCH = 200


def _decode(raw, kind, joint_reader):
    """Return the message of a recorded one: read from its CDR bytes, else by rosbags."""
    try:
        if kind == 'joints':
            return joint_reader.read(raw.data)
        return read_point_stamped(raw.data)
    except CdrError:
        return deserialize(raw)


def feed_messages(session: CalibrationSession, raws, kinds, frame_id='base_link',
                  joint_reader=None) -> None:
    """
    Decode, check and feed recorded messages of ``kinds`` ('joints' or 'points') at once.

    The checks run on the whole batch, as the calibrator's do. An unusable message is
    counted rejected under its topic; one whose bytes do not decode is counted
    (``undecodable``) and skipped, so one corrupt message does not cost the rest of a session.
    """
    robot = session.kinematics
    # A recorded session lies in the past of the wall clock: later stamps are corrupt.
    now_ns = time.time_ns()
    joint_reader = joint_reader or JointStateReader()
    decoded = {'joints': [], 'points': []}
    for raw, kind in zip(raws, kinds):
        try:
            decoded[kind].append((raw, _decode(raw, kind, joint_reader)))
        except BagError:
            session.reject(raw.topic.name, 'undecodable')
    joints, points = decoded['joints'], decoded['points']
    _, joint_stamps, readings, rejected = joint_states_to_arrays(
        [message for _, message in joints], robot.joint_names, robot.joint_limits,
        robot.joint_types, now_ns)
    for index, err in rejected:
        session.reject(joints[index][0].topic.name, err.reason)
    _, point_stamps, positions, rejected = points_to_arrays(
        [message for _, message in points], frame_id, now_ns)
    for index, err in rejected:
        session.reject(points[index][0].topic.name, err.reason)
    session.feed(joint_stamps, readings, point_stamps, positions)


def feed_message(session: CalibrationSession, raw, kind, frame_id='base_link') -> None:
    """Decode, check and feed one recorded message of ``kind``: :func:`feed_messages`."""
    feed_messages(session, [raw], [kind], frame_id)


def feed_bag(session: CalibrationSession, bag, frame_id='base_link', joint_topic=JOINT_TOPIC,
             point_topic=POINT_TOPIC) -> int:
    """
    Feed every joint state and tracker point of ``bag`` to ``session``; return the count.

    Messages go in batches of :data:`BATCH` in the bag's order. Raises BagError, naming the
    bag's topics, if it holds neither topic.
    """
    reader = BagReader(bag)
    wanted = {qualified(joint_topic): 'joints', qualified(point_topic): 'points'}
    kinds = {name: wanted[qualified(name)] for name in reader.topics
             if qualified(name) in wanted}
    missing = sorted(set(wanted) - {qualified(name) for name in kinds})
    if missing:
        raise BagError(f'{reader.path}: no topic {" or ".join(missing)} in the bag; it has '
                       f'{sorted(reader.topics)} (name them with --joint-topic and '
                       '--point-topic)')
    count, batch, joint_reader = 0, [], JointStateReader()
    for raw in reader.messages(set(kinds)):
        batch.append(raw)
        if len(batch) == BATCH:
            feed_messages(session, batch, [kinds[r.topic.name] for r in batch], frame_id,
                          joint_reader)
            count += len(batch)
            batch = []
    feed_messages(session, batch, [kinds[r.topic.name] for r in batch], frame_id,
                  joint_reader)
    return count + len(batch)


def replay_headless(bag, method='elga-relm', settings=None, data_dir=None, pairing=None,
                    frame_id='base_link', seed=0, test_fraction=0.2, min_samples=30, robot=None,
                    joint_topic=JOINT_TOPIC, point_topic=POINT_TOPIC) -> dict:
    """
    Replay ``bag`` without DDS and recalibrate; return the report with pairing statistics.

    Samples of ``robot`` (the roof bolter by default) go to ``data_dir`` (a temporary
    directory when None). A recalibration that cannot be done (too few samples) gives a
    report with ``error`` instead of metrics.
    """
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix='calib_ros_replay_') as scratch:
        session = CalibrationSession(Path(data_dir) if data_dir else Path(scratch), robot,
                                     pairing=pairing or PairingConfig())
        try:
            messages = feed_bag(session, bag, frame_id, joint_topic, point_topic)
            fed_s = time.monotonic() - started
            try:
                result = session.recalibrate(method=method, settings=settings,
                                             test_fraction=test_fraction, seed=seed,
                                             min_samples=min_samples)
                report = dict(result.report)
            except CalibRosError as err:
                report = {'error': str(err)}
            report.update(bag=str(Path(bag).resolve()), messages=messages,
                          replay_s=fed_s, total_s=time.monotonic() - started,
                          **session.statistics())
        finally:
            session.close()
    return report
