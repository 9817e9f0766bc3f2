"""
One function call in a forked child process, while the caller goes on: the second core.

The replay's figures hold the GIL for about a second (matplotlib import, drawing, PNG
encoding); :class:`ForkedCall` draws some of them in a child, which sees the caller's data as
it was at the fork (no copy, no pickling of the inputs), and sends the result back through a
pipe (pickled). Where there is no fork, or when the child fails, :meth:`ForkedCall.result`
calls the function in the caller instead: the result never depends on the child.

The child ignores SIGINT, SIGTERM and SIGHUP (the caller decides what a stop means; a second
signal raising in the caller ends the child through :meth:`ForkedCall.cancel`).
"""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any, Generic, TypeVar

from npts_ros.offline.stop import STOP_SIGNALS

__all__ = ['ForkedCall']

T = TypeVar('T')


class ForkedCall(Generic[T]):
    """
    ``function(*args)`` started in a forked child; :meth:`result` waits for it.

    :param function: a callable whose result can be pickled.
    """

    def __init__(self, function: Callable[..., T], *args: Any) -> None:
        self._function, self._args = function, args
        self._process: Any = None
        self._conn: Connection | None = None
        if 'fork' not in multiprocessing.get_all_start_methods():
            return
        context = multiprocessing.get_context('fork')
        self._conn, child_conn = context.Pipe(duplex=False)
        self._process = context.Process(target=_child, args=(child_conn, function, args),
                                        name='npts-forked', daemon=True)
        self._process.start()
        child_conn.close()

    def result(self) -> T:
        """The function's result: the child's, or computed here if the child failed."""
        value: Any = _FAILED
        if self._conn is not None:
            try:
                ok, value = self._conn.recv()
                if not ok:
                    value = _FAILED
            except (EOFError, OSError):
                value = _FAILED
            self.cancel()
        if value is _FAILED:
            return self._function(*self._args)
        return value

    def cancel(self) -> None:
        """End the child (idempotent)."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if self._process is not None:
            process, self._process = self._process, None
            process.join(0.5)
            if process.is_alive():
                process.kill()
                process.join()


class _Failed:
    """The child's failure (its exception may not pickle); the caller computes the result."""


_FAILED = _Failed()


def _child(conn: Connection, function: Callable[..., Any], args: tuple[Any, ...]) -> None:
    for signum in STOP_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)
    try:
        conn.send((True, function(*args)))
    except Exception:  # noqa: BLE001 - the caller computes it instead
        conn.send((False, None))
