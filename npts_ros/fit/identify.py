"""
Parameter identification: fit stiffness and damping to measured acceleration PSDs.

The paper tuned ``K1, K2, k, C1, C2, c`` (Table III) by hand "to drive the peak values of the
vertical PSDs toward the objective values and reduce the root-mean-square error between the
curves" (Sec. V) and names automatic optimisation as future work. :func:`fit_parameters`
does it by log-PSD least squares (:func:`scipy.optimize.least_squares`) over a band
(:mod:`npts_ros.fit.band`), comparing the measured spectra (:mod:`npts_ros.fit.spectra`)
with the model's Welch-consistent prediction from the measured floor input matrix
(:mod:`npts_ros.fit.predictor`): no re-simulation.

Two measured quantities can be fitted (``spectrum``):

- ``'auto'`` (default, the paper's criterion): the measured auto-PSD of each target.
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

Confidence (:mod:`npts_ros.fit.confidence`): standard errors from the Jacobian of the dB
residuals, sensitivities, correlations; parameters the targets do not determine are by
default held at their start values and the others refitted, so a fitted file never carries
a value the data did not determine.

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
import scipy.optimize
from numpy.typing import NDArray

from npts_ros.errors import InputError, ParameterError
from npts_ros.fit.band import choose_band
from npts_ros.fit.confidence import (ParameterEstimate, Residuals, central_jacobian, confidence,
                                     enbw_bins)
from npts_ros.fit.predictor import SpectrumPredictor
from npts_ros.fit.result import FitResult
from npts_ros.fit.spectra import GOOD_COHERENCE, TARGETS, MeasuredSpectra, Spectrum
from npts_ros.physics.model import SurgeMoment
from npts_ros.physics.params import (PAPER_PARAMETERS, PARAMETER_INFO, STIFFNESS_DAMPING,
                                     NptsParameters)

#: :func:`scipy.optimize.least_squares` losses.
Loss = Literal['linear', 'soft_l1', 'huber', 'cauchy', 'arctan']


def fit_parameters(spectra: MeasuredSpectra, *, start: NptsParameters = PAPER_PARAMETERS,
                   free: Sequence[str] = STIFFNESS_DAMPING,
                   targets: Sequence[str] | None = None,
                   band_hz: Sequence[float] | None = None, spectrum: Spectrum = 'auto',
                   min_coherence: float = 0.5, bound_factor: float = 10.0,
                   loss: Loss = 'linear',
                   unidentifiable: Literal['hold', 'keep'] = 'hold',
                   surge_moment: SurgeMoment = 'paper') -> FitResult:
    """
    Fit the free stiffness and damping parameters to measured PSDs (log-PSD least squares).

    Minimises ``sum_targets sum_bins (10 log10(P_model / P_measured))^2`` over the bins of
    ``band_hz`` (closed band) with :func:`scipy.optimize.least_squares` (``'trf'``, bounds),
    varying ``log(p / p_start)`` within ``[1/bound_factor, bound_factor]`` of the start.

    :param spectra: from :func:`measured_spectra`.
    :param start: starting (and fixed, for the others) parameters; default the paper's.
    :param free: parameters to fit, from :data:`npts_ros.physics.params.STIFFNESS_DAMPING`.
    :param targets: targets to fit (default: all in ``spectra``).
    :param band_hz: ``(f_lo, f_hi)``, Hz (see :func:`npts_ros.fit.band.check_band`), or None
        (default) for the band the data support (:func:`npts_ros.fit.band.choose_band`).
    :param spectrum: ``'auto'`` or ``'coherent'`` (see the module docstring).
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
    :param surge_moment: the model's surge moment (``model.surge_moment``), as the estimator
        that will use the fitted parameters has it.
    :raises ParameterError: unknown or non-fittable free parameter, zero start value,
        bad band, coherence threshold, bound factor, spectrum or loss.
    :raises InputError: a requested target was not measured, has no power in the band, or
        keeps fewer than 3 bins above ``min_coherence``.
    """
    t_start = time.perf_counter()
    free = check_free(free, start)
    targets = _check_targets(spectra, targets)
    _check_options(spectrum, loss, unidentifiable, bound_factor, min_coherence)
    chosen = choose_band(spectra, targets, band_hz=band_hz, start=start)
    band = chosen.hz
    bins = _band_bins(spectra.f_hz, band)
    if len(bins) * len(targets) <= len(free) or len(bins) < 3:
        raise ParameterError(f'band {band[0]:g}-{band[1]:g} Hz holds {len(bins)} PSD bins of '
                             f'{spectra.resolution_hz:g} Hz; need at least 3 and more '
                             f'residuals than the {len(free)} free parameters')
    objective = _Objective(spectra, bins, targets, start, spectrum, min_coherence,
                           surge_moment)
    limit = math.log(bound_factor)

    held: list[ParameterEstimate] = []
    nfev = 0
    fitting = free
    while True:
        residuals = objective.residuals_for(fitting)
        solution = scipy.optimize.least_squares(
            residuals, np.zeros(len(fitting)), bounds=(-limit, limit), method='trf',
            loss=loss, x_scale=1.0, xtol=1e-10, ftol=1e-10, gtol=1e-10,
            max_nfev=200 * (len(fitting) + 1))
        nfev += int(solution.nfev)
        theta = solution.x
        fitted = objective.params(fitting, theta)
        estimates, correlation, weakest, condition = confidence(
            fitting, objective.base(fitting), fitted,
            central_jacobian(residuals, theta, limit), solution.fun, theta, limit,
            enbw_bins(spectra.window))
        message, success = str(solution.message), bool(solution.success)
        bad = [e for e in estimates if not e.identifiable]
        if unidentifiable == 'keep' or not bad:
            break
        held += bad
        fitting = tuple(name for name in fitting if name not in {e.name for e in bad})
        if not fitting:
            fitted, estimates = start, ()
            correlation, weakest, condition = np.zeros((0, 0)), {}, math.nan
            message, success = 'no free parameter is identifiable: all held at start', False
            break

    f = spectra.f_hz
    plot_bins = np.flatnonzero((f > 0) & (f <= 2.0 * band[1])
                               & (2 * np.arange(len(f)) < spectra.nperseg))
    plot = SpectrumPredictor(spectra, plot_bins, targets=targets, surge_moment=surge_moment)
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
        fitted_bins=used, measured=plot.measured(spectrum) * display,
        predicted_start=plot.psd(start, spectrum) * display,
        predicted_fitted=plot.psd(fitted, spectrum) * display, spectra=spectra)


class _Objective:
    """dB residuals of the fitted quantity at the band bins, for any set of free names."""

    def __init__(self, spectra: MeasuredSpectra, bins: NDArray[np.int64],
                 targets: tuple[str, ...], start: NptsParameters, spectrum: Spectrum,
                 min_coherence: float, surge_moment: SurgeMoment = 'paper') -> None:
        self._predictor = SpectrumPredictor(spectra, bins, targets=targets,
                                            surge_moment=surge_moment)
        self._start = start
        self._spectrum = spectrum
        self._targets = targets
        measured = self._predictor.measured(spectrum)
        _check_power(measured, self._predictor.f_hz, targets, spectrum)
        self._log_measured = 10.0 * np.log10(measured)
        columns = [spectra.target_index(t) for t in targets]
        self._coherence = spectra.coherence()[bins][:, columns]
        self.mask = self._coherence >= min_coherence
        for i, target in enumerate(targets):
            if np.count_nonzero(self.mask[:, i]) < 3:
                raise InputError(
                    f'target {target} keeps {np.count_nonzero(self.mask[:, i])} of '
                    f'{len(bins)} bins with coherence >= {min_coherence:g} (max '
                    f'{self._coherence[:, i].max():.3f}); lower min_coherence or drop it')

    def base(self, names: tuple[str, ...]) -> NDArray[np.float64]:
        return np.array([getattr(self._start, name) for name in names])

    def params(self, names: tuple[str, ...], theta: NDArray[np.float64]) -> NptsParameters:
        values = self.base(names) * np.exp(theta)
        return self._start.replace(**dict(zip(names, values.tolist())))

    def matrix_db(self, params: NptsParameters) -> NDArray[np.float64]:
        predicted = np.maximum(self._predictor.psd(params, self._spectrum), 1e-300)
        return 10.0 * np.log10(predicted) - self._log_measured

    def residuals_for(self, names: tuple[str, ...]) -> Residuals:
        def residuals(theta: NDArray[np.float64]) -> NDArray[np.float64]:
            return self.matrix_db(self.params(names, theta))[self.mask]
        return residuals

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
                   min_coherence: float) -> None:
    if spectrum not in ('auto', 'coherent'):
        raise ParameterError(f"spectrum must be 'auto' or 'coherent', got {spectrum!r}")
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
