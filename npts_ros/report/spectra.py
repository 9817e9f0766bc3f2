"""
Whole-record spectra of an offline replay and the comparison of predicted with measured.

* :func:`record_psd` is the whole-record Welch PSD of the paper's Section IV (Hann,
  1000-point segments, 50 % overlap, through :func:`npts_ros.vibration.psd.welch_psd`, the one
  PSD of the package), averaged over the contiguous runs of a record (:func:`contiguous_runs`)
  so that a gap or a restart is never bridged; :func:`choose_nperseg` is the documented
  fallback for short records;
* :class:`StreamingRecordPsd` is their streaming twin for a record pushed in blocks (the
  replay's): the same runs, segment choice and PSD, in memory bounded by the record's runs,
  not its length;
* :func:`psd_peak_hz`, :func:`log_psd_rmse_db` (the paper's "root-mean-square error between
  the curves", in dB of the log PSD) and :func:`pitch_acc_psd_from_rate` (a gyro's pitch-rate
  PSD as pitch angular acceleration, ``(2 pi f)^2 S``) compare predicted with measured.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError, ParameterError
from npts_ros.imu.stamps import SampleClock
from npts_ros.vibration.psd import RollingWelch, welch_psd

#: Paper's Welch segment length, samples (Section IV).
PAPER_NPERSEG = 1000
#: Shortest segment :func:`choose_nperseg` accepts, samples.
MIN_NPERSEG = 32
#: Band of the predicted-vs-measured PSD error, Hz (0.5 Hz: ISO 2631-1's lower limit).
COMPARISON_BAND_HZ = (0.5, 30.0)
#: Lowest frequency considered for a PSD peak, Hz (below it: gravity tracking and drift).
PEAK_MIN_HZ = 0.5
#: Samples :class:`StreamingRecordPsd` keeps at most for the short-record fallback of
#: :func:`choose_nperseg` (32 MB for the replay's four channels).
FALLBACK_KEEP_SAMPLES = 1_000_000
#: Run rates :class:`StreamingRecordPsd` sums together: equal to this relative step (1e-6,
#: ten thousand times finer than :func:`record_psd`'s rate tolerance).
RATE_GROUP_REL = 1e-6

@dataclasses.dataclass(frozen=True)
class PsdChoice:
    """
    Welch segmenting for a record (:func:`choose_nperseg`).

    ``nperseg`` None means no PSD can be estimated; ``note`` says why the paper's 1000 was
    not used (None when it was).
    """

    nperseg: int | None
    note: str | None


def choose_nperseg(samples: int, *, nperseg: int = PAPER_NPERSEG) -> PsdChoice:
    """
    Segment length for a record of ``samples`` contiguous samples.

    The paper's 1000 points whenever the record holds at least four segments' worth
    (``samples >= 4 nperseg``: seven 50 %-overlapping segments); otherwise the documented
    fallback ``nperseg = samples // 4`` (seven segments again, coarser resolution
    ``fs / nperseg``), and no PSD below :data:`MIN_NPERSEG` points.
    """
    if int(nperseg) != nperseg or nperseg < MIN_NPERSEG:
        raise ParameterError(f'nperseg must be an integer >= {MIN_NPERSEG}, got {nperseg}')
    if samples >= 4 * nperseg:
        return PsdChoice(int(nperseg), None)
    fallback = samples // 4
    if fallback < MIN_NPERSEG:
        return PsdChoice(None, f'record of {samples} contiguous samples is too short for a '
                               f'Welch PSD (needs >= {4 * MIN_NPERSEG})')
    return PsdChoice(fallback, f'record of {samples} contiguous samples < 4 x {nperseg}: '
                               f'nperseg = samples // 4 = {fallback} instead of the '
                               f"paper's {nperseg}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class PsdSettings:
    """
    How a :class:`RecordPsd` was estimated (:meth:`RecordPsd.settings`), for metrics.json.

    Rate ``fs_hz``, Hz; ``nperseg``/``noverlap`` samples; the Welch window, detrend and
    scaling; bin spacing ``resolution_hz``, Hz; ``segments`` averaged; contiguous runs used
    and skipped; samples in the runs used.
    """

    fs_hz: float
    nperseg: int
    noverlap: int
    window: str = 'hann'
    detrend: str = 'constant'
    scaling: str = 'density'
    resolution_hz: float
    segments: int
    runs_used: int
    runs_skipped: int
    samples_used: int


@dataclasses.dataclass(frozen=True)
class RecordPsd:
    """
    Welch PSD of a whole record (:func:`record_psd`).

    ``f_hz`` (nfreq,); ``psd`` (channels, nfreq) one-sided density, (unit)^2/Hz; ``fs`` the
    rate used, Hz; ``nperseg``/``noverlap`` samples; ``segments`` averaged; ``runs_used`` and
    ``runs_skipped`` contiguous runs used and left out (too short or at another rate);
    ``samples_used`` the samples in the runs used.
    """

    f_hz: NDArray[np.float64]
    psd: NDArray[np.float64]
    fs: float
    nperseg: int
    noverlap: int
    segments: int
    runs_used: int
    runs_skipped: int
    samples_used: int

    @property
    def resolution_hz(self) -> float:
        """Bin spacing ``fs / nperseg``, Hz."""
        return self.fs / self.nperseg

    def settings(self) -> PsdSettings:
        """How the PSD was estimated (for metrics.json; no arrays)."""
        return PsdSettings(fs_hz=self.fs, nperseg=self.nperseg, noverlap=self.noverlap,
                           resolution_hz=self.resolution_hz, segments=self.segments,
                           runs_used=self.runs_used, runs_skipped=self.runs_skipped,
                           samples_used=self.samples_used)


def contiguous_runs(stamp_ns: ArrayLike) -> list[tuple[int, int, float]]:
    """
    ``[start, stop)`` index ranges of a record with no restart, each with its rate (Hz).

    A run ends where the input stage's sample clock (:class:`~npts_ros.imu.stamps.SampleClock`)
    restarts: a gap, a stamp going back, a rate change; the estimator restarts there too.
    The rate is the clock's long-run rate of the run (NaN if the run is too short).
    """
    stamps = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
    if not len(stamps):
        return []
    report = SampleClock().update_many(stamps)
    edges = [0, *np.flatnonzero(report.kind != 'ok').tolist(), len(stamps)]
    runs = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if b > a:
            period = float(report.period_s[b - 1])
            runs.append((int(a), int(b), 1.0 / period if period > 0 else math.nan))
    return runs


def record_psd(stamp_ns: ArrayLike, x: ArrayLike, *, fs: float, nperseg: int,
               rate_tolerance: float = 0.01,
               runs: Sequence[tuple[int, int, float]] | None = None) -> RecordPsd | None:
    """
    Welch PSD of a record, channels along the last axis, averaged over its contiguous runs.

    Each run (:func:`contiguous_runs`) at least ``nperseg`` long whose own long-run rate is
    within ``rate_tolerance`` of ``fs`` is estimated with
    :func:`npts_ros.vibration.psd.welch_psd` (Hann, 50 % overlap, constant detrend); the run
    PSDs are averaged weighted by their segment counts, which for one run is exactly
    ``welch_psd`` of the record.

    :param stamp_ns: (n,) sample times, ns.
    :param x: (n,) or (n, channels), SI units.
    :param fs: sample rate, Hz.
    :param nperseg: segment length (see :func:`choose_nperseg`).
    :param runs: :func:`contiguous_runs` of ``stamp_ns`` when the caller has them already.
    :returns: the PSD, or None when no run is long enough.
    """
    data = np.asarray(x, dtype=float)
    data = data.reshape(len(data), -1)
    stamps = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
    if len(stamps) != len(data):
        raise InputError(f'{len(stamps)} stamps for {len(data)} samples')
    noverlap = nperseg // 2
    hop = nperseg - noverlap
    total: NDArray[np.float64] | None = None
    f_hz: NDArray[np.float64] | None = None
    segments = used = skipped = samples = 0
    for start, stop, run_fs in (contiguous_runs(stamps) if runs is None else runs):
        length = stop - start
        if length < nperseg or not abs(run_fs / fs - 1.0) <= rate_tolerance:
            skipped += 1
            continue
        f_hz, psd = welch_psd(data[start:stop].T, fs, nperseg=nperseg, noverlap=noverlap)
        count = 1 + (length - nperseg) // hop
        total = psd * count if total is None else total + psd * count
        segments += count
        used += 1
        samples += length
    if total is None or f_hz is None:
        return None
    return RecordPsd(f_hz=f_hz, psd=total / segments, fs=float(fs), nperseg=int(nperseg),
                     noverlap=noverlap, segments=segments, runs_used=used,
                     runs_skipped=skipped, samples_used=samples)


def psd_peak_hz(f_hz: ArrayLike, psd: ArrayLike, *, f_min: float = PEAK_MIN_HZ) -> float:
    """Frequency (Hz) of the PSD maximum above ``f_min`` (NaN if no bin lies above it)."""
    f = np.asarray(f_hz, dtype=float)
    p = np.asarray(psd, dtype=float)
    above = f > f_min
    if not np.any(above) or not np.any(np.isfinite(p[above])):
        return math.nan
    return float(f[above][int(np.nanargmax(p[above]))])


def pitch_acc_psd_from_rate(f_hz: ArrayLike, rate_psd: ArrayLike) -> NDArray[np.float64]:
    """
    Pitch angular-acceleration PSD from a pitch-rate PSD: ``(2 pi f)^2 S_rate(f)``.

    Differentiation multiplies a spectrum by ``j 2 pi f``, so the density by ``(2 pi f)^2``:
    (rad/s)^2/Hz in, (rad/s^2)^2/Hz out. This is how a measured gyro is compared with the
    predicted pitch acceleration (the paper's Fig. 7) without differentiating noisy samples.
    Window leakage of a strong narrow peak is then weighted by each bin's own frequency
    instead of the peak's, so within a few bins of such a peak the result differs from the
    PSD of the differentiated signal (one bin from a pure 1.5 Hz tone at 0.4 Hz resolution:
    about 5 dB); broadband content is unaffected.
    """
    f = np.asarray(f_hz, dtype=float)
    return (2.0 * np.pi * f) ** 2 * np.asarray(rate_psd, dtype=float)


def log_psd_rmse_db(f_a: ArrayLike, psd_a: ArrayLike, f_b: ArrayLike, psd_b: ArrayLike, *,
                    band_hz: tuple[float, float] = COMPARISON_BAND_HZ) -> float:
    """
    R.m.s. difference of two PSD curves in dB, ``10 log10`` of each, over a band.

    Curve ``b`` is interpolated (linearly in dB) onto ``a``'s bins inside ``band_hz`` and
    within both axes; NaN if no bin remains or a density is not positive there.

    :returns: ``sqrt(mean((10 log10 a - 10 log10 b)^2))``, dB.
    """
    fa, pa = np.asarray(f_a, dtype=float), np.asarray(psd_a, dtype=float)
    fb, pb = np.asarray(f_b, dtype=float), np.asarray(psd_b, dtype=float)
    lo = max(band_hz[0], fa[0], fb[0])
    hi = min(band_hz[1], fa[-1], fb[-1])
    inside = (fa >= lo) & (fa <= hi)
    if not np.any(inside) or np.any(pa[inside] <= 0) or np.any(pb[(fb >= lo) & (fb <= hi)] <= 0):
        return math.nan
    db_a = 10.0 * np.log10(pa[inside])
    db_b = np.interp(fa[inside], fb, 10.0 * np.log10(np.maximum(pb, np.finfo(float).tiny)))
    return float(np.sqrt(np.mean((db_a - db_b) ** 2)))


class _RateGroup:
    """Runs of one rate (to :data:`RATE_GROUP_REL`): their periodogram sum and counts."""

    def __init__(self, nfreq: tuple[int, int]) -> None:
        self.total = np.zeros(nfreq)
        self.segments = self.runs = self.samples = 0
        self.rate_sum = 0.0


class StreamingRecordPsd:
    """
    :func:`contiguous_runs`, :func:`choose_nperseg` and :func:`record_psd` for a record
    pushed in blocks (any chunking), without keeping it.

    The stamps go through one :class:`~npts_ros.imu.stamps.SampleClock`, which finds the
    same runs block by block as over the whole record (it is the input stage's, chunk for
    chunk the same); each run's samples go through a
    :class:`~npts_ros.vibration.psd.RollingWelch` of ``nperseg`` (reset at every run start)
    whose every segment periodogram is summed: the sum over a run is ``welch_psd`` of it
    times its segment count, so the total over the runs is :func:`record_psd`'s weighted
    mean, to rounding (~1e-13 relative: the same FFTs, summed in another order). The runs'
    rates are known only at the end, so the sums are kept per run rate (to
    :data:`RATE_GROUP_REL`), and the record's rate chooses the runs then, as
    :func:`record_psd` does.

    The fallback segment (``longest run // 4`` when no run reaches ``4 nperseg``) needs
    the record itself: its samples are kept until a run reaches ``4 nperseg`` (then they
    are dropped: the paper's segment will do), and at most ``keep_samples`` of them
    (:data:`FALLBACK_KEEP_SAMPLES`): a longer record of only short runs gets no PSD, with
    the reason (:meth:`choice`).

    :param n_channels: channels of each sample.
    :param nperseg: the segment length, samples (the paper's 1000).
    :param keep_samples: most samples kept for the fallback.
    """

    def __init__(self, n_channels: int, *, nperseg: int = PAPER_NPERSEG,
                 keep_samples: int = FALLBACK_KEEP_SAMPLES) -> None:
        self.n_channels, self.nperseg = int(n_channels), int(nperseg)
        self._clock = SampleClock()
        # fs is a placeholder: the periodograms are unscaled, the density scale comes last
        self._welch = RollingWelch(1.0, n_channels=self.n_channels, nperseg=self.nperseg,
                                   n_segments=1, on_segment=self._add_segment)
        self._nfreq = (self.n_channels, self.nperseg // 2 + 1)
        self._groups: dict[int, _RateGroup] = {}
        self._run_total = np.zeros(self._nfreq)
        self._run_segments = self._run_length = 0
        self._period_s = math.nan             # the clock's period after the latest sample
        self.samples = self.longest = self.runs = self.runs_short = 0
        self._keep_samples = int(keep_samples)
        self._kept: list[tuple[NDArray[np.int64], NDArray[np.float64]]] | None = []
        self._kept_count = 0
        self._kept_overflow = False

    def push(self, stamp_ns: ArrayLike, x: ArrayLike) -> None:
        """
        Take the next samples of the record.

        :param stamp_ns: (n,) sample times, ns, after the earlier ones.
        :param x: (n,) or (n, channels), SI units.
        """
        stamps = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
        data = np.asarray(x, dtype=float).reshape(len(stamps), -1)
        if not len(stamps):
            return
        if data.shape[1] != self.n_channels:
            raise InputError(f'{data.shape[1]} channels pushed to a PSD of {self.n_channels}')
        self._keep(stamps, data)
        report = self._clock.update_many(stamps)
        starts = np.flatnonzero(report.kind != 'ok').tolist()
        if self.samples == 0 and (not starts or starts[0] != 0):
            starts.insert(0, 0)             # the record's first sample starts a run
        edges = [0, *[i for i in starts if i > 0], len(stamps)]
        begins = set(starts)
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            if a in begins:
                self._end_run()
            if b > a:
                self._welch.push(data[a:b])
                self._run_length += b - a
                self._period_s = float(report.period_s[b - 1])
        self.samples += len(stamps)

    @property
    def stamp_rate_hz(self) -> float:
        """The stamps' long-run rate so far (:func:`~npts_ros.imu.stamps.analyse_stamps`), Hz."""
        return self._clock.summary().rate_hz

    def choice(self) -> PsdChoice:
        """:func:`choose_nperseg` of the longest run so far (and why none, past the cap)."""
        longest = max(self.longest, self._run_length)
        choice = choose_nperseg(longest, nperseg=self.nperseg)
        if choice.nperseg is not None and choice.nperseg != self.nperseg \
                and self._kept is None:
            return PsdChoice(None, f'record of {self.samples} samples whose longest '
                                   f'contiguous run has {longest} (< 4 x {self.nperseg}): '
                                   f'the fallback nperseg {choice.nperseg} would need the '
                                   f'whole record, more than the {self._keep_samples} '
                                   'samples kept for it; no PSD')
        return choice

    def result(self, fs: float, *, rate_tolerance: float = 0.01) -> RecordPsd | None:
        """
        :func:`record_psd` of the record at ``fs`` with :meth:`choice`'s segment (None: no
        run long enough at that rate, or no segment choice).
        """
        choice = self.choice()
        if choice.nperseg is None:
            return None
        if choice.nperseg != self.nperseg:        # the fallback: the kept record itself
            assert self._kept is not None
            stamps = np.concatenate([s for s, _ in self._kept])
            data = np.concatenate([d for _, d in self._kept])
            return record_psd(stamps, data, fs=fs, nperseg=choice.nperseg,
                              rate_tolerance=rate_tolerance)
        groups = [*self._groups.values(), *self._open_run()]
        total: NDArray[np.float64] | None = None
        segments = used = samples = 0
        skipped = self.runs_short + (self._run_length > 0 and self._run_segments == 0)
        for group in groups:
            rate = group.rate_sum / group.runs
            if not abs(rate / fs - 1.0) <= rate_tolerance:
                skipped += group.runs
                continue
            total = group.total.copy() if total is None else total + group.total
            segments += group.segments
            used += group.runs
            samples += group.samples
        if total is None:
            return None
        window = self._welch.density_scale     # at fs = 1: 1 / sum(w^2)
        return RecordPsd(f_hz=np.fft.rfftfreq(self.nperseg, 1.0 / fs),
                         psd=total * (window / fs / segments), fs=float(fs),
                         nperseg=self.nperseg, noverlap=self._welch.noverlap,
                         segments=segments, runs_used=used, runs_skipped=int(skipped),
                         samples_used=samples)

    # --- internals -------------------------------------------------------------------------

    def _add_segment(self, periodogram: NDArray[np.float64]) -> None:
        self._run_total += periodogram
        self._run_segments += 1

    def _open_run(self) -> list[_RateGroup]:
        """The run still open, as a group of its own (empty if it has no segment)."""
        if not self._run_segments:
            return []
        group = _RateGroup(self._nfreq)
        group.total, group.segments = self._run_total, self._run_segments
        group.runs, group.samples = 1, self._run_length
        group.rate_sum = 1.0 / self._period_s if self._period_s > 0 else math.nan
        return [group]

    def _end_run(self) -> None:
        """The run so far is over (a restart in the stamps): into its rate's group."""
        if self._run_length:
            self.runs += 1
            self.longest = max(self.longest, self._run_length)
            rate = 1.0 / self._period_s if self._period_s > 0 else math.nan
            if not self._run_segments:
                self.runs_short += 1
            elif not math.isfinite(rate):
                self.runs_short += 1          # never at a rate: skipped as record_psd does
            else:
                key = round(math.log(rate) / RATE_GROUP_REL)
                group = self._groups.setdefault(key, _RateGroup(self._nfreq))
                group.total += self._run_total
                group.segments += self._run_segments
                group.runs += 1
                group.samples += self._run_length
                group.rate_sum += rate
        self._welch.reset()
        self._run_total = np.zeros(self._nfreq)
        self._run_segments = self._run_length = 0
        self._period_s = math.nan

    def _keep(self, stamps: NDArray[np.int64], data: NDArray[np.float64]) -> None:
        """Keep the samples for the fallback while it may still be needed (class doc)."""
        if self._kept is None:
            return
        if max(self.longest, self._run_length) >= 4 * self.nperseg \
                or self._kept_count + len(stamps) > self._keep_samples:
            self._kept = None                 # the paper's segment, or past the cap
            return
        self._kept.append((stamps.copy(), data.copy()))
        self._kept_count += len(stamps)
