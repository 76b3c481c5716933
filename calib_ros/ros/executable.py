# Copyright 2026 The calib_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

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


def run_node(node_class, args=None) -> None:
    """
    Build ``node_class()`` and spin it until shutdown; a bad configuration exits with 2.

    The node is built before the ``try``, so a failing constructor is reported as what it is.
    Nodes in its ``companion_nodes`` (the calibrator's solver) spin on executors of their own,
    each in its own thread, so a long callback there never stalls this node.
    """
    # A crash in the middleware (a signal, not an exception) then leaves every thread's
    # Python stack in the node's log, not only an exit status.
    faulthandler.enable()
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
    executors = [SingleThreadedExecutor() for _ in range(1 + len(companions(node)))]
    threads = []
    for executor, companion in zip(executors[1:], companions(node)):
        executor.add_node(companion)
        threads.append(threading.Thread(target=_spin, args=(executor, node.context),
                                        daemon=True))
        threads[-1].start()
    executors[0].add_node(node)
    try:
        executors[0].spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # A SIGINT that shuts the context down while a message is being taken surfaces as a
        # RuntimeError from rclpy; that is a shutdown too. Anything else is a real error.
        if node.context.ok():
            raise
    finally:
        stop_taking_signals()
        for executor in executors:
            executor.shutdown()
        # A callback still running on a companion (a recalibration waiting on its worker)
        # is ended first, or the join below would wait for the solve.
        getattr(node, 'interrupt_work', lambda: None)()
        for thread in threads:
            thread.join(timeout=COMPANION_STOP_S)
        if any(thread.is_alive() for thread in threads):
            # Destroying a node under an executor that still waits on it is a use after
            # free in rcl: leave the nodes to the process's exit instead.
            node.get_logger().error(f'a companion executor did not stop within '
                                    f'{COMPANION_STOP_S:.0f} s; exiting without clean-up')
        else:
            node.destroy_node()
        rclpy.try_shutdown()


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


def companions(node) -> tuple:
    """Return the nodes that ``node`` runs beside itself (spun by executors of their own)."""
    return tuple(getattr(node, 'companion_nodes', ()))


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
