# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The managed lifecycle, live: the calibrator executable taken through every transition.

Each state is held while dwells are sent, and what the calibrator published and stored in it
is counted: an unconfigured or inactive calibrator publishes nothing and stores nothing. A
SIGKILL in each state loses no acknowledged sample. (``test_ros2_launch`` drives the same
transitions with the real ``ros2 lifecycle`` and the launch file's bring-up.)
"""

from pathlib import Path
import signal
import subprocess
import sys

from calib_ros.kinematics.roof_bolter import JOINT_NAMES
from calib_ros.ros.wire import qos
from calib_ros.workflow.sample_store import SampleStore
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
import numpy as np
from ros_harness import acknowledged, DISCOVERY_S, Dwells

BIN = Path(sys.executable).parent


def _start(tmp_path, name, *parameters, node):
    log = open(tmp_path / name, 'w', encoding='utf-8')
    arguments = ['-r', f'__node:={node}', '-p', f'data_dir:={tmp_path / "data"}']
    for parameter in parameters:
        arguments += ['-p', parameter]
    process = subprocess.Popen([str(BIN / 'calibrator'), '--ros-args', *arguments],
                               stdout=log, stderr=subprocess.STDOUT)
    return process, log


def _stop(process, log):
    process.send_signal(signal.SIGINT)
    process.wait(timeout=30)
    log.close()


class Lifecycle:
    """
    A calibrator's lifecycle services, as ``ros2 lifecycle`` calls them.

    Each test's calibrator has a node name of its own: DDS lists a killed process's services
    until their lease runs out, and a call made once a stale one is listed could reach no one.
    """

    def __init__(self, graph, node):
        self.graph = graph
        assert graph.spin_until(lambda: node in graph.helper.get_node_names(), DISCOVERY_S)
        self._get = graph.helper.create_client(GetState, f'{node}/get_state')
        self._change = graph.helper.create_client(ChangeState, f'{node}/change_state')

    def state(self) -> str:
        return self.graph.call(self._get, GetState.Request()).current_state.label

    def change(self, transition_id) -> bool:
        request = ChangeState.Request(transition=Transition(id=transition_id))
        return self.graph.call(self._change, request).success


class Published:
    """What the calibrator publishes, counted: poses (nominal: no model yet) and diagnostics."""

    def __init__(self, graph):
        self.poses, self.diagnostics = [], []
        graph.helper.create_subscription(PoseStamped, 'calibrator/nominal_pose',
                                         self.poses.append, qos.POSE_OUTPUT)
        graph.helper.create_subscription(DiagnosticArray, 'diagnostics',
                                         self._on_diagnostics, qos.DIAGNOSTICS)

    def _on_diagnostics(self, message):
        if any(status.name.startswith('calibrator') for status in message.status):
            self.diagnostics.append(message)

    def counts(self) -> tuple:
        return len(self.poses), len(self.diagnostics)


def _nodes(graph) -> set:
    return set(graph.helper.get_node_names())


def _hold(graph, dwells, published, log_path, count=3) -> tuple:
    """Send ``count`` dwells, wait 2.5 s; return (poses, diagnostics, acknowledged) added."""
    before = (*published.counts(), len(acknowledged(log_path)))
    dwells.send(count)
    graph.spin_until(lambda: False, 2.5)   # more than a diagnostics period
    after = (*published.counts(), len(acknowledged(log_path)))
    return tuple(b - a for a, b in zip(before, after))


def test_each_state_publishes_and_stores_only_what_it_should(tmp_path, graph):
    process, log = _start(tmp_path, 'calibrator.log', 'autostart:=false',
                          node='calibrator_states')
    log_path = tmp_path / 'calibrator.log'
    lifecycle, published = Lifecycle(graph, 'calibrator_states'), Published(graph)
    dwells = Dwells(graph, JOINT_NAMES)
    try:
        assert lifecycle.state() == 'unconfigured'
        assert 'calibrator_states_solver' not in _nodes(graph)   # it serves recalibrate
        assert _hold(graph, dwells, published, log_path) == (0, 0, 0)
        assert not (tmp_path / 'data').exists(), 'unconfigured: no store opened'

        assert lifecycle.change(Transition.TRANSITION_CONFIGURE)
        assert lifecycle.state() == 'inactive'
        assert (tmp_path / 'data' / 'samples.sqlite3').exists()
        assert _hold(graph, dwells, published, log_path) == (0, 0, 0)

        assert lifecycle.change(Transition.TRANSITION_ACTIVATE)
        assert lifecycle.state() == 'active'
        # A transition the state has not is refused, and the node lives on.
        assert not lifecycle.change(Transition.TRANSITION_CONFIGURE)
        assert lifecycle.state() == 'active' and process.poll() is None
        dwells.wait_for_calibrator(DISCOVERY_S)
        assert graph.spin_until(lambda: 'calibrator_states_solver' in _nodes(graph), 20.0)
        poses, diagnostics, stored = _hold(graph, dwells, published, log_path, count=4)
        # A dwell is stored once the next one moves the arm away: the last waits.
        assert poses > 0 and diagnostics >= 2 and stored >= 3, (poses, diagnostics, stored)

        assert lifecycle.change(Transition.TRANSITION_DEACTIVATE)
        assert lifecycle.state() == 'inactive'
        graph.spin_until(lambda: False, 1.0)   # what was on the wire arrives
        kept = len(acknowledged(log_path))
        assert _hold(graph, dwells, published, log_path) == (0, 0, 0)

        assert lifecycle.change(Transition.TRANSITION_ACTIVATE)
        dwells.wait_for_calibrator(DISCOVERY_S)
        poses, diagnostics, stored = _hold(graph, dwells, published, log_path, count=4)
        assert poses > 0 and diagnostics >= 2 and stored >= 3, (poses, diagnostics, stored)
        ids = acknowledged(log_path)
        assert ids == list(range(1, len(ids) + 1)) and len(ids) > kept, 'the store went on'

        assert lifecycle.change(Transition.TRANSITION_DEACTIVATE)
        assert lifecycle.change(Transition.TRANSITION_CLEANUP)
        assert lifecycle.state() == 'unconfigured'
        # The data directory is let go: another writer may take it.
        store = SampleStore(tmp_path / 'data' / 'samples.sqlite3', exclusive=True)
        try:
            assert len(store) == len(ids)
        finally:
            store.close()
        assert lifecycle.change(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert lifecycle.state() == 'finalized'
        assert process.poll() is None, 'finalized, the process waits for its signal'
    finally:
        _stop(process, log)
    output = log_path.read_text(encoding='utf-8')
    assert 'Traceback' not in output, output[-3000:]
    assert process.returncode == 0, output[-3000:]


def test_a_configure_that_fails_leaves_the_node_unconfigured_and_saying_why(tmp_path, graph):
    process, log = _start(tmp_path, 'calibrator.log', 'autostart:=false',
                          f'robot:={tmp_path / "missing.yaml"}', node='calibrator_broken')
    lifecycle = Lifecycle(graph, 'calibrator_broken')
    try:
        assert not lifecycle.change(Transition.TRANSITION_CONFIGURE)
        assert lifecycle.state() == 'unconfigured'
        assert process.poll() is None, 'the node stays up for the next attempt'
    finally:
        _stop(process, log)
    output = (tmp_path / 'calibrator.log').read_text(encoding='utf-8')
    assert f"cannot configure: robot: '{tmp_path / 'missing.yaml'}'" in output, output[-2000:]
    assert 'Traceback' not in output, output[-3000:]


def test_sigkill_in_each_state_loses_no_acknowledged_sample(tmp_path, graph):
    dwells = Dwells(graph, JOINT_NAMES)
    acknowledged_ids = []
    for run, state in enumerate(('active', 'unconfigured', 'inactive', 'active')):
        name, node = f'run{run}.log', f'calibrator_{run}'   # a name of its own, as above
        process, log = _start(tmp_path, name, 'autostart:=false', node=node)
        lifecycle = Lifecycle(graph, node)
        try:
            assert lifecycle.state() == 'unconfigured'
            if state != 'unconfigured':
                assert lifecycle.change(Transition.TRANSITION_CONFIGURE)
            if state == 'active':
                assert lifecycle.change(Transition.TRANSITION_ACTIVATE)
                dwells.wait_for_calibrator(DISCOVERY_S)
                # Until it has acknowledged three (a killed one's subscriptions may still be
                # listed, so the first dwells can go unheard), then killed while dwells still
                # come: the newest may be mid-store.
                for _ in range(30):
                    dwells.send()
                    if len(acknowledged(tmp_path / name)) >= 3:
                        break
                assert len(acknowledged(tmp_path / name)) >= 3
                dwells.send(2)
            else:
                dwells.send(2)
            process.send_signal(signal.SIGKILL)
            process.wait(timeout=10)
        finally:
            log.close()
            if process.poll() is None:
                process.kill()
        acknowledged_ids += acknowledged(tmp_path / name)
    store = SampleStore(tmp_path / 'data' / 'samples.sqlite3', exclusive=True)
    try:
        assert len(store) >= max(acknowledged_ids)
        dataset = store.dataset()
    finally:
        store.close()
    # Every acknowledged sample is there, whole: each the dwell of its readings, once, with
    # that dwell's point (10 mm further along x at each dwell).
    of_samples = dwells.of_samples(dataset.joints)
    assert of_samples == sorted(set(of_samples))
    np.testing.assert_allclose(dataset.positions[:, 0], 3.0 + 0.01 * np.asarray(of_samples))
