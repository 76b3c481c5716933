# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The machine's own faults, live: a full disk, a read-only store, a second calibrator, the OOM.

The calibrator runs as a process with its ``data_dir`` on a small file system of its own: a
tmpfs mounted for the test (as root), filled to the last byte and freed, remounted
read-only. Where the test cannot mount one, the same faults come from the fake of
test/disk_faults.py, installed in the calibrator's process by its ``sitecustomize``. Each
test counts the dwells sent, the samples acknowledged (the log's "sample N stored"), those
stored (read back from the store) and those refused (``store_failed:<cause>``).
"""

import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

from calib_ros.kinematics.roof_bolter import JOINT_NAMES
from calib_ros.ros.wire import qos
from calib_ros.workflow.sample_store import SampleStore
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
import pytest
from ros_harness import (
    acknowledged, CalibratorWatch, Dwells, stored_campaign, worker_pids)
from std_srvs.srv import Trigger

TEST_DIR = Path(__file__).resolve().parent


class SmallDisk:
    """
    A small file system of the test's own at ``path``: a tmpfs where the test may mount one.

    ``fill()`` takes its last byte, ``free()`` gives the room back, ``read_only()`` remounts
    it read-only. Without a mount (not root), ``fake`` is set: the faults are the file
    ``fault`` that test/disk_faults.py reads in the processes given :meth:`environment`.
    """

    def __init__(self, path, size='2m'):
        self.path = Path(path)
        self.path.mkdir(parents=True)
        self.fault = self.path.parent / 'disk_fault'
        mounted = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={size}', 'tmpfs',
                                  str(self.path)], capture_output=True, check=False)
        self.fake = mounted.returncode != 0
        self._filler = self.path / 'filler'

    def environment(self) -> dict:
        """Return the environment of a process that uses this disk."""
        if not self.fake:
            return {}
        return {'PYTHONPATH': os.pathsep.join(
            [str(TEST_DIR / 'fault_site'), os.environ.get('PYTHONPATH', '')]),
            'CALIB_ROS_DISK_FAULT': str(self.fault)}

    def fill(self):
        """Take every byte left."""
        if self.fake:
            self.fault.write_text('full', encoding='utf-8')
            return
        with open(self._filler, 'ab', buffering=0) as filler:
            for size in (65536, 4096, 512, 1):   # the last blocks, ever smaller
                try:
                    while True:
                        filler.write(b'\0' * size)
                except OSError:
                    pass

    def free(self):
        """Give the room back."""
        if self.fake:
            self.fault.write_text('', encoding='utf-8')
            return
        self._filler.unlink(missing_ok=True)

    def read_only(self):
        """Make the file system read-only."""
        if self.fake:
            self.fault.write_text('read_only', encoding='utf-8')
            return
        subprocess.run(['mount', '-o', 'remount,ro', str(self.path)], check=True)

    def close(self):
        """Unmount it."""
        if not self.fake:
            subprocess.run(['umount', '-l', str(self.path)], check=False)


@pytest.fixture
def small_disk(tmp_path):
    disk = SmallDisk(tmp_path / 'disk')
    yield disk
    disk.close()


class Calibrator:
    """A calibrator process of the test (its exit status is the test's to check)."""

    def __init__(self, tmp_path, disk, name='calibrator', **parameters):
        self.log_path = tmp_path / f'{name}.log'
        self._log = open(self.log_path, 'w', encoding='utf-8')
        command = [str(Path(sys.executable).parent / 'calibrator'), '--ros-args']
        for key, value in {'seed': 0, 'max_stamp_future_s': 0.0, 'min_samples': 8,
                           'plan_learning_curve': False, **parameters}.items():
            text = str(value).lower() if isinstance(value, bool) else str(value)
            command += ['-p', f'{key}:={text}']
        self.process = subprocess.Popen(command, stdout=self._log, stderr=subprocess.STDOUT,
                                        env={**os.environ, **disk.environment()})

    def log(self) -> str:
        """Return the log so far."""
        return self.log_path.read_text(encoding='utf-8', errors='replace')

    def acknowledged(self) -> list:
        """Return the ids of the samples the calibrator said it stored."""
        return acknowledged(self.log_path)

    def stop(self) -> int:
        """Stop it with SIGINT; return its exit status."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
        try:
            return self.process.wait(timeout=30)
        finally:
            if self.process.poll() is None:
                self.process.kill()
            self._log.close()


def _watch(graph):
    """Return the diagnostics' newest status, and the corrected poses' arrival times."""
    statuses, poses = [], []
    graph.helper.create_subscription(
        DiagnosticArray, 'diagnostics', lambda message: statuses.append(message.status[0]),
        qos.DIAGNOSTICS)
    graph.helper.create_subscription(PoseStamped, 'calibrator/corrected_pose',
                                     lambda message: poses.append(time.monotonic()),
                                     qos.POSE_OUTPUT)
    return statuses, poses


def _values(statuses) -> dict:
    return {item.key: item.value for item in statuses[-1].values} if statuses else {}


def _failed(statuses, cause) -> int:
    return int(_values(statuses).get(f'store_failed:{cause}', 0))


def test_a_full_disk_never_stops_the_calibrator_and_loses_no_acknowledged_sample(
        tmp_path, graph, small_disk):
    # An earlier model that any recalibration beats (the design, placed), so that each one
    # comes to writing its model file.
    data_dir = small_disk.path / 'data'
    twin = stored_campaign(tmp_path / 'earlier', poses=20, method='rigid')
    data_dir.mkdir()
    shutil.copy(tmp_path / 'earlier' / 'model.json', data_dir / 'model.json')
    model_before = (data_dir / 'model.json').read_bytes()
    small_disk.fill()
    calibrator = Calibrator(tmp_path, small_disk, data_dir=data_dir)
    statuses, poses = _watch(graph)
    dwells = Dwells(graph, JOINT_NAMES, twin)
    try:
        # Full at start: the calibrator runs, without a store, and says so.
        dwells.wait_for_calibrator()
        dwells.send(4)
        assert graph.spin_until(lambda: _failed(statuses, 'full') == 4, 30.0), _values(statuses)
        status = statuses[-1]
        assert status.level == DiagnosticStatus.ERROR
        assert status.message.startswith('not storing: the disk is full'), status.message
        assert _values(statuses)['store'] == 'not storing: full'
        assert calibrator.process.poll() is None and poses   # corrected poses go on
        assert calibrator.acknowledged() == []
        # Room again: storing resumes by itself.
        small_disk.free()
        dwells.send(10)
        assert graph.spin_until(lambda: len(calibrator.acknowledged()) == 10, 30.0)
        assert graph.spin_until(lambda: _values(statuses).get('store') == 'writing', 10.0)
        # Full again mid-campaign, and a recalibration meanwhile: its model cannot be
        # written, and the active model stays, whole.
        small_disk.fill()
        dwells.send(3)
        assert graph.spin_until(lambda: _failed(statuses, 'full') == 7, 30.0)
        model_id = _values(statuses)['model_id']
        recalibrate = graph.helper.create_client(Trigger, 'calibrator/recalibrate')
        answer = graph.call(recalibrate, Trigger.Request(), timeout_s=120.0)
        assert not answer.success, answer.message
        assert 'cannot write the model file: the disk is full' in answer.message, answer.message
        assert (data_dir / 'model.json').read_bytes() == model_before
        assert _values(statuses)['model_id'] == model_id
        # Room again: the campaign goes on, and a recalibration is saved and activated.
        small_disk.free()
        dwells.send(4)
        assert graph.spin_until(lambda: len(calibrator.acknowledged()) == 14, 30.0)
        answer = graph.call(recalibrate, Trigger.Request(), timeout_s=120.0)
        assert answer.success, answer.message
        assert (data_dir / 'model.json').read_bytes() != model_before
        assert graph.spin_until(lambda: _values(statuses).get('model_id') ==
                                json.loads(answer.message)['model_id'], 10.0)
        assert calibrator.process.poll() is None
    finally:
        assert calibrator.stop() == 0, calibrator.log()[-3000:]
    # Every dwell sent was stored and acknowledged, or refused and counted; every
    # acknowledged sample is in the store, in order, and nothing else is.
    store = SampleStore(data_dir / 'samples.sqlite3')
    try:
        stored = dwells.of_samples(store.dataset().joints)
    finally:
        store.close()
    assert calibrator.acknowledged() == list(range(1, 15))
    assert stored == [*range(4, 14), *range(17, 21)]
    assert dwells.sent == len(stored) + 7


def test_a_read_only_store_keeps_the_calibrator_up_and_a_second_one_is_refused(
        tmp_path, graph, small_disk):
    data_dir = small_disk.path / 'data'
    twin = stored_campaign(data_dir, poses=20, method='rigid')
    small_disk.read_only()
    calibrator = Calibrator(tmp_path, small_disk, data_dir=data_dir)
    statuses, poses = _watch(graph)
    dwells = Dwells(graph, JOINT_NAMES, twin, seed=1)
    try:
        dwells.wait_for_calibrator()
        dwells.send(3)
        assert graph.spin_until(lambda: _failed(statuses, 'read_only') == 3, 30.0), \
            _values(statuses)
        assert statuses[-1].level == DiagnosticStatus.ERROR
        assert statuses[-1].message.startswith('not storing: the file system is read-only')
        # What is stored is read, and the model works: corrected poses, recalibration.
        assert _values(statuses)['samples_stored'] == '20' and poses
        recalibrate = graph.helper.create_client(Trigger, 'calibrator/recalibrate')
        answer = graph.call(recalibrate, Trigger.Request(), timeout_s=120.0)
        assert not answer.success
        assert 'cannot write the model file: the file system is read-only' in answer.message
        # A second calibrator on the same data_dir is refused at start, with the reason.
        second = Calibrator(tmp_path, small_disk, name='second', data_dir=data_dir)
        status = second.process.wait(timeout=60)
        assert status == 2, second.log()
        assert 'cannot start' in second.log()
        assert 'another calibrator writes to this data directory' in second.log()
        second.stop()
        assert calibrator.process.poll() is None and calibrator.acknowledged() == []
    finally:
        assert calibrator.stop() == 0, calibrator.log()[-3000:]


def test_the_solver_worker_killed_mid_recalibration_is_said_and_the_next_one_works(
        tmp_path, graph, small_disk):
    # The OOM killer ends the worker alone: SIGKILL to it, not to the calibrator.
    data_dir = tmp_path / 'data'
    stored_campaign(data_dir, poses=80, method='rigid')
    calibrator = Calibrator(tmp_path, small_disk, data_dir=data_dir, method='auto')
    watch = CalibratorWatch(graph)
    try:
        assert graph.spin_until(lambda: watch.stored() == 80, 60.0)
        recalibrate = graph.helper.create_client(Trigger, 'calibrator/recalibrate')
        assert recalibrate.wait_for_service(timeout_sec=60.0)
        solve = recalibrate.call_async(Trigger.Request())
        assert graph.spin_until(lambda: bool(worker_pids(calibrator.process.pid)), 30.0)
        graph.spin_until(lambda: solve.done(), 1.0)   # well into the solve
        assert not solve.done(), 'the solve ended before the worker could be killed'
        for pid in worker_pids(calibrator.process.pid):
            os.kill(pid, signal.SIGKILL)
        assert graph.spin_until(solve.done, 60.0)
        answer = solve.result()
        assert not answer.success and 'recalibration failed' in answer.message
        assert 'worker process ended' in answer.message and '-9' in answer.message, \
            answer.message
        again = graph.call(recalibrate, Trigger.Request(), timeout_s=300.0)
        assert again.success or again.message.startswith('kept model'), again.message
        assert json.loads(again.message)['n_samples'] == 80 if again.success else True
        assert calibrator.process.poll() is None
    finally:
        assert calibrator.stop() == 0, calibrator.log()[-3000:]
