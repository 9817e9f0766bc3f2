"""A plain-text progress bar of an offline replay: messages read against the bag's count."""

from __future__ import annotations

import time
from typing import TextIO

#: Bags with at least this many IMU messages get a progress bar.
PROGRESS_MIN_MESSAGES = 20_000


class Progress:
    """
    Progress on a stream: redrawn in place on a terminal, one line per 10 % otherwise.

    :param stream: where to draw (stderr).
    :param total: messages expected.
    """

    def __init__(self, stream: TextIO, total: int) -> None:
        """Start the clock; nothing is drawn before the first :meth:`update`."""
        self._stream, self._total, self._done = stream, max(total, 1), 0
        self._tty = bool(getattr(stream, 'isatty', lambda: False)())
        self._last_step = -1
        self._start = time.monotonic()

    def update(self, count: int) -> None:
        """``count`` more messages were read."""
        self._done += count
        fraction = min(self._done / self._total, 1.0)
        step = int(fraction * (100 if self._tty else 10))
        if step == self._last_step:
            return
        self._last_step = step
        width = 30
        bar = '#' * int(fraction * width) + '-' * (width - int(fraction * width))
        text = (f'replay [{bar}] {100 * fraction:5.1f} % ({self._done}/{self._total} '
                f'messages, {time.monotonic() - self._start:.0f} s)')
        self._stream.write(('\r' + text) if self._tty else text + '\n')
        self._stream.flush()

    def close(self) -> None:
        """End the line on a terminal."""
        if self._tty:
            self._stream.write('\n')
            self._stream.flush()
