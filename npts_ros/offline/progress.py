"""The progress bar of long offline work (tqdm, the field's standard): messages read."""

from __future__ import annotations

from typing import TextIO

from tqdm import tqdm

#: Bags with at least this many IMU messages get a progress bar.
PROGRESS_MIN_MESSAGES = 20_000


class Progress:
    """
    Progress of a replay on a stream (stderr): messages read against the bag's count.

    :param stream: where to draw.
    :param total: messages expected.
    """

    def __init__(self, stream: TextIO, total: int) -> None:
        """Start the bar."""
        self._bar = tqdm(total=max(total, 1), unit='msg', unit_scale=True, desc='replay',
                         file=stream, mininterval=0.5, dynamic_ncols=True, leave=True)

    def update(self, count: int) -> None:
        """``count`` more messages were read."""
        self._bar.update(count)

    def close(self) -> None:
        """End the bar."""
        self._bar.close()
