# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""A guided campaign live over DDS: joint_state_node follows calibrator/next_pose."""

import json

from calib_ros.kinematics.robot import load_robot
from calib_ros.ros.wire import qos
from calib_ros.workflow.sample_store import SampleStore
import numpy as np
from rclpy.qos import QoSProfile
from ros_harness import CalibratorWatch
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

#: How far (rad or m) the twin's hydraulic positioning may land from a commanded pose.
POSITIONING = 0.02
#: How this test hears the proposals: as the calibrator publishes them (qos.LATCHED), with a
#: history deep enough to keep two that arrive between two spins of its own executor. One
#: deep, a loaded machine's test lost two proposals that the twin had visited.
EVERY_PROPOSAL = QoSProfile(history=qos.LATCHED.history, depth=100,
                            reliability=qos.LATCHED.reliability,
                            durability=qos.LATCHED.durability)


def test_a_guided_twin_visits_each_next_pose_and_every_visit_is_stored(
        tmp_path, graph, processes):
    robot = load_robot('roof_bolter')
    watch = CalibratorWatch(graph)
    proposed, campaign = [], []
    graph.helper.create_subscription(JointState, 'calibrator/next_pose', proposed.append,
                                     EVERY_PROPOSAL)
    graph.helper.create_subscription(String, 'calibrator/campaign',
                                     lambda msg: campaign.append(json.loads(msg.data)),
                                     qos.LATCHED)
    processes('calibrator', data_dir=tmp_path / 'data', max_stamp_future_s=0.0,
              max_point_lag_s=15.0, min_samples=10)
    # The proposals are latched one deep: this test hears every one only once it has the
    # first, before the twin moves (CI's busy machine once matched it two poses late).
    assert graph.spin_until(lambda: proposed, 60.0), 'no first pose proposed'
    processes('tracker_bridge', wait_for_subscribers=1)
    processes('joint_state_node', plan='guided', n_poses=16, real_time_factor=30.0,
              rate_hz=10.0, wait_for_subscribers=2, start_delay_s=0.5, after_plan='hold')
    assert graph.spin_until(watch.plan_done, 120.0), 'the guided plan did not finish'
    visits = json.loads(watch.progress[-1].data)['n_visits']
    # The calibrator says enough after 12 poses at the earliest (min_samples, and a learning
    # curve from 2 poses over a window of 10), at the latest after the 16 asked for.
    assert 12 <= visits <= 16
    assert graph.spin_until(lambda: watch.stored() >= visits, 30.0), watch.values()
    graph.spin_until(lambda: False, 2.0)   # nothing more comes while the arm holds
    assert watch.stored() == visits
    assert graph.spin_until(lambda: campaign and campaign[-1]['samples'] == visits, 10.0)

    store = SampleStore(tmp_path / 'data' / 'samples.sqlite3', robot.joint_names,
                        robot.joint_types)
    stored = store.dataset().joints
    store.close()
    limits = np.asarray(robot.joint_limits)
    assert np.all(stored >= limits[:, 0]) and np.all(stored <= limits[:, 1])
    # Each stored pose is one the calibrator proposed, as the twin's positioning reached it,
    # and no two are the same pose.
    targets = np.array([[msg.position[msg.name.index(name)] for name in robot.joint_names]
                        for msg in proposed])
    nearest = np.min(np.max(np.abs(stored[:, None, :] - targets[None]), axis=2), axis=1)
    assert np.all(nearest < POSITIONING), nearest
    assert len({tuple(np.round(row, 2)) for row in stored}) == visits
    # The held-out error falls as predicted: the predicted error with each stored pose, and
    # the method's pose-disjoint CV error (the learning curve, which the calibrator measures
    # in the background, one point at a time) by more than its noise over the rule's window.
    predicted = [c['predicted_rmse_mm'] for c in campaign]
    assert all(b <= a + 1e-9 for a, b in zip(predicted, predicted[1:]))
    window = campaign[-1]['curve_window']

    def measured():
        return {point['poses']: point for point in campaign[-1]['learning_curve']}

    assert graph.spin_until(lambda: {visits, visits - window} <= set(measured()), 60.0), \
        measured()
    curve = measured()
    assert set(curve) <= set(range(2, visits + 1))
    assert curve[visits - window]['cv_rmse_mm'] - curve[visits]['cv_rmse_mm'] > \
        2 * curve[visits]['cv_se_mm'], curve
    # The stopping rule was said where the campaign ended (or the 16 poses ran out first).
    assert campaign[-1]['enough'] or visits == 16
    # diagnostics (1 Hz) carries the same status and CV figure once it has seen that plan; an
    # older message may still say the same status without the last point's figure.
    said = 'enough' if campaign[-1]['enough'] else 'continue'
    shown = {'campaign': said, 'campaign/cv_poses': str(visits),
             'campaign/cv_rmse_mm': f'{curve[visits]["cv_rmse_mm"]:.2f}'}
    assert graph.spin_until(lambda: shown.items() <= watch.values().items(), 5.0), \
        (shown, watch.values())
    # calibrator/plan_next answers with the same guidance.
    client = graph.helper.create_client(Trigger, 'calibrator/plan_next')
    answer = graph.call(client, Trigger.Request())
    assert answer.success
    plan = json.loads(answer.message)
    assert plan['samples'] == visits and plan['poses'] == visits
    np.testing.assert_allclose([plan['next_pose'][name] for name in robot.joint_names],
                               targets[-1], atol=1e-12)


def test_an_arm_steered_by_hand_is_shown_the_way_to_the_next_pose(tmp_path, graph):
    from calib_ros.ros.nodes.calibrator import CalibratorNode
    from calib_ros.ros.wire.conversions import array_to_joint_state, joint_state_to_array
    from calib_ros.ros.wire.markers import marker_layers, NEXT_POSE, NOW, TO_NEXT_POSE
    from rclpy.parameter import Parameter
    from visualization_msgs.msg import MarkerArray
    robot = load_robot('roof_bolter')
    node = graph.add(CalibratorNode(parameter_overrides=[
        Parameter('data_dir', value=str(tmp_path)),
        Parameter('plan_learning_curve', value=False),
        Parameter('max_stamp_future_s', value=0.0)]))
    proposed, campaign, markers = [], [], []
    graph.helper.create_subscription(JointState, 'calibrator/next_pose', proposed.append,
                                     qos.LATCHED)
    graph.helper.create_subscription(String, 'calibrator/campaign',
                                     lambda msg: campaign.append(json.loads(msg.data)),
                                     qos.LATCHED)
    graph.helper.create_subscription(MarkerArray, 'calibrator/next_pose_marker',
                                     markers.append, qos.LATCHED)
    joint_states = graph.helper.create_publisher(JointState, 'joint_states', qos.SENSOR_OUTPUT)
    assert graph.spin_until(lambda: proposed and campaign, 30.0)
    target = joint_state_to_array(proposed[-1], robot.joint_names)[1]
    here = np.asarray(robot.joint_limits).mean(axis=1)
    for reading in (here, here + 0.5 * (target - here)):   # the operator moves half-way
        def shown():
            joint_states.publish(array_to_joint_state(
                graph.helper.get_clock().now().nanoseconds, reading, robot.joint_names))
            distance = campaign[-1].get('distance_to_next_pose')
            return distance is not None and np.allclose(
                [distance[name] for name in robot.joint_names], target - reading, atol=1e-9)
        assert graph.spin_until(shown, 10.0), campaign[-1].get('distance_to_next_pose')
        # The marker: where the readings put the mast end now (no model: the nominal
        # kinematics), where the next pose puts it, and the line between.
        expected = node._kinematics.position(np.vstack([reading, target]))

        def drawn():
            layers = marker_layers(markers[-1]) if markers else {}
            return NOW in layers and np.allclose(layers[NOW][0][0], expected[0], atol=1e-9)
        assert graph.spin_until(drawn, 5.0)
        layers = marker_layers(markers[-1])
        np.testing.assert_allclose(layers[NEXT_POSE][0][0], expected[1], atol=1e-9)
        np.testing.assert_allclose(layers[TO_NEXT_POSE][0], expected, atol=1e-9)
        assert all(m.header.frame_id == 'base_link' for m in markers[-1].markers)
