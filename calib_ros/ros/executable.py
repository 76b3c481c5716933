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

import signal
import threading

from calib_ros.core.errors import CalibRosError
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor


def run_node(node_class, args=None) -> None:
    """
    Build ``node_class()`` and spin it until shutdown; a bad configuration exits with 2.

    The node is built before the ``try``, so a failing constructor is reported as what it is.
    Nodes in its ``companion_nodes`` (the calibrator's solver) spin on executors of their own,
    each in its own thread, so a long callback there never stalls this node.
    """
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
        # Stopping now: a second Ctrl-C (a terminal's, then a supervisor's) must not cut the
        # clean-up short with a traceback. It takes seconds at most.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        for executor in executors:
            executor.shutdown()
        for thread in threads:
            thread.join(timeout=5.0)
        node.destroy_node()
        rclpy.try_shutdown()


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
