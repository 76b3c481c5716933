# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Any arm through the live graph: the three executables over Fast DDS, robots described by files.

* an iiwa twin (the Adjoint paper's arm) through joint_state_node, tracker_bridge and the
  calibrator, calibrated with Method B and then with ``auto``;
* the real IRB120 measurements of ``../shared/data/abb-irb120-faro``, written to a bag with
  rosbags' own Writer and replayed by ``bag_replay`` into a calibrator that fits the tracker
  frame and the SMR offset.

(A roof bolter described wider than the built-in one runs through the graph in
test_ros_graph.py.)

Each waits on conditions (plan done, samples stored, the service's answer) and asserts on what
was sent and what was stored. No campaign is guided, so no learning curve is measured
(``plan_learning_curve`` false, as a replay in CI runs: test_ros_campaign measures it live).
"""

import importlib.util
import json
from pathlib import Path

from calib_ros.kinematics.robot import load_robot
from calib_ros.methods.rigid import fit_base_and_tool
from calib_ros.ros.wire import qos
from calib_ros.ros.wire.conversions import stamp_to_ns
from calib_ros.sim.protocol import make_twin
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
from ros_harness import CalibratorWatch
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

ROOT = Path(__file__).resolve().parents[1]
IRB120 = ROOT / 'examples' / 'abb_irb120'
DATA = ROOT.parent / 'shared' / 'data' / 'abb-irb120-faro'
IIWA = 'kuka_lbr_iiwa_7_r800'
NS = 10**9


def _twin_graph(processes, tmp_path, robot, poses, repeats, method, twin_config=''):
    """Start the calibrator, tracker_bridge and joint_state_node of ``robot``'s twin."""
    twin = {'robot': robot, 'twin_config': twin_config} if twin_config else {'robot': robot}
    # At 30x the default half second of stamps that points may lag is 17 ms of wall time:
    # on a loaded machine the tracker lags more (a fresh-clone run paired 5 of a dwell's 11
    # points). The lag in wall time, as on the machine.
    calibrator = processes('calibrator', data_dir=tmp_path / 'data', method=method,
                           max_stamp_future_s=0.0, publish_rate_hz=0.0, robot=robot,
                           max_point_lag_s=15.0, plan_learning_curve=False)
    processes('tracker_bridge', wait_for_subscribers=1, **twin)
    processes('joint_state_node', n_poses=poses, repeats=repeats, real_time_factor=30.0,
              rate_hz=10.0, wait_for_subscribers=2, start_delay_s=0.5, after_plan='hold',
              **twin)
    return calibrator


def _every_dwell_stored(graph, watch, visits):
    assert graph.spin_until(watch.plan_done, 180.0), 'the plan did not finish'
    assert graph.spin_until(lambda: watch.stored() >= visits, 60.0), sorted(
        watch.values().items())
    graph.spin_until(lambda: False, 2.0)   # nothing more comes while the arm holds
    assert watch.stored() == visits, watch.values()
    assert not [key for key in watch.values() if key.startswith('rejected/')], watch.values()


def _recalibrate(graph):
    client = graph.helper.create_client(Trigger, 'calibrator/recalibrate')
    answer = graph.call(client, Trigger.Request(), timeout_s=300.0)
    assert answer is not None, 'calibrator/recalibrate did not answer'
    return answer


def _live_errors(graph, twin, robot, count=400):
    """Send the twin to fresh poses; return mean |error| (m) of nominal and corrected poses."""
    joints, poses = [], {'nominal': {}, 'corrected': {}}
    subscriptions = [graph.helper.create_subscription(JointState, 'joint_states', joints.append,
                                                      qos.SENSOR_INPUT)]
    for kind, seen in poses.items():
        subscriptions.append(graph.helper.create_subscription(
            PoseStamped, f'calibrator/{kind}_pose',
            lambda msg, seen=seen: seen.__setitem__(stamp_to_ns(msg.header.stamp), msg),
            qos.SENSOR_INPUT))
    graph.set_parameters('joint_state_node', after_plan='fresh')
    assert graph.spin_until(lambda: len(joints) >= count, 120.0)
    graph.spin_until(lambda: False, 1.0)
    for subscription in subscriptions:
        graph.helper.destroy_subscription(subscription)
    # Joint states from the first fresh moves on, with both their poses.
    window = [m for m in joints[count // 4:]
              if all(stamp_to_ns(m.header.stamp) in seen for seen in poses.values())]
    assert len(window) > count // 2, len(window)
    readings = np.array([[m.position[m.name.index(n)] for n in robot.joint_names]
                         for m in window])
    truth = twin.expected_from_readings(readings)

    def mean_error(kind):
        found = np.array([[p.x, p.y, p.z] for p in (
            poses[kind][stamp_to_ns(m.header.stamp)].pose.position for m in window)])
        return float(np.mean(np.linalg.norm(found - truth, axis=1)))
    return mean_error('nominal'), mean_error('corrected')


def test_an_iiwa_twin_calibrates_live_with_method_b_then_auto(tmp_path, graph, processes):
    robot = load_robot(IIWA)
    watch = CalibratorWatch(graph)
    _twin_graph(processes, tmp_path, IIWA, poses=30, repeats=2, method='adjoint-ridge')
    _every_dwell_stored(graph, watch, 60)
    answer = _recalibrate(graph)
    assert answer.success, answer.message
    report = json.loads(answer.message)
    assert report['method'] == 'adjoint-ridge' and report['n_samples'] == 60
    twin = make_twin(robot, 0)
    nominal, corrected = _live_errors(graph, twin, robot)
    print(f'iiwa, adjoint-ridge live: nominal {nominal * 1e3:.2f} mm, corrected '
          f'{corrected * 1e3:.2f} mm ({100 * corrected / nominal:.1f} %)')
    assert corrected <= 0.25 * nominal, (nominal, corrected)
    # auto: every applicable method ranked by pose-disjoint CV. A model that validates
    # worse than the active one on the same held-out poses is refused, and says so.
    graph.set_parameters('calibrator', method='auto')
    answer = _recalibrate(graph)
    assert answer.success or answer.message.startswith('kept model adjoint-ridge-'), \
        answer.message
    nominal, corrected = _live_errors(graph, twin, robot)
    print(f'iiwa, auto live: nominal {nominal * 1e3:.2f} mm, corrected '
          f'{corrected * 1e3:.2f} mm ({100 * corrected / nominal:.1f} %)')
    assert corrected <= 0.25 * nominal, (nominal, corrected)


def _irb120_dataset():
    spec = importlib.util.spec_from_file_location('irb120_convert', IRB120 / 'convert.py')
    convert = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(convert)
    return convert.convert(DATA, smr=1)


def _irb120_bag(path, joints, points, names, dwell_steps=13, step_s=0.1):
    """Write dwells at the poses as a machine's recording: /joint_states, /tracker/points."""
    store = get_typestore(Stores.ROS2_JAZZY)
    JointStateType = store.types['sensor_msgs/msg/JointState']
    PointStamped = store.types['geometry_msgs/msg/PointStamped']
    Header, Time = store.types['std_msgs/msg/Header'], store.types['builtin_interfaces/msg/Time']
    Point = store.types['geometry_msgs/msg/Point']
    start_ns = 1_767_225_600 * NS
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        joint_topic = writer.add_connection('/joint_states', JointStateType.__msgtype__,
                                            typestore=store)
        point_topic = writer.add_connection('/tracker/points', PointStamped.__msgtype__,
                                            typestore=store)
        for pose, (reading, point) in enumerate(zip(joints, points)):
            for step in range(dwell_steps):
                stamp = start_ns + int(round((pose * (dwell_steps + 2) + step) * step_s * NS))
                header = Header(stamp=Time(sec=stamp // NS, nanosec=stamp % NS), frame_id='faro')
                joint_state = JointStateType(
                    header=Header(stamp=header.stamp, frame_id=''), name=list(names),
                    position=np.asarray(reading, dtype=float), velocity=np.zeros(0),
                    effort=np.zeros(0))
                writer.write(joint_topic, stamp, store.serialize_cdr(
                    joint_state, JointStateType.__msgtype__))
                writer.write(point_topic, stamp, store.serialize_cdr(
                    PointStamped(header=header, point=Point(x=point[0], y=point[1], z=point[2])),
                    PointStamped.__msgtype__))


def test_the_irb120_data_replayed_live_beats_the_rigid_fit(tmp_path, graph, processes):
    if not DATA.exists():
        pytest.fail(f'{DATA} is missing: the suite needs ../shared beside the checkout')
    robot = load_robot(IRB120 / 'irb120.yaml')
    dataset = _irb120_dataset()
    rows = np.arange(0, len(dataset), 6)            # 164 poses over the whole campaign
    joints, points = dataset.joints[rows], dataset.positions[rows]
    bag = tmp_path / 'irb120'
    _irb120_bag(bag, joints, points, robot.joint_names)
    watch = CalibratorWatch(graph)
    processes('calibrator', data_dir=tmp_path / 'data', robot=IRB120 / 'irb120.yaml',
              frame_id='faro', method='adjoint-ridge', estimate_base=True, estimate_tool=True,
              max_point_lag_s=10.0,   # the bag plays at 20x: half a second of wall time
              plan_learning_curve=False)
    player = processes('bag_replay', bag=bag, rate=20.0, wait_for_subscribers=1, delay=0.5)
    assert graph.spin_until(lambda: player.poll() is not None, 180.0), 'the bag did not end'
    assert graph.spin_until(lambda: watch.stored() >= len(rows), 30.0), watch.values()
    graph.spin_until(lambda: False, 1.5)
    values = watch.values()
    assert watch.stored() == len(rows), values
    assert values['received/joint_states'] == str(13 * len(rows)), values
    answer = _recalibrate(graph)
    assert answer.success, answer.message
    report = json.loads(answer.message)
    # 'before' is the nominal arm with its rigid fit (the base and the SMR offset): the
    # calibrated model beats it on the held-out poses, and beats the rigid fit of all poses.
    base, tool, rigid_rms = fit_base_and_tool(robot, joints, points)
    assert report['after']['rmse_total'] < report['before']['rmse_total']
    print(f"IRB120 bag live: held-out {report['after']['rmse_total']:.3f} mm, rigid fit "
          f'{1e3 * rigid_rms:.3f} mm')
    assert report['after']['rmse_total'] < 1e3 * rigid_rms, (report['after'], rigid_rms)
