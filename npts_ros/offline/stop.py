"""
Stop requests during an offline replay: Ctrl-C ends the run between chunks, cleanly.

:func:`deferred_stop` turns the first SIGINT into a flag the replay loop checks after each
chunk, so the outputs are finished (report of what was processed, a readable bag) instead of
abandoned; a second SIGINT raises KeyboardInterrupt at once (the bag writer still closes).
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager


class StopRequest:
    """Set by the first SIGINT (the loop stops after the chunk in hand)."""

    requested = False


@contextmanager
def deferred_stop() -> Iterator[StopRequest]:
    """
    Turn the first Ctrl-C into :attr:`StopRequest.requested` while the block runs.

    Only in the main thread, where Python delivers signals; elsewhere Python's default stays.
    """
    flag = StopRequest()

    def handler(signum: int, frame: object) -> None:
        if flag.requested:
            raise KeyboardInterrupt
        flag.requested = True

    try:
        previous = signal.signal(signal.SIGINT, handler)
    except ValueError:          # not the main thread: leave Python's default in place
        yield flag
        return
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)
