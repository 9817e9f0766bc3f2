"""ISO 2631-1:1997 whole-body vibration: frequency weightings and exposure metrics.

Frequency weightings (ISO 2631-1:1997, Annex A) are built from the standard's analog
definitions, H(s) = Hh(s) Hl(s) Ht(s) Hs(s):

* band limiting, second-order Butterworth (Q1 = Q2 = 1/sqrt(2)):
  high-pass ``Hh = s^2 / (s^2 + s w1/Q1 + w1^2)``, low-pass ``Hl = w2^2 / (s^2 + s w2/Q2 + w2^2)``;
* acceleration-velocity transition ``Ht = (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2)``;
* upward step ``Hs = (1 + s/(Q5 w5) + s^2/w5^2) / (1 + s/(Q6 w6) + s^2/w6^2) * (w5/w6)^2``

with ``w = 2 pi f`` and the per-weighting parameters of :data:`WEIGHTING_PARAMETERS`
(Annex A's parameter table). Written this way the upward step has gain ``(f5/f6)^2`` (0.50 for Wk)
well below f5 and 1 well above f6, which is what Table 3 tabulates.

Digital realisation (:func:`weighting_filter`): the analog poles and zeros, each corner
frequency pre-warped (``2 fs tan(pi f / fs)``), mapped by :func:`scipy.signal.bilinear_zpk`
and cascaded as second-order sections. The bilinear map compresses the frequency axis near
Nyquist, so the digital weighting follows the analog one to 0.5 dB only up to roughly
fs/8 to fs/6 (Wk: 18 Hz at fs = 100 Hz, 29 Hz at 200 Hz, 36 Hz at 250 Hz, 79 Hz at
500 Hz, 113 Hz at 1 kHz) and is too low above; :func:`npts_ros.quality.weighting_coverage`
reports the figure for a rate. For a flat acceleration spectrum from 0.5 Hz to
min(80 Hz, Nyquist) the Wk a_w comes out 7 % low at 100 Hz, 3 % at 200 Hz, 1.7 % at
250 Hz and under 0.4 % from 500 Hz: prefer IMU rates of 500 Hz or more for ISO figures.
When the 100 Hz band limit f2 lies above ``f2_limit`` (default 0.9) times Nyquist
(fs below about 222 Hz, e.g. 100 or 200 Hz IMUs) it cannot be realised: the low-pass
stage is omitted, and :attr:`WeightingFilter.omitted` says so ('f2'). The rest of the
response, which falls to zero at Nyquist anyway, then limits the band.

Metrics (clause 6): weighted r.m.s. ``a_w`` (6.2.1), running r.m.s. with linear
integration over tau = 1 s and MTVV its maximum (6.3.1), the fourth-power
vibration dose value ``VDV = (integral a_w^4 dt)^(1/4)`` (6.3.2), the crest factor
``max|a_w| / a_w`` (6.2.1), and the health guidance caution zones of Annex B (B.3.1,
Figure B.1). :func:`wbv_metrics` is the batch computation; :class:`WbvMeter` is its
streaming twin (own filter state, bounded memory) and gives the same numbers.

ISO 2631-1's health guidance applies primarily to seated persons in normal health (clause
7.2.1 says the health effects on standing, reclining or recumbent persons are not known).
For a recumbent neonate in an incubator the figures are exposure indices for comparison
with the literature and with adult guidance, not a health verdict
(:data:`EXPOSURE_INDEX_NOTE`). Wk serves the neonate's vertical axis here as such a
comparison index.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
import scipy.signal

from npts_ros.checks import check_fs
from npts_ros.errors import InputError, ParameterError

#: Label every neonate figure carries: exposure indices, not a health verdict.
EXPOSURE_INDEX_NOTE = (
    'ISO 2631-1:1997 health guidance (clause 7.2, Annex B) applies primarily to seated '
    'adults in normal health; for a recumbent neonate these weighted figures are exposure '
    'indices for comparison, not a health verdict.')

#: Q of the band-limiting Butterworth stages, Q1 = Q2 (ISO 2631-1:1997, Annex A).
Q_BAND_LIMIT = 1.0 / math.sqrt(2.0)

#: Integration time of the running r.m.s. for MTVV, s (ISO 2631-1:1997, 6.3.1).
TAU_S = 1.0

#: VDV bounds of the health guidance caution zone, m/s^1.75 (Annex B, B.3.1, Figure B.1).
VDV_CAUTION_ZONE = (8.5, 17.0)

#: R.m.s. bounds of the caution zone at 10 min, m/s^2: Figure B.1's Eq. (B.1) lines
#: a_w T^(1/2) = const pass through 3 and 6 m/s^2 at 10 min (0.43-0.87 m/s^2 at 8 h).
RMS_CAUTION_ZONE_10MIN = (3.0, 6.0)

#: Exposure durations Figure B.1 spans, s (10 min to 24 h). Outside it is extrapolation.
FIGURE_B1_RANGE_S = (600.0, 86400.0)

#: Thresholds beyond which the basic (r.m.s.) method may underestimate effects
#: (6.2.1: crest factor 9; 6.3.3: MTVV/a_w 1.5 and VDV/(a_w T^(1/4)) 1.75).
CREST_FACTOR_LIMIT = 9.0
MTVV_RATIO_LIMIT = 1.5
VDV_RATIO_LIMIT = 1.75

# Blocks up to this many samples run through the sections in Python (WbvMeter._push_one).
_DIRECT_SAMPLES = 8

#: Multiplying factors k for health, seated (clause 7.2): 1.0 for z with Wk, 1.4 for x, y with Wd.
HEALTH_K_FACTORS = {'k': 1.0, 'd': 1.4}

Weighting = Literal['k', 'd', 'e', 'f']
Zone = Literal['below', 'caution', 'above']


@dataclasses.dataclass(frozen=True)
class WeightingParameters:
    """
    Parameters of one ISO 2631-1 frequency weighting (Annex A).

    Frequencies in Hz; ``None`` stands for the table's infinity, i.e. the stage (or its
    numerator term) is absent.
    """

    name: str
    use: str
    f1_hz: float
    f2_hz: float
    f3_hz: float | None
    f4_hz: float | None
    q4: float | None
    f5_hz: float | None
    q5: float | None
    f6_hz: float | None
    q6: float | None


#: ISO 2631-1:1997, Annex A, table of transfer-function parameters (typed in from the
#: standard; band-limiting Q1 = Q2 = 1/sqrt(2)).
WEIGHTING_PARAMETERS: dict[str, WeightingParameters] = {
    'k': WeightingParameters('Wk', 'vertical (z) acceleration, health/comfort/perception',
                             0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91),
    'd': WeightingParameters('Wd', 'horizontal (x, y) acceleration, health/comfort',
                             0.4, 100.0, 2.0, 2.0, 0.63, None, None, None, None),
    'e': WeightingParameters('We', 'rotational (roll, pitch, yaw) acceleration, comfort',
                             0.4, 100.0, 1.0, 1.0, 0.63, None, None, None, None),
    'f': WeightingParameters('Wf', 'vertical acceleration, motion sickness',
                             0.08, 0.63, None, 0.25, 0.86, 0.0625, 0.80, 0.1, 0.80),
}


def _weighting_key(weighting: str) -> str:
    """Canonical key ('k', 'd', 'e', 'f') for 'k' or 'Wk' etc., else ParameterError."""
    key = str(weighting).strip()
    if len(key) == 2 and key[0] in 'Ww':
        key = key[1]
    if key not in WEIGHTING_PARAMETERS:
        raise ParameterError(f"weighting must be one of 'k', 'd', 'e', 'f' (or 'Wk', ...), "
                             f'got {weighting!r}')
    return key


def _quadratic_roots(w: float, q: float) -> NDArray[np.complex128]:
    """Roots of ``s^2 + s w/q + w^2`` (rad/s)."""
    return np.roots([1.0, w / q, w * w]).astype(complex)


def _analog_zpk(
    key: str, omega: dict[str, float], with_f2: bool,
) -> tuple[NDArray[np.complex128], NDArray[np.complex128], float]:
    """Zeros, poles (rad/s) and gain of Annex A's H(s) for corner angular freqs ``omega``."""
    p = WEIGHTING_PARAMETERS[key]
    zeros: list[complex] = [0.0, 0.0]                           # high-pass Hh
    poles = list(_quadratic_roots(omega['f1'], Q_BAND_LIMIT))
    gain = 1.0
    if with_f2:                                                  # low-pass Hl
        poles += list(_quadratic_roots(omega['f2'], Q_BAND_LIMIT))
        gain *= omega['f2'] ** 2
    if p.f4_hz is not None:                                      # a-v transition Ht
        w4 = omega['f4']
        poles += list(_quadratic_roots(w4, float(p.q4)))
        gain *= w4 ** 2
        if p.f3_hz is not None:
            zeros.append(-omega['f3'])
            gain /= omega['f3']
    if p.f5_hz is not None:                                      # upward step Hs
        zeros += list(_quadratic_roots(omega['f5'], float(p.q5)))
        poles += list(_quadratic_roots(omega['f6'], float(p.q6)))
    return np.array(zeros, dtype=complex), np.array(poles, dtype=complex), gain


def _corners_hz(key: str) -> dict[str, float]:
    """Finite corner frequencies (Hz) of a weighting, by their Annex A names."""
    p = WEIGHTING_PARAMETERS[key]
    corners = {'f1': p.f1_hz, 'f2': p.f2_hz, 'f3': p.f3_hz, 'f4': p.f4_hz,
               'f5': p.f5_hz, 'f6': p.f6_hz}
    return {name: f for name, f in corners.items() if f is not None}


def analog_weighting(f_hz: ArrayLike, *, weighting: str = 'k') -> NDArray[np.complex128]:
    """
    Complex frequency response H(j 2 pi f) of the analog weighting of Annex A.

    :param f_hz: frequencies, Hz.
    :param weighting: 'k' (Wk), 'd' (Wd), 'e' (We) or 'f' (Wf).
    :returns: complex response, dimensionless (``|H|`` is Table 3/4's weighting factor).
    """
    key = _weighting_key(weighting)
    omega = {name: 2.0 * math.pi * f for name, f in _corners_hz(key).items()}
    zeros, poles, gain = _analog_zpk(key, omega, with_f2=True)
    w = 2.0 * math.pi * np.asarray(f_hz, dtype=float)
    _, h = scipy.signal.freqs_zpk(zeros, poles, gain, worN=np.atleast_1d(w))
    return h.reshape(np.shape(w))


@dataclasses.dataclass(frozen=True)
class WeightingFilter:
    """
    A digital realisation of one ISO 2631-1 weighting for one sample rate.

    ``sos`` is for :func:`scipy.signal.sosfilt`; ``omitted`` names the Annex A corners
    the rate cannot realise (``('f2',)`` when the 100 Hz band limit is too near Nyquist).
    """

    weighting: str
    fs: float
    sos: NDArray[np.float64]
    f1_hz: float
    f2_hz: float | None
    omitted: tuple[str, ...]

    def response(self, f_hz: ArrayLike) -> NDArray[np.complex128]:
        """Complex response of the digital filter at ``f_hz`` (Hz, below Nyquist)."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        _, h = scipy.signal.freqz_sos(self.sos, worN=f, fs=self.fs)
        return h.reshape(np.shape(np.asarray(f_hz, dtype=float)))


def weighting_filter(
    fs: float, *, weighting: str = 'k', f2_limit: float = 0.9,
) -> WeightingFilter:
    """
    Digital ISO 2631-1 weighting filter: pre-warped bilinear map of Annex A's H(s).

    Every corner frequency f is pre-warped to ``2 fs tan(pi f / fs)`` before
    :func:`scipy.signal.bilinear_zpk`, so each stage's corner sits where the standard puts
    it. The band-limiting low-pass f2 is omitted (and reported in ``omitted``) when
    ``f2 > f2_limit * fs / 2``; any other corner above that limit is an error.

    :param fs: sample rate, Hz (intended range 100 Hz to 2 kHz).
    :param weighting: 'k' (Wk), 'd' (Wd), 'e' (We) or 'f' (Wf).
    :param f2_limit: fraction of Nyquist above which f2 is not realised, in (0, 1).
    :returns: the filter, its sample rate and the realised band limits.
    :raises ParameterError: if ``fs`` is too low for the weighting's other corners.
    """
    fs = check_fs(fs)
    key = _weighting_key(weighting)
    if not 0.0 < f2_limit < 1.0:
        raise ParameterError(f'f2_limit must be in (0, 1), got {f2_limit!r}')
    limit_hz = f2_limit * fs / 2.0
    corners = _corners_hz(key)
    with_f2 = corners['f2'] <= limit_hz
    too_high = [n for n, f in corners.items() if n != 'f2' and f > limit_hz]
    if too_high:
        raise ParameterError(
            f'fs={fs} Hz cannot realise W{key} corner(s) {too_high}: need them below '
            f'{f2_limit} * Nyquist = {limit_hz:.3g} Hz')
    warped = {n: 2.0 * fs * math.tan(math.pi * f / fs) for n, f in corners.items()
              if n != 'f2' or with_f2}
    zeros, poles, gain = _analog_zpk(key, warped, with_f2=with_f2)
    zd, pd, kd = scipy.signal.bilinear_zpk(zeros, poles, gain, fs)
    sos = scipy.signal.zpk2sos(zd, pd, kd)
    p = WEIGHTING_PARAMETERS[key]
    return WeightingFilter(weighting=p.name, fs=fs, sos=sos, f1_hz=p.f1_hz,
                           f2_hz=p.f2_hz if with_f2 else None,
                           omitted=() if with_f2 else ('f2',))


def weighted(x: ArrayLike, fs: float, *, weighting: str = 'k', axis: int = -1,
             ) -> NDArray[np.float64]:
    """
    Frequency-weighted acceleration a_w(t): causal filtering from rest.

    The filter starts from zero state, like an instrument switched on with the record,
    so its transient (a few seconds for the 0.4 Hz high-pass) is part of the output; use
    ``skip_s`` of :func:`wbv_metrics` to keep it out of the metrics. Causal, not
    zero-phase: the standard's weightings have phase, and MTVV, VDV and peaks depend on it.

    :param x: acceleration, m/s^2 (rad/s^2 for We), time along ``axis``.
    :param fs: sample rate, Hz.
    :param weighting: 'k', 'd', 'e' or 'f'.
    :param axis: time axis.
    :returns: weighted acceleration, same shape and unit as ``x``.
    """
    filt = weighting_filter(fs, weighting=weighting)
    data = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(data)):
        raise InputError('x contains NaN or infinite samples')
    return scipy.signal.sosfilt(filt.sos, data, axis=axis)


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
    name = WEIGHTING_PARAMETERS[_weighting_key(weighting)].name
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


def push_meters(meters: Sequence[WbvMeter], samples: ArrayLike) -> NDArray[np.float64]:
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
        raise ParameterError('push_meters needs meters with the same filter (weighting, fs)')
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


def rms_caution_zone(exposure_s: float) -> tuple[float, float]:
    """
    R.m.s. bounds of the health guidance caution zone for a daily exposure (Annex B).

    Eq. (B.1), ``a_w1 T1^(1/2) = a_w2 T2^(1/2)``, through Figure B.1's bounds of 3 and
    6 m/s^2 at 10 min: ``(3, 6) * sqrt(600 s / T)``, e.g. 0.43 and 0.87 m/s^2 at 8 h.
    Figure B.1 spans 10 min to 24 h (:data:`FIGURE_B1_RANGE_S`); the guidance rests
    mainly on 4 h to 8 h exposures and shorter ones are to be treated with extreme caution.

    :param exposure_s: daily exposure duration T, s, > 0.
    :returns: ``(lower, upper)`` weighted r.m.s., m/s^2.
    """
    if not math.isfinite(exposure_s) or exposure_s <= 0.0:
        raise ParameterError(f'exposure_s must be finite and > 0 s, got {exposure_s!r}')
    scale = math.sqrt(FIGURE_B1_RANGE_S[0] / exposure_s)
    return RMS_CAUTION_ZONE_10MIN[0] * scale, RMS_CAUTION_ZONE_10MIN[1] * scale


def zone(value: float, bounds: tuple[float, float]) -> Zone | None:
    """'below', 'caution' (bounds inclusive) or 'above' the zone; ``None`` for NaN."""
    if math.isnan(value):
        return None
    if value < bounds[0]:
        return 'below'
    return 'caution' if value <= bounds[1] else 'above'


@dataclasses.dataclass(frozen=True)
class HealthGuidance:
    """
    Where an exposure lies relative to ISO 2631-1 Annex B's caution zones (Figure B.1).

    ``rms_bounds`` (m/s^2) and ``rms_zone`` compare ``k * a_w`` with Eq. (B.1)'s zone for
    ``exposure_s``; ``vdv_daily`` (m/s^1.75) is the VDV extrapolated to the daily
    exposure, ``vdv * (exposure_s / duration_s)^(1/4)`` (the measured period taken as
    representative), compared with 8.5 to 17 m/s^1.75 (``vdv_zone``).
    ``basic_method_adequate`` is False when 6.2.1/6.3.3 call for the additional methods
    (crest factor > 9, MTVV/a_w > 1.5 or VDV/(a_w T^(1/4)) > 1.75); then prefer the
    VDV form. ``within_figure_range`` is False outside 10 min to 24 h. ``note`` is
    :data:`EXPOSURE_INDEX_NOTE`: for a neonate these are exposure indices only.
    """

    exposure_s: float
    k_factor: float
    rms_bounds: tuple[float, float]
    rms_zone: Zone | None
    vdv_daily: float
    vdv_bounds: tuple[float, float]
    vdv_zone: Zone | None
    basic_method_adequate: bool
    within_figure_range: bool
    note: str = EXPOSURE_INDEX_NOTE

    def as_dict(self) -> dict[str, object]:
        """Plain-JSON dict; NaN becomes ``None``, bound pairs become lists."""
        out: dict[str, object] = {}
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, tuple):
                value = list(value)
            elif isinstance(value, float) and not math.isfinite(value):
                value = None
            out[field.name] = value
        return out


def health_guidance(
    metrics: WbvMetrics, exposure_s: float, *, k_factor: float | None = None,
) -> HealthGuidance:
    """
    Evaluate Annex B's health guidance caution zones for a daily exposure duration.

    :param metrics: figures of a Wk (vertical) or Wd (horizontal) channel.
    :param exposure_s: daily exposure duration, s.
    :param k_factor: multiplying factor (clause 7.2); default 1.0 for Wk, 1.4 for Wd.
    :returns: zones for the r.m.s. (Eq. B.1) and VDV forms.
    :raises ParameterError: for We/Wf channels (no health guidance) or a bad duration.
    """
    key = _weighting_key(metrics.weighting)
    if key not in HEALTH_K_FACTORS:
        raise ParameterError(f'health guidance (Annex B) needs a Wk or Wd channel, got '
                             f'{metrics.weighting}')
    k = HEALTH_K_FACTORS[key] if k_factor is None else float(k_factor)
    bounds = rms_caution_zone(exposure_s)
    nan = float('nan')
    if metrics.samples == 0:
        vdv_daily, adequate = nan, False
    else:
        vdv_daily = k * metrics.vdv * (exposure_s / metrics.duration_s) ** 0.25
        ratios_ok = (
            metrics.crest_factor <= CREST_FACTOR_LIMIT
            and not metrics.mtvv > MTVV_RATIO_LIMIT * metrics.a_w
            and metrics.vdv <= VDV_RATIO_LIMIT * metrics.a_w * metrics.duration_s ** 0.25)
        adequate = bool(ratios_ok)
    return HealthGuidance(
        exposure_s=float(exposure_s), k_factor=k, rms_bounds=bounds,
        rms_zone=zone(k * metrics.a_w, bounds), vdv_daily=vdv_daily,
        vdv_bounds=VDV_CAUTION_ZONE, vdv_zone=zone(vdv_daily, VDV_CAUTION_ZONE),
        basic_method_adequate=adequate,
        within_figure_range=FIGURE_B1_RANGE_S[0] <= exposure_s <= FIGURE_B1_RANGE_S[1])
