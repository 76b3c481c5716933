# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""The warm worker process: jobs in order, its priority, a close that does not wait, on demand."""

from concurrent.futures import ThreadPoolExecutor
import math
import os
import signal
import time

from calib_ros.worker import OnDemandWorker, Worker, WorkerDied
import pytest


@pytest.mark.process
def test_a_background_worker_runs_at_its_niceness_and_answers_in_order():
    worker = Worker(name='test-curve', nice=19)
    try:
        assert os.getpriority(os.PRIO_PROCESS, worker.pid) == 19
        futures = [worker.submit(pow, 2, n) for n in range(5)]
        assert [future.result(timeout=30) for future in futures] == [1, 2, 4, 8, 16]
    finally:
        worker.close()


@pytest.mark.process
def test_a_failing_job_raises_its_exception_with_where_the_worker_raised_it():
    worker = Worker(name='test-fault')
    try:
        with pytest.raises(ValueError, match='math domain error') as raised:
            worker.submit(math.sqrt, -1.0).result(timeout=30)
        assert raised.value.worker_traceback.startswith('Traceback (most recent call last)')
        assert 'ValueError: math domain error' in raised.value.worker_traceback
        assert worker.submit(pow, 2, 3).result(timeout=30) == 8   # and it serves on
    finally:
        worker.close()


@pytest.mark.process
def test_close_without_waiting_ends_a_long_job_and_fails_what_was_queued():
    worker = Worker(name='test-close')
    running = worker.submit(time.sleep, 60)
    queued = worker.submit(pow, 2, 3)
    started = time.monotonic()
    worker.close(timeout=0.0)
    assert time.monotonic() - started < 5.0
    assert not worker.alive()
    for future in (running, queued):
        with pytest.raises(WorkerDied):
            future.result(timeout=5)


@pytest.mark.process
def test_an_on_demand_worker_starts_when_first_needed_once_again_if_killed_never_after_close():
    worker = OnDemandWorker(name='test-on-demand')
    assert not worker.started
    try:
        # Eight threads ask at once: one worker answers them all, and it outlives the
        # thread that started it (the pool's threads have ended here).
        with ThreadPoolExecutor(8) as pool:
            pids = set(pool.map(lambda _: worker.submit(os.getpid).result(timeout=60),
                                range(8)))
        assert worker.started and len(pids) == 1 and os.getpid() not in pids
        first = pids.pop()
        time.sleep(0.5)
        assert worker.submit(os.getpid).result(timeout=60) == first
        # A job under way when the worker is killed fails with the signal's exit code, and
        # the answer thread reaps the worker (the pipe closes before the process is a zombie).
        running = worker.submit(time.sleep, 60)
        os.kill(first, signal.SIGKILL)
        with pytest.raises(WorkerDied, match=f'exit code -{signal.SIGKILL}'):
            running.result(timeout=30)
        assert not os.path.exists(f'/proc/{first}')
        second = worker.submit(os.getpid).result(timeout=60)
        assert second != first
    finally:
        worker.close()
    assert not os.path.exists(f'/proc/{second}')
    worker.start()
    with pytest.raises(WorkerDied):
        worker.submit(os.getpid).result(timeout=5)
