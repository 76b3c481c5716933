# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""Running a node as an executable: init, build, spin, clean up (the demo_nodes_py shape)."""

import faulthandler
import signal
import threading

from calib_ros.errors import CalibRosError
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import uninstall_signal_handlers


#: How long a companion executor's thread may take to stop after its shutdown (s): its
#: callbacks are done by then, so only a loaded machine's scheduling delays it.
COMPANION_STOP_S = 30.0
#: The signal on which a running node prints every thread's Python stack to its stderr (the
#: launch's or the terminal's output) and runs on.
STACK_DUMP_SIGNAL = signal.SIGUSR1


def run_node(node_class, args=None) -> None:
    """
    Build ``node_class()`` and spin it until shutdown; a bad configuration exits with 2.

    The node is built before the ``try``, so a failing constructor (a managed node's
    configure or activate, with ``autostart``) is reported as what it is. At the end its
    work is interrupted (a recalibration waiting on its worker fails at once), then it is
    destroyed, which takes it down through its lifecycle.
    """
    # A crash in the middleware (a signal, not an exception) then leaves every thread's
    # Python stack in the node's log, not only an exit status; and a node that hangs on the
    # machine shows where, without being stopped: ``kill -USR1 <pid>`` (STACK_DUMP_SIGNAL).
    faulthandler.enable()
    faulthandler.register(STACK_DUMP_SIGNAL, all_threads=True)
    rclpy.init(args=args)
    try:
        node = node_class()
    except (CalibRosError, ValueError, OSError) as err:
        rclpy.logging.get_logger(node_class.__name__).fatal(f'cannot start: {err}')
        rclpy.try_shutdown()
        raise SystemExit(2) from err
    except KeyboardInterrupt:
        rclpy.try_shutdown()   # SIGINT while the node was being built: stop, quietly
        return
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # A SIGINT that shuts the context down while a message is being taken surfaces as a
        # RuntimeError from rclpy; that is a shutdown too. Anything else is a real error.
        if node.context.ok():
            raise
    finally:
        stop_taking_signals()
        executor.shutdown()
        getattr(node, 'interrupt_work', lambda: None)()
        node.destroy_node()
        rclpy.try_shutdown()


class CompanionExecutors:
    """
    Companion nodes, each spun by a single-threaded executor in a thread of its own.

    A node's companions (the calibrator's solver and commands) take the callbacks that must
    not wait for each other: a long one on a companion never stalls the node or the others.
    """

    def __init__(self):
        self._running = []   # (executor, thread)

    def start(self, nodes) -> None:
        """Spin each of ``nodes`` on an executor and a thread of its own."""
        for node in nodes:
            executor = SingleThreadedExecutor(context=node.context)
            executor.add_node(node)
            thread = threading.Thread(target=_spin, args=(executor, node.context),
                                      name=f'{node.get_name()}-executor', daemon=True)
            thread.start()
            self._running.append((executor, thread))

    def stop(self, timeout_s=COMPANION_STOP_S) -> bool:
        """Stop the executors once their callbacks end; return whether all did in time."""
        running, self._running = self._running, []
        for executor, _ in running:
            executor.shutdown(timeout_sec=timeout_s)
        for _, thread in running:
            thread.join(timeout=timeout_s)
        return not any(thread.is_alive() for _, thread in running)


def stop_taking_signals() -> None:
    """
    Ignore SIGINT from now on and wait until rclpy has finished handling the last signal.

    Call it first in a clean-up, before any executor or node is shut down. A second Ctrl-C
    (a terminal's, then a supervisor's) must not cut the clean-up short with a traceback, and
    rclpy (Jazzy) handles a signal on a thread of its own that walks the executors' guard
    conditions through raw pointers: an executor shut down meanwhile frees the one that
    thread triggers next, and the process dies of SIGSEGV (test_ros_kill makes that thread
    slow to show it). Uninstalling rclpy's handlers joins that thread; SIGTERM then has its
    default action again, so a supervisor's SIGTERM ends a clean-up that hangs.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    uninstall_signal_handlers()


def companion_arguments(argv) -> list:
    """Return the ROS remapping rules in ``argv`` that a companion node shares: all but names."""
    rules, in_ros_args = [], False
    arguments = iter(argv)
    for argument in arguments:
        if argument == '--ros-args':
            in_ros_args = True
        elif argument == '--':
            in_ros_args = False
        elif in_ros_args and argument in ('-r', '--remap'):
            rule = next(arguments, '')
            if rule.split(':=')[0].split(':')[-1] not in ('__node', '__name'):
                rules += ['-r', rule]
    return ['--ros-args', *rules] if rules else []


def _spin(executor, context):
    try:
        executor.spin()
    except ExternalShutdownException:
        pass
    except RuntimeError:
        # What rclpy raises while a SIGINT shuts the context down (a handle being destroyed)
        # is the shutdown. The executor may have no nodes left by then: the context decides.
        if context.ok():
            raise
