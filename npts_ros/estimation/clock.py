"""
The measured IMUs' clocks against the floor IMU's: refusing stamps that cannot be right,
estimating each measured IMU's clock offset from the data, ROS-free.

A measured IMU (the NPTS IMU, the neonate / manikin IMU) is usually a second device with a
clock of its own. Its stamps are judged against the floor's sample time:

* :class:`ClockGate`: a stamp more than ``window_s`` from the floor's newest sample time, or
  not after the measured stream's previous accepted stamp, is refused and counted by reason;
  a refused stamp is never adopted as the stream's latest, so one message stamped 1e6 s ahead
  (or backwards) costs that message only;
* :func:`estimate_offset`: the offset ``d`` (s) by which the measured IMU's stamps run ahead of
  the floor's (measured stamp = floor time of the same instant + ``d``).

The offset is measured on the **surge** channel, ``x''`` of the input stage (vehicle frame,
gravity removed as for the floor). The model (paper Eq. 31) has no surge degree of freedom:
the NPTS and the neonate ride the floor rigidly in surge, so the floor-to-measured response is
1 in that channel whatever the stretcher interface or mattress parameters, and the phase of
the cross spectrum is the delay alone: ``angle S_fm(f) = -2 pi f d``. (The vertical channel
against the model's prediction would carry the phase of any model error into ``d``: with the
truth's interface 20-30 % off that is 1-7 ms, measured in docs/kalman_and_options.md.)

The estimate, in two steps:

1. coarse: the peak of the cross-correlation of the two surge series (both on the floor's
   sample grid, the measured one linearly interpolated at the floor's times), over lags up to
   ``max_lag_s``, refined by a parabola through the peak and its neighbours;
2. fine: with the coarse lag taken out, the weighted least-squares slope of the Welch
   cross-spectral phase through the origin over the bins of ``band_hz`` whose coherence
   ``gamma^2`` is at least :data:`MIN_COHERENCE`, weights ``2 n gamma^2 / (1 - gamma^2)``
   (``n`` averaged segments): the inverse variance of the phase estimate (Bendat & Piersol,
   Random Data, Eq. 9.52). Its standard error is ``1 / (2 pi sqrt(sum w f^2))``.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter, deque

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from npts_ros.config.schema import CLOCK_WINDOW_S
from npts_ros.imu.samples import NS_PER_S

#: Band of the phase slope, Hz: above the gravity tracker, below the floor's noise floor.
OFFSET_BAND_HZ = (0.5, 40.0)
#: Bins with less coherence are left out of the phase slope.
MIN_COHERENCE = 0.5
#: Fewest coherent bins for an estimate.
MIN_BINS = 8
#: Offsets beyond this are *gross* (no configured wait covers them), s.
GROSS_OFFSET_S = 0.5
#: Reasons of :class:`ClockGate`.
REASON_FAR = 'stamp far from the floor IMU\'s time'
REASON_BACKWARD = 'stamp not after the previous one'


@dataclasses.dataclass(frozen=True)
class OffsetEstimate:
    """
    A measured IMU's clock offset against the floor IMU's.

    :param offset_s: its stamps run this far ahead of the floor's (negative: behind), s.
    :param std_s: standard error, s.
    :param coherence: mean surge coherence over the bins used.
    :param bins: frequency bins used. :param duration_s: data used, s.
    """

    offset_s: float
    std_s: float
    coherence: float
    bins: int
    duration_s: float

    def text(self, label: str) -> str:
        """``npts/imu clock 20.0 ms ahead of the floor IMU's (+- 0.1 ms)``."""
        side = 'ahead of' if self.offset_s >= 0 else 'behind'
        return (f'{label} clock {_duration(abs(self.offset_s))} {side} the floor IMU\'s '
                f'(+- {_duration(self.std_s)})')

    def as_dict(self) -> dict[str, float | int]:
        """For ``metrics.json`` and /diagnostics."""
        return dataclasses.asdict(self)


def _duration(seconds: float) -> str:
    return f'{seconds * 1e3:.2f} ms' if seconds < 1.0 else f'{seconds:.3f} s'


def estimate_offset(floor_ns: ArrayLike, floor_surge: ArrayLike, measured_ns: ArrayLike,
                    measured_surge: ArrayLike, *, max_lag_s: float = CLOCK_WINDOW_S / 2,
                    band_hz: tuple[float, float] = OFFSET_BAND_HZ,
                    nperseg: int | None = None) -> OffsetEstimate | None:
    """
    The measured IMU's clock offset from the two surge series (module docstring).

    :param floor_ns: (n,) increasing floor sample times, ns; :param floor_surge: (n,) its
        ``x''``, m/s^2. :param measured_ns: (m,) increasing measured stamps, ns (its own
        clock); :param measured_surge: (m,) its ``x''``, m/s^2.
    :param max_lag_s: largest offset searched, s.
    :param nperseg: Welch segment, samples (None: the power of two nearest 2 s of the floor's
        rate, 0.5 Hz bins).
    :returns: None when the record is too short or the surge not coherent enough.
    """
    tf = np.asarray(floor_ns, dtype=np.int64)
    tm = np.asarray(measured_ns, dtype=np.int64)
    xf = np.asarray(floor_surge, dtype=float)
    xm = np.asarray(measured_surge, dtype=float)
    if len(tf) < 64 or len(tm) < 16:
        return None
    dt = float(np.median(np.diff(tf))) / NS_PER_S
    if not dt > 0.0:
        return None
    fs = 1.0 / dt
    if nperseg is None:
        nperseg = int(2 ** round(math.log2(2.0 * fs)))
    origin = int(tf[0])
    t_f = (tf - origin) / NS_PER_S
    t_m = (tm - origin) / NS_PER_S
    # coarse: cross-correlation over the lags, the measured series shifted onto the floor's
    max_lag = int(min(max_lag_s * fs, len(tf) // 4))
    inside = (t_f >= t_m[0]) & (t_f <= t_m[-1])
    if np.count_nonzero(inside) < 2 * max_lag + 4 * nperseg:
        max_lag = max(0, (int(np.count_nonzero(inside)) - 4 * nperseg) // 2)
    lo_i, hi_i = np.flatnonzero(inside)[[0, -1]]
    grid_m = np.interp(t_f[lo_i:hi_i + 1], t_m, xm)
    grid_f = xf[lo_i:hi_i + 1]
    if len(grid_f) < 4 * nperseg:
        return None
    a = _band_passed(grid_f, fs, band_hz)
    b = _band_passed(grid_m, fs, band_hz)
    coarse = _xcorr_peak(a, b, max_lag) * dt if max_lag > 0 else 0.0
    # fine: the phase slope with the coarse lag removed (the measured series at t + coarse)
    t_use = t_f[lo_i:hi_i + 1]
    keep = (t_use + coarse >= t_m[0]) & (t_use + coarse <= t_m[-1])
    if np.count_nonzero(keep) < 4 * nperseg:
        return None
    m_shift = np.interp(t_use[keep] + coarse, t_m, xm)
    f_use = grid_f[keep]
    noverlap = nperseg // 2
    f, s_fm = scipy.signal.csd(f_use, m_shift, fs=fs, nperseg=nperseg, noverlap=noverlap,
                               detrend='linear')
    _, coh = scipy.signal.coherence(f_use, m_shift, fs=fs, nperseg=nperseg, noverlap=noverlap,
                                    detrend='linear')
    segments = max(1, (len(f_use) - noverlap) // (nperseg - noverlap))
    sel = (f >= band_hz[0]) & (f <= band_hz[1]) & (coh >= MIN_COHERENCE) & (coh < 1.0)
    if np.count_nonzero(sel) < MIN_BINS:
        return None
    phase = np.angle(s_fm[sel])            # small after the coarse step: no unwrapping
    weight = 2.0 * segments * coh[sel] / (1.0 - coh[sel])
    omega = 2.0 * np.pi * f[sel]
    # angle S_fm = angle(conj(F) M) = -omega d
    fine = -float(np.sum(weight * omega * phase) / np.sum(weight * omega ** 2))
    std = float(1.0 / math.sqrt(float(np.sum(weight * omega ** 2))))
    residual = phase + omega * fine
    chi2 = float(np.sum(weight * residual ** 2)) / max(1, int(np.count_nonzero(sel)) - 1)
    std *= math.sqrt(max(1.0, chi2))       # a phase that scatters more widens the error
    return OffsetEstimate(offset_s=coarse + fine, std_s=std, coherence=float(np.mean(coh[sel])),
                          bins=int(np.count_nonzero(sel)), duration_s=len(f_use) * dt)


def _band_passed(x: NDArray[np.float64], fs: float,
                 band_hz: tuple[float, float]) -> NDArray[np.float64]:
    """``x`` with its mean removed and the FFT bins outside ``band_hz`` zeroed."""
    spectrum = np.fft.rfft(x - np.mean(x))
    f = np.fft.rfftfreq(len(x), 1.0 / fs)
    spectrum[(f < band_hz[0]) | (f > band_hz[1])] = 0.0
    return np.fft.irfft(spectrum, len(x))


def _xcorr_peak(a: NDArray[np.float64], b: NDArray[np.float64], max_lag: int) -> float:
    """The lag (samples, parabola-refined) maximising ``sum a[t] b[t + lag]``."""
    n = len(a)
    size = 1 << int(math.ceil(math.log2(2 * n)))
    r = np.fft.irfft(np.conj(np.fft.rfft(a, size)) * np.fft.rfft(b, size), size)
    lags = np.concatenate([r[:max_lag + 1], r[size - max_lag:]]) if max_lag else r[:1]
    index = np.concatenate([np.arange(max_lag + 1), np.arange(-max_lag, 0)])
    k = int(np.argmax(lags))
    peak = float(index[k])
    if 0 < k < len(lags) - 1 and k != max_lag:
        y0, y1, y2 = lags[k - 1], lags[k], lags[k + 1]
        denominator = y0 - 2.0 * y1 + y2
        if denominator < 0.0:
            peak += 0.5 * (y0 - y2) / denominator
    return peak


class ClockGate:
    """
    Measured stamps judged against the floor's clock (module docstring).

    :param window_s: a stamp further than this from the floor's newest sample time (plus the
        offset applied) is refused, s.
    """

    def __init__(self, window_s: float = CLOCK_WINDOW_S) -> None:
        """Nothing accepted yet."""
        self._window_ns = int(window_s * NS_PER_S)
        self._last: int | None = None
        self.refused: Counter[str] = Counter()

    def accept(self, stamps: NDArray[np.int64], floor_newest_ns: int, offset_s: float = 0.0,
               *, floor_oldest_ns: int | None = None) -> NDArray[np.bool_]:
        """
        Which of ``stamps`` (arrival order) to use; the others are counted by reason.

        :param floor_newest_ns: the floor's newest sample time, ns.
        :param offset_s: the measured clock's offset applied, s.
        :param floor_oldest_ns: a whole record: the floor's first sample time (stamps within
            the window of the floor's span are accepted); None: live, the newest alone.
        """
        stamps = np.asarray(stamps, dtype=np.int64)
        if not len(stamps):
            return np.zeros(0, dtype=bool)
        shift = int(round(offset_s * NS_PER_S))
        oldest = floor_newest_ns if floor_oldest_ns is None else floor_oldest_ns
        centre = np.clip(stamps - shift, oldest, floor_newest_ns) + shift
        near = np.abs(stamps - centre) <= self._window_ns
        # a row is kept when later than every earlier near one (a backward row moves no max)
        floor_value = np.iinfo(np.int64).min if self._last is None else self._last
        previous = np.maximum.accumulate(np.where(near, stamps, np.iinfo(np.int64).min))
        before = np.concatenate([[floor_value], np.maximum(previous[:-1], floor_value)])
        keep = near & (stamps > before)
        self.refused[REASON_FAR] += int(np.count_nonzero(~near))
        self.refused[REASON_BACKWARD] += int(np.count_nonzero(near & ~keep))
        if np.any(keep):
            self._last = max(floor_value, int(stamps[keep].max()))
        for reason in (REASON_FAR, REASON_BACKWARD):
            if not self.refused[reason]:
                del self.refused[reason]
        return keep


class SurgeHistory:
    """
    The last ``keep_s`` of a surge series (times in ns, values in m/s^2), for
    :func:`estimate_offset` while live.
    """

    def __init__(self, keep_s: float) -> None:
        """Empty."""
        self._keep_ns = int(keep_s * NS_PER_S)
        self._parts: deque[tuple[NDArray[np.int64], NDArray[np.float64]]] = deque()

    def push(self, stamps: NDArray[np.int64], values: NDArray[np.float64]) -> None:
        """Samples in increasing time."""
        if not len(stamps):
            return
        self._parts.append((np.asarray(stamps, dtype=np.int64).copy(),
                            np.asarray(values, dtype=float).copy()))
        if len(self._parts) > 256:              # live blocks are small: keep few parts
            self._parts = deque([self.arrays()])
        newest = int(self._parts[-1][0][-1])
        while len(self._parts) > 1 and int(self._parts[0][0][-1]) < newest - self._keep_ns:
            self._parts.popleft()

    def arrays(self) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """All kept samples."""
        if not self._parts:
            return np.empty(0, dtype=np.int64), np.empty(0)
        return (np.concatenate([p[0] for p in self._parts]),
                np.concatenate([p[1] for p in self._parts]))

    @property
    def newest_ns(self) -> int | None:
        """The newest sample time, ns (None: empty)."""
        return int(self._parts[-1][0][-1]) if self._parts else None

    @property
    def span_s(self) -> float:
        """Time from the oldest kept sample to the newest, s."""
        if not self._parts:
            return 0.0
        return (int(self._parts[-1][0][-1]) - int(self._parts[0][0][0])) / NS_PER_S


#: Auto offsets smaller than this (or than 3 standard errors) are left at 0 / unchanged, s.
APPLY_MIN_S = 0.5e-3


def significant(estimate: OffsetEstimate, applied_s: float) -> bool:
    """Whether ``estimate`` differs from the offset applied by more than its resolution."""
    return abs(estimate.offset_s - applied_s) > max(APPLY_MIN_S, 3.0 * estimate.std_s)


def surge_of(stamp_ns: ArrayLike, specific_force: ArrayLike, angular_velocity: ArrayLike, *,
             rotation: ArrayLike, position_m: tuple[float, float, float],
             gravity_cutoff_hz: float) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """A whole record of a measured IMU's raw rows -> its ``x''`` (the input stage's)."""
    from npts_ros.estimation.npts_imu import NptsImuStream
    stream = NptsImuStream(rotation=rotation, position_m=position_m,
                           gravity_cutoff_hz=gravity_cutoff_hz)
    stamps, u = stream.push_inputs(stamp_ns, specific_force, angular_velocity)
    return stamps, u[:, 2]


def batch_offset(floor_ns: ArrayLike, floor_surge: ArrayLike, measured_ns: ArrayLike,
                 measured_surge: ArrayLike, setting: float | None
                 ) -> tuple[OffsetEstimate | None, float]:
    """
    A whole record: ``(estimate or None, offset to apply)``; ``setting`` None is auto (the
    estimate when :func:`significant`, else 0), a number is applied as it is.
    """
    estimate = estimate_offset(floor_ns, floor_surge, measured_ns, measured_surge)
    if setting is not None:
        return estimate, setting
    if estimate is not None and significant(estimate, 0.0):
        return estimate, estimate.offset_s
    return estimate, 0.0


class LiveOffsets:
    """
    The measured IMUs' clock offsets while live: the last ``keep_s`` of the floor's and of each
    measured IMU's surge, estimated every ``every_s`` of floor sample time once both span
    ``first_after_s``; in auto (setting None) a :func:`significant` change is applied.

    :param settings: per source (``npts``, ``neonate``) the offset setting (None: auto).
    """

    def __init__(self, settings: dict[str, float | None], *,
                 keep_s: float = 60.0, first_after_s: float = 20.0,
                 every_s: float = 10.0) -> None:
        """No data yet; the fixed offsets applied from the start."""
        self._settings = dict(settings)
        self._floor = SurgeHistory(keep_s)
        self._measured = {source: SurgeHistory(keep_s) for source in settings}
        self._first_after_s, self._every_ns = first_after_s, int(every_s * NS_PER_S)
        self._next_ns: dict[str, int | None] = {source: None for source in settings}
        self.estimates: dict[str, OffsetEstimate] = {}
        self.applied: dict[str, float] = {s: (v or 0.0) for s, v in settings.items()}

    def auto(self, source: str) -> bool:
        """Whether the offset of ``source`` is estimated and applied (``auto``)."""
        return self._settings.get(source) is None

    def push_floor(self, stamps: NDArray[np.int64], surge: NDArray[np.float64]) -> None:
        """Floor sample times (ns) and ``x''`` (m/s^2), increasing."""
        self._floor.push(stamps, surge)

    def push_measured(self, source: str, stamps: NDArray[np.int64],
                      surge: NDArray[np.float64]) -> None:
        """Accepted rows of ``source`` through its input stage: own stamps (ns), ``x''``."""
        self._measured[source].push(stamps, surge)

    def update(self) -> dict[str, float]:
        """Estimate where due; returns the offsets newly applied, per source (s)."""
        changed: dict[str, float] = {}
        newest = self._floor.newest_ns
        if newest is None or self._floor.span_s < self._first_after_s:
            return changed
        for source, history in self._measured.items():
            due = self._next_ns[source]
            if history.span_s < self._first_after_s or (due is not None and newest < due):
                continue
            self._next_ns[source] = newest + self._every_ns
            floor_t, floor_x = self._floor.arrays()
            measured_t, measured_x = history.arrays()
            estimate = estimate_offset(floor_t, floor_x, measured_t, measured_x)
            if estimate is None:
                continue
            self.estimates[source] = estimate
            if self.auto(source) and significant(estimate, self.applied[source]):
                self.applied[source] = changed[source] = estimate.offset_s
        return changed


def gated_record(stamp_ns: NDArray[np.int64], floor_ns: NDArray[np.int64]
                 ) -> tuple[NDArray[np.bool_], dict[str, int]]:
    """A whole record's measured stamps judged by a :class:`ClockGate` against the floor's span:
    ``(rows kept, refused count per reason)``."""
    gate = ClockGate()
    if not len(floor_ns):
        return np.ones(len(stamp_ns), dtype=bool), {}
    keep = gate.accept(stamp_ns, int(np.max(floor_ns)), floor_oldest_ns=int(np.min(floor_ns)))
    return keep, dict(gate.refused)
