"""
The noise level of a fit's residuals: how far measured and predicted spectra differ at the
true parameters, from the Welch estimate's statistics and the measured coherence.

A residual is only meaningful against this level: a fit whose residual is well above it
has not found what the data define (a local minimum or a model that cannot fit), and a
start whose residual is already within it needs no change (:mod:`npts_ros.fit.identify`).

Welch statistics. ``K`` segments of ``nperseg`` samples stepping by ``nperseg - noverlap``:
the variance of their average is ``v / K`` of one segment's, ``v = 1 + 2 sum_j (1 - j/K)
rho_j^2`` with ``rho_j`` the window's overlap correlation at lag ``j`` steps (Welch 1967;
:func:`variance_factor`, 1.06 for Hann at 50 %). Neighbouring bins of one segment's DFT are
correlated too: for a smooth spectrum ``corr(X_k, X_k+l) = sum w^2 e^(-2 pi i l n / N) /
sum w^2`` (-2/3, 1/6 at lags 1, 2 for Hann), so the spectral estimates at bins ``l`` apart
correlate by its square (4/9, 1/36: :func:`bin_correlation`). The standard errors of
:mod:`npts_ros.fit.confidence` use this correlation; ignoring it understates them.

The residual at the truth, per bin, for a target of multiple coherence ``g2`` with the
three floor inputs (the prediction uses the measured input matrix of the same segments, so
the floor's own scatter cancels and only the output's unexplained part ``N = (1 - g2) S_yy``
remains):

- ``'auto'`` (log-PSD, dB): ``S_yy^ - H S_uu^ H^H = 2 Re(H S_un^) + S_nn^`` has relative
  variance ``(1 - g2^2) v / K`` (``2 S N + N^2`` over ``(S + N)^2``) (:func:`residual_noise_db`).
  The prediction also misses the unexplained power itself, a bias of ``10 log10 g2`` dB:
  that is not noise but what the auto-PSD criterion cannot fit (sensor noise inflates the
  fitted response), so a fit that absorbs it is judged a model mismatch.
- ``'coherent'``: the random error of ``S_yu S_uu^-1 S_uy`` about ``H S_uu H^H``, relative
  variance ``2 (1 - g2) v / (g2 K)``; no bias.
- ``'frf'``: the H1 estimate's error ``(H1^ - H) S_uu^(1/2) = S_nu^ S_uu^(-1/2)`` is white
  over the three whitened inputs, each complex component of variance ``N v / K``; relative
  to the coherent output PSD ``C`` and split in real (log-magnitude) and imaginary (phase)
  parts, each of the six components has a standard deviation of ``20 / ln 10 x
  sqrt(N v / (2 K C))`` dB-equivalent.

The unexplained power ``N`` comes from segments ``fine_factor`` times longer
(:meth:`~npts_ros.fit.spectra.MeasuredSpectra.unexplained_psd`): at the fit's own resolution
a resonance narrower than the window's kernel lowers the estimated coherence by leakage (to
0.88 at the neonate's 8.5 Hz peak of a simulated record whose true coherence was 0.99),
which would be read as noise. Every level has :data:`PREDICTION_FLOOR_DB` added in
quadrature, the accuracy of the Welch-consistent prediction itself
(:mod:`npts_ros.fit.predictor`: 0.03 dB r.m.s. against ``scipy.signal.welch`` of simulated
outputs).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from npts_ros.fit.spectra import MeasuredSpectra, Spectrum

#: dB, the prediction's own accuracy, added in quadrature to every noise level.
PREDICTION_FLOOR_DB = 0.02
#: Neighbouring-bin correlations below this are neglected.
_MIN_BIN_CORRELATION = 1e-4
_DB_PER_NEPER_POWER = 10.0 / math.log(10.0)


def welch_segments(spectra: MeasuredSpectra) -> int:
    """Number ``K`` of Welch segments the spectra average."""
    step = spectra.nperseg - spectra.noverlap
    return max(1 + (spectra.samples - spectra.nperseg) // step, 1)


def variance_factor(spectra: MeasuredSpectra) -> float:
    """``v`` of the module docstring: a K-segment average's variance is ``v / K``."""
    window = np.asarray(spectra.window, dtype=float)
    step = spectra.nperseg - spectra.noverlap
    segments = welch_segments(spectra)
    energy = float(np.sum(window ** 2))
    v = 1.0
    for j in range(1, segments):
        lag = j * step
        if lag >= len(window):
            break
        rho = float(np.sum(window[:-lag] * window[lag:])) / energy
        v += 2.0 * (1.0 - j / segments) * rho ** 2
    return v


def bin_correlation(window: NDArray[np.float64], step: int | None = None,
                    segments: int = 1) -> NDArray[np.float64]:
    """
    Correlation of Welch spectral estimates ``l`` bins apart, ``l = 0, 1, ...`` (module
    docstring), up to the last lag above 1e-4: ``sum_j (1 - |j|/K) |c_jl|^2`` normalised
    to 1 at ``l = 0``, with ``c_jl = sum_n w[n] w[n + j step] e^(-2 pi i l n / N) / sum w^2``
    the overlap of segments ``j`` apart at bins ``l`` apart (one segment, no overlap: Hann
    1, 4/9, 1/36; Hann at 50 % overlap, many segments: 1, 0.46, 0.04).

    :param step: samples between segment starts (default: no overlap counted).
    :param segments: number ``K`` of segments.
    """
    w = np.asarray(window, dtype=float)
    length = len(w)
    n = np.arange(length)
    energy = float(np.sum(w ** 2))
    lags = [0]
    if step is not None and 0 < step < length:
        lags += [j for j in range(1, segments) if j * step < length]

    def power(lag_bins: int) -> float:
        total = 0.0
        for j in lags:
            overlap = w[:length - j * step] * w[j * step:] if j else w ** 2
            c = np.sum(overlap * np.exp(-2j * np.pi * lag_bins * n[:len(overlap)] / length))
            total += (1.0 if j == 0 else 2.0 * (1.0 - j / segments)) * abs(c / energy) ** 2
        return total

    zero = power(0)
    values = [1.0]
    for lag_bins in range(1, length // 2):
        rho = power(lag_bins) / zero
        if rho < _MIN_BIN_CORRELATION:
            break
        values.append(float(rho))
    return np.array(values)


def welch_noise_db(spectra: MeasuredSpectra) -> float:
    """
    The r.m.s. scatter of ``10 log10`` of a Welch PSD about its expectation, dB: the log of
    a chi-square with ``nu = 2K / v`` degrees of freedom has a standard deviation of
    ``sqrt(trigamma(nu / 2))`` nepers, ``10 / ln 10`` times that in dB.
    """
    from scipy.special import polygamma

    nu = 2.0 * welch_segments(spectra) / variance_factor(spectra)
    return float(_DB_PER_NEPER_POWER * math.sqrt(polygamma(1, nu / 2.0)))


def residual_noise_db(spectra: MeasuredSpectra, bins: NDArray[np.int64],
                      columns: list[int], spectrum: Spectrum) -> NDArray[np.float64]:
    """
    Standard deviation of each residual at the true parameters, dB (module docstring):
    (n_bins, n_targets, 1) for ``'auto'`` and ``'coherent'``, (n_bins, n_targets, 6) for
    ``'frf'`` (real parts over the three whitened inputs, then imaginary parts).

    :param bins: indices into ``spectra.f_hz``; :param columns: target columns.
    """
    segments = welch_segments(spectra)
    scale = variance_factor(spectra) / segments
    auto = spectra.s_yy[bins][:, columns]
    unexplained = np.minimum(spectra.unexplained_psd()[bins][:, columns], auto)
    g2 = np.clip(1.0 - unexplained / auto, 1e-6, 1.0)
    if spectrum == 'auto':
        variance = _DB_PER_NEPER_POWER ** 2 * scale * (1.0 - g2 ** 2)
        components = 1
    elif spectrum == 'coherent':
        variance = _DB_PER_NEPER_POWER ** 2 * scale * 2.0 * (1.0 - g2) / g2
        components = 1
    else:
        ratio = unexplained / np.maximum(auto - unexplained, 1e-300)
        variance = (2.0 * _DB_PER_NEPER_POWER) ** 2 * scale * ratio / 2.0
        components = 6
    sigma = np.sqrt(variance + PREDICTION_FLOOR_DB ** 2)
    return np.repeat(sigma[:, :, None], components, axis=2)


def residual_covariance(sigma: NDArray[np.float64], bin_of: NDArray[np.int64],
                        series_of: NDArray[np.int64],
                        correlation: NDArray[np.float64]) -> NDArray[np.float64]:
    """
    Covariance of a residual vector: ``sigma_i sigma_j rho_|k_i - k_j|`` between residuals
    of one series (target and component) at bins ``k_i``, ``k_j``; 0 between series.

    :param sigma: (m,) standard deviations; :param bin_of: (m,) bin index of each;
    :param series_of: (m,) series label of each; :param correlation: :func:`bin_correlation`.
    """
    lag = np.abs(bin_of[:, None] - bin_of[None, :])
    rho = np.where(lag < len(correlation), correlation[np.minimum(lag, len(correlation) - 1)],
                   0.0)
    rho = np.where(series_of[:, None] == series_of[None, :], rho, 0.0)
    return rho * np.outer(sigma, sigma)
