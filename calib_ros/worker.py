# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
A warm worker process for long computations (recalibrations, reports), kept for its parent.

The calibrator cannot fit in its own process: a fit holds the GIL for its whole duration and
would stall the sensor callbacks. :class:`Worker` starts one Python process when it is built
(a fresh interpreter, never a fork of one that runs DDS threads), has it import what it is
asked to in advance (``preload``), and runs the jobs it is given in order, each answered
through a :class:`concurrent.futures.Future`. Unlike a ``ProcessPoolExecutor`` it leaves
nothing behind on a terminal's Ctrl-C:

* the worker runs in a session of its own, so the SIGINT that a terminal sends to its
  foreground process group never reaches it, not even while it starts; its parent alone
  decides when it stops (:meth:`Worker.close`), so no traceback of an interrupted job;
* jobs and answers travel over one pipe (``multiprocessing.connection``), with no semaphore
  for a resource tracker to find leaked;
* the worker kills itself when its parent process dies, so no job outlives the parent.

A worker that dies (killed, out of memory) fails its pending futures with
:class:`WorkerDied`; :meth:`Worker.alive` tells the parent to start another.
:class:`OnDemandWorker` does so: it starts its worker when first asked for, so a parent that
never needs one holds no second interpreter with everything imported.
"""

from concurrent.futures import Future
import importlib
import itertools
from multiprocessing.connection import Connection, Pipe
import os
import select
import signal
import subprocess
import sys
import threading
import time
import traceback

from calib_ros.errors import CalibRosError

#: Where the parent cannot be waited on (no pidfd), how often the worker looks whether it
#: still has its parent (s).
PARENT_POLL_S = 0.2
#: How long the answer thread waits for a worker that closed its pipe to exit (s): for its
#: exit code, before the jobs it did not answer fail.
EXIT_WAIT_S = 5.0


class WorkerDied(CalibRosError):
    """The worker process ended before it answered."""


class Worker:
    """
    One worker process running submitted jobs in order (module docstring).

    ``nice``: the worker's niceness (Linux: 19 runs only when nothing else wants the core).
    """

    def __init__(self, preload=(), name='calib_ros-worker', nice=0):
        self._connection, child = Pipe()
        # The parent's import path, as multiprocessing's spawn passes it on.
        environment = {**os.environ, 'PYTHONPATH': os.pathsep.join(filter(None, sys.path))}
        self._process = subprocess.Popen(
            [sys.executable, '-c', 'from calib_ros.worker import serve; serve()',
             str(child.fileno()), str(os.getpid()), *preload],
            pass_fds=[child.fileno()], stdin=subprocess.DEVNULL, env=environment,
            start_new_session=True)
        child.close()
        if nice:   # background work: yields the cores to everything else of the machine
            os.setpriority(os.PRIO_PROCESS, self._process.pid, nice)
        self._pending = {}
        self._ids = itertools.count()
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, name=f'{name}-answers', daemon=True)
        self._reader.start()

    @property
    def pid(self) -> int:
        """Return the worker's process id."""
        return self._process.pid

    def submit(self, function, *args, **kwargs) -> Future:
        """Run ``function(*args, **kwargs)`` in the worker; return the future of its result."""
        future = Future()
        with self._lock:
            if not self.alive():
                future.set_exception(WorkerDied('the worker process is not running'))
                return future
            job = next(self._ids)
            self._pending[job] = future
            try:
                self._connection.send((job, function, args, kwargs))
            except (OSError, EOFError) as err:
                del self._pending[job]
                future.set_exception(WorkerDied(f'cannot reach the worker process: {err}'))
        return future

    def alive(self) -> bool:
        """Return whether the worker process is running."""
        return self._process.poll() is None

    def _read(self):
        while True:
            try:
                job, ok, value = self._connection.recv()
            except (OSError, EOFError):
                break
            with self._lock:
                future = self._pending.pop(job, None)
            if future is not None:
                if ok:
                    future.set_result(value)
                else:
                    future.set_exception(value)
        with self._lock:
            pending, self._pending = self._pending, {}
        # The pipe closes as the worker exits, before the kernel has made it a zombie: poll()
        # would often find it still running, leave it unreaped and say no exit code.
        try:
            code = self._process.wait(EXIT_WAIT_S)
        except subprocess.TimeoutExpired:
            code = None
        for future in pending.values():
            future.set_exception(WorkerDied(f'the worker process ended (exit code {code}) '
                                            'before it answered'))

    def close(self, timeout=2.0) -> None:
        """Stop the worker: after its current job if that ends within ``timeout``, else now."""
        with self._lock:
            try:
                self._connection.send(None)
            except (OSError, EOFError):
                pass
        try:
            self._process.wait(timeout)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        self._connection.close()
        self._reader.join(timeout)


class OnDemandWorker:
    """
    A :class:`Worker` started when first needed, again if it died, never after close().

    Threads may ask at once: one worker starts. The arguments are :class:`Worker`'s.
    """

    def __init__(self, preload=(), name='calib_ros-worker', nice=0):
        self._arguments = (tuple(preload), name, nice)
        self._lock = threading.Lock()
        self._worker, self._closed = None, False

    @property
    def started(self) -> bool:
        """Return whether a worker was ever started; it may have died since."""
        return self._worker is not None

    def start(self) -> None:
        """Start the worker unless one runs or close() was called (OSError if it cannot)."""
        self._running()

    def _running(self):
        """Return the running worker, started now if none runs; None after close()."""
        with self._lock:
            if self._closed:
                return None
            if self._worker is None or not self._worker.alive():
                self._worker = Worker(*self._arguments)
            return self._worker

    def submit(self, function, *args, **kwargs) -> Future:
        """Run ``function(*args, **kwargs)`` in the worker, started now if none runs."""
        worker = self._running()
        if worker is None:
            future = Future()
            future.set_exception(WorkerDied('the worker was closed: its parent is stopping'))
            return future
        return worker.submit(function, *args, **kwargs)

    def close(self, timeout=2.0) -> None:
        """Stop the worker if one was started (:meth:`Worker.close`); none starts after."""
        with self._lock:
            self._closed = True
            worker = self._worker
        if worker is not None:
            worker.close(timeout)


def fault_report(err) -> tuple:
    """
    Return (answer, log) for a job's exception that is not the package's: a fault, not a refusal.

    The answer names the exception; the log adds where the worker raised it, to report.
    """
    answer = f'unexpected {type(err).__name__}: {err}'
    return answer, f'{answer}\n{getattr(err, "worker_traceback", "")}'.rstrip()


def serve():
    """Run as the worker (``sys.argv``: the pipe's descriptor, the parent's pid, preloads)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the parent says when to stop
    _die_with(int(sys.argv[2]))
    connection = Connection(int(sys.argv[1]))
    for module in sys.argv[3:]:
        importlib.import_module(module)
    while True:
        try:
            message = connection.recv()
        except (OSError, EOFError):
            return
        if message is None:
            return
        job, function, args, kwargs = message
        try:
            answer = (job, True, function(*args, **kwargs))
        except Exception as err:  # noqa: B902 - every failure goes back to the caller
            try:   # where it failed, for the caller's log: a pickled exception has no traceback
                err.worker_traceback = traceback.format_exc()
            except AttributeError:   # an exception type without attributes of its own
                pass
            answer = (job, False, err)
        try:
            connection.send(answer)
        except (OSError, EOFError):
            return
        except Exception as err:  # noqa: B902 - an answer that does not pickle
            connection.send((job, False, WorkerDied(f'the answer could not be sent: {err!r}')))


def _die_with(parent_pid):
    """
    Kill this process when the process ``parent_pid`` ends, so no job outlives it.

    Not prctl's PR_SET_PDEATHSIG: its signal comes when the *thread* that started the worker
    ends, and a worker started from a short-lived thread would die with that thread. A thread
    here waits on a pidfd of the parent (Linux 5.3 and later); without one, it looks every
    :data:`PARENT_POLL_S` whether the parent is still this process's parent.
    """
    def watch():
        try:
            parent = os.pidfd_open(parent_pid)
        except (AttributeError, OSError):   # no pidfd here, or the parent has already gone
            while os.getppid() == parent_pid:
                time.sleep(PARENT_POLL_S)
        else:
            select.select([parent], [], [])
        os.kill(os.getpid(), signal.SIGKILL)
    threading.Thread(target=watch, name='calib_ros-worker-parent', daemon=True).start()
