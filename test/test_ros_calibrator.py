# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The calibrator node in-process: pairing, storage, services, diagnostics, parameters."""

import json
import math
import os
from pathlib import Path
import re
import time

from calib_ros.kinematics.roof_bolter import JOINT_NAMES
from calib_ros.ros.calibrator import heal, recalibration
from calib_ros.ros.calibrator.campaign import CURVE_PRELOAD
from calib_ros.ros.nodes.calibrator import CalibratorNode, PLAN_CHECK_S, WORKER_PRELOAD
from calib_ros.ros.wire import qos
from calib_ros.ros.wire.conversions import (
    array_to_joint_state, array_to_point, joint_state_to_array, stamp_to_ns)
from calib_ros.sim.twin import RoofBolterTwin
from calib_ros.workflow.model_io import model_from_document
from calib_ros.workflow.pairing import Sample
from calib_ros.workflow.sample_store import SampleStore
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from ros_harness import worker_pids
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

ROOT = Path(__file__).resolve().parents[1]
NS = 10**9


def _calibrator(graph, tmp_path, **overrides):
    parameters = [Parameter('data_dir', value=str(tmp_path / 'data')),
                  *(Parameter(name, value=value) for name, value in overrides.items())]
    return graph.add(CalibratorNode(parameter_overrides=parameters))


class _Io:
    """Publishers into the calibrator and recorders of what it publishes."""

    def __init__(self, graph):
        helper = graph.helper
        self.joints = helper.create_publisher(JointState, 'joint_states', qos.SENSOR_OUTPUT)
        self.points = helper.create_publisher(PointStamped, 'tracker/points', qos.SENSOR_OUTPUT)
        self.received = {'corrected': [], 'nominal': [], 'diagnostics': [], 'report': []}
        for kind in ('corrected', 'nominal'):
            helper.create_subscription(
                PoseStamped, f'calibrator/{kind}_pose',
                lambda msg, kind=kind: self.received[kind].append(msg), qos.SENSOR_INPUT)
        helper.create_subscription(DiagnosticArray, 'diagnostics',
                                   self.received['diagnostics'].append, qos.DIAGNOSTICS)
        helper.create_subscription(String, 'calibrator/report', self.received['report'].append,
                                   qos.LATCHED)
        self.capture = helper.create_client(Trigger, 'calibrator/capture')
        self.recalibrate = helper.create_client(Trigger, 'calibrator/recalibrate')
        self.graph = graph

    def matched(self):
        return self.graph.spin_until(lambda: self.joints.get_subscription_count() > 0 and
                                     self.points.get_subscription_count() > 0)

    def dwell(self, joints, point, start_s, seconds=1.5, rate_hz=20.0):
        for step in range(int(seconds * rate_hz)):
            stamp = int(round((start_s + step / rate_hz) * NS))
            self.points.publish(array_to_point(stamp, point, 'base_link'))
            self.joints.publish(array_to_joint_state(stamp, joints, JOINT_NAMES))
            self.graph.executor.spin_once(timeout_sec=0.0)

    def diagnostics(self):
        if not self.received['diagnostics']:
            return {}
        status = self.received['diagnostics'][-1].status[0]
        return {kv.key: kv.value for kv in status.values}


def _solver_workers() -> list:
    return worker_pids(os.getpid(), WORKER_PRELOAD)


def _curve_workers() -> list:
    return worker_pids(os.getpid(), CURVE_PRELOAD)


def test_the_solver_worker_starts_with_the_first_stored_sample_not_before(graph, tmp_path):
    # A calibrator that only publishes poses holds no second interpreter; once there is
    # something to fit, the worker is warm before the first recalibration is asked for.
    _calibrator(graph, tmp_path, publish_rate_hz=0.0)
    io = _Io(graph)
    assert io.matched()
    graph.spin_until(lambda: False, 1.5)   # more than a diagnostics period, nothing stored
    assert _solver_workers() == []
    io.dwell(np.full(6, 0.1), [3.7, -0.1, 1.5], start_s=1.0)
    io.dwell(np.full(6, 0.2), [3.6, -0.2, 1.6], start_s=3.0)
    assert graph.spin_until(lambda: io.diagnostics().get('samples_stored') == '2')
    assert graph.spin_until(lambda: len(_solver_workers()) == 1, 5.0), _solver_workers()


def test_without_the_learning_curve_no_curve_worker_runs_and_the_campaign_never_says_enough(
        graph, tmp_path):
    # plan_learning_curve false (a bag replayed in CI): the campaign is planned on the stored
    # samples as before, with no curve and no background process (test_ros_campaign has
    # the curve measured live).
    earlier = set(_curve_workers())   # an earlier test's, ending
    node = _calibrator(graph, tmp_path, publish_rate_hz=0.0, plan_learning_curve=False)
    io = _Io(graph)
    campaign = []
    graph.helper.create_subscription(String, 'calibrator/campaign',
                                     lambda msg: campaign.append(json.loads(msg.data)),
                                     qos.LATCHED)
    assert io.matched()
    io.dwell(np.full(6, 0.1), [3.7, -0.1, 1.5], start_s=1.0)
    io.dwell(np.full(6, 0.2), [3.6, -0.2, 1.6], start_s=3.0)
    assert graph.spin_until(lambda: campaign and campaign[-1]['samples'] == 2)
    graph.spin_until(lambda: False, 3 * PLAN_CHECK_S + 1.0)
    assert campaign[-1]['learning_curve'] == [] and not campaign[-1]['enough'], campaign[-1]
    assert set(_curve_workers()) <= earlier
    assert graph.spin_until(lambda: len(_solver_workers()) == 1, 5.0), 'the solver starts'
    # Read only: a curve cannot be turned on under a campaign that was planned without one.
    refused = node.set_parameters([Parameter('plan_learning_curve', value=True)])
    assert not refused[0].successful


@pytest.mark.parametrize('inputs', [{}, {'input_thread': False}, {'input_poll_hz': 200.0}],
                         ids=['input thread', 'executor', 'polled'])
def test_a_dwell_becomes_one_stored_sample_and_poses_flow(graph, tmp_path, inputs):
    # On the input thread, per message through the executor, or polled from the inbox by the
    # executor: the same samples and every pose.
    node = _calibrator(graph, tmp_path, publish_rate_hz=0.0, **inputs)
    io = _Io(graph)
    assert io.matched()
    io.dwell(np.full(6, 0.1), [3.7, -0.1, 1.5], start_s=1.0)
    io.dwell(np.full(6, 0.2), [3.6, -0.2, 1.6], start_s=3.0)
    assert graph.spin_until(lambda: io.diagnostics().get('samples_stored') == '2')
    dataset = node.session.store.dataset()
    np.testing.assert_allclose(dataset.positions, [[3.7, -0.1, 1.5], [3.6, -0.2, 1.6]])
    # A nominal pose for every joint state, with its stamp; no corrected pose without a model.
    assert graph.spin_until(lambda: len(io.received['nominal']) == 60)
    assert stamp_to_ns(io.received['nominal'][0].header.stamp) == NS
    assert io.received['corrected'] == []
    assert io.diagnostics()['model_id'] == ''


def test_poses_go_out_at_the_publish_rate_for_the_newest_joint_state(graph, tmp_path):
    _calibrator(graph, tmp_path, publish_rate_hz=20.0)
    io = _Io(graph)
    assert io.matched()
    good, bad = [], []
    started = time.monotonic()
    for step in range(400):
        stamp = (10 + step) * NS // 100
        positions = np.full(6, 0.01 * (step % 7))
        if step % 3 == 2:   # every third one beyond the boom swing's limit
            positions[0] = 1.5
        io.joints.publish(array_to_joint_state(stamp, positions, JOINT_NAMES))
        (bad if step % 3 == 2 else good).append(stamp)
        graph.spin_until(lambda: False, 0.002)
    counts = {'received/joint_states': str(len(good)),
              'rejected/joint_states:out_of_limits': str(len(bad))}
    assert graph.spin_until(lambda: counts.items() <= io.diagnostics().items(), 10.0), \
        io.diagnostics()
    elapsed = time.monotonic() - started
    stamps = [stamp_to_ns(msg.header.stamp) for msg in io.received['nominal']]
    # Never faster than the rate (one per 50 ms of this node's clock, the first at once), each
    # for a joint state that was sent and passed its checks, in order; and not starved.
    assert 2 <= len(stamps) <= elapsed * 20.0 + 1, (len(stamps), elapsed)
    assert set(stamps) <= set(good) and stamps == sorted(stamps)


def test_capture_answers_why_or_stores(graph, tmp_path):
    _calibrator(graph, tmp_path, auto_capture=False)
    io = _Io(graph)
    assert io.matched()
    answer = graph.call(io.capture, Trigger.Request())
    assert not answer.success and 'no joint states received yet' in answer.message
    io.dwell(np.zeros(6), [3.0, 0.0, 1.5], start_s=1.0, seconds=0.5)
    graph.spin_until(lambda: False, 0.3)
    answer = graph.call(io.capture, Trigger.Request())
    assert not answer.success and 'dwell_s is 1.00 s' in answer.message
    io.dwell(np.zeros(6), [3.0, 0.0, 1.5], start_s=1.5, seconds=1.0)
    graph.spin_until(lambda: False, 0.3)
    answer = graph.call(io.capture, Trigger.Request())
    assert answer.success and answer.message.startswith('sample 1 stored')


def test_bad_messages_are_counted_and_dropped(graph, tmp_path):
    _calibrator(graph, tmp_path, publish_rate_hz=0.0)
    io = _Io(graph)
    assert io.matched()
    good = array_to_joint_state(NS, np.zeros(6), JOINT_NAMES)
    unknown = array_to_joint_state(NS, np.zeros(7), (*JOINT_NAMES, 'drill_feed'))
    missing = array_to_joint_state(NS, np.zeros(5), JOINT_NAMES[:5])
    nan = array_to_joint_state(NS, [np.nan] + [0.0] * 5, JOINT_NAMES)
    shuffled = array_to_joint_state(2 * NS, np.arange(6) * 0.01, JOINT_NAMES[::-1])
    duplicate = array_to_joint_state(NS, np.zeros(6), (*JOINT_NAMES[:5], JOINT_NAMES[0]))
    short = array_to_joint_state(NS, np.zeros(6), JOINT_NAMES)
    short.position = [0.0] * 5
    extension_mm = array_to_joint_state(NS, [0, 0, 800.0, 0, 0, 0], JOINT_NAMES)
    swing_degrees = array_to_joint_state(NS, [20.0, 0, 0, 0, 0, 0], JOINT_NAMES)
    unstamped = array_to_joint_state(0, np.zeros(6), JOINT_NAMES)
    an_hour_ahead = time.time_ns() + 3600 * NS
    future = array_to_joint_state(an_hour_ahead, np.zeros(6), JOINT_NAMES)
    for msg in (good, unknown, missing, nan, shuffled, duplicate, short, extension_mm,
                swing_degrees, unstamped, future):
        io.joints.publish(msg)
    io.points.publish(array_to_point(NS, [3.0, 0, 1.5], 'tracker'))
    io.points.publish(array_to_point(NS, [np.inf, 0, 1.5], 'base_link'))
    io.points.publish(array_to_point(NS, [3000.0, 0, 1500.0], 'base_link'))
    io.points.publish(array_to_point(an_hour_ahead, [3.0, 0, 1.5], 'base_link'))
    expected = {'rejected/joint_states:unknown_joint': '1',
                'rejected/joint_states:missing_joint': '1',
                'rejected/joint_states:not_finite': '1',
                'rejected/joint_states:duplicate_joint': '1',
                'rejected/joint_states:length_mismatch': '1',
                'rejected/joint_states:out_of_limits': '2',
                'rejected/joint_states:stamp_zero': '1',
                'rejected/joint_states:stamp_in_future': '1',
                'rejected/tracker/points:wrong_frame': '1',
                'rejected/tracker/points:not_finite': '1',
                'rejected/tracker/points:not_metres': '1',
                'rejected/tracker/points:stamp_in_future': '1'}
    assert graph.spin_until(
        lambda: all(io.diagnostics().get(k) == v for k, v in expected.items()), 5.0), \
        io.diagnostics()
    # The good and the reordered joint states still produce nominal poses.
    assert graph.spin_until(lambda: len(io.received['nominal']) == 2)


def test_invalid_parameters_are_refused_and_the_old_value_kept(graph, tmp_path):
    node = _calibrator(graph, tmp_path)
    result = node.set_parameters([Parameter('method', value='neural-net')])[0]
    assert not result.successful and "'neural-net' is not one of" in result.reason
    assert node.get_parameter('method').value == 'elga-relm'
    result = node.set_parameters([Parameter('dwell_s', value=-1.0)])[0]
    assert not result.successful and node.get_parameter('dwell_s').value == 1.0
    result = node.set_parameters([Parameter('data_dir', value='/elsewhere')])[0]
    assert not result.successful
    assert node.set_parameters([Parameter('dwell_s', value=0.5)])[0].successful
    assert node.session.pairer.config.dwell_s == 0.5


def test_recalibrate_with_too_few_samples_says_so(graph, tmp_path):
    _calibrator(graph, tmp_path)
    io = _Io(graph)
    answer = graph.call(io.recalibrate, Trigger.Request())
    assert not answer.success
    assert answer.message == ('recalibration failed: 0 samples stored; recalibration needs at '
                              'least 30')


def _preload(data_dir, count=480):
    twin = RoofBolterTwin()
    samples = twin.acquire()
    store = SampleStore(data_dir / 'samples.sqlite3')
    for i in range(count):
        store.append(Sample(i * NS, i * NS + NS, samples.readings[i], samples.measured[i], 11,
                            10, 'auto', 1e-4))
    store.close()
    return twin


def test_recalibrate_swaps_in_a_model_that_survives_a_restart(graph, tmp_path):
    twin = _preload(tmp_path / 'data')
    node = _calibrator(graph, tmp_path, publish_rate_hz=0.0)
    io = _Io(graph)
    answer = graph.call(io.recalibrate, Trigger.Request())
    assert answer.success, answer.message
    report = json.loads(answer.message)
    assert {'n', 'units', 'before', 'after', 'reduction_pct'} <= set(report)
    assert report['n_samples'] == 480 and report['split'] == 'pose'
    assert report['n_train'] + report['n_test'] == 480
    assert min(report['reduction_pct']['rmse']) >= 78.0
    assert (tmp_path / 'data' / 'model.json').exists()
    assert graph.spin_until(lambda: io.received['report'])
    assert json.loads(io.received['report'][-1].data)['model_id'] == report['model_id']
    # Corrected poses flow now, closer to the twin's truth than the nominal ones.
    assert io.matched()
    readings = twin.acquire().readings[:20]
    for i, reading in enumerate(readings):
        io.joints.publish(array_to_joint_state((1000 + i) * NS, reading, JOINT_NAMES))
    assert graph.spin_until(lambda: len(io.received['corrected']) == 20)
    truth = dict(zip(range(1000, 1020), twin.expected_from_readings(readings)))

    def errors(kind):
        return {stamp_to_ns(m.header.stamp) // NS: np.linalg.norm(
            [m.pose.position.x - truth[stamp_to_ns(m.header.stamp) // NS][0],
             m.pose.position.y - truth[stamp_to_ns(m.header.stamp) // NS][1],
             m.pose.position.z - truth[stamp_to_ns(m.header.stamp) // NS][2]])
            for m in io.received[kind] if stamp_to_ns(m.header.stamp) // NS in truth}
    corrected, nominal = errors('corrected'), errors('nominal')
    assert sorted(corrected) == list(range(1000, 1020))
    assert all(corrected[stamp] < nominal[stamp] for stamp in corrected if stamp in nominal)
    assert np.mean(list(corrected.values())) < 0.015
    model_id = report['model_id']
    graph.remove(node)
    restarted = _calibrator(graph, tmp_path)
    assert restarted.active_model()[0] == model_id and len(restarted.session.store) == 480


def test_a_fault_of_the_solver_is_answered_and_the_services_serve_on(
        graph, tmp_path, monkeypatch):
    """A job that raises what is no error of the package (a bug) fails its call alone."""
    _preload(tmp_path / 'data', count=120)
    _calibrator(graph, tmp_path, publish_rate_hz=0.0)
    io = _Io(graph)
    heal_client = graph.helper.create_client(Trigger, 'calibrator/heal')
    # A solver with a bug: called as the recalibration's and the heal's jobs, math.sqrt
    # raises a TypeError in the worker process.
    monkeypatch.setattr(recalibration, 'recalibrate_detached', math.sqrt)
    answer = graph.call(io.recalibrate, Trigger.Request())
    assert answer is not None and not answer.success
    assert answer.message.startswith('recalibration failed: unexpected TypeError: '), \
        answer.message
    monkeypatch.undo()
    answer = graph.call(io.recalibrate, Trigger.Request())
    assert answer is not None and answer.success, answer and answer.message
    monkeypatch.setattr(heal, 'heal_detached', math.sqrt)
    answer = graph.call(heal_client, Trigger.Request())
    assert answer is not None and not answer.success
    assert answer.message.startswith('heal failed: unexpected TypeError: '), answer.message
    monkeypatch.undo()
    answer = graph.call(heal_client, Trigger.Request())
    assert answer is not None and not answer.success   # no check dwells yet: refused, said why
    assert 'check dwells' in json.loads(answer.message)['message'], answer.message


def test_solver_shares_remappings_but_not_a_rename(graph, tmp_path):
    node = graph.add(CalibratorNode(
        parameter_overrides=[Parameter('data_dir', value=str(tmp_path))],
        cli_args=['--ros-args', '-r', '__node:=roof_cal', '-r',
                  'calibrator/recalibrate:=roof_cal/recalibrate']))
    assert node.get_name() == 'roof_cal' and node.solver_node.get_name() == 'roof_cal_solver'
    assert node.commands_node.get_name() == 'roof_cal_commands'
    client = graph.helper.create_client(Trigger, 'roof_cal/recalibrate')
    answer = graph.call(client, Trigger.Request())
    assert not answer.success and '0 samples stored' in answer.message


def test_companion_arguments_drop_only_renames():
    from calib_ros.ros.framework.executable import companion_arguments
    argv = ['calibrator', '--ros-args', '-r', '__node:=a', '-r', '__ns:=/robot', '-p', 'x:=1',
            '--remap', 'joint_states:=js', '-r', 'calibrator:__node:=b', '--', '-r', 'y:=z']
    assert companion_arguments(argv) == ['--ros-args', '-r', '__ns:=/robot', '-r',
                                         'joint_states:=js']
    assert companion_arguments(['calibrator']) == []


def test_a_worse_model_never_replaces_the_active_one(graph, tmp_path):
    _preload(tmp_path / 'data')
    node = _calibrator(graph, tmp_path)
    io = _Io(graph)
    first = graph.call(io.recalibrate, Trigger.Request())
    assert first.success, first.message
    model_id = json.loads(first.message)['model_id']
    active = (tmp_path / 'data' / 'model.json').read_bytes()
    # A hopeless configuration: one generation of two individuals, one hidden node.
    assert all(r.successful for r in node.set_parameters([
        Parameter('elga_pop_size', value=2), Parameter('elga_generations', value=1),
        Parameter('relm_hidden_nodes', value=1), Parameter('seed', value=0)]))
    second = graph.call(io.recalibrate, Trigger.Request())
    assert not second.success
    assert second.message.startswith(f'kept model {model_id}: the new model')
    assert 'validates worse on the same held-out poses' in second.message
    assert node.active_model()[0] == model_id
    assert (tmp_path / 'data' / 'model.json').read_bytes() == active
    assert [p.stem for p in (tmp_path / 'data' / 'models').iterdir()] == [model_id]


def test_not_even_the_first_model_is_activated_if_it_validates_worse_than_the_nominal(
        graph, tmp_path):
    # The design arm measured with 2 mm of noise: nothing to calibrate. The paper's stages
    # (no gate) with a RELM of 140 nodes and almost no penalty fit the noise and lose on the
    # held-out poses.
    robot = RoofBolterTwin().kinematics
    rng = np.random.default_rng(5)
    low, high = robot.joint_limits.T
    store = SampleStore(tmp_path / 'data' / 'samples.sqlite3')
    for i, reading in enumerate(rng.uniform(low, high, size=(40, robot.n_joints))):
        point = robot.position(reading[None])[0] + rng.normal(0.0, 2e-3, 3)
        store.append(Sample(i * NS, i * NS + NS, reading, point, 11, 10, 'auto', 1e-4))
    store.close()
    node = _calibrator(graph, tmp_path, relm_lambda=1e-6, seed=0, paper_stages=True)
    io = _Io(graph)
    answer = graph.call(io.recalibrate, Trigger.Request())
    assert not answer.success
    assert answer.message.startswith('not activated: the new model elga-relm-')
    assert 'validates worse than the rigid fit on the held-out poses' in answer.message
    assert 'no model active' in answer.message
    assert node.active_model() == ('', None)
    assert not (tmp_path / 'data' / 'model.json').exists()


def test_a_corrupt_active_model_is_reported_and_the_last_good_one_loads(graph, tmp_path):
    _preload(tmp_path / 'data')
    node = _calibrator(graph, tmp_path)
    io = _Io(graph)
    answer = graph.call(io.recalibrate, Trigger.Request())
    assert answer.success, answer.message
    model_id = json.loads(answer.message)['model_id']
    graph.remove(node)
    path = tmp_path / 'data' / 'model.json'
    path.write_bytes(path.read_bytes()[:200])    # cut off, as a full disk would leave it
    restarted = _calibrator(graph, tmp_path)
    assert restarted.active_model()[0] == model_id
    assert restarted.session.rejected['model_file_invalid'] == 1


def test_method_b_chosen_at_run_time_replaces_elga_relm_when_it_validates_better(
        graph, tmp_path):
    _preload(tmp_path / 'data')
    node = _calibrator(graph, tmp_path)
    io = _Io(graph)
    first = graph.call(io.recalibrate, Trigger.Request())
    assert first.success, first.message
    assert all(r.successful for r in node.set_parameters([
        Parameter('method', value='adjoint-ridge'), Parameter('adjoint_degree', value=2)]))
    second = graph.call(io.recalibrate, Trigger.Request())
    assert second.success, second.message
    report = json.loads(second.message)
    assert report['method'] == 'adjoint-ridge' and report['better_than_incumbent']
    # The twin's protocol moves every joint; what the constant errors could not identify
    # above the noise may be said, and what of the joints' limits the campaign left out.
    assert not [text for text in report['warnings'] if text.startswith('the poses hold')]
    assert all('cannot be identified above the noise' in text or
               text.startswith('the campaign covered only part of the range of')
               for text in report['warnings'])
    assert report['beyond_campaign']['predicted_rmse_beyond_m'] > 0
    # Every field of the answer is documented.
    documented = set()
    for page_name in ('calibrator_report.md', 'calibrator_recalibrate.md'):
        documented |= set(re.findall(r'`(\w+)`', (ROOT / 'msg_docs' / page_name).read_text(
            encoding='utf-8')))
    assert set(report) <= documented, set(report) - documented
    # Every recalibration leaves its HTML report with the figures in data_dir/reports,
    # written after the answer.
    page = Path(report['report_html'])
    assert page.parent == tmp_path / 'data' / 'reports' / report['model_id']
    assert graph.spin_until(page.exists, 60.0)
    assert 'Errors (Table 4)' in page.read_text(encoding='utf-8')
    assert (page.parent / 'distance_histograms.png').stat().st_size > 10_000
    assert report['after']['rmse_total'] < report['incumbent_after']['rmse_total']
    assert node.active_model()[0] == report['model_id']
    assert node.active_model()[1]['method'] == 'adjoint-ridge'
    document = json.loads((tmp_path / 'data' / 'model.json').read_text(encoding='utf-8'))
    assert document['method'] == 'adjoint-ridge'
    result = node.set_parameters([Parameter('adjoint_inputs', value='torques')])[0]
    assert not result.successful


def test_a_target_point_gets_the_compensated_joint_command(graph, tmp_path):
    _preload(tmp_path / 'data')
    node = _calibrator(graph, tmp_path)
    helper = graph.helper
    targets = helper.create_publisher(PointStamped, 'calibrator/target', qos.SENSOR_OUTPUT)
    commands = []
    helper.create_subscription(JointState, 'calibrator/compensated_command', commands.append,
                               qos.SENSOR_INPUT)
    io = _Io(graph)
    assert graph.spin_until(lambda: targets.get_subscription_count() > 0)
    # Before any model: counted, nothing published.
    targets.publish(array_to_point(NS, [3.5, 0.2, 1.8], 'base_link'))
    assert graph.spin_until(
        lambda: io.diagnostics().get('rejected/calibrator/target:no_model') == '1', 5.0)
    assert graph.call(io.recalibrate, Trigger.Request()).success
    targets.publish(array_to_point(2 * NS, [3.5, 0.2, 1.8], 'base_link'))
    targets.publish(array_to_point(3 * NS, [30.0, 0.0, 0.0], 'base_link'))   # out of reach
    assert graph.spin_until(lambda: len(commands) == 1, 10.0)
    assert stamp_to_ns(commands[0].header.stamp) == 2 * NS
    command = joint_state_to_array(commands[0], JOINT_NAMES)[1]
    model = model_from_document(node.active_model()[1], node.kinematics)
    np.testing.assert_allclose(model.predict(command[None])[0], [3.5, 0.2, 1.8], atol=1e-4)
    assert graph.spin_until(
        lambda: io.diagnostics().get('rejected/calibrator/target:unreachable') == '1', 10.0)


def test_corrected_poses_carry_their_predicted_covariance(graph, tmp_path):
    from geometry_msgs.msg import PoseWithCovarianceStamped
    twin = _preload(tmp_path / 'data')
    node = _calibrator(graph, tmp_path)
    assert all(r.successful for r in node.set_parameters([Parameter('method', value='lm-relm')]))
    received = []
    graph.helper.create_subscription(PoseWithCovarianceStamped, 'calibrator/corrected_pose_cov',
                                     received.append, qos.SENSOR_INPUT)
    io = _Io(graph)
    assert io.matched()
    assert graph.call(io.recalibrate, Trigger.Request()).success
    reading = twin.acquire().readings[0]
    io.joints.publish(array_to_joint_state(5 * NS, reading, JOINT_NAMES))
    assert graph.spin_until(lambda: received, 5.0)
    covariance = np.asarray(received[0].pose.covariance).reshape(6, 6)
    position = covariance[:3, :3]
    # A few millimetres, symmetric, positive definite; orientation marked not estimated.
    assert np.allclose(position, position.T) and np.all(np.linalg.eigvalsh(position) > 0)
    assert 1e-3 < np.sqrt(np.trace(position) / 3) < 1e-2
    assert covariance[3, 3] == 1e6 and received[0].header.stamp.sec == 5
