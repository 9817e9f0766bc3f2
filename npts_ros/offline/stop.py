"""
Stop requests during an offline replay: SIGINT, SIGTERM and SIGHUP end a run cleanly.

Ctrl-C (SIGINT), ``kill``, ``timeout``, ``systemctl stop`` or ``docker stop`` (SIGTERM) and a
closed terminal (SIGHUP) all mean "stop now, keep what you have". :func:`deferred_stop` turns
the first of them into a flag the replay loop checks after each chunk, so the outputs are
finished (the report of what was processed, marked partial; a closed, readable bag) instead
of abandoned. A second signal raises :class:`~npts_ros.errors.Interrupted` at once (the
files still close in their ``finally``). SIGKILL cannot be caught: the bag's MCAP file is
then left without its summary, and :class:`~npts_ros.bag.reader.BagReader` salvages the
records written before it.

A tool whose partial output is worthless (``synth``: half a synthetic bag) uses
:func:`raise_on_stop` instead: any of the signals raises at once, so its cleanup runs.
"""

from __future__ import annotations

import signal
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from types import FrameType

from npts_ros.errors import Interrupted

#: The signals a replay finishes cleanly on.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class StopRequest:
    """The first stop signal received (None: none yet)."""

    def __init__(self) -> None:
        """No request yet."""
        self.signal: signal.Signals | None = None

    @property
    def requested(self) -> bool:
        """A stop signal has arrived."""
        return self.signal is not None

    def check(self) -> None:
        """Raise :class:`~npts_ros.errors.Interrupted` if a stop was requested."""
        if self.signal is not None:
            raise Interrupted(self.signal)


@contextmanager
def deferred_stop() -> Iterator[StopRequest]:
    """
    Record the first of :data:`STOP_SIGNALS` in a :class:`StopRequest` while the block runs.

    The previous handlers come back when the block ends.
    """
    request = StopRequest()

    def handler(signum: int, frame: FrameType | None) -> None:
        if request.signal is not None:
            raise Interrupted(signal.Signals(signum))
        request.signal = signal.Signals(signum)

    with _handling(handler):
        yield request


@contextmanager
def raise_on_stop() -> Iterator[None]:
    """Raise :class:`~npts_ros.errors.Interrupted` at once on any of :data:`STOP_SIGNALS`."""

    def handler(signum: int, frame: FrameType | None) -> None:
        raise Interrupted(signal.Signals(signum))

    with _handling(handler):
        yield


@contextmanager
def _handling(handler: Callable[[int, FrameType | None], None]) -> Iterator[None]:
    """Install ``handler`` for :data:`STOP_SIGNALS`, restore the previous ones after.

    Only in the main thread, where Python delivers signals; elsewhere the defaults stay.
    """
    with ExitStack() as restore:
        for signum in STOP_SIGNALS:
            try:
                previous = signal.signal(signum, handler)
            except ValueError:          # not the main thread: leave the defaults in place
                break
            restore.callback(signal.signal, signum, previous)
        yield
