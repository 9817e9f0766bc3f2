"""
Parameter identification: fit stiffness and damping to the measured response to the floor.

The paper tuned ``K1, K2, k, C1, C2, c`` (Table III) by hand "to drive the peak values of the
vertical PSDs toward the objective values and reduce the root-mean-square error between the
curves" (Sec. V) and names automatic optimisation as future work. :func:`fit_parameters`
does it by least squares over a band (:mod:`npts_ros.fit.band`), comparing the measured
spectra (:mod:`npts_ros.fit.spectra`) with the model's Welch-consistent prediction from the
measured floor input matrix (:mod:`npts_ros.fit.predictor`): no re-simulation. The search
is global (:mod:`npts_ros.fit.multistart`), and the residual is judged against its noise
level (:mod:`npts_ros.fit.noise`), which gives the status (:func:`judge`): ``ok``, ``no
significant change`` (the start values are kept), ``local minimum or model mismatch``
(never reported as ok) or ``not converged``.

Three measured quantities can be fitted (``spectrum``; ``'choose'``, the default, takes
``'frf'`` when every target is coherent with the floor, else ``'auto'``):

- ``'frf'``: the complex frequency response from the floor, ``H1 = S_yu S_uu^-1``,
  magnitude and phase: the residual is ``(H1_model - H1) S_uu^(1/2)`` (whitened over the
  three inputs) relative to the floor-coherent output amplitude, real and imaginary parts
  (log-magnitude and phase errors, dB-equivalent), each divided by its noise level, which
  weights the bins by their coherence. Sensor noise on the measured IMUs drops out.
- ``'auto'`` (the paper's criterion): the log of the measured auto-PSD of each target.
  Sensor noise and motion the floor does not explain add to it, and the fit then inflates
  the response (less damping) where they matter.
- ``'coherent'``: the part of each target's PSD that is linearly explained by the floor,
  ``S_yu S_uu^-1 S_uy`` (the output spectrum implied by the H1 estimator ``S_yu S_uu^-1``),
  against the model's ``S_yu`` through the same formula. Uncorrelated output noise drops
  out (only its random error remains). It needs the floor inputs to be measured with little
  noise and the three inputs to be the only paths from the road; the report gives the
  multiple coherence of each target so the choice can be made from data.

Parameters are fitted as ``log(p / p_start)`` within ``[1/bound_factor, bound_factor]`` of
the start, so they stay positive and the problem is scaled. Only the Table III stiffness and
damping may be freed: masses and lengths are measured (Table I), and scaling all of ``M, C, K``
together leaves every transmissibility unchanged, so they could not be fitted alongside.

Confidence (:mod:`npts_ros.fit.confidence`): standard errors from the Jacobian with the
correlation of neighbouring Welch bins (sandwich), sensitivities, correlations; parameters
the targets do not determine are by default held at their start values and the others
refitted, so a fitted file never carries a value the data did not determine.

Coherence. Bins where a target's multiple coherence with the three floor inputs is below
``min_coherence`` (default 0.5) are left out for that target, and the report warns where it
is below 0.9: there the measured PSD holds power the floor does not explain (sensor noise on
either IMU, roll, other paths), which no PSD criterion can fit without bias. On a synthetic
ISO 8608 road the floor's content falls below the IMUs' noise above about 18-22 Hz; the
default band (:func:`npts_ros.fit.band.choose_band`) ends there and recovers the parameters
to about 1.5 %, where the paper's 0.5-30 Hz band puts the mattress damping 12-14 % high.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Literal

import numpy as np
import scipy.stats
from numpy.typing import NDArray

from npts_ros.errors import InputError, ParameterError
from npts_ros.fit.band import choose_band
from npts_ros.fit.confidence import (Covariance, ParameterEstimate, Residuals, central_jacobian,
                                     confidence)
from npts_ros.fit.multistart import Search, global_least_squares
from npts_ros.fit.noise import (bin_correlation, residual_covariance, residual_noise_db,
                                welch_segments)
from npts_ros.fit.predictor import SpectrumPredictor
from npts_ros.fit.result import FitResult
from npts_ros.fit.spectra import GOOD_COHERENCE, TARGETS, MeasuredSpectra, Spectrum
from npts_ros.physics.model import DEFAULT_SURGE_MOMENT, SurgeMoment
from npts_ros.physics.params import (PAPER_PARAMETERS, PARAMETER_INFO, STIFFNESS_DAMPING,
                                     NptsParameters)

#: :func:`scipy.optimize.least_squares` losses.
Loss = Literal['linear', 'soft_l1', 'huber', 'cauchy', 'arctan']


def fit_parameters(spectra: MeasuredSpectra, *, start: NptsParameters = PAPER_PARAMETERS,
                   free: Sequence[str] = STIFFNESS_DAMPING,
                   targets: Sequence[str] | None = None,
                   band_hz: Sequence[float] | None = None,
                   spectrum: Spectrum | Literal['choose'] = 'choose',
                   min_coherence: float = 0.5, bound_factor: float = 10.0,
                   loss: Loss = 'linear',
                   unidentifiable: Literal['hold', 'keep'] = 'hold',
                   search: Search = 'global',
                   surge_moment: SurgeMoment = DEFAULT_SURGE_MOMENT) -> FitResult:
    """
    Fit the free stiffness and damping parameters to the measured spectra.

    Minimises the criterion of ``spectrum`` (module docstring) over the bins of ``band_hz``
    (closed band), varying ``log(p / p_start)`` within ``[1/bound_factor, bound_factor]`` of
    the start: screened multi-start, then :func:`scipy.optimize.least_squares` (``'trf'``,
    bounds; :mod:`npts_ros.fit.multistart`). The residual is judged against its noise level
    (:mod:`npts_ros.fit.noise`): :attr:`FitResult.status`.

    :param spectra: from :func:`measured_spectra`.
    :param start: starting (and fixed, for the others) parameters; default the paper's.
    :param free: parameters to fit, from :data:`npts_ros.physics.params.STIFFNESS_DAMPING`.
    :param targets: targets to fit (default: all in ``spectra``).
    :param band_hz: ``(f_lo, f_hi)``, Hz (see :func:`npts_ros.fit.band.check_band`), or None
        (default) for the band the data support (:func:`npts_ros.fit.band.choose_band`).
    :param spectrum: ``'frf'``, ``'auto'``, ``'coherent'`` or ``'choose'`` (default):
        ``'frf'`` when every target's mean coherence with the floor over the band is at least
        :data:`~npts_ros.fit.spectra.GOOD_COHERENCE`, else the paper's ``'auto'``.
    :param min_coherence: bins where a target's multiple coherence with the floor inputs is
        below this (0..1) are left out for that target: with the default 0.5, bins where
        less than half the measured PSD is explained by the floor (sensor noise, roll, other
        paths) do not drive the fit. 0 uses every bin, the plain log-PSD criterion.
    :param bound_factor: > 1, how far from the start a parameter may move (factor).
    :param loss: :func:`scipy.optimize.least_squares` loss; ``'soft_l1'`` resists narrow
        peaks the model cannot have (engine orders).
    :param unidentifiable: ``'hold'`` (default): free parameters the targets do not determine
        (see :class:`ParameterEstimate`) are put back to their start values and the rest is
        refitted, until every fitted parameter is identifiable; they are reported in
        :attr:`FitResult.held`. ``'keep'``: report them but keep their fitted values.
    :param search: ``'global'`` (default, :mod:`npts_ros.fit.multistart`) or ``'single'``
        (one least-squares fit from the start: the former method, which can stop in a local
        minimum; kept for comparison).
    :param surge_moment: the model's surge moment (``model.surge_moment``), as the estimator
        that will use the fitted parameters has it.
    :raises ParameterError: unknown or non-fittable free parameter, zero start value,
        bad band, coherence threshold, bound factor, spectrum, loss or search.
    :raises InputError: a requested target was not measured, has no power in the band, or
        keeps fewer than 3 bins above ``min_coherence``.
    """
    t_start = time.perf_counter()
    free = check_free(free, start)
    targets = _check_targets(spectra, targets)
    _check_options(spectrum, loss, unidentifiable, bound_factor, min_coherence, search)
    chosen = choose_band(spectra, targets, band_hz=band_hz, start=start)
    band = chosen.hz
    bins = _band_bins(spectra.f_hz, band)
    if len(bins) * len(targets) <= len(free) or len(bins) < 3:
        raise ParameterError(f'band {band[0]:g}-{band[1]:g} Hz holds {len(bins)} PSD bins of '
                             f'{spectra.resolution_hz:g} Hz; need at least 3 and more '
                             f'residuals than the {len(free)} free parameters')
    if spectrum == 'choose':
        spectrum = choose_spectrum(spectra, bins, targets)
    objective = _Objective(spectra, bins, targets, start, spectrum, min_coherence,
                           surge_moment)
    limit = math.log(bound_factor)

    held: list[ParameterEstimate] = []
    nfev = 0
    fitting = free
    while True:
        residuals = objective.residuals_for(fitting)
        found = global_least_squares(residuals, len(fitting), limit, search=search, loss=loss)
        solution = found.solution
        nfev += found.nfev
        theta = solution.x
        fitted = objective.params(fitting, theta)
        estimates, correlation, weakest, condition, covariance = confidence(
            fitting, objective.base(fitting), fitted,
            central_jacobian(residuals, theta, limit), residuals(theta),
            objective.noise_covariance(), theta, limit,
            central_jacobian(objective.residuals_for(fitting, weighted=False), theta, limit))
        message, success = str(solution.message), bool(solution.success)
        bad = [e for e in estimates if not e.identifiable]
        if unidentifiable == 'keep' or not bad:
            break
        held += bad
        fitting = tuple(name for name in fitting if name not in {e.name for e in bad})
        if not fitting:
            fitted, estimates = start, ()
            correlation, weakest, condition = np.zeros((0, 0)), {}, math.nan
            covariance = Covariance(np.zeros((0, 0)), objective.noise_ratio(start), 0.0)
            message, success = 'no free parameter is identifiable: all held at start', False
            break
    status = judge(covariance, len(fitting), success)
    if status == NO_CHANGE:
        fitted = start

    f = spectra.f_hz
    plot_bins = np.flatnonzero((f > 0) & (f <= 2.0 * band[1])
                               & (2 * np.arange(len(f)) < spectra.nperseg))
    plot = SpectrumPredictor(spectra, plot_bins, targets=targets, surge_moment=surge_moment)
    shown: Spectrum = 'coherent' if spectrum == 'frf' else spectrum
    display = _display_scale(plot.f_hz, targets)
    used = np.zeros((len(plot_bins), len(targets)), dtype=bool)
    used[np.searchsorted(plot_bins, bins)] = objective.mask
    return FitResult(
        start=start, fitted=fitted, free=free, fitted_names=fitting, targets=targets,
        band_hz=band, band_source=chosen.source, band_notes=chosen.notes, spectrum=spectrum,
        min_coherence=float(min_coherence), loss=loss,
        bound_factor=float(bound_factor), estimates=estimates, held=tuple(held),
        correlation=correlation, weakest_direction=weakest, condition=condition,
        rmse_db_start=objective.rmse_db(start), rmse_db_fitted=objective.rmse_db(fitted),
        bins_used=objective.bins_used(), bins_in_band=len(bins),
        mean_coherence=objective.mean_coherence(),
        incoherent_bins=objective.incoherent_bins(),
        residual_rms_db=objective.rms_db(fitted), success=success, message=message,
        nfev=nfev, runtime_s=time.perf_counter() - t_start, plot_f_hz=plot.f_hz,
        fitted_bins=used, measured=plot.measured(shown) * display,
        predicted_start=plot.psd(start, shown) * display,
        predicted_fitted=plot.psd(fitted, shown) * display, spectra=spectra,
        status=status, search=search, noise_db=objective.noise_db(),
        noise_ratio=covariance.noise_ratio, noise_ratio_start=objective.noise_ratio(start),
        start_distance=covariance.start_distance, minima_found=len(found.minima),
        start_fit_was_local=found.start_fit_was_local)


#: The fit's statuses (:func:`judge`).
OK = 'ok'
NO_CHANGE = 'no significant change'
MISMATCH = 'local minimum or model mismatch'
NOT_CONVERGED = 'not converged'
#: A fitted residual above this many times its noise level is a local minimum or a model
#: mismatch, never "ok".
MISMATCH_RATIO = 3.0
#: The change from the start is significant when its Wald distance exceeds the chi-square
#: quantile of this probability (n degrees of freedom).
SIGNIFICANCE = 0.99


def judge(covariance: Covariance, n_free: int, success: bool) -> str:
    """
    The status of a fit (module docstring): :data:`NO_CHANGE` when the fitted values are
    within the uncertainty of the start (Wald distance below the chi-square quantile of
    :data:`SIGNIFICANCE`); else :data:`MISMATCH` when the residual is above
    :data:`MISMATCH_RATIO` times the noise; else :data:`NOT_CONVERGED` or :data:`OK`.
    """
    if n_free and covariance.start_distance < scipy.stats.chi2.ppf(SIGNIFICANCE, n_free):
        return NO_CHANGE
    if covariance.noise_ratio > MISMATCH_RATIO:
        return MISMATCH
    return OK if success else NOT_CONVERGED


def choose_spectrum(spectra: MeasuredSpectra, bins: NDArray[np.int64],
                    targets: Sequence[str]) -> Spectrum:
    """``'frf'`` when every target's mean coherence over ``bins`` is at least
    :data:`~npts_ros.fit.spectra.GOOD_COHERENCE`, else ``'auto'``."""
    columns = [spectra.target_index(t) for t in targets]
    coherence = spectra.coherence()[bins][:, columns]
    return 'frf' if bool(np.all(np.mean(coherence, axis=0) >= GOOD_COHERENCE)) else 'auto'


class _Objective:
    """dB residuals of the fitted quantity at the band bins, for any set of free names.

    Residual matrix (n_bins, n_targets, n_components): one component for the PSD criteria,
    six for ``'frf'`` (real and imaginary parts of the whitened relative H1 error, module
    docstring); ``mask`` (n_bins, n_targets) the bins each target is fitted on.
    """

    def __init__(self, spectra: MeasuredSpectra, bins: NDArray[np.int64],
                 targets: tuple[str, ...], start: NptsParameters, spectrum: Spectrum,
                 min_coherence: float,
                 surge_moment: SurgeMoment = DEFAULT_SURGE_MOMENT) -> None:
        self._predictor = SpectrumPredictor(spectra, bins, targets=targets,
                                            surge_moment=surge_moment)
        self._start = start
        self._spectrum = spectrum
        self._targets = targets
        columns = [spectra.target_index(t) for t in targets]
        if spectrum == 'frf':
            measured = self._predictor.measured('coherent')
            _check_power(measured, self._predictor.f_hz, targets, 'coherent')
            self._s_yu = spectra.s_yu[bins][:, columns]
            self._whiten = _inverse_sqrt(spectra.s_uu[bins])
            self._scale = _DB_AMPLITUDE / np.sqrt(measured)
        else:
            measured = self._predictor.measured(spectrum)
            _check_power(measured, self._predictor.f_hz, targets, spectrum)
            self._log_measured = 10.0 * np.log10(measured)
        self._coherence = spectra.coherence()[bins][:, columns]
        self.mask = self._coherence >= min_coherence
        for i, target in enumerate(targets):
            if np.count_nonzero(self.mask[:, i]) < 3:
                raise InputError(
                    f'target {target} keeps {np.count_nonzero(self.mask[:, i])} of '
                    f'{len(bins)} bins with coherence >= {min_coherence:g} (max '
                    f'{self._coherence[:, i].max():.3f}); lower min_coherence or drop it')
        self._sigma = residual_noise_db(spectra, bins, columns, spectrum)
        self._weights = (1.0 / self._sigma[self.mask].ravel() if spectrum == 'frf'
                         else np.ones(self._sigma[self.mask].size))
        self._correlation = bin_correlation(spectra.window, spectra.nperseg - spectra.noverlap,
                                            welch_segments(spectra))

    def base(self, names: tuple[str, ...]) -> NDArray[np.float64]:
        return np.array([getattr(self._start, name) for name in names])

    def params(self, names: tuple[str, ...], theta: NDArray[np.float64]) -> NptsParameters:
        values = self.base(names) * np.exp(theta)
        return self._start.replace(**dict(zip(names, values.tolist())))

    def matrix_db(self, params: NptsParameters) -> NDArray[np.float64]:
        """(n_bins, n_targets, n_components) residuals, dB (model minus measured)."""
        if self._spectrum == 'frf':
            error = self._predictor.cross_spectra(params) - self._s_yu
            whitened = np.einsum('fta,fab->ftb', error, self._whiten) * self._scale[:, :, None]
            return np.concatenate([whitened.real, whitened.imag], axis=2)
        predicted = np.maximum(self._predictor.psd(params, self._spectrum), 1e-300)
        return (10.0 * np.log10(predicted) - self._log_measured)[:, :, None]

    def residuals_for(self, names: tuple[str, ...], *, weighted: bool = True) -> Residuals:
        weights = self._weights if weighted else 1.0

        def residuals(theta: NDArray[np.float64]) -> NDArray[np.float64]:
            return self.matrix_db(self.params(names, theta))[self.mask].ravel() * weights
        return residuals

    def noise_covariance(self) -> NDArray[np.float64]:
        """Covariance of the weighted residual vector at the truth (:mod:`..noise`)."""
        shape = self._sigma.shape
        bins, targets, components = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]),
                                                np.arange(shape[2]), indexing='ij')
        sigma = self._sigma[self.mask].ravel() * self._weights
        series = (targets * shape[2] + components)[self.mask].ravel()
        return residual_covariance(sigma, bins[self.mask].ravel(), series, self._correlation)

    def noise_ratio(self, params: NptsParameters) -> float:
        """r.m.s. of the residuals in units of their noise level (1 at the truth)."""
        z = self.matrix_db(params)[self.mask] / self._sigma[self.mask]
        return float(np.sqrt(np.mean(z ** 2)))

    def noise_db(self) -> dict[str, float]:
        """Each target's noise level, r.m.s. over its fitted bins and components, dB."""
        return {t: float(np.sqrt(np.mean(self._sigma[self.mask[:, i], i] ** 2)))
                for i, t in enumerate(self._targets)}

    def rmse_db(self, params: NptsParameters) -> dict[str, float]:
        errors = self.matrix_db(params)
        return {t: float(np.sqrt(np.mean(errors[self.mask[:, i], i] ** 2)))
                for i, t in enumerate(self._targets)}

    def rms_db(self, params: NptsParameters) -> float:
        return float(np.sqrt(np.mean(self.matrix_db(params)[self.mask] ** 2)))

    def bins_used(self) -> dict[str, int]:
        return {t: int(np.count_nonzero(self.mask[:, i])) for i, t in enumerate(self._targets)}

    def mean_coherence(self) -> dict[str, float]:
        return {t: float(np.mean(self._coherence[:, i])) for i, t in enumerate(self._targets)}

    def incoherent_bins(self) -> dict[str, tuple[int, float, float]]:
        found = {}
        for i, target in enumerate(self._targets):
            low = self._predictor.f_hz[self._coherence[:, i] < GOOD_COHERENCE]
            found[target] = ((len(low), float(low[0]), float(low[-1])) if len(low)
                             else (0, math.nan, math.nan))
        return found


_DB_AMPLITUDE = 20.0 / math.log(10.0)


def _inverse_sqrt(matrices: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """``S^(-1/2)`` of Hermitian positive semi-definite matrices (silent directions: 0)."""
    values, vectors = np.linalg.eigh(matrices)
    top = np.max(values, axis=-1, keepdims=True)
    inverse = np.where(values > 1e-10 * top, 1.0 / np.sqrt(np.maximum(values, 1e-300)), 0.0)
    return np.einsum('fab,fb,fcb->fac', vectors, inverse, np.conj(vectors))


#: One bag's residuals for any free set: what a joint fit of several bags sums
#: (:mod:`npts_ros.fleet.jointfit`); ``band_bins`` the bins of a band.
Objective = _Objective


def _check_targets(spectra: MeasuredSpectra, targets: Sequence[str] | None) -> tuple[str, ...]:
    targets = spectra.targets if targets is None else tuple(targets)
    if not targets:
        raise ParameterError(f'no targets chosen; measured: {", ".join(spectra.targets)}')
    for target in targets:
        if target not in TARGETS:
            raise ParameterError(f'unknown target {target!r}; known: {", ".join(TARGETS)}')
        spectra.target_index(target)
    if len(set(targets)) != len(targets):
        raise ParameterError(f'targets repeated: {", ".join(targets)}')
    return tuple(t for t in TARGETS if t in targets)


def check_fit_options(*, spectrum: str = 'auto', loss: str = 'linear',
                      unidentifiable: str = 'hold', bound_factor: float = 10.0,
                      min_coherence: float = 0.5, band_hz: Sequence[float] | None = None,
                      nperseg: int = 1000, noverlap: int | None = None) -> None:
    """
    The fit's options that need no data, checked before any bag is read or replayed (the
    band against the data's Nyquist frequency and resolution only once they are known).

    :raises ParameterError: one line naming the option and its value.
    """
    _check_options(spectrum, loss, unidentifiable, bound_factor, min_coherence)
    if band_hz is not None:
        f_lo, f_hi = (float(v) for v in band_hz)
        if not (math.isfinite(f_lo) and math.isfinite(f_hi) and 0.0 < f_lo < f_hi):
            raise ParameterError(f'band must satisfy 0 < f_lo < f_hi, got {f_lo:g} .. '
                                 f'{f_hi:g} Hz')
    if isinstance(nperseg, bool) or int(nperseg) != nperseg or nperseg < 2:
        raise ParameterError(f'nperseg must be an integer >= 2, got {nperseg!r}')
    if noverlap is not None and not 0 <= noverlap < nperseg:
        raise ParameterError(f'noverlap must be in [0, nperseg={nperseg}), got {noverlap!r}')


def _check_options(spectrum: str, loss: str, unidentifiable: str, bound_factor: float,
                   min_coherence: float, search: str = 'global') -> None:
    if spectrum not in ('choose', 'frf', 'auto', 'coherent'):
        raise ParameterError(f"spectrum must be 'choose', 'frf', 'auto' or 'coherent', got "
                             f"{spectrum!r}")
    if search not in ('global', 'single'):
        raise ParameterError(f"search must be 'global' or 'single', got {search!r}")
    if loss not in ('linear', 'soft_l1', 'huber', 'cauchy', 'arctan'):
        raise ParameterError(f'loss must be one of linear, soft_l1, huber, cauchy, arctan, '
                             f'got {loss!r}')
    if unidentifiable not in ('hold', 'keep'):
        raise ParameterError(f"unidentifiable must be 'hold' or 'keep', got {unidentifiable!r}")
    if not (math.isfinite(bound_factor) and bound_factor > 1.0):
        raise ParameterError(f'bound_factor must be a number > 1, got {bound_factor!r}')
    if not 0.0 <= min_coherence < 1.0:
        raise ParameterError(f'min_coherence must be in [0, 1), got {min_coherence!r}')


def _band_bins(f_hz: NDArray[np.float64], band: tuple[float, float]) -> NDArray[np.int64]:
    return np.flatnonzero((f_hz >= band[0] * (1 - 1e-9)) & (f_hz <= band[1] * (1 + 1e-9)))


band_bins = _band_bins


def check_free(free: Sequence[str] | str,
               start: NptsParameters = PAPER_PARAMETERS) -> tuple[str, ...]:
    """
    Check the names of the parameters to free; return them in Table III order.

    :param free: names, or one comma-separated string.
    :param start: the start values (a freed parameter must start above 0).
    :raises ParameterError: unknown, non-fittable, repeated or zero-start names.
    """
    if isinstance(free, str):
        free = [name.strip() for name in free.split(',') if name.strip()]
    free = tuple(free)
    if not free:
        raise ParameterError(f'no free parameters; choose from {", ".join(STIFFNESS_DAMPING)}')
    for name in free:
        if name in PARAMETER_INFO and name not in STIFFNESS_DAMPING:
            raise ParameterError(
                f'{name} ({PARAMETER_INFO[name][1]}) cannot be fitted: only the Table III '
                f'stiffness and damping {", ".join(STIFFNESS_DAMPING)} can (masses and lengths '
                'are measured, and scaling M, C, K together leaves the PSDs unchanged)')
        if name not in STIFFNESS_DAMPING:
            raise ParameterError(f'unknown free parameter {name!r}; choose from '
                                 f'{", ".join(STIFFNESS_DAMPING)}')
        if getattr(start, name) <= 0.0:
            raise ParameterError(f'free parameter {name} starts at {getattr(start, name)} '
                                 f'{PARAMETER_INFO[name][0]}; a fit needs a positive start value')
    if len(set(free)) != len(free):
        raise ParameterError(f'free parameters repeated: {", ".join(free)}')
    return tuple(sorted(free, key=STIFFNESS_DAMPING.index))


def _check_power(measured: NDArray[np.float64], f_hz: NDArray[np.float64],
                 targets: Sequence[str], spectrum: Spectrum) -> None:
    bad = ~(measured > 0.0) | ~np.isfinite(measured)
    if np.any(bad):
        i, t = np.argwhere(bad)[0]
        raise InputError(f'measured {spectrum} PSD of target {targets[t]} is '
                         f'{measured[i, t]:g} at {f_hz[i]:g} Hz in the band: that channel '
                         'carries no signal (a log-PSD fit needs power at every bin)')


def _display_scale(f_hz: NDArray[np.float64], targets: Sequence[str]) -> NDArray[np.float64]:
    """Columns of ones, ``(2 pi f)^2`` for pitch (rate PSD -> acceleration PSD)."""
    return np.column_stack([(2 * np.pi * f_hz) ** 2 if t == 'pitch' else np.ones_like(f_hz)
                            for t in targets])
