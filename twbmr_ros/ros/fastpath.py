# Copyright 2026 The twbmr_ros Authors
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

"""
The nodes' hot path: a few subscriptions taken directly from a wait set, not by an executor.

rclpy's executor costs about 0.1 ms per callback, which at several samples per millisecond
of wall time is most of the CPU and most of the round-trip time between the simulator and
the controller.  So each node keeps an ordinary executor (parameters, services, timers)
and puts its hot subscriptions into a `NeverExecute` callback group, which rclpy's
executors leave out of their wait sets; one thread of the node waits on those
subscriptions itself with `HotWait` (one rcl wait set, reused) and takes their messages,
serialized or not, as they arrive.  Waiting releases the GIL.

`HotWait` uses rclpy's own wait-set binding (``rclpy.impl.implementation_singleton``), the
one its executors use; every other call here is public rclpy API.
"""

from contextlib import ExitStack
import time
from typing import Sequence

from rclpy.callback_groups import CallbackGroup
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy


class NeverExecute(CallbackGroup):
    """A callback group that rclpy executors never take from (see `HotWait`)."""

    def can_execute(self, entity) -> bool:
        """Return False: the executor leaves these entities to their `HotWait`."""
        return False

    def beginning_execution(self, entity) -> bool:
        """Return False: never executed by an executor."""
        return False

    def ending_execution(self, entity) -> None:
        """Nothing to do."""


class HotWait:
    """
    Wait on some subscriptions and a guard condition; take their messages directly.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns the subscriptions (their callback group is a `NeverExecute`).
    subscriptions : sequence of rclpy.subscription.Subscription
        In the order of the indices `wait` returns.
    polled : sequence of rclpy.subscription.Subscription
        More subscriptions, only taken from (indices after those of ``subscriptions``):
        `wait` does not wake for them.

    Notes
    -----
    One thread uses an instance; `wake` may be called from any thread.  `close` before the
    node is destroyed.

    """

    def __init__(self, node, subscriptions: Sequence, polled: Sequence = ()):
        self._stack = ExitStack()
        self._node = node
        self.subscriptions = list(subscriptions) + list(polled)
        waited = len(subscriptions)
        self._guard = node.create_guard_condition(lambda: None, callback_group=NeverExecute())
        self._handles = [sub.handle for sub in self.subscriptions]
        for handle in self._handles:
            self._stack.enter_context(handle)      # kept alive while the wait set uses them
        self._stack.enter_context(self._guard.handle)
        self._stack.enter_context(node.context.handle)
        self._types = [(sub.msg_type, sub.raw) for sub in self.subscriptions]
        self._waited = self._handles[:waited]
        self._wait_set = _rclpy.WaitSet(waited, 1, 0, 0, 0, 0, node.context.handle)
        self._indices = range(waited)

    def wait(self, timeout: float, only=None) -> list:
        """
        Block until a subscription has a message, `wake` is called or ``timeout`` passes.

        Parameters
        ----------
        timeout : float
            Seconds; negative waits without limit.
        only : sequence of int, optional
            Wait for these subscriptions only (default: all but the polled ones).

        Returns
        -------
        list of int
            The indices of the subscriptions with a message.

        """
        wait_set = self._wait_set
        indices = self._indices if only is None else only
        with wait_set:                  # in use: not destroyed under the wait (see `close`)
            wait_set.clear_entities()
            for index in indices:
                wait_set.add_subscription(self._handles[index])
            wait_set.add_guard_condition(self._guard.handle)
            wait_set.wait(-1 if timeout < 0 else int(timeout * 1e9))
            return [index for position, index in enumerate(indices)
                    if wait_set.is_ready('subscription', position)]

    def take(self, index: int):
        """Return the next message of subscription ``index`` (bytes if raw), or None."""
        msg_type, raw = self._types[index]
        taken = self._handles[index].take_message(msg_type, raw)
        return None if taken is None else taken[0]

    def take_info(self, index: int):
        """
        Return the next message of subscription ``index`` with its message info, or None.

        Returns
        -------
        tuple or None
            ``(message, info)``: ``info`` is the middleware's dict, with
            ``source_timestamp`` (when it was published) and ``received_timestamp`` (when it
            arrived), both in nanoseconds of the system clock.

        """
        msg_type, raw = self._types[index]
        return self._handles[index].take_message(msg_type, raw)

    def take_timed(self, index: int):
        """
        Return the next message of subscription ``index`` and when it was received, or None.

        Returns
        -------
        tuple or None
            ``(message, received)``: ``received`` is ``time.monotonic()`` of its reception
            (the middleware stamps it on the system clock; converted here).

        """
        msg_type, raw = self._types[index]
        taken = self._handles[index].take_message(msg_type, raw)
        if taken is None:
            return None
        offset = time.time_ns() - time.monotonic_ns()
        return taken[0], (taken[1]['received_timestamp'] - offset) * 1e-9

    def wake(self) -> None:
        """Make a `wait` in progress (or the next one) return at once."""
        self._guard.trigger()

    def stop_thread(self, thread, stop, timeout: float = 5.0) -> None:
        """
        End the thread that waits here: set ``stop``, wake it, join it, `close`.

        Parameters
        ----------
        thread : threading.Thread
            The thread that calls `wait` until ``stop`` is set.
        stop : threading.Event
            Its stop flag.
        timeout : float
            Longest wait for the thread to end (s).

        """
        stop.set()
        self.wake()
        if thread.is_alive():
            thread.join(timeout=timeout)
        self.close()

    def close(self) -> None:
        """
        Destroy the wait set and release the handles (the node may then be destroyed).

        The rcl wait set still points at the entities of its last `wait`: it goes first,
        before they (and the node and context they belong to) can be finalised.  No thread
        may be in `wait` (see `stop_thread`).  A second call does nothing.
        """
        if self._wait_set is None:
            return
        self._wait_set.destroy_when_not_in_use()
        self._wait_set = None
        self._stack.close()
        self._node.destroy_guard_condition(self._guard)
