# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Taking messages in batches: what has queued on a subscription, read from its raw bytes.

rclpy's executor wakes up, builds its wait set and calls back once per message; at 1 kHz that
alone costs as much as the rest of a message's work, and building each message as a Python
object (85 us for a JointState) more. A node that must keep up subscribes raw, takes whatever
has queued (:func:`take_queued`) and reads the lot (:func:`read_views`) with
:mod:`calib_ros.ros.wire.cdr`, from a callback or, cheaper, from a :class:`WaitThread`
that waits on its subscriptions alone.
"""

from contextlib import ExitStack
import threading

from calib_ros.ros.wire.cdr import CdrError
from rclpy.exceptions import InvalidHandle
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.serialization import deserialize_message

#: Most messages taken from one subscription per callback: a burst is drained, but the other
#: callbacks (services, timers) still get their turn within a few milliseconds.
MAX_BATCH = 500


def read_views(raw_messages, read, message_type) -> tuple:
    """
    Return (views, undecodable) of serialized messages: read by ``read``, else by rclpy.

    ``undecodable`` counts the messages neither could read (bytes corrupted on the way, or
    another message type under the topic's name): they are left out.
    """
    views, undecodable = [], 0
    for data in raw_messages:
        try:
            views.append(read(data))
        except CdrError:
            try:
                views.append(deserialize_message(data, message_type))
            except RuntimeError:   # rclpy's RMWError: Fast CDR could not read it either
                undecodable += 1
    return views, undecodable


def take_queued(subscription, limit, received_ns=None) -> list:
    """
    Return up to ``limit`` messages already queued on ``subscription``, without waiting.

    The same take the executor makes for one message (rclpy's Subscription handle), repeated:
    when the executor later finds the queue empty it skips the callback. ``received_ns``, a
    list, gets each message's reception time by the middleware (ns, the system clock).
    """
    taken = []
    with subscription.handle:
        while len(taken) < limit:
            info = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            if info is None:
                break
            taken.append(info[0])
            if received_ns is not None:
                received_ns.append(info[1]['received_timestamp'])
    return taken


class WaitThread:
    """
    Call ``on_wake()`` from a thread of its own when one of ``subscriptions`` has data.

    And at least every WAIT_NS, so that what the callback keeps back is not kept long when the
    messages stop. rclpy's executor rebuilds its wait set in Python from every entity of its
    nodes at each wake-up: for 1 kHz joint states and 1 kHz tracker points that alone takes
    most of a core. This thread waits on a wait set of the subscriptions alone (rcl_wait, the
    GIL released), a fraction of that (bench/README.md, Figures behind design choices). The
    subscriptions must belong to a node that no executor spins, or both would take from them.
    An exception of ``on_wake`` ends the thread; :attr:`error` holds it for the node to raise.
    """

    #: Longest wait (ns) before ``on_wake`` is called and the thread looks whether to stop.
    WAIT_NS = 50_000_000

    def __init__(self, node, subscriptions, on_wake, name):
        self._subscriptions = tuple(subscriptions)
        self._on_wake = on_wake
        self._context = node.context
        self._wake = node.create_guard_condition(lambda: None)   # only ever waited on here
        self._stopping = threading.Event()
        self.error = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self):
        wait_set = _rclpy.WaitSet(len(self._subscriptions), 1, 0, 0, 0, 0,
                                  self._context.handle)
        try:
            while self._wait(wait_set):
                self._on_wake()
        except Exception as err:   # noqa: B902 - whatever it is, the node raises it
            self.error = err

    def _wait(self, wait_set) -> bool:
        """Wait until a subscription has data or WAIT_NS pass (True), or the stop (False)."""
        if self._stopping.is_set():
            return False
        try:
            with ExitStack() as in_use:
                for entity in (*self._subscriptions, self._wake):
                    in_use.enter_context(entity.handle)
                in_use.enter_context(self._context.handle)
                wait_set.clear_entities()
                for subscription in self._subscriptions:
                    wait_set.add_subscription(subscription.handle)
                wait_set.add_guard_condition(self._wake.handle)
                wait_set.wait(self.WAIT_NS)
        except (InvalidHandle, RuntimeError):
            # A SIGINT shuts the context down (rcl_wait fails, handles go): the end.
            if self._context.ok() and not self._stopping.is_set():
                raise
            return False
        return not self._stopping.is_set()

    def stop(self, timeout_s=5.0) -> bool:
        """Stop the thread (a callback in progress finishes); return whether it has."""
        self._stopping.set()
        try:
            self._wake.trigger()
        except InvalidHandle:
            pass   # the node is gone already: the thread sees _stopping within WAIT_NS
        self._thread.join(timeout=timeout_s)
        return not self._thread.is_alive()
