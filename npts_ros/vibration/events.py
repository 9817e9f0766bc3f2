"""
Discrete events in an acceleration record (shocks, transients), streaming and batch.

The paper's "discrete event inputs" (bumps, kerbs, potholes) as they show in one
acceleration channel ``a(t)`` (m/s^2, gravity removed):

* ``shock``: ``|a(t)|`` above ``peak_factor`` times the background r.m.s., the r.m.s. of
  ``a`` over the ``background_s`` seconds that end ``guard_s`` before the sample (so a
  shock does not raise its own threshold);
* ``transient``: the ISO 2631-1 6.3.1 running r.m.s. (Wk weighted, linear, ``tau_s``) above
  ``mtvv_ratio`` times the weighted r.m.s. a_w of the record so far: the moments that make
  MTVV/a_w exceed 1.5 (the 6.3 check).

Samples over the threshold less than ``merge_s`` apart form one event. An event has its
start (first sample over), peak (largest ``|a|``, or largest running r.m.s., m/s^2) and its
time, duration (first to last sample over plus one period, s) and the threshold at the
start, m/s^2. No shock is looked for before ``background_s + guard_s`` of data, no
transient before ``background_s``.

:class:`EventDetector` is the streaming form (bounded memory: the last
``background_s + guard_s`` of squares and the filter state); :func:`find_events` the batch
form over a whole record. Both run the same threshold arithmetic, so any chunking gives the
same events. :class:`ChannelEvents` keeps one detector per channel and the latest events.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Literal

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError, ParameterError
from npts_ros.vibration.checks import check_fs
from npts_ros.vibration.guidance import MTVV_RATIO_LIMIT
from npts_ros.vibration.weighting import weighting_filter

EventKind = Literal['shock', 'transient']


@dataclasses.dataclass(frozen=True)
class EventSettings:
    """
    How events are found (module docstring); times in s, factors dimensionless.

    :raises ParameterError: a value that is not finite and positive (``guard_s`` >= 0).
    """

    peak_factor: float = 6.0
    background_s: float = 10.0
    guard_s: float = 1.0
    merge_s: float = 0.5
    mtvv_ratio: float = MTVV_RATIO_LIMIT
    tau_s: float = 1.0

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            low_ok = value >= 0.0 if field.name in ('guard_s', 'merge_s') else value > 0.0
            if not (isinstance(value, (int, float)) and math.isfinite(value) and low_ok):
                raise ParameterError(f'events.{field.name} must be finite and '
                                     f'{">= 0" if field.name.endswith("_s") else "> 0"}, '
                                     f'got {value!r}')


@dataclasses.dataclass(frozen=True)
class VibrationEvent:
    """
    One event: ``kind``, ``channel``; ``time_s`` its start and ``peak_time_s`` its peak on
    the caller's time axis, s; ``duration_s``, s; ``peak`` and ``threshold``, m/s^2
    (``|a|`` for a shock, weighted running r.m.s. for a transient).
    """

    kind: EventKind
    channel: str
    time_s: float
    peak_time_s: float
    duration_s: float
    peak: float
    threshold: float

    def summary(self) -> str:
        """One line: ``shock neonate at 12.345 s: peak 1.23 m/s^2 for 0.120 s``."""
        return (f'{self.kind} {self.channel} at {self.time_s:.3f} s: peak {self.peak:.3g} '
                f'm/s^2 (threshold {self.threshold:.3g}) for {self.duration_s:.3f} s')


@dataclasses.dataclass
class _Open:
    """An event still growing: its first and last sample over, and its peak so far."""

    start_i: int
    start_t: float
    last_i: int
    last_t: float
    peak: float
    peak_t: float
    threshold: float


class _Grouper:
    """Samples over a threshold -> events, merging those under ``merge`` samples apart."""

    def __init__(self, kind: EventKind, channel: str, merge: int, period_s: float) -> None:
        self._kind, self._channel, self._merge, self._period = kind, channel, merge, period_s
        self._open: _Open | None = None

    def push(self, first_i: int, t: NDArray[np.float64], value: NDArray[np.float64],
             above: NDArray[np.bool_], threshold: NDArray[np.float64]) -> list[VibrationEvent]:
        """Take a chunk (global index of its first sample); return the events it closed."""
        out: list[VibrationEvent] = []
        local = np.flatnonzero(above)
        if local.size:
            cuts = np.flatnonzero(np.diff(local) > self._merge) + 1
            for group in np.split(local, cuts):
                start, end = int(group[0]), int(group[-1])
                top = int(group[np.argmax(value[group])])
                ev = self._open
                if ev is not None and first_i + start - ev.last_i > self._merge:
                    out.append(self._close())
                    ev = None
                if ev is None:
                    ev = self._open = _Open(first_i + start, float(t[start]), first_i + start,
                                            float(t[start]), -math.inf, math.nan,
                                            float(threshold[start]))
                ev.last_i, ev.last_t = first_i + end, float(t[end])
                if value[top] > ev.peak:
                    ev.peak, ev.peak_t = float(value[top]), float(t[top])
        if self._open is not None and first_i + len(t) - 1 - self._open.last_i > self._merge:
            out.append(self._close())
        return out

    def close(self) -> list[VibrationEvent]:
        """The end of the record: the open event, if any."""
        return [self._close()] if self._open is not None else []

    def _close(self) -> VibrationEvent:
        ev = self._open
        assert ev is not None
        self._open = None
        return VibrationEvent(self._kind, self._channel, ev.start_t, ev.peak_t,
                              ev.last_t - ev.start_t + self._period, ev.peak, ev.threshold)


class EventDetector:
    """
    Streaming shock and transient detector of one channel (module docstring).

    :param fs: sample rate, Hz (the weighting needs >= ~20 Hz).
    :param channel: name the events carry.
    :param settings: thresholds and times.
    """

    def __init__(self, fs: float, channel: str = 'a',
                 settings: EventSettings | None = None) -> None:
        self.fs = check_fs(fs)
        self.settings = s = settings or EventSettings()
        self._background = max(1, round(s.background_s * fs))
        self._guard = round(s.guard_s * fs)
        self._window = max(1, round(s.tau_s * fs))
        self._sos = weighting_filter(fs, weighting='k').sos
        self._zi = np.zeros((self._sos.shape[0], 2))
        self._raw_sq = np.zeros(0)              # last background + guard squares of a
        self._w_sq = np.zeros(0)                # last window - 1 squares of a_w(t)
        self._w_sum = 0.0                       # sum of a_w(t)^2 so far
        self._n = 0
        merge = round(s.merge_s * fs)
        self._shocks = _Grouper('shock', channel, merge, 1.0 / fs)
        self._transients = _Grouper('transient', channel, merge, 1.0 / fs)

    def push(self, time_s: ArrayLike, a: ArrayLike) -> list[VibrationEvent]:
        """Take samples (times, s; acceleration, m/s^2); return the events they closed."""
        t = np.asarray(time_s, dtype=float).reshape(-1)
        x = np.asarray(a, dtype=float).reshape(-1)
        if t.shape != x.shape:
            raise InputError(f'time_s and a differ in length: {t.size} vs {x.size}')
        if not x.size:
            return []
        n0 = self._n
        events = self._shocks.push(n0, t, np.abs(x), *self._shock_threshold(n0, x))
        events += self._transients.push(n0, t, *self._transient_values(n0, x))
        self._n += x.size
        return sorted(events, key=lambda e: e.time_s)

    def close(self) -> list[VibrationEvent]:
        """End of the record: the events still open."""
        return sorted(self._shocks.close() + self._transients.close(), key=lambda e: e.time_s)

    def _shock_threshold(self, n0: int, x: NDArray[np.float64],
                         ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        """Over-threshold mask and threshold ``k * background r.m.s.`` of each sample."""
        span = self._background + self._guard
        sq = np.concatenate((self._raw_sq, x ** 2))
        c = np.concatenate(([0.0], np.cumsum(sq)))
        j = np.arange(len(self._raw_sq), len(sq))           # local index of each new sample
        ok = (n0 + j - len(self._raw_sq)) >= span
        hi = np.clip(j - self._guard, 0, None)
        lo = np.clip(hi - self._background, 0, None)
        threshold = self.settings.peak_factor * np.sqrt(
            np.maximum(c[hi] - c[lo], 0.0) / self._background)
        threshold = np.where(ok, threshold, math.nan)
        self._raw_sq = sq[-span:]
        return ok & (np.abs(x) > threshold), threshold

    def _transient_values(self, n0: int, x: NDArray[np.float64],
                          ) -> tuple[NDArray[np.float64], NDArray[np.bool_],
                                     NDArray[np.float64]]:
        """Running r.m.s. of a_w(t), its over-threshold mask and the threshold per sample."""
        aw, self._zi = scipy.signal.sosfilt(self._sos, x, zi=self._zi)
        sq = np.concatenate((self._w_sq, aw ** 2))
        c = np.concatenate(([0.0], np.cumsum(sq)))
        m, j = self._window, np.arange(len(self._w_sq), len(sq))
        running = np.sqrt(np.maximum(c[j + 1] - c[np.clip(j + 1 - m, 0, None)], 0.0) / m)
        index = n0 + np.arange(x.size)                       # global index of each sample
        total = self._w_sum + np.cumsum(aw ** 2)
        threshold = self.settings.mtvv_ratio * np.sqrt(total / (index + 1))
        ok = (index >= m - 1) & (index + 1 >= self._background)
        threshold = np.where(ok, threshold, math.nan)
        self._w_sum = float(total[-1])
        self._w_sq = sq[-(m - 1):] if m > 1 else np.zeros(0)
        return running, ok & (running > threshold), threshold


def find_events(time_s: ArrayLike, a: ArrayLike, fs: float, *, channel: str = 'a',
                settings: EventSettings | None = None) -> list[VibrationEvent]:
    """
    The events of a whole record (batch twin of :class:`EventDetector`), by start time.

    :param time_s: sample times, s; :param a: acceleration, m/s^2; :param fs: rate, Hz.
    """
    detector = EventDetector(fs, channel, settings)
    return sorted(detector.push(time_s, a) + detector.close(), key=lambda e: e.time_s)


class ChannelEvents:
    """
    One :class:`EventDetector` per channel; the latest ``keep`` events and the total count.

    :param fs: sample rate, Hz; :param channels: channel names; :param keep: events kept.
    """

    def __init__(self, fs: float, channels: Sequence[str],
                 settings: EventSettings | None = None, *, keep: int = 100) -> None:
        self.settings = settings or EventSettings()
        self.fs = check_fs(fs)
        self._detectors = {c: EventDetector(fs, c, self.settings) for c in channels}
        self._keep = keep
        self.events: list[VibrationEvent] = []
        self.total = 0

    def push(self, time_s: ArrayLike, columns: Mapping[str, ArrayLike]) -> list[VibrationEvent]:
        """Take one block of every channel; return (and keep) the events it closed."""
        new = sorted((e for c, d in self._detectors.items() for e in d.push(time_s, columns[c])),
                     key=lambda e: e.time_s)
        self._add(new)
        return new

    def close(self) -> list[VibrationEvent]:
        """End of the record: every channel's open event."""
        new = sorted((e for d in self._detectors.values() for e in d.close()),
                     key=lambda e: e.time_s)
        self._add(new)
        return new

    def _add(self, new: list[VibrationEvent]) -> None:
        self.total += len(new)
        self.events = (self.events + new)[-self._keep:]
