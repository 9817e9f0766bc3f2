"""
The live node's intake: a thread waiting on its own wait set that holds only the IMU inputs.

The executor rebuilds its wait set from every entity of the node (timers, services,
subscriptions, guard conditions) on each wake-up; at 1 kHz that rebuild and its ``rcl_wait``
were most of the node's time. :class:`Intake` instead waits, in a thread of its own, on an
rcl wait set holding the raw IMU subscriptions (the floor IMU, and the NPTS and neonate IMUs
of the Kalman correction and the model validation) and one guard condition (rclpy's
``wait_for_message`` pattern): a wake-up costs one ``rcl_wait``. Each wake-up hands control
to ``on_ready`` (the node takes everything waiting and processes it as one block);
:meth:`Intake.hold` lets it wait, at most a given time, for more messages to arrive first
(adaptive batching: a trickle is processed in blocks of a few messages, a backlog at once).

The subscriptions must be in a callback group the executor never runs
(:class:`PolledGroup`), so that only this thread takes its messages. The node's timers and
services keep running in the executor, in the thread that spins it.
"""

from __future__ import annotations

import threading
from contextlib import ExitStack
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.callback_groups import CallbackGroup
from rclpy.context import Context
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription

__all__ = ['Intake', 'PolledGroup']

#: Longest single wait, so that a stop is noticed even without the guard condition, ns.
_WAIT_NS = 200_000_000


class PolledGroup(CallbackGroup):
    """
    A callback group the executor never runs: its entities stay out of the executor's wait set.

    The IMU subscription is in one; :class:`Intake` (or a timer) takes its messages.
    """

    def can_execute(self, entity: Any) -> bool:
        """Never: the entity is polled."""
        return False

    def beginning_execution(self, entity: Any) -> bool:
        """Never."""
        return False

    def ending_execution(self, entity: Any) -> None:
        """Nothing to release."""


class Intake:
    """
    Wait for the subscriptions' messages in a thread; call ``on_ready`` when some wait.

    :param subscription: the raw IMU subscription (in a :class:`PolledGroup`), or several.
    :param context: its node's context.
    :param on_ready: called in the intake thread after each wake-up with messages on any of
        them; it takes them (``subscription.handle.take_message``). Exceptions end the
        thread: catch them.
    """

    def __init__(self, subscription: Subscription | Sequence[Subscription], context: Context,
                 on_ready: Callable[[], None]) -> None:
        """Prepare the wait set; :meth:`start` starts the thread."""
        self._subscriptions = (tuple(subscription) if isinstance(subscription, Sequence)
                               else (subscription,))
        self._context = context
        self._on_ready = on_ready
        self._guard = GuardCondition(None, None, context=context)
        self._stopping = False
        self._stopped = threading.Event()
        with context.handle:
            self._wait_set = _rclpy.WaitSet(len(self._subscriptions), 1, 0, 0, 0, 0,
                                            context.handle)
        self._thread = threading.Thread(target=self._run, name='npts-intake', daemon=True)

    def start(self) -> None:
        """Start waiting."""
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        """Wake the thread and wait for it to end (idempotent)."""
        self._stopping = True
        self._stopped.set()
        if self._thread.is_alive():
            self._guard.trigger()
            if threading.current_thread() is not self._thread:
                self._thread.join(timeout_s)
        if not self._thread.is_alive():
            self._guard.destroy()

    def _wait(self, timeout_ns: int) -> bool:
        """Wait until a message waits, a stop or ``timeout_ns``; True if messages wait."""
        wait_set = self._wait_set
        wait_set.clear_entities()
        handles = [s.handle for s in self._subscriptions]
        guard = self._guard.handle
        with ExitStack() as stack:
            for handle in handles:
                stack.enter_context(handle)
            stack.enter_context(guard)
            for handle in handles:
                wait_set.add_subscription(handle)
            wait_set.add_guard_condition(guard)
            wait_set.wait(timeout_ns)
            ready = wait_set.get_ready_entities('subscription')
            return bool(ready) and any(h.pointer in ready for h in handles)

    def hold(self, timeout_ns: int) -> bool:
        """From ``on_ready``: sleep ``timeout_ns`` (one wake-up, whatever arrives meanwhile).

        Returns at once, False, when a stop is requested; True otherwise.
        """
        if timeout_ns > 0:
            self._stopped.wait(timeout_ns / 1e9)
        return not self._stopping

    def _run(self) -> None:
        try:
            while not self._stopping and self._context.ok():
                if self._wait(_WAIT_NS) and not self._stopping:
                    self._on_ready()
        except Exception:  # noqa: BLE001 - the context went away under the wait (shutdown)
            if not self._stopping and self._context.ok():
                raise
