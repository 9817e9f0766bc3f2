"""Input quality beside the ISO 2631-1 figures: sample rate, stamp jitter, clipping, band.

Three questions a user must be able to answer before trusting a weighted r.m.s.:

* did the IMU deliver the rate it claims, and how regular were its stamps
  (:func:`sample_rate_stats`, from header stamps in seconds);
* did the sensor saturate (:func:`count_clipped`, against its full scale, a parameter);
* which part of the ISO 2631-1 weighting can this rate realise
  (:func:`weighting_coverage`: band limits realised and the frequency up to which the
  digital weighting follows the standard's analog one within a tolerance).

Pure functions of arrays; the core never reads a clock.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import ArrayLike

from npts_ros.errors import InputError, ParameterError
from npts_ros.iso2631 import analog_weighting, weighting_filter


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


def count_clipped(x: ArrayLike, full_scale: float, *, rtol: float = 1e-3,
                  axis: int | None = None) -> int:
    """
    Samples at or beyond the sensor's full scale: ``|x| >= full_scale * (1 - rtol)``.

    :param x: samples in the sensor's unit (e.g. specific force, m/s^2), any shape.
    :param full_scale: the sensor's full-scale magnitude in that unit (e.g. 16 g =
        156.9 m/s^2), > 0.
    :param rtol: relative margin below full scale that still counts as clipped.
    :param axis: ``None`` counts every clipped value; an axis counts the samples with any
        clipped component along it (e.g. ``axis=1`` for (n, 3) IMU rows).
    :returns: number of clipped values or samples.
    """
    if not math.isfinite(full_scale) or full_scale <= 0.0:
        raise ParameterError(f'full_scale must be finite and > 0, got {full_scale!r}')
    if not 0.0 <= rtol < 1.0:
        raise ParameterError(f'rtol must be in [0, 1), got {rtol!r}')
    clipped = np.abs(np.asarray(x, dtype=float)) >= full_scale * (1.0 - rtol)
    return int(np.count_nonzero(clipped if axis is None else clipped.any(axis=axis)))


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
