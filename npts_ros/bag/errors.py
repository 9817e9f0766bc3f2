"""Errors of the bag tools, all :class:`npts_ros.errors.BagError` subclasses.

The command-line tools catch :class:`~npts_ros.errors.NptsError` and print its message, so every
message here is one line that names the bag and says what was wrong.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from npts_ros.errors import BagError
from npts_ros.imu.samples import ImuArrays

__all__ = [
    'BagDamagedError',
    'BagEmptyError',
    'BagError',
    'BagFormatError',
    'BagNotFoundError',
    'BagTopicError',
    'describe',
    'one_line',
]


def one_line(text: str) -> str:
    """Collapse whitespace and newlines, so an error message stays on one line."""
    return ' '.join(str(text).split())


def describe(exc: BaseException) -> str:
    """One line for an exception from a library; rosbags' own errors speak for themselves."""
    text = one_line(str(exc))
    if type(exc).__module__.startswith('rosbags') and text:
        return text
    return f'{type(exc).__name__}: {text}' if text else type(exc).__name__


class BagNotFoundError(BagError):
    """The bag path does not exist."""


class BagFormatError(BagError):
    """The path is not a bag rosbags can open (wrong format, unreadable, unsupported)."""


class BagEmptyError(BagError):
    """The bag, or the requested topic, holds no messages."""


class BagTopicError(BagError):
    """A requested topic is missing, has the wrong type, or cannot be chosen automatically."""


class BagDamagedError(BagError):
    """The bag is truncated or corrupted; the data before the damage was delivered.

    Streaming readers (:meth:`~npts_ros.bag.reader.BagReader.iter_imu`) raise it after they have
    yielded every message read before the damage. Whole-bag readers attach what they read in
    :attr:`partial`, so a caller can still write out results computed from it.

    :param path: bag path.
    :param reason: what is wrong, one line.
    :param messages_read: per topic, the number of messages delivered before the damage.
    :param partial: per topic, the samples read before the damage (whole-bag readers only).
    """

    def __init__(
        self,
        path: Path | str,
        reason: str,
        *,
        messages_read: Mapping[str, int] | None = None,
        partial: Mapping[str, ImuArrays] | None = None,
    ) -> None:
        self.path = Path(path)
        self.reason = one_line(reason)
        self.messages_read: dict[str, int] = dict(messages_read or {})
        self.partial: dict[str, ImuArrays] = dict(partial or {})
        read = ', '.join(f'{n} of {topic}' for topic, n in self.messages_read.items())
        tail = f'; read {read} messages before the damage' if read else ''
        super().__init__(f'bag {self.path} is damaged: {self.reason}{tail}')

    def with_progress(
        self,
        messages_read: Mapping[str, int],
        partial: Mapping[str, ImuArrays] | None = None,
    ) -> BagDamagedError:
        """Return a copy of this error that also reports how much was read before the damage."""
        return BagDamagedError(
            self.path, self.reason, messages_read=messages_read, partial=partial,
        )
