# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
A recalibration never stalls the machine: what it uses keeps answering during a solve.

The calibrator runs as a process on a stored campaign of 120 poses and its model; targets
go to ``calibrator/target`` at 20 Hz, and an ``auto`` recalibration (seconds of solve) is
asked for. The test counts what was sent and answered, and when: every target gets its
command, those sent during the solve are answered during it, and ``verify``,
``plan_next``, ``diagnostics`` and the corrected poses answer meanwhile too.
(bench/bench_commands.py measures the commands' latency at rest and during the solve.)
"""

import json
import time

from calib_ros.ros.wire import qos
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from ros_harness import stored_campaign, TargetStream
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger


def test_targets_and_services_answer_during_an_auto_recalibration(tmp_path, graph, processes):
    data_dir = tmp_path / 'data'
    twin = stored_campaign(data_dir, poses=120)
    processes('calibrator', data_dir=data_dir, method='auto', seed=0,
              plan_learning_curve=False, max_stamp_future_s=0.5)
    targets = TargetStream(graph, twin)
    diagnostics, poses = [], []
    helper = graph.helper
    helper.create_subscription(DiagnosticArray, 'diagnostics',
                               lambda message: diagnostics.append(time.monotonic()),
                               qos.DIAGNOSTICS)
    helper.create_subscription(PoseStamped, 'calibrator/corrected_pose',
                               lambda message: poses.append(time.monotonic()), qos.POSE_OUTPUT)
    joints = helper.create_publisher(JointState, 'joint_states', qos.SENSOR_OUTPUT)
    reading = twin.home.tolist()

    def publish_joints():
        message = JointState(name=list(twin.kinematics.joint_names), position=reading)
        message.header.stamp = helper.get_clock().now().to_msg()
        joints.publish(message)
    helper.create_timer(0.05, publish_joints)

    # At rest: the targets are answered as they come.
    assert graph.spin_until(lambda: len(targets.answered) >= 40, 120.0), targets.sent
    recalibrate = helper.create_client(Trigger, 'calibrator/recalibrate')
    verify = helper.create_client(Trigger, 'calibrator/verify')
    plan_next = helper.create_client(Trigger, 'calibrator/plan_next')
    for client in (recalibrate, verify, plan_next):
        assert client.wait_for_service(timeout_sec=60.0), client.srv_name
    asked = time.monotonic()
    solve = recalibrate.call_async(Trigger.Request())
    # Once the solve is under way (a second in), the other services are asked.
    graph.spin_until(lambda: time.monotonic() > asked + 1.0 or solve.done(), 5.0)
    others = [verify.call_async(Trigger.Request()), plan_next.call_async(Trigger.Request())]
    assert graph.spin_until(solve.done, 300.0), 'calibrator/recalibrate did not answer'
    answered = time.monotonic()
    answer = solve.result()
    # A new model, or the active one kept as the better on the same held-out poses: either
    # way a whole solve ran.
    assert answer.success or answer.message.startswith('kept model'), answer.message
    assert answered - asked > 2.0, 'the solve was too short to tell anything'
    # Both other services were answered before the recalibration was.
    assert all(future.done() for future in others)
    assert others[0].result().success and json.loads(others[1].result().message)
    # Every target sent during the solve (but the last few, still in flight at its end) was
    # answered during it; and once the stream stops, every target sent has its command.
    during = targets.between(asked, answered - 0.5)
    assert len(during) >= 20, len(during)
    assert all(targets.answered.get(stamp, float('inf')) < answered for stamp in during)
    targets.sending = False
    graph.spin_until(lambda: not targets.unanswered(), 10.0)
    assert not targets.unanswered() and len(targets.answered) >= 60
    # The diagnostics (1 Hz) and the corrected poses (20 Hz of joint states) went on too.
    assert sum(asked <= t < answered for t in diagnostics) >= int(answered - asked) - 2
    assert sum(asked <= t < answered for t in poses) >= 10 * (answered - asked)
