# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Model health, RViz markers and the heal, live over DDS: a roof bolter's twin calibrated, knocked.

The three executables run as processes; the twin's mast-pitch sensor is shifted by 5 mrad
half-way through the checks (tracker_bridge's ``twin_knock``), which the calibrator is not
told; ``calibrator/heal`` finds it, and with ``heal: auto`` a second knock is healed by the
calibrator itself. (bench/bench_health.py runs the knock over seeds, and for the iiwa with
Method B; bench/bench_heal.py the heal, with the core alone.)
"""

import json

from calib_ros.ros.wire import qos
from calib_ros.ros.wire.markers import LEVEL_COLOURS, marker_layers, residual_redness
from calib_ros.workflow.health import DRIFTING, HOLDS, LEVELS, NO_LONGER_HOLDS, UNCHECKED
from calib_ros.workflow.model_io import model_from_document, read_document
from calib_ros.workflow.sample_store import SampleStore
from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
import pytest
from ros_harness import KnockedRun
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

#: 5 mrad on the mast pitch: centimetres at the mast end, a few times the model's error.
KNOCK = [0.0, 0.0, 0.0, 0.005, 0.0, 0.0]
CHECKS = 30


def test_a_knocked_twin_turns_the_verdict_the_markers_show_it_and_it_heals(
        tmp_path, graph, processes):
    # No campaign is guided here, so no learning curve is measured beside it.
    run = KnockedRun(graph, processes, tmp_path / 'data', 'roof_bolter', 'elga-relm', seed=1,
                     knock=KNOCK, poses=80, repeats=1, checks=CHECKS, markers_period_s=0.5,
                     markers_residual_scale=10.0, plan_learning_curve=False)
    answer = run.calibrate()
    assert answer.success, answer.message
    model_id = json.loads(answer.message)['model_id']
    checks = run.check_and_knock(model_id)
    # The knock is set once: the checks are unchanged, then knocked.
    assert not checks.after[:checks.first_knocked].any() and \
        checks.after[checks.first_knocked:].all()
    assert len(checks.before()) >= CHECKS and len(checks.since()) >= CHECKS
    # No false alarm on the twin as calibrated (the rate is 1e-3 a test), and the verdict
    # turns after the knock, WARN first, and ERROR stays.
    assert checks.before()[:4] == [UNCHECKED] * 4
    assert set(checks.before()[4:]) == {HOLDS}, checks.before()
    warned, turned = checks.dwells_to({DRIFTING, NO_LONGER_HOLDS}), checks.dwells_to(
        {NO_LONGER_HOLDS})
    assert 0 < warned < turned <= CHECKS, checks.since()
    assert set(checks.since()[turned - 1:]) == {NO_LONGER_HOLDS}

    # calibrator/verify answers with the same verdict and its figures.
    client = graph.helper.create_client(Trigger, 'calibrator/verify')
    verify = graph.call(client, Trigger.Request())
    assert verify.success, verify.message
    health = json.loads(verify.message)
    stored_ids = checks.ids.tolist()
    assert health['model_id'] == model_id and health['verdict'] == NO_LONGER_HOLDS
    assert health['level'] == 'error' and health['checks'] >= len(stored_ids)
    assert health['rms_mm'] > 2 * health['expected_rms_mm'] > 0
    assert health['statistic']['p_value'] <= health['threshold']['error_p'] == 1e-5
    knocked_ids = set(checks.ids[checks.after].tolist())
    assert {worst['sample_id'] for worst in health['worst']} <= knocked_ids
    # The diagnostics say it too.
    assert graph.spin_until(lambda: run.watch.values().get('health/verdict') ==
                            NO_LONGER_HOLDS, 10.0)
    status = run.watch.diagnostics[-1].status[0]
    assert status.level == DiagnosticStatus.ERROR and status.message == NO_LONGER_HOLDS
    # What the campaign left out of the joints' limits, and the error predicted there: in the
    # recalibration's answer, the model file and the diagnostics alike.
    reach = read_document(tmp_path / 'data' / 'model.json')['beyond_campaign']
    assert reach == json.loads(answer.message)['beyond_campaign'] and reach['left_out']
    assert any('beyond the trained ranges the model is predicted at' in text
               for text in json.loads(answer.message)['warnings'])
    values = {item.key: item.value for item in status.values}
    assert values['beyond_campaign/left_out'] == ','.join(reach['left_out'])
    assert float(values['beyond_campaign/predicted_rmse_mm']) == pytest.approx(
        reach['predicted_rmse_beyond_m'] * 1e3, abs=0.006)

    # calibrator/markers (transient local: this late subscriber gets the newest array) show
    # every stored sample, the model's predictions, the residuals and the checks.
    arrays = []
    graph.helper.create_subscription(MarkerArray, 'calibrator/markers', arrays.append,
                                     qos.LATCHED)
    store = SampleStore(tmp_path / 'data' / 'samples.sqlite3', run.robot.joint_names,
                        run.robot.joint_types)
    stored = []

    def markers_show_every_check():
        # The arm holds now; a dwell that was under way may still be stored and checked.
        stored[:] = [store.checks(model_id), store.dataset()]
        return arrays and len(marker_layers(arrays[-1]).get('checks', ((),))[0]) == len(
            stored[0][0]) and len(marker_layers(arrays[-1])['measured'][0]) == len(stored[1])
    assert graph.spin_until(markers_show_every_check, 20.0)
    (_, _, check_points, _, verdicts), dataset = stored
    store.close()
    layers = marker_layers(arrays[-1])
    assert sorted(layers) == ['checks', 'measured', 'predicted', 'residuals']
    assert all(m.header.frame_id == 'base_link' for m in arrays[-1].markers)
    model = model_from_document(read_document(tmp_path / 'data' / 'model.json'), run.robot)
    measured, _ = layers['measured']
    np.testing.assert_allclose(measured, dataset.positions)
    predicted, _ = layers['predicted']
    np.testing.assert_allclose(predicted, model.predict(dataset.joints), atol=1e-9)
    lines, colours = layers['residuals']
    assert len(lines) == 2 * len(dataset)
    np.testing.assert_allclose(lines[0::2], predicted, atol=1e-9)
    np.testing.assert_allclose(lines[1::2] - lines[0::2], 10.0 * (measured - predicted),
                               atol=1e-7)
    redness = residual_redness(np.linalg.norm(measured - predicted, axis=1))
    np.testing.assert_allclose(colours[0::2, 0], redness, atol=1e-6)
    np.testing.assert_allclose(colours[0::2, 1], 1 - redness, atol=1e-6)
    # The knocked checks' residuals are the large ones: redder than the unchanged checks'.
    rows = checks.ids - 1   # the store's ids count from 1, in dataset order
    assert redness[rows[checks.after]].mean() > 2 * redness[rows[~checks.after]].mean()
    points, check_colours = layers['checks']
    np.testing.assert_allclose(points, check_points)
    np.testing.assert_allclose(check_colours[:, :3],
                               [LEVEL_COLOURS[LEVELS[v]] for v in verdicts], atol=1e-6)

    # calibrator/heal: the knock found from the check dwells since the verdict turned, the
    # healed model activated, and its heal kept in the store (over a restart too).
    heal = graph.helper.create_client(Trigger, 'calibrator/heal')
    answer = graph.call(heal, Trigger.Request(), timeout_s=120.0)
    assert answer.success, answer.message
    healed = json.loads(answer.message)
    healed_id = healed['model_id']
    assert healed['change']['kind'] == 'joint_zero' and healed['change']['joint'] == 3
    assert healed['change']['delta'][0] == pytest.approx(KNOCK[3], abs=1.5e-3)
    assert healed['text'].startswith('mast_pitch zero +') and healed['from_model_id'] == model_id
    # The dwells since the change: every knocked check, and of the unchanged ones at most
    # those of the window whose test first turned the verdict.
    used = healed['dwell_ids']
    assert knocked_ids <= set(used) and used == list(range(used[0], used[-1] + 1))
    assert min(knocked_ids) - used[0] < run.watch.window()
    assert graph.spin_until(lambda: run.watch.values().get('model_id') == healed_id, 10.0)
    assert run.watch.values()['health/healed'] == (
        f'healed: model {model_id} -> {healed_id} after {len(healed["dwell_ids"])} check dwells')
    assert (tmp_path / 'data' / 'models' / f'{healed_id}.json').exists()
    assert read_document(tmp_path / 'data' / 'model.json')['method'] == 'healed'
    store = SampleStore(tmp_path / 'data' / 'samples.sqlite3', run.robot.joint_names,
                        run.robot.joint_types)
    try:
        assert store.heal_of(healed_id)['from_model_id'] == model_id
        # The healed model's own checks, of the knocked arm as it is: it holds.
        graph.set_parameters('joint_state_node', after_plan='fresh')
        assert graph.spin_until(lambda: len(store.checks(healed_id)[0]) >= 12, 180.0)
        graph.set_parameters('joint_state_node', after_plan='hold')
        verdicts = store.checks(healed_id)[4]
    finally:
        store.close()
    assert NO_LONGER_HOLDS not in verdicts and verdicts[-1] == HOLDS, verdicts

    # heal: auto. A second knock (the boom lift's zero): once the verdict turns, the
    # calibrator heals by itself, on the dwells since.
    graph.set_parameters('calibrator', heal='auto')
    graph.set_parameters('tracker_bridge',
                         twin_knock=[0.0, 0.005, 0.0, KNOCK[3], 0.0, 0.0])
    graph.set_parameters('joint_state_node', after_plan='fresh')
    assert graph.spin_until(lambda: run.watch.values().get('model_id') not in (
        model_id, healed_id), 240.0), run.watch.values()
    graph.set_parameters('joint_state_node', after_plan='hold')
    assert run.watch.values()['health/healed'].startswith(f'healed: model {healed_id} -> ')
    state = read_document(tmp_path / 'data' / 'model.json')['model']
    assert state['change'] == {'kind': 'joint_zero', 'joint': 1}
    assert state['delta'][0] == pytest.approx(0.005, abs=1.5e-3)
    assert state['inner_method'] == 'healed'   # a heal of the heal: it nests
