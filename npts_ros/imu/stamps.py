"""
Sample period and stamp faults from header stamps: the long-run rate of each run of samples.

Real drivers stamp samples through a clock of their own: quantised (a 1 ms clock stamps a
400 Hz IMU 2 or 3 ms apart), jittered, in batches (bursts of equal or nearly equal stamps),
rounded through float seconds, with dropped samples, gaps, clock steps and rate changes. The
differences of such stamps, and any median of them, are biased by the pattern (a 1 ms clock
turns 400 Hz into 500 Hz); the sample count is not. :class:`SampleClock` therefore fits a
straight line, stamp against sample index, to each **run** (the samples between restarts) and
takes its least-squares slope as the period:

1. **Line.** The index advances by ``1 + missed`` at each sample. The slope is unbiased by any
   zero-mean stamp pattern and its standard error falls as ``n^-1.5``: a few hundred samples
   give the rate to 0.05 % or better, ppm for stamps rounded through float seconds.
2. **Band.** Each new stamp's residual ``e`` from the line's prediction is compared with the
   band ``H = 4 s sqrt(1 + 1/n + (j - mean index)^2 / Sxx) + T / 1024``: four times the
   prediction error of the residual r.m.s. ``s`` (which holds the quantisation, jitter and
   bursts the stream shows) plus 1/1024 of the period ``T``. ``|e| <= H`` is an ordinary
   sample; this is the only case :meth:`SampleClock.update_many` handles vectorised.
3. **Drops.** ``e > H``: the smallest ``m`` with ``e - m T <= H`` counts ``m`` missed
   samples and advances the index, if ``e - m T`` then lies in the band (otherwise the stamp
   is an outlier between lattice points, ``m = 0``). Drops hidden by a coarse pattern are
   found later, once the index lags by more than the band, so they never bias the rate. A
   drop followed by a stamp early by about the same amount was a late sample (a stall, its
   queue released at once): the judgement is withdrawn and the queued samples are not fitted.
4. **Gaps** (``e > gap_factor T + H``), **backward steps** (a stamp below the previous one)
   and **rate changes** restart the run at that sample. A rate change is a persistent
   departure from the line: a CUSUM of out-of-band residuals (+2 for a residual outside the
   band on one side, -1 otherwise, alarm at 8) on either side, 5 consecutive samples with
   drops, or 16 drops within the last 32 samples; the drops judged in those samples are
   withdrawn. A gap (or rate change) is confirmed when the new run is warm: a period within
   1 % of the old one makes it a gap (a clock step), otherwise a rate change.
5. **Warm.** The period is given once the run has ``warmup_samples`` samples and a relative
   standard error of at most 0.5 %, or ``16 * warmup_samples`` samples whatever the error.
   Stamps are classified (steps 3 and 4) once the run has 8 samples and an error of at most
   10 %; before that, the run is checked once for a leading stray part (a stale first stamp
   followed by a gap), which is dropped from the fit and counted as a gap.

Stamps are integer nanoseconds. Each run is fitted in local coordinates (index and stamp
relative to a recent sample, minus a whole-nanosecond reference line), with exact integer
sums since that origin and centred sums before it (the origin moves at 8, 16, ... 65536
samples, then every 65536), so epoch stamps lose no precision. :meth:`SampleClock.update`
and :meth:`SampleClock.update_many` perform the same floating-point operations in the same
order: any chunking of a stream gives identical reports. :func:`analyse_stamps` is the batch
twin, :func:`stamp_quantum_ns` finds the stamp clock's quantum and
:func:`choose_time_source` picks header stamps or receive times.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import numbers
import operator
from collections.abc import Callable
from typing import TypeVar

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError, ParameterError

#: The per-sample classifications, in the order of their integer codes.
STAMP_KINDS = ('ok', 'gap', 'backwards', 'rate_change')

_OK, _GAP, _BACKWARDS, _RATE_CHANGE = range(len(STAMP_KINDS))
_NAN = math.nan
_NS = 1e-9                      # s per ns

_BAND_SIGMAS = 4.0              # band half-width in prediction standard errors
_BAND_FLOOR = 1.0 / 1024.0      # ... plus this fraction of the period
_EXTENT_MARGIN = 0.25           # periods beyond the residual extent seen that are ordinary
_CLASSIFY_SAMPLES = 8           # a run's stamps are classified from this many samples
_CLASSIFY_REL = 0.1             # ... and this relative standard error on
_WARM_REL = 0.005               # relative standard error at which the period is given
_WARM_CAP = 16                  # ... or after this many times warmup_samples
_SAME_RATE = 0.01               # a restart with the period within this is a gap
_CUSUM_STEP, _CUSUM_ALARM = 2, 8
_DROP_RUN = 5                   # consecutive samples with drops that make a rate change
_DROP_WINDOW, _DROP_ALARM = 32, 16
_BURST_FRACTION = 0.25          # differences below this fraction of the period are bursts
_FIRST_FOLD, _FOLD_EVERY = 8, 65536
_EARLY_LIMIT = 1024             # samples kept for the checks of a run's early part
_REINDEX_ROUNDS = 4             # refits when counting the drops of a run's early part
_REINDEX_GAIN = 0.1             # periods the residual envelope must narrow by for them
_MIN_PASS, _MAX_PASS = 16, 65536
_QUANTUM_VALUES = 64            # distinct stamp differences counted for the quantum
_QUANTUM_COMMON = 1000          # a difference value is common above 1 / this of all
_QUANTUM_UNEXPLAINED = 100      # at most 1 / this of all differences may be uncommon
_SOURCE_JITTER_RATIO, _SOURCE_JITTER_PERIODS = 3.0, 0.2

_Value = TypeVar('_Value', float, NDArray[np.float64])


# --- results --------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True, slots=True)
class StampCheck:
    """
    What :meth:`SampleClock.update` found for one stamp: one row of a :class:`StampReport`.

    :param kind: one of :data:`STAMP_KINDS`.
    :param period_s: long-run period after this sample (s), NaN while not warm.
    :param rel_stderr: relative standard error of ``period_s`` (1), NaN while not warm.
    :param dt_s: difference to the previous stamp (s), NaN for the first after construction or
        :meth:`SampleClock.reset`.
    :param missed: samples judged dropped just before this one.
    """

    kind: str
    period_s: float
    rel_stderr: float
    dt_s: float
    missed: int


@dataclasses.dataclass(frozen=True)
class StampReport:
    """
    :meth:`SampleClock.update_many` over n stamps: the fields of :class:`StampCheck` as arrays.

    :param kind: (n,) strings of :data:`STAMP_KINDS`.
    :param period_s: (n,) long-run period after each sample (s), NaN while not warm.
    :param rel_stderr: (n,) relative standard error of ``period_s`` (1), NaN while not warm.
    :param dt_s: (n,) stamp differences (s), NaN for the first after construction or reset.
    :param missed: (n,) int64 samples judged dropped just before each one. A judgement that
        later turns out wrong (a late sample, the first samples of a rate change) stays here;
        :attr:`StampSummary.missed` counts only the drops that stood.
    """

    kind: NDArray[np.str_]
    period_s: NDArray[np.float64]
    rel_stderr: NDArray[np.float64]
    dt_s: NDArray[np.float64]
    missed: NDArray[np.int64]

    def __len__(self) -> int:
        """Number of samples."""
        return len(self.kind)


@dataclasses.dataclass(frozen=True)
class StampSummary:
    """
    What the stamps showed since the clock was made, for ``/diagnostics`` and metrics files.

    :param samples: stamps seen.
    :param rate_hz: long-run rate of the current run, or of the last warm one (Hz); NaN if
        no run got warm.
    :param period_s: ``1 / rate_hz`` (s).
    :param jitter_s: r.m.s. of the stamp residuals about each run's line, pooled over runs
        (quantisation, jitter and bursts included), s.
    :param quantum_s: the stamp clock's quantum (s), see :func:`stamp_quantum_ns`; None when
        not detectable or below 1 % of the period.
    :param bursts: runs of at least 2 samples less than ``0.25 * period`` apart.
    :param burst_fraction: fraction of the classified stamp differences below
        ``0.25 * period`` (NaN before any).
    :param missed: dropped samples found inside runs (withdrawn judgements not counted).
    :param gaps: restarts confirmed as gaps or clock steps (same rate after).
    :param gap_time_s: total time the stamps jumped ahead of their line at those gaps (s).
    :param rate_changes: restarts at which the rate changed by more than 1 %.
    :param backwards: stamps below the previous one.
    """

    samples: int
    rate_hz: float
    period_s: float
    jitter_s: float
    quantum_s: float | None
    bursts: int
    burst_fraction: float
    missed: int
    gaps: int
    gap_time_s: float
    rate_changes: int
    backwards: int

    def as_dict(self) -> dict[str, object]:
        """The fields as a JSON-friendly dict (NaN becomes None)."""
        return {key: None if isinstance(value, float) and math.isnan(value) else value
                for key, value in dataclasses.asdict(self).items()}


# --- the clock ------------------------------------------------------------------------------

class SampleClock:
    """
    Long-run sample period of header stamps, and what each stamp is (module docstring).

    Feed every stamp in arrival order, one at a time with :meth:`update` (a few microseconds)
    or in blocks with :meth:`update_many` (vectorised); both give the same numbers for any
    chunking. :meth:`summary` reports everything since construction.

    :param gap_factor: a stamp later than the line predicts by more than ``gap_factor``
        periods plus the band is a gap (> 1).
    :param warmup_samples: samples a run needs before its period is given (3 to 10^6).
    """

    def __init__(self, *, gap_factor: float = 5.0, warmup_samples: int = 32) -> None:
        """Check the options; no stamp seen yet."""
        _check_options(gap_factor, warmup_samples)
        self._gap_factor = float(gap_factor)
        self._warmup = int(warmup_samples)
        self._warm_cap = _WARM_CAP * self._warmup
        self._samples = 0
        self._missed = 0
        self._backwards = 0
        self._gaps = 0
        self._gap_time_ns = 0.0
        self._rate_changes = 0
        self._judged = 0                  # stamp differences compared with a period
        self._short = 0                   # ... of them below the burst fraction
        self._bursts = 0
        self._pooled_ssr = 0.0            # ns^2, over closed runs
        self._pooled_dof = 0
        self._last_period_ns = _NAN       # of the last warm run
        self._differences = _DifferenceCounts()
        self._pending: tuple[int, float, float] | None = None   # kind, old period, lateness
        self._last: int | None = None
        self._begin_run(0)

    @property
    def period_s(self) -> float:
        """Long-run period of the current run (s); NaN while not warm."""
        return self._f_period * _NS if self._warm else _NAN

    @property
    def rel_stderr(self) -> float:
        """Relative standard error of :attr:`period_s` (1); NaN while not warm."""
        return self._f_rel if self._warm else _NAN

    @property
    def warm(self) -> bool:
        """True once the current run's period is known well enough to be given."""
        return self._warm

    @property
    def last_stamp_ns(self) -> int | None:
        """The newest stamp (ns); None before any and after :meth:`reset`."""
        return self._last

    def reset(self) -> None:
        """Forget the current run (a model restart); the counters of :meth:`summary` stay."""
        if self._last is not None:
            self._close_run()
            self._settle_pending()
        self._last = None
        self._begin_run(0)

    def update(self, stamp_ns: int) -> StampCheck:
        """
        Classify one header stamp (integer ns) and update the period.

        :raises InputError: the stamp is not an integer.
        """
        try:
            stamp = operator.index(stamp_ns)
        except TypeError as err:
            raise InputError(f'stamp_ns must be an integer (nanoseconds), got '
                             f'{type(stamp_ns).__name__}') from err
        code, period_s, rel, dt_s, missed = self._step(stamp)
        return StampCheck(kind=STAMP_KINDS[code], period_s=period_s, rel_stderr=rel,
                          dt_s=dt_s, missed=missed)

    def update_many(self, stamp_ns: ArrayLike) -> StampReport:
        """
        Classify a block of header stamps (integer ns), as :meth:`update` on each in turn.

        Stretches of ordinary samples are done vectorised, anything else one by one.
        """
        stamps = _as_stamps(stamp_ns)
        n = len(stamps)
        if n == 1:      # the live node's usual block; under _MIN_PASS: _step, as below
            kind, period, rel_stderr, dt, missed = self._step(int(stamps[0]))
            return StampReport(kind=_KINDS[kind:kind + 1].copy(), period_s=np.array([period]),
                               rel_stderr=np.array([rel_stderr]), dt_s=np.array([dt]),
                               missed=np.array([missed], dtype=np.int64))
        code = np.zeros(n, dtype=np.int8)
        rows = _Rows(code=code, period_s=np.full(n, _NAN), rel_stderr=np.full(n, _NAN),
                     dt_s=np.full(n, _NAN), missed=np.zeros(n, dtype=np.int64))
        k = 0
        reach = _MIN_PASS
        while k < n:
            if self._warm and n - k >= _MIN_PASS:
                span = min(n - k, reach, self._next_fold - self._fit_count)
                used = self._pass(stamps[k:k + span], k, rows)
                stopped = used < span
                k += used
                reach = max(_MIN_PASS, 2 * used) if stopped else min(_MAX_PASS, 4 * reach)
                if not stopped:
                    continue
            if k < n:
                (code[k], rows.period_s[k], rows.rel_stderr[k], rows.dt_s[k],
                 rows.missed[k]) = self._step(int(stamps[k]))
                k += 1
        return StampReport(kind=np.array(STAMP_KINDS)[code], period_s=rows.period_s,
                           rel_stderr=rows.rel_stderr, dt_s=rows.dt_s, missed=rows.missed)

    def summary(self) -> StampSummary:
        """What the stamps showed since construction (:meth:`reset` keeps the counters)."""
        gaps, gap_time_ns, changes = self._gaps, self._gap_time_ns, self._rate_changes
        if self._pending is not None:             # not confirmed yet: taken as it was seen
            kind, _, lateness = self._pending
            gaps += kind == _GAP
            gap_time_ns += lateness if kind == _GAP else 0.0
            changes += kind == _RATE_CHANGE
        period_ns = self._f_period if self._warm else self._last_period_ns
        ssr, dof = self._pooled_ssr, self._pooled_dof
        if self._last is not None and self._snap_dof > 0:
            ssr, dof = ssr + self._snap_ssr, dof + self._snap_dof
        quantum = self._differences.quantum_ns()
        if quantum is not None and quantum < 0.01 * period_ns:
            quantum = None
        return StampSummary(
            samples=self._samples,
            rate_hz=1e9 / period_ns if period_ns > 0.0 else _NAN,
            period_s=period_ns * _NS if period_ns > 0.0 else _NAN,
            jitter_s=math.sqrt(ssr / dof) * _NS if dof else _NAN,
            quantum_s=None if quantum is None else quantum * _NS,
            bursts=self._bursts,
            burst_fraction=self._short / self._judged if self._judged else _NAN,
            missed=self._missed, gaps=gaps, gap_time_s=gap_time_ns * _NS,
            rate_changes=changes, backwards=self._backwards)

    # --- one sample -------------------------------------------------------------------------

    def _step(self, stamp: int) -> tuple[int, float, float, float, int]:
        """One stamp: (kind code, period_s, rel_stderr, dt_s, missed)."""
        self._samples += 1
        last = self._last
        self._last = stamp
        if last is None:
            self._begin_run(stamp)
            return _OK, _NAN, _NAN, _NAN, 0
        diff = stamp - last
        dt_s = diff * _NS
        if diff < 0:
            self._backwards += 1
            self._restart(stamp, _BACKWARDS, 0.0)
            return _BACKWARDS, _NAN, _NAN, dt_s, 0
        self._differences.add(diff)
        self._run_count += 1
        local = self._index + 1 - self._ck_index
        offset = stamp - self._ck_stamp - self._q * local
        if not self._usable:
            return (_OK, *self._boot_sample(stamp, local, offset), dt_s, 0)
        period = self._f_period
        dj = local - self._f_mi
        e = offset - (self._f_my + self._f_slope * dj)
        band = _band(self._f_var, self._f_n, dj, self._f_cxx, period,
                     max(self._extent_prev, self._extent), math.sqrt, min)
        link = float(diff * 4) < period
        self._judged += 1
        self._short += link
        self._bursts += link and not self._prev_link
        self._prev_link = link
        if -band <= e <= band:                   # the ordinary sample
            if abs(e) > self._extent:
                self._extent = abs(e)
            if self._cusum_hi:
                self._cusum_hi -= 1
            if self._cusum_lo:
                self._cusum_lo -= 1
            self._drop_run = self._m_prev = 0
            self._catchup = False
            return (_OK, *self._fit_sample(stamp, local, offset, True), dt_s, 0)
        return self._judge(stamp, local, offset, e, band, dt_s)

    def _judge(self, stamp: int, local: int, offset: int, e: float, band: float,
               dt_s: float) -> tuple[int, float, float, float, int]:
        """A stamp outside the band: gap, drops, late, outlier or rate change."""
        period = self._f_period
        if e > self._gap_factor * period + band:
            if not self._warm:          # or the end of a first burst: look at more samples
                self._usable = False
                return (_OK, *self._boot_sample(stamp, local, offset), dt_s, 0)
            self._restart(stamp, _GAP, e)
            return _GAP, _NAN, _NAN, dt_s, 0
        m_prev, self._m_prev = self._m_prev, 0
        missed, high, low, fitted = 0, False, False, True
        if self._catchup and band < e <= self._catchup_bound + band:
            self._catchup_bound, fitted = e, False          # still releasing a queue
        else:
            self._catchup = False
            if e < -band and m_prev and e + m_prev * period >= -band:
                self._withdraw_last(m_prev)                  # that "drop" was a late sample
                local -= m_prev
                offset += self._q * m_prev
                e += m_prev * period
                if e > band:
                    self._catchup, self._catchup_bound, fitted = True, e, False
                else:
                    self._extent = max(self._extent, abs(e))
            elif e < -band:
                low = True
            else:
                missed = math.ceil((e - band) / period)
                if e - missed * period < -band:
                    missed, high = 0, True
                else:
                    local += missed
                    offset -= self._q * missed
                    self._extent = max(self._extent, abs(e - missed * period))
                    self._record_drop(missed)
        self._cusum_hi = self._cusum_hi + _CUSUM_STEP if high else max(0, self._cusum_hi - 1)
        self._cusum_lo = self._cusum_lo + _CUSUM_STEP if low else max(0, self._cusum_lo - 1)
        self._drop_run = self._drop_run + 1 if missed else 0
        self._prune_window()
        if (self._cusum_hi >= _CUSUM_ALARM or self._cusum_lo >= _CUSUM_ALARM
                or self._drop_run >= _DROP_RUN or self._window_sum >= _DROP_ALARM):
            self._missed -= self._window_sum                 # the rate changed instead
            self._restart(stamp, _RATE_CHANGE, e)
            return _RATE_CHANGE, _NAN, _NAN, dt_s, 0
        if fitted:
            return (_OK, *self._fit_sample(stamp, local, offset, not (high or low)), dt_s,
                    missed)
        self._index = self._ck_index + local
        return _OK, self.period_s, self.rel_stderr, dt_s, missed

    def _record_drop(self, missed: int) -> None:
        """Count ``missed`` samples dropped before the current one."""
        self._missed += missed
        self._m_prev = missed
        self._window.append((self._run_count, missed))
        self._window_sum += missed

    def _prune_window(self) -> None:
        """Forget the drops judged more than the window's length of samples ago."""
        window = self._window
        while window and window[0][0] <= self._run_count - _DROP_WINDOW:
            self._window_sum -= window.popleft()[1]

    def _withdraw_last(self, missed: int) -> None:
        """The previous sample's ``missed`` drops were a late sample after all."""
        self._missed -= missed
        self._index -= missed
        self._window_sum -= self._window.pop()[1]
        self._drop_run = 0

    def _boot_sample(self, stamp: int, local: int, offset: int) -> tuple[float, float]:
        """A sample while the run is too short to classify stamps: fitted as it comes."""
        self._add(local, offset)
        self._keep_early(stamp)
        self._check_usable()
        return self._after_add(True)

    def _keep_early(self, stamp: int) -> None:
        """Keep a fitted stamp and its index until the run is warm; note the largest step."""
        early = self._early
        if early is None:
            return
        if early and stamp - early[-1] > self._early_max:
            self._early_max, self._early_at = stamp - early[-1], len(early)
        early.append(stamp)
        self._early_index.append(self._index)
        if len(early) > _EARLY_LIMIT:
            self._early = None

    def _check_usable(self) -> None:
        """
        Start classifying once the line is good, after two checks of the early samples.

        A stray leading part (a stale first stamp, a gap in the first samples) is dropped.
        """
        while self._fit_count >= _CLASSIFY_SAMPLES and self._f_rel <= _CLASSIFY_REL:
            early, index, at = self._early, self._early_index, self._early_at
            if early is not None and self._early_max > self._gap_factor * self._f_period:
                if len(early) - at < _CLASSIFY_SAMPLES:
                    return                               # too few samples after it to tell
                lateness = _lateness_after(early, index, at, self._gap_factor)
                if lateness is not None:
                    self._settle_pending()
                    self._pending = (_GAP, _NAN, lateness)
                    self._refit_early(early[at:], [i - index[at] for i in index[at:]])
                    continue
            self._classify(math.inf)
            return

    def _reindex_early(self) -> float:
        """Refit the early samples at the indices their drops imply: their extent (ns)."""
        early = self._early
        if early is None:
            return math.inf
        index, extent = _reindexed(early, self._early_index)
        if index is not None:
            self._missed += index[-1] - self._early_index[-1]
            self._refit_early(early, index)
        return extent

    def _classify(self, extent: float) -> None:
        """Classify stamps from now on; ``extent`` (ns) bounds the residuals seen so far."""
        self._usable = True
        self._cusum_hi = self._cusum_lo = self._drop_run = self._m_prev = 0
        self._catchup = False
        self._extent_prev, self._extent = extent, -1.0

    def _refit_early(self, stamps: list[int], index: list[int]) -> None:
        """Fit the run afresh to these of its early stamps, at these indices from 0."""
        run_count = self._run_count
        self._begin_run(stamps[0])
        for stamp, at in zip(stamps[1:], index[1:]):
            local = at - self._ck_index
            self._add(local, stamp - self._ck_stamp - self._q * local)
            self._keep_early(stamp)
            self._after_add(True)
        self._run_count = run_count

    # --- the fit ----------------------------------------------------------------------------

    def _fit_sample(self, stamp: int, local: int, offset: int,
                    in_band: bool) -> tuple[float, float]:
        """Add a classified sample to the line: (period_s, rel_stderr) after it."""
        self._add(local, offset)
        self._keep_early(stamp)
        return self._after_add(in_band)

    def _add(self, local: int, offset: int) -> None:
        """Add the sample at local index ``local`` with local stamp ``offset`` (ns)."""
        self._index = self._ck_index + local
        self._last_offset = offset
        self._nb += 1
        self._bi += local
        self._by += offset
        self._bii += local * local
        y = float(offset)
        self._biy += float(local) * y
        self._byy += y * y
        self._fit_count += 1
        self._refit()

    def _after_add(self, in_band: bool) -> tuple[float, float]:
        """Warm-up, snapshot and fold after a sample was added: (period_s, rel_stderr)."""
        if self._usable and not self._warm and self._warm_now():
            self._classify(self._reindex_early())       # hindsight on the early samples
            if self._warm_now():
                self._warm = True
                self._early = None
                self._confirm_pending(self._f_period)
        if in_band:
            self._snap_period, self._snap_warm = self._f_period, self._warm
            self._snap_ssr, self._snap_dof = self._f_ssr, self._fit_count - 2
        result = ((self._f_period * _NS, self._f_rel) if self._warm else (_NAN, _NAN))
        if self._fit_count == self._next_fold:
            self._fold()
        return result

    def _warm_now(self) -> bool:
        """Whether the current line is good enough to give its period."""
        return bool(_warm_condition(self._f_n, self._f_rel, self._f_period, self._warmup,
                                    self._warm_cap))

    def _refit(self) -> None:
        """The line through the run's samples, from the sums."""
        if self._fit_count < 3:
            self._f_n = float(self._fit_count)
            self._f_mi = self._f_my = self._f_cxx = self._f_cxy = self._f_cyy = _NAN
            self._f_slope = self._f_var = self._f_period = self._f_rel = _NAN
            self._f_ssr = 0.0
            return
        if self._nb:
            n, mi, my, cxx, cxy, cyy = _combine(
                float(self._na), self._mia, self._mya, self._cxxa, self._cxya, self._cyya,
                float(self._nb), float(self._bi), float(self._by), float(self._bii),
                self._biy, self._byy)
        else:
            n, mi, my = float(self._na), self._mia, self._mya
            cxx, cxy, cyy = self._cxxa, self._cxya, self._cyya
        slope, ssr, var, period, se = _line(n, cxx, cxy, cyy, float(self._q), math.sqrt)
        self._f_n, self._f_mi, self._f_my, self._f_cxx = n, mi, my, cxx
        self._f_cxy, self._f_cyy, self._f_slope, self._f_var = cxy, cyy, slope, var
        self._f_period, self._f_ssr = period, ssr
        self._f_rel = se / period if period > 0.0 else math.inf

    def _fold(self) -> None:
        """Move the local origin to the newest sample: centred sums, new reference line."""
        q = round(self._f_period) if self._f_period > 0.0 else self._q
        shift = self._index - self._ck_index              # of the newest sample, the origin
        moved = self._last_offset + self._q * shift        # its stamp minus the old origin's
        dq = float(self._q - q)
        mi, cxx, cxy = self._f_mi, self._f_cxx, self._f_cxy
        self._na = self._fit_count
        self._mia = mi - shift
        self._mya = self._f_my + dq * mi + float(q * shift - moved)
        self._cxxa = cxx
        self._cxya = cxy + dq * cxx
        self._cyya = self._f_cyy + 2.0 * dq * cxy + dq * dq * cxx
        self._nb = self._bi = self._by = self._bii = 0
        self._biy = self._byy = 0.0
        self._ck_index, self._ck_stamp, self._q = self._index, self._ck_stamp + moved, q
        if self._extent >= 0.0:
            self._extent_prev, self._extent = self._extent, -1.0
        self._next_fold = (2 * self._next_fold if self._next_fold < _FOLD_EVERY
                           else self._next_fold + _FOLD_EVERY)
        self._refit()

    # --- runs -------------------------------------------------------------------------------

    def _begin_run(self, stamp: int) -> None:
        """Start a run at ``stamp``: its first sample, index 0."""
        self._na = 0
        self._mia = self._mya = self._cxxa = self._cxya = self._cyya = 0.0
        self._nb, self._bi, self._by, self._bii = 1, 0, 0, 0
        self._biy = self._byy = 0.0
        self._ck_index, self._ck_stamp, self._q = 0, stamp, 0
        self._index = self._last_offset = 0
        self._fit_count = self._run_count = 1
        self._next_fold = _FIRST_FOLD
        self._usable = self._warm = False
        self._cusum_hi = self._cusum_lo = self._drop_run = self._m_prev = 0
        self._window: collections.deque[tuple[int, int]] = collections.deque()
        self._window_sum = 0
        self._catchup, self._catchup_bound = False, 0.0
        self._extent_prev, self._extent = math.inf, -1.0     # none seen: band from spread
        self._prev_link = False
        self._early: list[int] | None = [stamp]        # fitted stamps until warm
        self._early_index = [0]
        self._early_max, self._early_at = -1, 0
        self._snap_period, self._snap_warm, self._snap_ssr, self._snap_dof = _NAN, False, 0.0, 0
        self._refit()

    def _restart(self, stamp: int, kind: int, lateness: float) -> None:
        """Close the run and start a new one at ``stamp`` (a gap, backward step, rate change)."""
        old_period = self._snap_period if self._usable else _NAN
        self._close_run()
        self._settle_pending()
        if kind != _BACKWARDS:
            self._pending = (kind, old_period, lateness)
        self._begin_run(stamp)

    def _close_run(self) -> None:
        """Pool the closing run's residuals; keep its period if it was warm."""
        if self._snap_dof > 0:
            self._pooled_ssr += self._snap_ssr
            self._pooled_dof += self._snap_dof
        if self._snap_warm:
            self._last_period_ns = self._snap_period

    def _settle_pending(self) -> None:
        """A restart whose new run never got warm counts as what it looked like."""
        if self._pending is not None:
            kind, _, lateness = self._pending
            self._pending = None
            if kind == _GAP:
                self._gaps += 1
                self._gap_time_ns += lateness
            else:
                self._rate_changes += 1

    def _confirm_pending(self, period: float) -> None:
        """The run after a restart is warm: same period (gap) or not (rate change)."""
        if self._pending is None:
            return
        _, old_period, lateness = self._pending
        if math.isnan(old_period):                    # nothing to compare with
            self._settle_pending()
            return
        if abs(period / old_period - 1.0) <= _SAME_RATE:
            self._gaps += 1
            self._gap_time_ns += lateness
        else:
            self._rate_changes += 1
        self._pending = None

    # --- ordinary samples, vectorised -------------------------------------------------------

    def _pass(self, x: NDArray[np.int64], lo: int, rows: _Rows) -> int:
        """
        Take the leading ordinary samples of ``x`` (rows from ``lo``), vectorised: how many.

        Only for a warm run. Every sample is first assumed ordinary (no drop, in the band): the sums and the line
        after each one are cumulative, so the residual of each against the line before it
        follows directly. The samples before the first that is not ordinary are taken, with
        the floating-point operations of :meth:`_step`. ``x`` must end at the next fold.
        """
        span = len(x)
        diff = np.empty(span, dtype=np.int64)
        diff[0] = x[0] - self._last
        np.subtract(x[1:], x[:-1], out=diff[1:])
        first = self._index + 1 - self._ck_index
        local = np.arange(first, first + span, dtype=np.int64)
        offset = (x - self._ck_stamp) - self._q * local
        jf, yf = local.astype(float), offset.astype(float)
        bi = self._bi + np.cumsum(local)
        by = self._by + np.cumsum(offset)
        bii = self._bii + np.cumsum(local * local)
        biy = _running_sum(self._biy, jf * yf)
        byy = _running_sum(self._byy, yf * yf)
        nb = (self._nb + np.arange(1, span + 1)).astype(float)
        n, mi, my, cxx, cxy, cyy = _combine(
            float(self._na), self._mia, self._mya, self._cxxa, self._cxya, self._cyya,
            nb, bi.astype(float), by.astype(float), bii.astype(float), biy, byy)
        with np.errstate(divide='ignore', invalid='ignore'):
            slope, ssr, var, period, se = _line(n, cxx, cxy, cyy, float(self._q), np.sqrt)
            rel = np.where(period > 0.0, se / period, np.inf)
        n_b, mi_b, my_b = _before(self._f_n, n), _before(self._f_mi, mi), _before(self._f_my, my)
        slope_b, period_b = _before(self._f_slope, slope), _before(self._f_period, period)
        dj = jf - mi_b
        e = yf - (my_b + slope_b * dj)
        extent = np.maximum.accumulate(np.concatenate(([self._extent], np.abs(e))))
        band = _band(_before(self._f_var, var), n_b, dj, _before(self._f_cxx, cxx), period_b,
                     np.maximum(self._extent_prev, extent[:-1]), np.sqrt, np.minimum)
        ordinary = (e >= -band) & (e <= band) & (diff >= 0)
        used = span if ordinary.all() else int(np.argmin(ordinary))
        if not used:
            return 0
        last = used - 1
        out = slice(lo, lo + used)
        rows.dt_s[out] = diff[:used] * _NS
        rows.period_s[out] = period[:used] * _NS
        rows.rel_stderr[out] = rel[:used]
        link = (diff[:used] * 4).astype(float) < period_b[:used]
        self._judged += used
        self._short += int(np.count_nonzero(link))
        self._bursts += (int(np.count_nonzero(link[1:] & ~link[:-1]))
                         + (bool(link[0]) and not self._prev_link))
        self._prev_link = bool(link[last])
        self._differences.add_many(diff[:used])
        self._samples += used
        self._run_count += used
        self._cusum_hi, self._cusum_lo = max(0, self._cusum_hi - used), max(0, self._cusum_lo - used)
        self._drop_run = self._m_prev = 0
        self._catchup = False
        self._extent = float(extent[used])
        self._last = int(x[last])
        self._index += used
        self._last_offset = int(offset[last])
        self._nb += used
        self._bi, self._by, self._bii = int(bi[last]), int(by[last]), int(bii[last])
        self._biy, self._byy = float(biy[last]), float(byy[last])
        self._fit_count += used
        self._f_n, self._f_mi, self._f_my = float(n[last]), float(mi[last]), float(my[last])
        self._f_cxx, self._f_cxy, self._f_cyy = float(cxx[last]), float(cxy[last]), float(cyy[last])
        self._f_slope, self._f_var = float(slope[last]), float(var[last])
        self._f_period, self._f_rel = float(period[last]), float(rel[last])
        self._f_ssr = float(ssr[last])
        self._snap_period, self._snap_warm = self._f_period, True
        self._snap_ssr, self._snap_dof = self._f_ssr, self._fit_count - 2
        if self._fit_count == self._next_fold:
            self._fold()
        return used


@dataclasses.dataclass(frozen=True, slots=True)
class _Rows:
    """Output arrays of :meth:`SampleClock.update_many`, filled in place."""

    code: NDArray[np.int8]
    period_s: NDArray[np.float64]
    rel_stderr: NDArray[np.float64]
    dt_s: NDArray[np.float64]
    missed: NDArray[np.int64]


def analyse_stamps(stamp_ns: ArrayLike, *, gap_factor: float = 5.0) -> StampSummary:
    """
    Batch twin of :class:`SampleClock`: the summary of a whole record of stamps (ns).

    Equal to ``SampleClock(gap_factor=gap_factor)``, :meth:`~SampleClock.update_many`, then
    :meth:`~SampleClock.summary`.
    """
    clock = SampleClock(gap_factor=gap_factor)
    clock.update_many(stamp_ns)
    return clock.summary()


def stamp_quantum_ns(stamp_ns: ArrayLike) -> int | None:
    """
    The quantum (ns) of the clock that made the stamps, or None if none shows.

    The greatest common divisor of the common non-negative stamp differences (each value at
    least 0.1 % of them, together at least 99 %; the first 64 distinct values are counted). It
    must be finer than the smallest common positive difference unless equal stamps are
    common: a clean clock with drops (differences T and 2T) has no quantum, a 10 ms clock at
    200 Hz (differences 0 and 10 ms) has one. Fine-grained stamps give None.
    """
    stamps = _as_stamps(stamp_ns)
    differences = np.diff(stamps)
    counts = _DifferenceCounts()
    counts.add_many(differences[differences >= 0])
    return counts.quantum_ns()


def choose_time_source(header_ns: ArrayLike, receive_ns: ArrayLike) -> tuple[str, str]:
    """
    Pick ``'header'`` stamps or ``'receive'`` times of the same samples, with a reason.

    Header stamps are the sample times and win unless they are unusable (mostly zero or
    negative, all equal, going backwards at more than a quarter of the samples, no steady
    rate) or markedly worse: residual jitter about the long-run line above 3 times that of the
    receive times and above 20 % of a period.

    :param header_ns: (n,) header stamps (ns), in arrival order.
    :param receive_ns: (n,) receive (bag) times of the same messages (ns).
    :returns: the source and a one-line reason, e.g.
        ``'header stamps: 400.00 Hz, jitter 0.289 ms (1 ms clock quantum)'``.
    """
    header, receive = _as_stamps(header_ns), _as_stamps(receive_ns)
    if len(header) != len(receive) or len(header) < 2:
        raise InputError(f'need at least 2 header stamps and as many receive times, got '
                         f'{len(header)} and {len(receive)}')
    valid = header > 0
    if not valid.any():
        return 'receive', 'receive times: header stamps all zero'
    if 2 * np.count_nonzero(valid) < len(header):
        return 'receive', (f'receive times: header stamps zero or negative in '
                           f'{len(header) - np.count_nonzero(valid)} of {len(header)}')
    used = header[valid]
    if np.all(used == used[0]):
        return 'receive', 'receive times: header stamps all equal'
    head = analyse_stamps(used)
    if 4 * head.backwards > head.samples:
        return 'receive', (f'receive times: header stamps go backwards at {head.backwards} '
                           f'of {head.samples} samples')
    if not head.rate_hz > 0.0:
        return 'receive', 'receive times: header stamps show no steady rate'
    rec = analyse_stamps(receive)
    described = (f'{head.rate_hz:.2f} Hz, jitter {_duration(head.jitter_s)}'
                 + ('' if head.quantum_s is None
                    else f' ({_duration(head.quantum_s)} clock quantum)'))
    if (head.jitter_s > _SOURCE_JITTER_RATIO * rec.jitter_s
            and head.jitter_s > _SOURCE_JITTER_PERIODS * head.period_s):
        return 'receive', (f'receive times: header stamps {described} vs receive jitter '
                           f'{_duration(rec.jitter_s)}')
    return 'header', f'header stamps: {described}'


# --- helpers --------------------------------------------------------------------------------

class _DifferenceCounts:
    """How often each non-negative stamp difference occurred (the first 64 distinct values)."""

    __slots__ = ('counts', 'other', 'total')

    def __init__(self) -> None:
        """No difference counted."""
        self.counts: dict[int, int] = {}
        self.other = 0
        self.total = 0

    def add(self, diff: int) -> None:
        """Count one difference (ns)."""
        self.total += 1
        counts = self.counts
        if diff in counts:
            counts[diff] += 1
        elif len(counts) < _QUANTUM_VALUES:
            counts[diff] = 1
        else:
            self.other += 1

    def add_many(self, diffs: NDArray[np.int64]) -> None:
        """Count differences (ns) in order, as :meth:`add` on each would."""
        if not len(diffs):
            return
        self.total += len(diffs)
        values, first, freq = np.unique(diffs, return_index=True, return_counts=True)
        counts = self.counts
        known = np.isin(values, np.fromiter(counts, dtype=np.int64, count=len(counts)))
        for value, count in zip(values[known].tolist(), freq[known].tolist()):
            counts[value] += count
        new = np.flatnonzero(~known)
        new = new[np.argsort(first[new], kind='stable')]
        room = _QUANTUM_VALUES - len(counts)
        for value, count in zip(values[new[:room]].tolist(), freq[new[:room]].tolist()):
            counts[value] = count
        self.other += int(freq[new[room:]].sum())

    def quantum_ns(self) -> int | None:
        """The rule of :func:`stamp_quantum_ns` on the counts."""
        common = [v for v, c in self.counts.items() if c * _QUANTUM_COMMON >= self.total]
        explained = sum(self.counts[v] for v in common)
        if len(common) < 2 or (self.total - explained) * _QUANTUM_UNEXPLAINED > self.total:
            return None
        quantum = math.gcd(*common)
        if 0 not in common and quantum == min(common):
            return None
        return quantum or None


def _combine(na: float, mia: float, mya: float, cxxa: float, cxya: float, cyya: float,
             nb: _Value, bi: _Value, by: _Value, bii: _Value, biy: _Value, byy: _Value,
             ) -> tuple[_Value, _Value, _Value, _Value, _Value, _Value]:
    """
    Count, means and centred sums of two parts of a run (Chan's parallel formulas).

    Part A is given centred (count, mean index and stamp, ``Sxx``, ``Sxy``, ``Syy``), part B
    as raw sums of local index, stamp, index^2, index * stamp and stamp^2 (floats or float
    arrays: the same operations either way).
    """
    n = na + nb
    mib = bi / nb
    myb = by / nb
    di = mib - mia
    dy = myb - mya
    w = na * nb / n
    wb = nb / n
    return (n, mia + di * wb, mya + dy * wb,
            cxxa + (bii - bi * mib) + di * di * w,
            cxya + (biy - bi * myb) + di * dy * w,
            cyya + (byy - by * myb) + dy * dy * w)


def _line(n: _Value, cxx: _Value, cxy: _Value, cyy: _Value, q: float,
          sqrt: Callable[[_Value], _Value]) -> tuple[_Value, _Value, _Value, _Value, _Value]:
    """Slope, residual sum of squares, variance, period (q + slope) and slope error (ns)."""
    slope = cxy / cxx
    ssr = cyy - slope * cxy
    ssr = (ssr + abs(ssr)) * 0.5                     # max(ssr, 0) for floats and arrays
    var = ssr / (n - 2.0)
    return slope, ssr, var, q + slope, sqrt(var / cxx)


def _band(var: _Value, n: _Value, dj: _Value, cxx: _Value, period: _Value, extent: _Value,
          sqrt: Callable[[_Value], _Value],
          minimum: Callable[[_Value, _Value], _Value]) -> _Value:
    """
    Half-width (ns) of the band a new residual is expected in, ``dj`` from the mean index.

    Four prediction standard errors, or the residual ``extent`` seen plus half a period if
    less (a bounded pattern: quantisation, bursts), plus the floor.
    """
    spread = _BAND_SIGMAS * sqrt(var * (1.0 + 1.0 / n + dj * dj / cxx))
    return minimum(spread, extent + _EXTENT_MARGIN * period) + period * _BAND_FLOOR


def _warm_condition(n: _Value, rel: _Value, period: _Value, warmup: int, cap: int) -> _Value:
    """Whether a run of ``n`` samples with this relative error gives its period."""
    return (n >= warmup) & ((rel <= _WARM_REL) | ((n >= cap) & (period > 0.0)))


def _running_sum(start: float, values: NDArray[np.float64]) -> NDArray[np.float64]:
    """``start`` plus the cumulative sums of ``values``, added one by one as a loop would."""
    return np.cumsum(np.concatenate(([start], values)))[1:]


def _before(value: float, after: NDArray[np.float64]) -> NDArray[np.float64]:
    """The values before each sample: ``value``, then ``after`` shifted by one."""
    return np.concatenate(([value], after[:-1]))


def _lateness_after(stamps: list[int], index: list[int], at: int,
                    gap_factor: float) -> float | None:
    """
    How much later (ns) ``stamps[at:]`` lie than the sample before them, or None if in line.

    The line through ``stamps[at:]`` (at ``index[at:]``) predicts the stamp before them; if
    that is earlier than predicted by more than ``gap_factor`` periods plus the band, the
    run has a gap at ``at``.
    """
    x = np.array(index[at:], dtype=float) - index[at]
    y = (np.array(stamps[at:], dtype=np.int64) - stamps[at]).astype(float)
    mi, my, cxx, slope, residual = _least_squares(x, y)
    var = float(residual @ residual) / (len(x) - 2.0)
    dj = (index[at - 1] - index[at]) - mi
    before = (stamps[at - 1] - stamps[at]) - (my + slope * dj)
    band = _band(var, float(len(x)), dj, cxx, slope, math.inf, math.sqrt, min)
    return -before if before < -(gap_factor * slope + band) else None


def _reindexed(stamps: list[int], index: list[int]) -> tuple[list[int] | None, float]:
    """
    Indices of a run's early samples corrected for the drops their stamps show.

    A drop raises the lag (stamp in periods minus samples received) by one for good; the
    stamp pattern only makes it oscillate. The fewest drops that explain the lag are the
    non-decreasing fit of it (isotonic regression) rounded to whole periods, refitted a few
    times. They replace the indices if the residual envelope (max - min) narrows by
    :data:`_REINDEX_GAIN` periods. Returns the new indices (None if unchanged) and the
    largest residual of the final fit (ns).
    """
    y = (np.array(stamps, dtype=np.int64) - stamps[0]).astype(float)
    count = np.arange(len(y), dtype=float)
    x = np.array(index, dtype=float)
    slope, residual = _least_squares(x, y)[3:]
    trial = x
    for _ in range(_REINDEX_ROUNDS):
        level = scipy.optimize.isotonic_regression(y / _least_squares(trial, y)[3] - count).x
        turn = 2.0 * np.pi * level
        offset = math.atan2(float(np.sin(turn).sum()), float(np.cos(turn).sum())) / (2.0 * np.pi)
        drops = np.rint(level - offset)
        update = count + drops - drops[0]
        if np.array_equal(update, trial):
            break
        trial = update
    if np.array_equal(trial, x):
        return None, float(np.abs(residual).max())
    trial_slope, trial_residual = _least_squares(trial, y)[3:]
    if (float(trial_residual.max() - trial_residual.min()) / trial_slope
            > float(residual.max() - residual.min()) / slope - _REINDEX_GAIN):
        return None, float(np.abs(residual).max())
    return trial.astype(np.int64).tolist(), float(np.abs(trial_residual).max())


def _least_squares(x: NDArray[np.float64], y: NDArray[np.float64],
                   ) -> tuple[float, float, float, float, NDArray[np.float64]]:
    """Mean x, mean y, centred sum of x^2, slope and residuals of a straight-line fit."""
    mi, my = float(x.mean()), float(y.mean())
    xc = x - mi
    cxx = float(xc @ xc)
    slope = float(xc @ (y - my)) / cxx
    return mi, my, cxx, slope, y - my - slope * xc


def _duration(seconds: float) -> str:
    """A duration with a unit that keeps it at 0.1 or more, three significant digits."""
    for unit, scale in (('s', 1.0), ('ms', 1e-3), ('us', 1e-6)):
        if seconds >= 0.1 * scale:
            return f'{seconds / scale:.3g} {unit}'
    return f'{seconds * 1e9:.3g} ns'


#: STAMP_KINDS as the array :meth:`SampleClock.update_many` indexes (its report's dtype).
_KINDS = np.array(STAMP_KINDS)


def _as_stamps(stamp_ns: ArrayLike) -> NDArray[np.int64]:
    stamps = np.asarray(stamp_ns)
    if stamps.ndim != 1 or not (np.issubdtype(stamps.dtype, np.integer) or stamps.size == 0):
        raise InputError(f'stamp_ns must be a 1-D integer array (nanoseconds), got shape '
                         f'{stamps.shape} dtype {stamps.dtype}')
    return stamps.astype(np.int64, copy=False)


def _check_options(gap_factor: float, warmup_samples: int) -> None:
    if not (isinstance(gap_factor, numbers.Real) and math.isfinite(gap_factor)
            and gap_factor > 1.0):
        raise ParameterError(f'gap_factor must be a finite number > 1 (periods), got '
                             f'{gap_factor!r}')
    if (isinstance(warmup_samples, bool) or not isinstance(warmup_samples, numbers.Integral)
            or not 3 <= warmup_samples <= 1_000_000):
        raise ParameterError(f'warmup_samples must be an integer from 3 to 1000000, got '
                             f'{warmup_samples!r}')


if __name__ == '__main__':
    import time

    def _benchmark(n: int = 1_000_000) -> None:
        """Print the cost per sample of update() and update_many() on a jittered 1 kHz."""
        rng = np.random.default_rng(1)
        stamps = (1_700_000_000 * 10**9 + np.arange(n) * 1_000_000
                  + np.rint(rng.normal(0.0, 20_000.0, n))).astype(np.int64)
        clock = SampleClock()
        start = time.perf_counter()
        clock.update_many(stamps)
        many = time.perf_counter() - start
        clock = SampleClock()
        values = stamps.tolist()
        start = time.perf_counter()
        for value in values:
            clock.update(value)
        single = time.perf_counter() - start
        print(f'{n} samples: update() {single / n * 1e6:.2f} us/sample, update_many '
              f'{many / n * 1e6:.3f} us/sample ({many:.3f} s)')

    _benchmark()
