# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The whole graph over Fast DDS: the real executables as separate processes on the twin.

The machine is described by an edited ``config/roof_bolter.yaml``: its mast rolls to
+-1.55 rad, where the built-in limits (+-0.4 rad) would refuse most of the plan. All three
nodes take the description; joint_state_node drives the twin (its workspace as wide) through
40 poses x 3 passes at 30x real time and then holds the last pose, tracker_bridge measures
it, the calibrator pairs and stores; a client in this process calls both services and checks
that every dwell was stored, the held-out metrics, and the corrected poses against the
twin's truth.
"""

import json
from pathlib import Path

from calib_ros.kinematics.robot import load_robot
from calib_ros.ros.wire import qos
from calib_ros.ros.wire.conversions import joint_state_to_array, stamp_to_ns
from calib_ros.sim.protocol import make_twin
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
import rclpy
from ros_harness import Graph
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

POSES, REPEATS = 40, 3


ROOT = Path(__file__).resolve().parents[1]
WIDE_WORKSPACE = [[-0.45, 0.45], [-0.45, 0.10], [0.05, 0.90], [-0.25, 0.55], [-0.50, 0.50],
                  [-1.50, 1.50]]


def _wide_roof_bolter(tmp_path):
    """Return (robot file, twin file) of a roof bolter whose mast rolls to +-1.55 rad."""
    robot = tmp_path / 'bolter.yaml'
    robot.write_text((ROOT / 'config' / 'roof_bolter.yaml').read_text(
        encoding='utf-8').replace('limits: [-0.40, 0.40]}', 'limits: [-1.55, 1.55]}'),
        encoding='utf-8')
    twin = tmp_path / 'twin.yaml'
    twin.write_text(json.dumps({'workspace': WIDE_WORKSPACE}), encoding='utf-8')
    return robot, twin


def test_graph_of_executables_calibrates_a_machine_described_wider(tmp_path, processes):
    robot_file, twin_file = _wide_roof_bolter(tmp_path)
    robot = load_robot(robot_file)
    twin = make_twin(robot, 0, str(twin_file))
    # The plan really rolls the mast where the built-in limits would refuse it.
    plan = twin.plan_poses(POSES, np.random.default_rng(0))
    assert np.sum(np.abs(plan[:, 5]) > 0.45) >= 10
    rclpy.init()
    graph = Graph()
    try:
        helper = graph.helper
        joints, diagnostics, progress = [], [], []
        poses = {'corrected': [], 'nominal': []}
        helper.create_subscription(JointState, 'joint_states', joints.append, qos.SENSOR_INPUT)
        helper.create_subscription(DiagnosticArray, 'diagnostics', diagnostics.append,
                                   qos.DIAGNOSTICS)
        helper.create_subscription(String, 'joint_state_node/progress', progress.append,
                                   qos.LATCHED)
        for kind in poses:
            helper.create_subscription(PoseStamped, f'calibrator/{kind}_pose',
                                       poses[kind].append, qos.SENSOR_INPUT)
        capture = helper.create_client(Trigger, 'calibrator/capture')
        recalibrate = helper.create_client(Trigger, 'calibrator/recalibrate')

        # The twin at 30x real time stamps ahead of the clock: no future check, and the points'
        # lag allowed in wall time (half a second), not the default's half a second of stamps.
        # No campaign is guided: no learning curve (test_ros_campaign measures it live).
        calibrator = processes('calibrator', data_dir=tmp_path / 'data', max_stamp_future_s=0.0,
                               publish_rate_hz=0.0, robot=robot_file, max_point_lag_s=15.0,
                               plan_learning_curve=False)
        processes('tracker_bridge', wait_for_subscribers=1, robot=robot_file,
                  twin_config=twin_file)
        # Before any joint state: capture answers why it cannot.
        answer = graph.call(capture, Trigger.Request())
        assert not answer.success and 'no joint states received yet' in answer.message
        processes('joint_state_node', n_poses=POSES, repeats=REPEATS, real_time_factor=30.0,
                  rate_hz=10.0, wait_for_subscribers=3, start_delay_s=0.5, after_plan='hold',
                  robot=robot_file, twin_config=twin_file)

        def stored():
            if not diagnostics:
                return 0
            values = {kv.key: kv.value for kv in diagnostics[-1].status[0].values}
            return int(values['samples_stored'])

        n_visits = POSES * REPEATS
        assert graph.spin_until(lambda: progress and json.loads(progress[-1].data)['done'],
                                180.0), 'the plan did not finish'
        assert graph.spin_until(lambda: stored() >= n_visits, 60.0), (
            [(kv.key, kv.value) for kv in diagnostics[-1].status[0].values],
            (tmp_path / 'calibrator.log').read_text(encoding='utf-8')[:3000])
        # Every dwell of the plan, none of its readings refused.
        values = {kv.key: kv.value for kv in diagnostics[-1].status[0].values}
        assert not [key for key in values if key.startswith('rejected/')], values
        answer = graph.call(recalibrate, Trigger.Request(), timeout_s=60.0)
        assert answer.success, answer.message
        report = json.loads(answer.message)
        # One sample per dwell, the held last pose included once.
        assert report['n_samples'] == n_visits
        assert report['n_poses'] == POSES
        print(f"roof bolter, mast_roll to ±1.55 rad: {report['n_samples']} of {n_visits} "
              f"dwells stored, held-out reduction {report['reduction_pct']['rmse']} %")
        assert min(report['reduction_pct']['rmse']) >= 78.0, report
        assert max(report['after']['maxe']) < 30.0, report
        # After the swap: a corrected pose for every joint state (the arm holds its last
        # pose), closer to the truth than the nominal one. A loaded calibrator is still taking
        # joint states from before the swap when it answers: the 160 joint states checked start
        # at the first one it answered with a corrected pose, and none after it may lack one.
        first = len(joints)

        def stamps_of(messages):
            return [stamp_to_ns(m.header.stamp) for m in messages]

        def window_after_swap():
            answered = set(stamps_of(poses['corrected']))
            later = stamps_of(joints[first:])
            start = next((i for i, stamp in enumerate(later) if stamp in answered), len(later))
            return joints[first + start:first + start + 160]
        assert graph.spin_until(lambda: len(window_after_swap()) == 160, 60.0), \
            'no corrected poses'
        window = window_after_swap()
        stamps = stamps_of(window)

        def answered(kind):
            return set(stamps_of(poses[kind])) >= set(stamps)
        # A slow machine answers later: wait for the poses, not a fixed time.
        graph.spin_until(lambda: answered('corrected') and answered('nominal'), 30.0)
        corrected = {stamp_to_ns(m.header.stamp): m.pose.position for m in poses['corrected']}
        nominal = {stamp_to_ns(m.header.stamp): m.pose.position for m in poses['nominal']}
        missing = [stamp for stamp in stamps if stamp not in corrected]
        assert not missing, f'{len(missing)} of {len(stamps)} joint states had no corrected pose'
        readings = np.array([joint_state_to_array(m, robot.joint_names)[1] for m in window])
        truth = twin.expected_from_readings(readings)

        def error(found):
            return np.array([np.linalg.norm(np.array([found[s].x, found[s].y, found[s].z]) - t)
                             for s, t in zip(stamps, truth)])
        assert np.mean(error(corrected)) < 0.25 * np.mean(error(nominal))
        assert calibrator.poll() is None
    finally:
        graph.close()
        rclpy.shutdown()
