"""
ISO 2631-1:1997 frequency weightings (Annex A) as digital filters, and their coverage per rate.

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
500 Hz, 113 Hz at 1 kHz) and is too low above; :func:`weighting_coverage`
reports the figure for a rate. For a flat acceleration spectrum from 0.5 Hz to
min(80 Hz, Nyquist) the Wk a_w comes out 7 % low at 100 Hz, 3 % at 200 Hz, 1.7 % at
250 Hz and under 0.4 % from 500 Hz: prefer IMU rates of 500 Hz or more for ISO figures.
When the 100 Hz band limit f2 lies above ``f2_limit`` (default 0.9) times Nyquist
(fs below about 222 Hz, e.g. 100 or 200 Hz IMUs) it cannot be realised: the low-pass
stage is omitted, and :attr:`WeightingFilter.omitted` says so ('f2'). The rest of the
response, which falls to zero at Nyquist anyway, then limits the band.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError, ParameterError
from npts_ros.vibration.checks import check_fs

#: Q of the band-limiting Butterworth stages, Q1 = Q2 (ISO 2631-1:1997, Annex A).
Q_BAND_LIMIT = 1.0 / math.sqrt(2.0)

Weighting = Literal['k', 'd', 'e', 'f']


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


def weighting_key(weighting: str) -> str:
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
    key = weighting_key(weighting)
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


def weighting_problem(fs: float, *, weighting: str = 'k',
                      f2_limit: float = 0.9) -> str | None:
    """
    Why ``fs`` cannot realise the weighting (:func:`weighting_filter` refuses it), or None.

    The corners other than the band limit f2 must lie at or below ``f2_limit`` times
    Nyquist; no filter is designed.
    """
    fs = check_fs(fs)
    key = weighting_key(weighting)
    if not 0.0 < f2_limit < 1.0:
        raise ParameterError(f'f2_limit must be in (0, 1), got {f2_limit!r}')
    limit_hz = f2_limit * fs / 2.0
    too_high = [n for n, f in _corners_hz(key).items() if n != 'f2' and f > limit_hz]
    if not too_high:
        return None
    return (f'fs={fs} Hz cannot realise W{key} corner(s) {too_high}: need them below '
            f'{f2_limit} * Nyquist = {limit_hz:.3g} Hz')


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
    key = weighting_key(weighting)
    problem = weighting_problem(fs, weighting=weighting, f2_limit=f2_limit)
    if problem is not None:
        raise ParameterError(problem)
    corners = _corners_hz(key)
    with_f2 = corners['f2'] <= f2_limit * fs / 2.0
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


@dataclasses.dataclass(frozen=True)
class WeightingCoverage:
    """
    What an ISO 2631-1 weighting looks like at one sample rate.

    ``f1_hz``/``f2_hz`` are the band limits realised (``f2_hz`` None when the rate omits
    it, ``omitted`` lists such corners); ``accurate_to_hz`` is the highest frequency up
    to which the digital weighting stays within ``tol_db`` of the analog Annex A
    weighting at every frequency (checked on a fine logarithmic grid from f1/10);
    ``nyquist_hz`` is ``fs / 2``.
    """

    weighting: str
    fs_hz: float
    nyquist_hz: float
    f1_hz: float
    f2_hz: float | None
    omitted: tuple[str, ...]
    tol_db: float
    accurate_to_hz: float

    def as_dict(self) -> dict[str, object]:
        """Plain dict of the fields (``omitted`` as a list)."""
        out = dataclasses.asdict(self)
        out['omitted'] = list(self.omitted)
        return out


#: The IMU rate ISO figures prefer, Hz (module docstring: Wk within 0.5 dB to ~79 Hz, a_w of
#: a flat spectrum under 0.4 % low), and the tolerance of the check, a fraction: a rate
#: estimated from stamps carries the estimate's own uncertainty and the IMU clock's offset
#: (a nominal 500 Hz IMU may read 499.9 Hz), so rates within 1 % below count as 500 Hz.
ISO_PREFERRED_RATE_HZ = 500.0
RATE_TOLERANCE = 0.01


def below_preferred_rate(fs: float) -> bool:
    """True when ``fs`` (Hz, as estimated) is below :data:`ISO_PREFERRED_RATE_HZ` by more
    than :data:`RATE_TOLERANCE`: then the ISO figures miss content and the report says so."""
    return math.isfinite(fs) and fs < ISO_PREFERRED_RATE_HZ * (1.0 - RATE_TOLERANCE)


def weighting_coverage(
    fs: float, *, weighting: str = 'k', tol_db: float = 0.5, points_per_decade: int = 200,
) -> WeightingCoverage:
    """
    Band limits a rate realises and the band where the digital weighting is accurate.

    :param fs: sample rate, Hz.
    :param weighting: 'k', 'd', 'e' or 'f'.
    :param tol_db: tolerated magnitude deviation from the analog weighting, dB.
    :param points_per_decade: density of the logarithmic check grid.
    :returns: the coverage (see :class:`WeightingCoverage`).
    """
    if not math.isfinite(tol_db) or tol_db <= 0.0:
        raise ParameterError(f'tol_db must be finite and > 0 dB, got {tol_db!r}')
    filt = weighting_filter(fs, weighting=weighting)
    nyquist = filt.fs / 2.0
    lo = filt.f1_hz / 10.0
    n = max(2, int(math.ceil(points_per_decade * math.log10(nyquist / lo))))
    f = np.geomspace(lo, nyquist, n, endpoint=False)
    dev_db = 20.0 * np.log10(np.abs(filt.response(f)) / np.abs(analog_weighting(
        f, weighting=weighting)))
    bad = np.flatnonzero(np.abs(dev_db) > tol_db)
    if bad.size == 0:
        accurate_to = nyquist
    elif bad[0] == 0:
        accurate_to = 0.0
    else:
        accurate_to = float(f[bad[0] - 1])
    return WeightingCoverage(
        weighting=filt.weighting, fs_hz=filt.fs, nyquist_hz=nyquist, f1_hz=filt.f1_hz,
        f2_hz=filt.f2_hz, omitted=filt.omitted, tol_db=float(tol_db),
        accurate_to_hz=accurate_to)
