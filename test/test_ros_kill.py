# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Signals: SIGKILL mid-collection or mid-recalibration loses nothing; SIGINT always stops."""

import itertools
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

from calib_ros.kinematics.roof_bolter import JOINT_NAMES
from calib_ros.ros.calibrator.campaign import CURVE_NICE
from calib_ros.ros.framework.executable import STACK_DUMP_SIGNAL
from calib_ros.ros.nodes.calibrator import WORKER_PRELOAD
from calib_ros.ros.wire import qos
from calib_ros.workflow.model_io import read_document
from calib_ros.workflow.sample_store import SampleStore
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from ros_harness import acknowledged, DISCOVERY_S, Dwells, worker_pids
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

BIN = Path(sys.executable).parent


def _start(tmp_path, name):
    log = open(tmp_path / name, 'w', encoding='utf-8')
    process = subprocess.Popen([str(BIN / 'calibrator'), '--ros-args', '-p',
                                f'data_dir:={tmp_path / "data"}'],
                               stdout=log, stderr=subprocess.STDOUT)
    return process, log


def test_sigkill_mid_collection_loses_no_acknowledged_sample(tmp_path, graph):
    process, log = _start(tmp_path, 'first.log')
    dwells = Dwells(graph, JOINT_NAMES)
    dwells.wait_for_calibrator()
    killed = False
    for _ in range(40):
        dwells.send()
        log.flush()
        if not killed and len(acknowledged(tmp_path / 'first.log')) >= 8:
            process.send_signal(signal.SIGKILL)   # mid-collection: dwells are still coming
            killed = True
    process.wait(timeout=10)
    log.close()
    assert killed, 'the calibrator never acknowledged 8 samples'
    stored = acknowledged(tmp_path / 'first.log')
    store = SampleStore(tmp_path / 'data' / 'samples.sqlite3')
    try:
        assert len(store) >= max(stored)
        positions = store.dataset().positions
        # Every acknowledged sample is there, whole.
        np.testing.assert_allclose(positions[:max(stored), 0],
                                   3.0 + 0.01 * np.arange(max(stored)))
    finally:
        store.close()
    # A restarted calibrator continues with them. (It says so in its first log line: a
    # service call could reach the killed process's endpoint, which DDS lists until its
    # lease runs out.)
    restarted, log = _start(tmp_path, 'second.log')
    try:
        def started():
            return re.search(r'(\d+) samples stored',
                             (tmp_path / 'second.log').read_text(encoding='utf-8'))
        assert graph.spin_until(started, DISCOVERY_S)
        assert int(started().group(1)) >= max(stored)
    finally:
        restarted.send_signal(signal.SIGINT)
        restarted.wait(timeout=10)
        log.close()


def _cpu_seconds(pid) -> float:
    """Return the CPU time (user and system) that process ``pid`` has used, s."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _alive(pid) -> bool:
    """Return whether ``pid`` runs (a zombie, dead but not reaped, does not)."""
    try:
        status = Path(f'/proc/{pid}/status').read_text()
    except FileNotFoundError:
        return False
    return '\nState:\tZ' not in status


def _set_parameters(graph, node, values):
    client = graph.helper.create_client(SetParameters, f'{node}/set_parameters')
    request = SetParameters.Request()
    for name, value in values.items():
        request.parameters.append(ParameterMsg(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_INTEGER, integer_value=value)))
    results = graph.call(client, request).results
    assert all(result.successful for result in results), results


def test_sigkill_mid_recalibration_keeps_the_previous_model(tmp_path, graph):
    from test_ros_calibrator import _preload
    _preload(tmp_path / 'data')
    process, log = _start(tmp_path, 'first.log')
    model_path = tmp_path / 'data' / 'model.json'
    try:
        recalibrate = graph.helper.create_client(Trigger, 'calibrator/recalibrate')
        answer = graph.call(recalibrate, Trigger.Request(), timeout_s=60.0)
        assert answer.success, answer.message
        model_id = json.loads(answer.message)['model_id']
        before = model_path.read_bytes()
        # A solve long enough to be killed in the middle of it.
        _set_parameters(graph, 'calibrator', {'elga_pop_size': 4000,
                                              'elga_generations': 5000})
        recalibrate.call_async(Trigger.Request())
        deadline = time.monotonic() + 1.5
        graph.spin_until(lambda: time.monotonic() > deadline, 5.0)
        workers = worker_pids(process.pid)
        assert workers, 'the solve runs in a worker process'
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=10)
        # The worker dies with the calibrator: no solve outlives it and loads the machine.
        deadline = time.monotonic() + 5.0
        while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(_alive(pid) for pid in workers)
    finally:
        log.close()
    assert model_path.read_bytes() == before
    assert read_document(model_path)['model']['settings']['pop_size'] == 30
    leftovers = [p.name for p in model_path.parent.iterdir() if p.name.startswith('.')]
    restarted, log = _start(tmp_path, 'second.log')
    try:
        assert graph.spin_until(lambda: 'loaded model' in (tmp_path / 'second.log').read_text(
            encoding='utf-8'), DISCOVERY_S)
        assert f'loaded model {model_id}' in (tmp_path / 'second.log').read_text(
            encoding='utf-8')
    finally:
        restarted.send_signal(signal.SIGINT)
        restarted.wait(timeout=10)
        log.close()
    # A write that was cut off leaves at most its temporary file, never a half model.
    assert all(name.endswith('.tmp') for name in leftovers)


def _catches_sigint(pid) -> bool:
    """Return whether process ``pid`` has a handler for SIGINT (bit 2 of SigCgt)."""
    status = Path(f'/proc/{pid}/status').read_text(encoding='utf-8')
    caught = int(re.search(r'^SigCgt:\s*([0-9a-f]+)$', status, re.MULTILINE).group(1), 16)
    return bool(caught & (1 << (signal.SIGINT - 1)))


def _until_logged(log_path, process, text, deadline) -> None:
    """Wait until ``text`` is in the node's log, failing if it ends or ``deadline`` passes."""
    while text not in log_path.read_text(encoding='utf-8'):
        assert time.monotonic() < deadline and process.poll() is None, \
            log_path.read_text(encoding='utf-8')
        time.sleep(0.1)


@pytest.mark.parametrize('phase', ['importing', 'running'])
def test_sigint_stops_a_node_started_with_sigint_ignored(tmp_path, phase):
    # A background job of a non-interactive shell starts with SIGINT ignored. rclpy.init
    # handles it from then on; the entry point must from before the imports that precede it.
    log_path = tmp_path / 'node.log'
    with open(log_path, 'w', encoding='utf-8') as log:
        process = subprocess.Popen(
            ['bash', '-c', 'trap "" INT; exec "$0" "$@"', str(BIN / 'joint_state_node'),
             '--ros-args', '-p', 'real_time_factor:=30.0'], stdout=log, stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + 30.0
            if phase == 'importing':
                while not _catches_sigint(process.pid):
                    assert time.monotonic() < deadline and process.poll() is None
                    time.sleep(0.002)
                # The handler is there before rclpy is even loaded (imports take a second).
                assert 'rclpy' not in Path(f'/proc/{process.pid}/maps').read_text(
                    encoding='utf-8')
            else:
                _until_logged(log_path, process, 'twin source', deadline)
            process.send_signal(signal.SIGINT)
            returncode = process.wait(timeout=20)
        finally:
            if process.poll() is None:
                process.kill()
    # 130: stopped while importing; 0: a clean shutdown of the running node.
    assert returncode == (130 if phase == 'importing' else 0), log_path.read_text(
        encoding='utf-8')


def test_sigusr1_prints_where_a_running_node_waits_and_it_runs_on(tmp_path):
    # kill -USR1: how a node that hangs on the machine shows where, without being stopped
    # (every Python thread's stack; joint_state_node has one).
    log_path = tmp_path / 'node.log'
    with open(log_path, 'w', encoding='utf-8') as log:
        process = subprocess.Popen(
            [str(BIN / 'joint_state_node'), '--ros-args', '-p', 'real_time_factor:=30.0'],
            stdout=log, stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + 30.0
            _until_logged(log_path, process, 'twin source', deadline)
            # Logged while it configures: on a loaded machine the first dump may come before
            # the executor spins, and shows the configuration. It is asked again until a dump
            # shows the spin (each ends with the main thread's module frame).
            for dumps in itertools.count(1):
                process.send_signal(STACK_DUMP_SIGNAL)
                while log_path.read_text(encoding='utf-8').count(' in <module>') < dumps:
                    assert time.monotonic() < deadline and process.poll() is None
                    time.sleep(0.1)
                text = log_path.read_text(encoding='utf-8')
                dump = text[text.rindex('Current thread 0x'):]
                if 'in spin' in dump or time.monotonic() > deadline:
                    break
                time.sleep(0.2)
            time.sleep(0.5)
            assert process.poll() is None   # it runs on
            process.send_signal(signal.SIGINT)
            returncode = process.wait(timeout=20)
        finally:
            if process.poll() is None:
                process.kill()
    text = log_path.read_text(encoding='utf-8')
    # The main thread's stack, where it waits: in the executor's spin, under run_node.
    assert 'in spin' in dump and dump.index('in spin') < dump.index('in run_node'), dump
    assert returncode == 0, text


@pytest.fixture(scope='module')
def slow_signal_thread(tmp_path_factory):
    """Return a preload library that makes rclpy's signal thread slow (slow_signal_thread.c)."""
    library = tmp_path_factory.mktemp('preload') / 'slow_signal_thread.so'
    subprocess.run(['gcc', '-shared', '-fPIC', '-o', str(library),
                    str(Path(__file__).resolve().parent / 'slow_signal_thread.c'), '-ldl'],
                   check=True)
    return library


def test_sigint_while_rclpy_is_still_handling_it_stops_cleanly(tmp_path, graph,
                                                               slow_signal_thread):
    # rclpy handles a signal on a thread of its own that triggers every executor's guard
    # condition; made slow, it is still at it when the clean-up starts. Clean-ups that shut
    # their executors down at once died of SIGSEGV here: the calibrator in its first run, the
    # recorder in 3 of 5 (and the calibrator once in CI, unaided).
    env = {**os.environ, 'LD_PRELOAD': str(slow_signal_thread)}
    # The recorder starts once its topic has a publisher.
    graph.helper.create_publisher(JointState, 'joint_states', qos.SENSOR_OUTPUT)
    # The calibrator in a namespace of its own: another test's services may still be listed.
    runs = {'calibrator': [str(BIN / 'calibrator'), '--ros-args', '-r', '__ns:=/lagging',
                           '-p', f'data_dir:={tmp_path / "data"}', '-p', 'input_poll_hz:=200.0']}
    runs.update({f'record-{run}': [sys.executable, '-m', 'calib_ros', 'record', '--out',
                                   str(tmp_path / f'bag{run}'), '--topics', 'joint_states']
                 for run in range(2)})
    for name, command in runs.items():
        log_path = tmp_path / f'{name}.log'
        with open(log_path, 'w', encoding='utf-8') as log:
            process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env)
            try:
                if name == 'calibrator':
                    # Both executors spin: both nodes answer (with no samples, that they cannot).
                    for service in ('capture', 'recalibrate'):
                        client = graph.helper.create_client(
                            Trigger, f'/lagging/calibrator/{service}')
                        assert graph.call(client, Trigger.Request()) is not None, service
                else:
                    assert graph.spin_until(
                        lambda: 'recording' in log_path.read_text(encoding='utf-8'), 60.0)
                process.send_signal(signal.SIGINT)
                returncode = process.wait(timeout=30)
            finally:
                if process.poll() is None:
                    process.kill()
        assert returncode == 0, f'{name}: {log_path.read_text(encoding="utf-8")}'


@pytest.mark.parametrize('inputs', [[], ['-p', 'input_thread:=false'],
                                    ['-p', 'input_poll_hz:=200.0']],
                         ids=['input thread', 'executor', 'polled'])
def test_ctrl_c_of_the_process_group_mid_solve_stops_everything_quietly(tmp_path, graph, inputs):
    # A terminal's Ctrl-C reaches every process of the group: the calibrator (with its input
    # thread, or not) and its worker.
    from test_ros_calibrator import _preload
    _preload(tmp_path / 'data')
    log_path = tmp_path / 'calibrator.log'
    with open(log_path, 'w', encoding='utf-8') as log:
        process = subprocess.Popen(
            [str(BIN / 'calibrator'), '--ros-args', '-p', f'data_dir:={tmp_path / "data"}',
             '-p', 'elga_pop_size:=4000', '-p', 'elga_generations:=5000', *inputs],
            stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            recalibrate = graph.helper.create_client(Trigger, 'calibrator/recalibrate')
            assert recalibrate.wait_for_service(timeout_sec=60.0)
            assert graph.spin_until(
                lambda: len(worker_pids(process.pid, WORKER_PRELOAD)) == 1, 30.0), \
                'the solve runs in a worker process'
            solvers = worker_pids(process.pid, WORKER_PRELOAD)
            workers = worker_pids(process.pid)
            assert os.getpriority(os.PRIO_PROCESS, solvers[0]) == 0
            # The learning curve's may run beside it, at the lowest priority, which its parent
            # sets just after starting it (calib_ros.worker, os.setpriority).
            assert graph.spin_until(lambda: all(
                os.getpriority(os.PRIO_PROCESS, pid) == CURVE_NICE
                for pid in set(workers) - set(solvers)), 5.0)
            started = _cpu_seconds(solvers[0])
            recalibrate.call_async(Trigger.Request())
            # Mid-solve: the worker has worked a second on it.
            assert graph.spin_until(lambda: _cpu_seconds(solvers[0]) > started + 1.0, 120.0)
            os.killpg(process.pid, signal.SIGINT)
            returncode = process.wait(timeout=30)
        finally:
            if process.poll() is None:
                process.kill()
    output = log_path.read_text(encoding='utf-8')
    assert returncode in (0, 130), output
    for noise in ('Traceback', 'resource_tracker', 'leaked', 'SpawnProcess', 'KeyboardInterrupt'):
        assert noise not in output, output
    deadline = time.monotonic() + 5.0
    while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(pid) for pid in workers)


def test_ctrl_c_of_the_demo_stops_it_and_its_nodes_quietly(tmp_path):
    process = subprocess.Popen(
        [sys.executable, '-m', 'calib_ros', 'demo', '--poses', '10', '--repeats', '6', '--out',
         str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True)
    try:
        # Interrupted mid-campaign, once the plan is under way.
        lines = []
        for line in process.stdout:
            lines.append(line)
            if line.startswith('  visit') and int(line.split()[1].split('/')[0]) > 0:
                break
        os.killpg(process.pid, signal.SIGINT)
        out, _ = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    output = ''.join(lines) + out
    assert process.returncode in (0, 130), output
    logs = {name: (tmp_path / f'{name}.log').read_text(encoding='utf-8')
            for name in ('calibrator', 'tracker_bridge', 'joint_state_node')}
    for text in (output, *logs.values()):
        for noise in ('Traceback', 'resource_tracker', 'leaked', 'SpawnProcess'):
            assert noise not in text, text
