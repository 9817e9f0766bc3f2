"""
Sample period from header stamps, and the classification of every stamp.
"""

from __future__ import annotations

import bisect
import collections
import dataclasses
import math
from typing import Literal

import numpy as np
import scipy.ndimage
import scipy.signal
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError, ParameterError


# --- sample period from stamps --------------------------------------------------------------

StampKind = Literal['first', 'ok', 'duplicate', 'backwards', 'gap']

# Differences within a quarter of the window's median (|k - m| <= m // 4 in integer ns, which
# is |k - m| <= m / 4 exactly) are averaged into the period.
_BAND_DIVISOR = 4
# Window slot not filled yet (sorts after every real difference).
_EMPTY_NS = np.iinfo(np.int64).max
_KIND_CODES = ('first', 'ok', 'duplicate', 'backwards', 'gap')
_ROWS_PER_CHUNK = 4096


@dataclasses.dataclass(frozen=True, slots=True)
class StampCheck:
    """
    What :meth:`PeriodEstimator.update` found for one stamp.

    ``kind``: ``'first'`` (nothing to compare with), ``'ok'``, ``'duplicate'`` (dt == 0),
    ``'backwards'`` (dt < 0), ``'gap'`` (dt > gap_factor * period). ``dt_s`` is the difference
    to the previous stamp (NaN for the first); ``missed`` the samples apparently missing before
    this one, ``max(0, round(dt / period) - 1)`` with the period before this stamp;
    ``period_s`` and ``jitter_s`` the estimates after it (NaN until known);
    ``rate_changed`` True when the period has moved by more than the tolerance.
    """

    kind: StampKind
    dt_s: float
    missed: int
    period_s: float
    jitter_s: float
    rate_changed: bool


class PeriodEstimator:
    """
    Sample period from header stamps: a drifting median of the last stamp differences.

    The last ``window`` positive differences are kept (duplicates and backward steps are not
    periods; gaps are, so that a lasting drop in rate is adopted once it fills half the
    window). Their lower median ``m`` is robust to jitter and to single outliers; the
    period is the mean of the differences within 25 % of ``m``, which is as robust but far
    more precise under stamp jitter (consecutive differences of jittered stamps telescope:
    the mean of N of them errs by ``sqrt(2) sigma / N``, the median by about
    ``1.8 sigma / sqrt(N)``). ``jitter_s`` is the standard deviation of those differences.
    After a backward step the estimator follows the new stamps (a bag loop); call
    :meth:`reset` to forget everything.

    The statistics are computed from the integer nanosecond differences (exact sums, so the
    result does not depend on the order of summation): :meth:`update` keeps the window
    sorted and costs a few microseconds a stamp; :meth:`update_many` is its vectorised twin
    for blocks (the same numbers and the same state afterwards).

    :param window: number of positive differences kept (at least 3).
    :param gap_factor: a difference above ``gap_factor * period`` is a gap (> 1).
    :param rate_change_tolerance: relative change of the period, from the value at the last
        report (or when the window first filled), that counts as a rate change (0 to 1).
    """

    def __init__(self, *, window: int = 64, gap_factor: float = 5.0,
                 rate_change_tolerance: float = 0.1) -> None:
        """Check the options; no stamp seen yet."""
        _check_stamp_options(window, gap_factor, rate_change_tolerance)
        self._window = int(window)
        self._gap_factor = float(gap_factor)
        self._tolerance = float(rate_change_tolerance)
        self.reset()

    def reset(self) -> None:
        """Forget all stamps; the next one is ``'first'``."""
        self._last_ns: int | None = None
        self._dts: collections.deque[int] = collections.deque(maxlen=self._window)  # ns
        self._sorted: list[int] = []        # the same differences, ascending
        self._squares: list[int] = []       # their squares, in the same order
        self._total_ns = 0
        self._period = math.nan
        self._jitter = math.nan
        self._reference = math.nan

    @property
    def period_s(self) -> float:
        """Estimated sample period (s); NaN before two distinct stamps."""
        return self._period

    @property
    def rate_hz(self) -> float:
        """Nominal sample rate, ``1 / period_s`` (Hz)."""
        return 1.0 / self._period

    @property
    def jitter_s(self) -> float:
        """Standard deviation of the in-band stamp differences in the window (s)."""
        return self._jitter

    @property
    def achieved_rate_hz(self) -> float:
        """Samples per second actually received over the window, gaps included (Hz)."""
        return len(self._dts) / (self._total_ns * 1e-9) if self._dts else math.nan

    @property
    def last_stamp_ns(self) -> int | None:
        """The newest stamp seen (ns), None after :meth:`reset`."""
        return self._last_ns

    def update(self, stamp_ns: int) -> StampCheck:
        """Classify a new header stamp (integer ns) and update the period estimate."""
        stamp_ns = int(stamp_ns)
        if self._last_ns is None:
            self._last_ns = stamp_ns
            return self._check('first', math.nan, 0, False)
        diff = stamp_ns - self._last_ns
        if diff == 0:
            return self._check('duplicate', 0.0, 0, False)
        self._last_ns = stamp_ns
        dt = diff * 1e-9
        if diff < 0:
            return self._check('backwards', dt, 0, False)
        before = self._period
        kind: StampKind = 'gap' if dt > self._gap_factor * before else 'ok'
        missed = max(0, int(round(dt / before)) - 1) if math.isfinite(before) else 0
        self._insert(diff)
        self._period, self._jitter = _sorted_window_estimates(self._sorted, self._squares)
        changed = False
        if len(self._dts) == self._window:
            if math.isnan(self._reference):
                self._reference = self._period
            elif abs(self._period / self._reference - 1.0) > self._tolerance:
                self._reference = self._period
                changed = True
        return self._check(kind, dt, missed, changed)

    def update_many(self, stamp_ns: ArrayLike) -> StampReport:
        """
        Classify a block of stamps (integer ns), as :meth:`update` on each one in turn would.

        The report holds the :class:`StampCheck` fields per stamp, and the estimator is left
        in the state those updates would leave it in.
        """
        stamps = _as_stamps(stamp_ns)
        n = len(stamps)
        window = self._window
        diffs = np.empty(n, dtype=np.int64)
        if n:
            diffs[1:] = np.diff(stamps)
            diffs[0] = 0 if self._last_ns is None else stamps[0] - self._last_ns
        dt = diffs * 1e-9
        positive = diffs > 0
        if n and self._last_ns is None:
            dt[0] = math.nan
        new = diffs[positive]
        held = len(self._dts)
        tail = np.array(list(self._dts)[held - min(held, window - 1):], dtype=np.int64)
        period_after, jitter_after = _block_window_estimates(tail, new, window)
        seen = np.cumsum(positive) - 1               # latest positive difference so far
        known = seen >= 0
        period = np.where(known, period_after[np.maximum(seen, 0)] if len(new) else 0.0,
                          self._period)
        jitter = np.where(known, jitter_after[np.maximum(seen, 0)] if len(new) else 0.0,
                          self._jitter)
        before = np.concatenate([[self._period], period[:-1]])[:n]
        code = np.ones(n, dtype=np.int8)
        code[diffs == 0] = 2
        code[diffs < 0] = 3
        with np.errstate(invalid='ignore'):
            code[positive & (dt > self._gap_factor * before)] = 4
            missed = np.where(positive & np.isfinite(before),
                              np.maximum(np.rint(dt / before) - 1.0, 0.0), 0.0).astype(np.int64)
        if n and self._last_ns is None:
            code[0] = 0
        # Rate changes: the reference is set when the window first fills.
        start = 0 if math.isfinite(self._reference) else window - 1 - held
        changes, self._reference = _rate_changes(period_after, start, self._reference,
                                                 self._tolerance)
        changed = np.zeros(n, dtype=bool)
        changed[np.flatnonzero(positive)[changes]] = True
        if n:
            self._last_ns = int(stamps[-1])
            self._period, self._jitter = float(period[-1]), float(jitter[-1])
        if len(new):
            self._dts.extend(new[-window:].tolist())
            self._sorted = sorted(self._dts)
            self._squares = [d * d for d in self._sorted]
            self._total_ns = sum(self._dts)
        return StampReport(kind=np.array(_KIND_CODES)[code], dt_s=dt, missed=missed,
                           period_s=period, jitter_s=jitter, rate_changed=changed)

    def _insert(self, diff_ns: int) -> None:
        """Add a positive difference to the window, dropping the oldest if it is full."""
        if len(self._dts) == self._window:
            oldest = self._dts[0]
            at = bisect.bisect_left(self._sorted, oldest)
            del self._sorted[at], self._squares[at]
            self._total_ns -= oldest
        self._dts.append(diff_ns)
        at = bisect.bisect_left(self._sorted, diff_ns)
        self._sorted.insert(at, diff_ns)
        self._squares.insert(at, diff_ns * diff_ns)
        self._total_ns += diff_ns

    def _check(self, kind: StampKind, dt: float, missed: int, changed: bool) -> StampCheck:
        return StampCheck(kind=kind, dt_s=dt, missed=missed, period_s=self._period,
                          jitter_s=self._jitter, rate_changed=changed)


@dataclasses.dataclass(frozen=True, slots=True)
class StampReport:
    """
    :func:`check_stamps` over n stamps: the fields of :class:`StampCheck` as (n,) arrays.

    ``kind`` holds the :data:`StampKind` strings; ``missed`` is int64, ``rate_changed`` bool.
    """

    kind: NDArray[np.str_]
    dt_s: NDArray[np.float64]
    missed: NDArray[np.int64]
    period_s: NDArray[np.float64]
    jitter_s: NDArray[np.float64]
    rate_changed: NDArray[np.bool_]

    def counts(self) -> dict[str, int]:
        """Number of stamps of each kind (every kind present as a key)."""
        return {kind: int(np.sum(self.kind == kind)) for kind in _KIND_CODES}

    @property
    def achieved_rate_hz(self) -> float:
        """Positive differences per second of their sum, over all stamps (Hz)."""
        positive = self.dt_s[self.dt_s > 0.0]
        return len(positive) / float(np.sum(positive)) if len(positive) else math.nan


def check_stamps(stamp_ns: ArrayLike, *, window: int = 64, gap_factor: float = 5.0,
                 rate_change_tolerance: float = 0.1) -> StampReport:
    """
    Batch twin of :class:`PeriodEstimator`: the same checks over an array of stamps.

    The results equal those of feeding the stamps one by one to a new estimator.

    :param stamp_ns: (n,) integer header stamps (ns), in arrival order.
    Other options as for :class:`PeriodEstimator`.
    """
    estimator = PeriodEstimator(window=window, gap_factor=gap_factor,
                                rate_change_tolerance=rate_change_tolerance)
    return estimator.update_many(stamp_ns)


def _as_stamps(stamp_ns: ArrayLike) -> NDArray[np.int64]:
    stamps = np.asarray(stamp_ns)
    if stamps.ndim != 1 or not np.issubdtype(stamps.dtype, np.integer):
        raise InputError(f'stamp_ns must be a 1-D integer array (nanoseconds), got shape '
                         f'{stamps.shape} dtype {stamps.dtype}')
    return stamps.astype(np.int64, copy=False)


def _estimates_from_sums(median_ns: NDArray[np.float64], used: NDArray[np.float64],
                         sum_ns: NDArray[np.float64], sum_sq_ns2: NDArray[np.float64],
                         ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """
    Period and jitter (s) from exact integer sums over the in-band differences.

    ``sum_ns`` is the sum of ``k - m`` and ``sum_sq_ns2`` of ``(k - m)^2`` over the ``used``
    in-band differences ``k`` around the lower median ``m`` (all ns, exact integers given as
    floats): period ``m + sum / used``, jitter ``sqrt(sum_sq / used - (sum / used)^2)``.
    :func:`_sorted_window_estimates` does the same floating-point operations, so the
    streaming and the vectorised estimates are equal, not merely close.
    """
    mean = sum_ns / used
    variance = sum_sq_ns2 / used - mean * mean
    return (median_ns + mean) * 1e-9, np.sqrt(np.maximum(variance, 0.0)) * 1e-9


def _sorted_window_estimates(values: list[int], squares: list[int]) -> tuple[float, float]:
    """Period and jitter (s) of a sorted window of differences (ns) and their squares."""
    m = values[(len(values) - 1) // 2]
    limit = m // _BAND_DIVISOR
    lo = bisect.bisect_left(values, m - limit)
    hi = bisect.bisect_right(values, m + limit)
    used = hi - lo
    total = sum(values[lo:hi])
    sum_sq = sum(squares[lo:hi]) - 2 * m * total + used * m * m
    # The operations of _estimates_from_sums, on Python floats.
    mean = float(total - used * m) / used
    variance = float(sum_sq) / used - mean * mean
    return (float(m) + mean) * 1e-9, math.sqrt(max(variance, 0.0)) * 1e-9


def _block_window_estimates(tail: NDArray[np.int64], new: NDArray[np.int64],
                            window: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """
    Period and jitter (s) after each of the ``new`` differences (ns), vectorised.

    ``tail`` holds up to ``window - 1`` earlier differences (oldest first); the window after
    ``new[j]`` is the last ``window`` of ``tail, new[:j + 1]``.
    """
    if len(new) == 0:
        return np.empty(0), np.empty(0)
    pad = np.full(window - 1 - len(tail), _EMPTY_NS, dtype=np.int64)
    sequence = np.concatenate([pad, tail, new])
    windows = sliding_window_view(sequence, window)
    median = np.empty(len(new), dtype=np.int64)
    partial = min(len(pad), len(new))   # rows with empty slots (the first ones only)
    if partial:
        rows = np.sort(windows[:partial], axis=1)
        count = window - len(pad) + np.arange(partial)
        median[:partial] = rows[np.arange(partial), (count - 1) // 2]
    if partial < len(new):
        # Sliding lower median over full windows: rank (window - 1) // 2, window ending here.
        ranked = scipy.ndimage.rank_filter(sequence[partial:], rank=(window - 1) // 2,
                                           size=window, origin=(window - 1) // 2)
        median[partial:] = ranked[window - 1:]
    period = np.empty(len(new))
    jitter = np.empty(len(new))
    for start in range(0, len(new), _ROWS_PER_CHUNK):             # bounded memory
        rows = slice(start, start + _ROWS_PER_CHUNK)
        period[rows], jitter[rows] = _window_sums_estimates(windows[rows], median[rows])
    return period, jitter


def _window_sums_estimates(windows: NDArray[np.int64], median: NDArray[np.int64],
                           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Period and jitter (s) of windows of differences (ns) with their lower medians."""
    window = windows.shape[1]
    limit = median // _BAND_DIVISOR
    if int(limit.max()) ** 2 * window >= 2 ** 62:     # int64 sums could overflow: exact ints
        rows = [sorted(v for v in row if v != _EMPTY_NS) for row in windows.tolist()]
        pairs = [_sorted_window_estimates(row, [v * v for v in row]) for row in rows]
        return np.array([p for p, _ in pairs]), np.array([j for _, j in pairs])
    deviation = windows - median[:, np.newaxis]
    band = np.abs(deviation) <= limit[:, np.newaxis]
    deviation = np.where(band, deviation, 0)
    used = np.count_nonzero(band, axis=1)
    sum_ns = deviation.sum(axis=1)
    sum_sq = np.einsum('ij,ij->i', deviation, deviation)
    return _estimates_from_sums(median.astype(float), used.astype(float),
                                sum_ns.astype(float), sum_sq.astype(float))


def _rate_changes(period_after: NDArray[np.float64], start: int, reference: float,
                  tolerance: float) -> tuple[NDArray[np.int64], float]:
    """
    Indices (into ``period_after``) where the period left the tolerance, and the reference.

    With a NaN ``reference`` the reference becomes ``period_after[start]`` (the window has
    just filled there) and the search starts after it; otherwise it starts at 0.
    """
    changes = []
    if math.isnan(reference):
        if not 0 <= start < len(period_after):
            return np.array(changes, dtype=np.int64), reference
        reference = float(period_after[start])
    else:
        start = -1
    while True:
        rest = np.abs(period_after[start + 1:] / reference - 1.0) > tolerance
        if not rest.any():
            break
        start += 1 + int(np.argmax(rest))
        changes.append(start)
        reference = float(period_after[start])
    return np.array(changes, dtype=np.int64), reference


def _check_stamp_options(window: int, gap_factor: float, tolerance: float) -> None:
    if int(window) != window or window < 3:
        raise ParameterError(f'period window must be an integer >= 3, got {window}')
    if not (math.isfinite(gap_factor) and gap_factor > 1.0):
        raise ParameterError(f'gap_factor must be > 1, got {gap_factor}')
    if not 0.0 < tolerance < 1.0:
        raise ParameterError(f'rate_change_tolerance must be in (0, 1), got {tolerance}')


@dataclasses.dataclass(frozen=True)
class SampleRateStats:
    """
    Achieved sample rate and timing regularity of a stamp sequence.

    ``fs_hz`` is ``1 / period_s`` with ``period_s`` the median stamp difference (robust to
    gaps and outliers, the nominal rate actually delivered); ``mean_fs_hz`` is
    ``(n - 1) / (t[-1] - t[0])``, lower than ``fs_hz`` when samples are missing.
    ``jitter_s`` is the standard deviation of the stamp differences that are not gaps
    (for independent stamp errors of standard deviation sigma it is ``sqrt(2) sigma``),
    ``jitter_max_s`` their largest deviation from the median. A difference above
    ``gap_factor * period_s`` is a gap; ``missing_samples`` estimates the samples lost in
    gaps, ``round(dt / period) - 1`` each. ``non_increasing`` counts differences <= 0.
    """

    samples: int
    period_s: float
    fs_hz: float
    mean_fs_hz: float
    jitter_s: float
    jitter_max_s: float
    gaps: int
    missing_samples: int
    non_increasing: int

    def as_dict(self) -> dict[str, float | int]:
        """Plain dict of the fields."""
        return dataclasses.asdict(self)


def sample_rate_stats(stamps_s: ArrayLike, *, gap_factor: float = 1.5) -> SampleRateStats:
    """
    Achieved sample rate and jitter from sample stamps.

    :param stamps_s: stamps in seconds, in arrival order, at least 3.
    :param gap_factor: a stamp difference above ``gap_factor`` median periods is a gap.
    :returns: the statistics (see :class:`SampleRateStats`).
    :raises InputError: for fewer than 3 stamps, non-finite stamps, or a median period
        that is not positive.
    :raises ParameterError: if ``gap_factor`` is not > 1.
    """
    t = np.asarray(stamps_s, dtype=float)
    if t.ndim != 1 or t.size < 3:
        raise InputError(f'stamps_s must be 1-D with >= 3 stamps, got shape {t.shape}')
    if not np.all(np.isfinite(t)):
        raise InputError('stamps_s contains NaN or infinite stamps')
    if not math.isfinite(gap_factor) or gap_factor <= 1.0:
        raise ParameterError(f'gap_factor must be > 1, got {gap_factor!r}')
    dt = np.diff(t)
    period = float(np.median(dt))
    if period <= 0.0:
        raise InputError(f'median stamp difference must be > 0 s, got {period} s')
    gap = dt > gap_factor * period
    regular = dt[~gap & (dt > 0.0)]
    span = float(t[-1] - t[0])
    return SampleRateStats(
        samples=int(t.size),
        period_s=period,
        fs_hz=1.0 / period,
        mean_fs_hz=(t.size - 1) / span if span > 0.0 else float('nan'),
        jitter_s=float(np.std(regular)) if regular.size else float('nan'),
        jitter_max_s=float(np.max(np.abs(regular - period))) if regular.size else float('nan'),
        gaps=int(np.count_nonzero(gap)),
        missing_samples=int(np.sum(np.maximum(np.round(dt[gap] / period) - 1.0, 0.0))),
        non_increasing=int(np.count_nonzero(dt <= 0.0)),
    )
