"""
ISO 2631-1:1997 exposure metrics (clause 6), batch and streaming.

Metrics (clause 6): weighted r.m.s. ``a_w`` (6.2.1), running r.m.s. with linear
integration over tau = 1 s and MTVV its maximum (6.3.1), the fourth-power
vibration dose value ``VDV = (integral a_w^4 dt)^(1/4)`` (6.3.2), the crest factor
``max|a_w| / a_w`` (6.2.1), and the health guidance caution zones of Annex B (B.3.1,
Figure B.1). :func:`wbv_metrics` is the batch computation; :class:`WbvMeter` is its
streaming twin (own filter state, bounded memory) and gives the same numbers.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError, ParameterError
from npts_ros.vibration.checks import check_fs
from npts_ros.vibration.weighting import (
    WEIGHTING_PARAMETERS,
    WeightingFilter,
    weighted,
    weighting_filter,
    weighting_key,
)

#: Label every neonate figure carries: exposure indices, not a health verdict.
EXPOSURE_INDEX_NOTE = (
    'ISO 2631-1:1997 health guidance (clause 7.2, Annex B) applies primarily to seated '
    'adults in normal health; for a recumbent neonate these weighted figures are exposure '
    'indices for comparison, not a health verdict.')


#: Integration time of the running r.m.s. for MTVV, s (ISO 2631-1:1997, 6.3.1).
TAU_S = 1.0

# Blocks up to this many samples run through the sections in Python (WbvMeter._push_one).
_DIRECT_SAMPLES = 8


def _window_samples(tau_s: float, fs: float) -> int:
    """Samples in the running-r.m.s. integration time tau (>= 1)."""
    if not math.isfinite(tau_s) or tau_s <= 0.0:
        raise ParameterError(f'tau_s must be finite and > 0 s, got {tau_s!r}')
    return max(1, int(round(tau_s * fs)))


def _skip_samples(skip_s: float, fs: float) -> int:
    """Samples at the start that only settle the filter."""
    if not math.isfinite(skip_s) or skip_s < 0.0:
        raise ParameterError(f'skip_s must be finite and >= 0 s, got {skip_s!r}')
    return int(round(skip_s * fs))


def running_rms(a_w: ArrayLike, fs: float, *, tau_s: float = TAU_S) -> NDArray[np.float64]:
    """
    Running r.m.s. with linear integration (ISO 2631-1:1997, 6.3.1).

    ``a_w(t0) = sqrt((1/tau) integral_{t0 - tau}^{t0} a_w(t)^2 dt)``, evaluated as the mean
    square over the last ``round(tau fs)`` samples, at every sample where a whole window
    exists. (The standard also allows an exponential form; this is the linear one.)

    :param a_w: weighted acceleration, 1-D, m/s^2.
    :param fs: sample rate, Hz.
    :param tau_s: integration time, s (1 s for MTVV).
    :returns: running r.m.s. at samples ``M-1 .. n-1`` (``M = round(tau fs)``); empty if
        ``n < M``.
    """
    fs = check_fs(fs)
    m = _window_samples(tau_s, fs)
    sq = np.asarray(a_w, dtype=float) ** 2
    if sq.ndim != 1:
        raise InputError(f'a_w must be 1-D, got shape {sq.shape}')
    if sq.size < m:
        return np.empty(0)
    c = np.concatenate(([0.0], np.cumsum(sq)))
    return np.sqrt(np.maximum(c[m:] - c[:-m], 0.0) / m)


@dataclasses.dataclass(frozen=True)
class WbvMetrics:
    """
    ISO 2631-1 whole-body-vibration figures of one channel.

    Units for translational acceleration (rad/s^2 etc. for We): ``a_w`` weighted r.m.s.,
    m/s^2 (6.2.1); ``mtvv`` maximum transient vibration value, the maximum of the 1 s
    linear running r.m.s., m/s^2 (6.3.1), NaN if shorter than tau; ``vdv`` vibration
    dose value, m/s^1.75 (6.3.2); ``crest_factor`` ``peak / a_w`` (6.2.1); ``peak``
    maximum ``|a_w(t)|``, m/s^2; ``rms`` unweighted r.m.s. of the input as given, m/s^2;
    ``duration_s`` time the figures cover, s; ``samples`` their count. Undefined figures
    (no samples, zero signal) are NaN. ``note`` is :data:`EXPOSURE_INDEX_NOTE`.
    """

    weighting: str
    a_w: float
    mtvv: float
    vdv: float
    crest_factor: float
    peak: float
    rms: float
    duration_s: float
    samples: int
    note: str = EXPOSURE_INDEX_NOTE

    def as_dict(self) -> dict[str, float | int | str | None]:
        """Plain-JSON dict of the fields; NaN/inf become ``None``."""
        out: dict[str, float | int | str | None] = {}
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, float) and not math.isfinite(value):
                value = None
            out[field.name] = value
        return out


def _metrics_from_sums(
    name: str, fs: float, n: int, sum2: float, sum4: float, peak: float, raw_sum2: float,
    max_ms: float,
) -> WbvMetrics:
    """Assemble :class:`WbvMetrics` from accumulated sums (shared by batch and streaming)."""
    nan = float('nan')
    if n == 0:
        return WbvMetrics(name, nan, nan, nan, nan, nan, nan, 0.0, 0)
    a_w = math.sqrt(sum2 / n)
    crest = peak / a_w if a_w > 0.0 else nan
    mtvv = math.sqrt(max_ms) if max_ms >= 0.0 else nan
    return WbvMetrics(
        weighting=name, a_w=a_w, mtvv=mtvv, vdv=(sum4 / fs) ** 0.25, crest_factor=crest,
        peak=peak, rms=math.sqrt(raw_sum2 / n), duration_s=n / fs, samples=n)


def wbv_metrics(
    x: ArrayLike, fs: float, *, weighting: str = 'k', tau_s: float = TAU_S,
    skip_s: float = 0.0,
) -> WbvMetrics:
    """
    Batch ISO 2631-1 figures of one acceleration channel.

    Filters ``x`` with :func:`weighted` from rest, drops the first ``skip_s`` seconds
    (they only settle the filter), and computes a_w, MTVV, VDV, crest factor, peak and
    unweighted r.m.s. over the rest. :class:`WbvMeter` gives the same numbers streaming.

    :param x: acceleration, 1-D, m/s^2 (rad/s^2 for We).
    :param fs: sample rate, Hz.
    :param weighting: 'k', 'd', 'e' or 'f'.
    :param tau_s: running r.m.s. integration time for MTVV, s.
    :param skip_s: settling time excluded from the figures, s.
    :returns: the figures.
    """
    fs = check_fs(fs)
    data = np.asarray(x, dtype=float)
    if data.ndim != 1:
        raise InputError(f'x must be 1-D (one channel), got shape {data.shape}')
    name = WEIGHTING_PARAMETERS[weighting_key(weighting)].name
    m = _window_samples(tau_s, fs)
    skip = _skip_samples(skip_s, fs)
    aw = weighted(data, fs, weighting=weighting)[skip:]
    raw = data[skip:]
    run = running_rms(aw, fs, tau_s=tau_s)
    max_ms = float(np.max(run) ** 2) if run.size and aw.size >= m else -1.0
    peak = float(np.max(np.abs(aw))) if aw.size else float('nan')
    return _metrics_from_sums(name, fs, int(aw.size), float(np.sum(aw ** 2)),
                              float(np.sum(aw ** 4)), peak, float(np.sum(raw ** 2)), max_ms)


class WbvMeter:
    """
    Streaming ISO 2631-1 meter for one channel: the twin of :func:`wbv_metrics`.

    Keeps its own second-order-section filter state, running sums of a_w^2, a_w^4 and
    x^2, the peak, and the last ``round(tau fs) - 1`` squared weighted samples for the
    running r.m.s.: memory is bounded by the integration time, not the record. Pushing a
    record in any chunking (down to single samples) gives :func:`wbv_metrics`'s numbers
    on the same record, to rounding. Single samples run through the same direct-form-II
    transposed recursion as :func:`scipy.signal.sosfilt` in plain Python (a scipy call
    per sample would cost ~40 us) and are accumulated in blocks. The sample rate is
    fixed: a new rate needs a new meter (the filter coefficients depend on it).
    """

    def __init__(self, fs: float, *, weighting: str = 'k', tau_s: float = TAU_S,
                 skip_s: float = 0.0) -> None:
        """
        Build a meter at rest.

        :param fs: sample rate, Hz.
        :param weighting: 'k', 'd', 'e' or 'f'.
        :param tau_s: running r.m.s. integration time for MTVV, s.
        :param skip_s: settling time excluded from the figures, s.
        """
        self._fs = check_fs(fs)
        self._filter = weighting_filter(self._fs, weighting=weighting)
        self._m = _window_samples(tau_s, self._fs)
        self._skip = _skip_samples(skip_s, self._fs)
        # (b0, b1, b2, a1, a2) per section; zpk2sos normalises a0 to 1.
        self._coeffs = [tuple(float(c) for c in row[[0, 1, 2, 4, 5]])
                        for row in self._filter.sos]
        self._pending_aw = np.empty(max(self._m, 256))
        self._pending_raw = np.empty_like(self._pending_aw)
        self.reset()

    @property
    def fs(self) -> float:
        """Sample rate, Hz."""
        return self._fs

    @property
    def filter(self) -> WeightingFilter:
        """The weighting filter in use."""
        return self._filter

    @property
    def samples(self) -> int:
        """Samples in the figures so far (after the settling time)."""
        return self._n + self._pending

    @property
    def running_rms(self) -> float:
        """Latest 1 s (tau) running r.m.s., m/s^2; NaN until a whole window is in."""
        self._flush()
        return math.sqrt(self._last_ms) if self._last_ms >= 0.0 else float('nan')

    def reset(self) -> None:
        """Return to rest: zero filter state, no samples."""
        self._zi = [[0.0, 0.0] for _ in self._coeffs]
        self._seen = 0
        self._pending = 0
        self._n = 0
        self._sum2 = 0.0
        self._sum4 = 0.0
        self._raw_sum2 = 0.0
        self._peak = float('nan')
        self._tail = np.empty(0)
        self._max_ms = -1.0
        self._last_ms = -1.0

    def push(self, x: float | ArrayLike) -> NDArray[np.float64]:
        """
        Filter and accumulate one sample or a block.

        :param x: acceleration sample(s), m/s^2, contiguous with the previous ones.
        :returns: the weighted samples of this push, m/s^2 (including settling samples).
        :raises InputError: on non-finite samples or a multi-dimensional block.
        """
        if isinstance(x, float) or np.ndim(x) == 0:
            return np.array([self._push_one(float(x))])  # type: ignore[arg-type]
        data = np.asarray(x, dtype=float)
        if data.ndim != 1:
            raise InputError(f'x must be a sample or a 1-D block, got shape {data.shape}')
        if data.size <= _DIRECT_SAMPLES:    # sosfilt's checks alone cost ~40 us a call
            values = data.tolist()
            if not all(map(math.isfinite, values)):
                raise InputError('x contains NaN or infinite samples')
            return np.array([self._push_one(v) for v in values])
        if not np.all(np.isfinite(data)):
            raise InputError('x contains NaN or infinite samples')
        self._flush()
        aw, zi = scipy.signal.sosfilt(self._filter.sos, data, zi=np.array(self._zi))
        self._add_filtered(data, aw, zi.tolist())
        return aw

    def metrics(self) -> WbvMetrics:
        """Figures over everything pushed since reset (after the settling time)."""
        self._flush()
        return _metrics_from_sums(self._filter.weighting, self._fs, self._n, self._sum2,
                                  self._sum4, self._peak, self._raw_sum2, self._max_ms)

    def _add_filtered(self, data: NDArray[np.float64], aw: NDArray[np.float64],
                      zi: list[list[float]]) -> None:
        """Take a block filtered elsewhere (``aw``, final state ``zi``) into the figures."""
        self._zi = zi
        start = min(max(self._skip - self._seen, 0), data.size)
        self._seen += data.size
        self._accumulate(aw[start:], data[start:])

    def _push_one(self, value: float) -> float:
        """One sample through the sections (sosfilt's recursion); queue it for the sums."""
        if not math.isfinite(value):
            raise InputError(f'x must be finite, got {value!r}')
        cur = value
        for (b0, b1, b2, a1, a2), z in zip(self._coeffs, self._zi):
            new = b0 * cur + z[0]
            z[0] = b1 * cur - a1 * new + z[1]
            z[1] = b2 * cur - a2 * new
            cur = new
        self._seen += 1
        if self._seen > self._skip:
            self._pending_aw[self._pending] = cur
            self._pending_raw[self._pending] = value
            self._pending += 1
            if self._pending == self._pending_aw.size:
                self._flush()
        return cur

    def _flush(self) -> None:
        """Accumulate the queued single samples."""
        if self._pending:
            n, self._pending = self._pending, 0
            self._accumulate(self._pending_aw[:n], self._pending_raw[:n])

    def _accumulate(self, aw: NDArray[np.float64], raw: NDArray[np.float64]) -> None:
        """Add a block of weighted (and raw) samples to the sums and the running r.m.s."""
        if aw.size == 0:
            return
        sq = aw ** 2
        self._n += aw.size
        self._sum2 += float(np.sum(sq))
        self._sum4 += float(np.sum(sq ** 2))
        self._raw_sum2 += float(np.sum(raw ** 2))
        peak = float(np.max(np.abs(aw)))
        self._peak = peak if math.isnan(self._peak) else max(self._peak, peak)
        buf = np.concatenate((self._tail, sq))
        if buf.size >= self._m:
            c = np.concatenate(([0.0], np.cumsum(buf)))
            window_ms = np.maximum(c[self._m:] - c[:-self._m], 0.0) / self._m
            self._max_ms = max(self._max_ms, float(np.max(window_ms)))
            self._last_ms = float(window_ms[-1])
        self._tail = buf[max(0, buf.size - (self._m - 1)):].copy() if self._m > 1 else buf[:0]


    @staticmethod
    def push_many(meters: Sequence[WbvMeter], samples: ArrayLike) -> NDArray[np.float64]:
        """
        Push a block ``(n, c)`` to ``c`` meters of the same weighting and rate at once.

        The same as ``meters[j].push(samples[:, j])`` for every ``j`` (the same numbers), with
        one ``scipy.signal.sosfilt`` call for all channels instead of one per channel.

        :param meters: the meters, one per column, all with the same filter.
        :param samples: ``(n, c)`` accelerations, m/s^2, contiguous with what each meter has.
        :returns: ``(n, c)`` weighted samples, m/s^2.
        :raises InputError: on a shape mismatch or non-finite samples.
        :raises ParameterError: if the meters' filters differ.
        """
        data = np.asarray(samples, dtype=float)
        if data.ndim != 2 or data.shape[1] != len(meters):
            raise InputError(f'samples must have shape (n, {len(meters)}), one column per meter, '
                             f'got {data.shape}')
        sos = meters[0].filter.sos if meters else None
        if any(m.filter.sos is not sos and not np.array_equal(m.filter.sos, sos) for m in meters):
            raise ParameterError('push_many needs meters with the same filter (weighting, fs)')
        if data.shape[0] <= _DIRECT_SAMPLES or not meters:
            return np.column_stack([m.push(data[:, j]) for j, m in enumerate(meters)]
                                   ) if meters else data.copy()
        if not np.all(np.isfinite(data)):
            raise InputError('samples contain NaN or infinite values')
        for meter in meters:
            meter._flush()
        # sosfilt state for (c, n) data along the last axis: (sections, c, 2).
        zi = np.array([m._zi for m in meters]).transpose(1, 0, 2)
        columns = np.ascontiguousarray(data.T)
        aw, zf = scipy.signal.sosfilt(sos, columns, axis=-1, zi=zi)
        for j, meter in enumerate(meters):
            meter._add_filtered(columns[j], aw[j], zf[:, j, :].tolist())
        return aw.T


def combine_metrics(parts: list[WbvMetrics]) -> WbvMetrics:
    """
    ISO 2631-1 figures of consecutive records from each record's figures.

    Mean squares add weighted by duration (a_w, rms), fourth powers add (VDV, 6.3.2),
    MTVV and peak are maxima; the crest factor follows from peak and a_w.
    """
    parts = [p for p in parts if p.samples]
    if not parts:
        nan = math.nan
        return WbvMetrics('Wk', nan, nan, nan, nan, nan, nan, 0.0, 0)
    if len(parts) == 1:
        return parts[0]
    duration = sum(p.duration_s for p in parts)
    a_w = math.sqrt(sum(p.a_w**2 * p.duration_s for p in parts) / duration)
    peak = max(p.peak for p in parts)
    mtvvs = [p.mtvv for p in parts if math.isfinite(p.mtvv)]
    return WbvMetrics(
        weighting=parts[0].weighting, a_w=a_w, mtvv=max(mtvvs) if mtvvs else math.nan,
        vdv=sum(p.vdv**4 for p in parts) ** 0.25,
        crest_factor=peak / a_w if a_w > 0 else math.nan, peak=peak,
        rms=math.sqrt(sum(p.rms**2 * p.duration_s for p in parts) / duration),
        duration_s=duration, samples=sum(p.samples for p in parts))
