"""
The outcome of a fit (:class:`FitResult`): fitted values, confidence, RMSE, report, summary.

:func:`npts_ros.fit.identify.fit_parameters` builds it; :meth:`FitResult.as_json_dict` is the
JSON report (method, parameters with confidence from :mod:`npts_ros.fit.confidence`, RMSE
per target in dB before and after, coherence, modes by :func:`npts_ros.physics.model.
modal_analysis`) and :meth:`FitResult.summary` its printable form; :attr:`FitResult.
warnings` says, one line each, what a user must know before trusting the fitted file.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from npts_ros.errors import ParameterError
from npts_ros.fit.confidence import CORRELATED, ParameterEstimate, finite_or_none
from npts_ros.fit.spectra import GOOD_COHERENCE, MeasuredSpectra, Spectrum
from npts_ros.physics.model import modal_analysis
from npts_ros.physics.params import NptsParameters


@dataclasses.dataclass(frozen=True)
class FitResult:
    """
    Outcome of :func:`fit_parameters`.

    ``free`` are the parameters asked for; ``fitted_names`` those finally fitted, with
    ``estimates``; ``held`` the estimates (from the pass that flagged them) of those put back
    to their start values as not identifiable. ``rmse_db_start``/``rmse_db_fitted`` are per
    target over the bins used (``bins_used`` of ``bins_in_band``; see ``min_coherence``).
    ``band_hz`` is the band fitted, ``band_source`` ``'given'`` or ``'default'`` (chosen from
    the data, :mod:`npts_ros.fit.band`) and ``band_notes`` how it was chosen or adjusted.
    ``weakest_direction`` is the least determined combination of log-parameters (unit
    vector of the smallest singular value of the Jacobian) and ``condition`` the ratio of
    the largest to the smallest singular value. ``plot_f_hz`` with ``measured``,
    ``predicted_start`` and ``predicted_fitted`` (n_plot, n_targets) are the fitted quantity
    over twice the band, in each target's PSD unit (pitch as acceleration);
    ``fitted_bins`` marks the bins each target was fitted on. ``status`` is
    :func:`npts_ros.fit.identify.judge`'s (``noise_ratio``: the residual over its noise level,
    ``start_distance``: the Wald distance of the solution from the start); with ``'no
    significant change'`` ``fitted`` is the start while ``estimates`` keep the values the
    optimiser reached, with their standard errors. ``minima_found`` counts the distinct
    minima of the global search, ``start_fit_was_local`` whether the fit from the start
    alone ended in a worse one.
    """

    start: NptsParameters
    fitted: NptsParameters
    free: tuple[str, ...]
    fitted_names: tuple[str, ...]
    targets: tuple[str, ...]
    band_hz: tuple[float, float]
    band_source: Literal['given', 'default']
    band_notes: tuple[str, ...]
    spectrum: Spectrum
    min_coherence: float
    loss: str
    bound_factor: float
    estimates: tuple[ParameterEstimate, ...]
    held: tuple[ParameterEstimate, ...]
    correlation: NDArray[np.float64]
    weakest_direction: dict[str, float]
    condition: float
    rmse_db_start: dict[str, float]
    rmse_db_fitted: dict[str, float]
    bins_used: dict[str, int]
    bins_in_band: int
    mean_coherence: dict[str, float]
    incoherent_bins: dict[str, tuple[int, float, float]]
    residual_rms_db: float
    success: bool
    message: str
    nfev: int
    runtime_s: float
    plot_f_hz: NDArray[np.float64]
    fitted_bins: NDArray[np.bool_]
    measured: NDArray[np.float64]
    predicted_start: NDArray[np.float64]
    predicted_fitted: NDArray[np.float64]
    spectra: MeasuredSpectra = dataclasses.field(repr=False)
    status: str = 'ok'
    search: str = 'global'
    noise_db: dict[str, float] = dataclasses.field(default_factory=dict)
    noise_ratio: float = float('nan')
    noise_ratio_start: float = float('nan')
    start_distance: float = float('nan')
    minima_found: int = 1
    start_fit_was_local: bool = False

    @property
    def correlated_pairs(self) -> tuple[tuple[str, str, float], ...]:
        """Pairs of fitted parameters whose estimates correlate beyond
        :data:`~npts_ros.fit.confidence.CORRELATED`, strongest first."""
        names = self.fitted_names
        pairs = [(names[i], names[j], float(self.correlation[i, j]))
                 for i in range(len(names)) for j in range(i + 1, len(names))
                 if abs(self.correlation[i, j]) > CORRELATED]
        return tuple(sorted(pairs, key=lambda p: -abs(p[2])))

    @property
    def criterion(self) -> str:
        """What was compared, in words: ``'FRF (H1, magnitude and phase)'``, ``'auto PSD'``,
        ``'coherent PSD'``."""
        return ('FRF (H1, magnitude and phase)' if self.spectrum == 'frf'
                else f'{self.spectrum} PSD')

    @property
    def status_line(self) -> str:
        """The status with what it rests on: residual / noise, Wald distance."""
        line = (f'{self.status}: residual {self.noise_ratio:.2f} x its noise level '
                f'(start {self.noise_ratio_start:.2f} x), Wald distance from the start '
                f'{self.start_distance:.1f}')
        if self.status == 'no significant change':
            line += ('; the fitted values lie within the uncertainty of the start, so the '
                     'start values are kept')
        elif self.status == 'local minimum or model mismatch' and self.search == 'global':
            line += (f'; the global search found no better minimum among '
                     f'{self.minima_found}, so the model does not describe these data to '
                     f'their noise ({self.residual_rms_db:.3f} dB r.m.s.): the values are its '
                     'best approximation, with standard errors widened by the ratio; look '
                     'for what differs (a delay between the IMUs, another mount, filtering)')
        elif self.status == 'local minimum or model mismatch':
            line += ('; a single fit from the start (--search single) may have stopped in a '
                     'local minimum: do not use the values, run the global search')
        return line

    @property
    def not_identifiable(self) -> tuple[str, ...]:
        """Free parameters the chosen targets do not determine (held or kept)."""
        return tuple(e.name for e in self.held + self.estimates if not e.identifiable)

    def estimate(self, name: str) -> ParameterEstimate:
        """The estimate of free parameter ``name`` (the flagging pass's, if it was held)."""
        for estimate in self.estimates + self.held:
            if estimate.name == name:
                return estimate
        raise ParameterError(f'{name} was not a free parameter; free: {", ".join(self.free)}')

    @property
    def warnings(self) -> tuple[str, ...]:
        """What a user must know before trusting the fitted file (one line each)."""
        notes = []
        if self.status == 'local minimum or model mismatch':
            notes.append(self.status_line)
        elif self.noise_ratio > 3.0:
            notes.append(f'the model does not reach the noise: residual {self.noise_ratio:.1f} x '
                         f'its noise level at the start and after the fit (model mismatch: '
                         'a delay between the IMUs, another mount, sensor filtering); the '
                         'start values are kept')
        if self.start_fit_was_local:
            notes.append(f'a single fit from the start stops in a local minimum: '
                         f'{self.minima_found} distinct minima found, the best is reported')
        if not self.success:
            notes.append(f'the optimiser did not converge: {self.message}')
        if self.not_identifiable:
            what = ('held at their start values, the others refitted' if self.held else
                    'kept at fitted values the data do not determine')
            notes.append(f'not identifiable from targets {", ".join(self.targets)}: '
                         f'{", ".join(self.not_identifiable)} ({what})')
        for target, (count, f_lo, f_hi) in self.incoherent_bins.items():
            if count >= 0.1 * self.bins_in_band:
                left_out = self.bins_in_band - self.bins_used[target]
                notes.append(
                    f'{target}: coherence with the floor below {GOOD_COHERENCE:g} in {count} '
                    f'of {self.bins_in_band} bins, between {f_lo:.1f} and {f_hi:.1f} Hz '
                    f'({left_out} below {self.min_coherence:g} left out): the floor does not '
                    'explain that part of the measured PSD (sensor noise, roll, other paths; '
                    'noise on the floor IMU too), which biases the fit; a band avoiding it '
                    'is safer')
        return tuple(notes)

    def as_json_dict(self) -> dict[str, object]:
        """The report: method, parameters with confidence, RMSE, modes (JSON-ready)."""
        spectra = self.spectra
        return {
            'method': {
                'criterion': ('complex H1 frequency response (magnitude and phase), '
                              'coherence-weighted' if self.spectrum == 'frf' else
                              'log-PSD least squares (dB residuals)')
                + ', scipy.optimize.least_squares over log(p / p_start)',
                'search': ('screened multi-start (Sobol points, then least squares from the '
                           'best)' if self.search == 'global' else 'single start'),
                'prediction': 'S_yy = H S_uu H^H from the measured floor cross-spectral '
                              'matrix, Welch-consistent (window kernel applied)',
                'spectrum': self.spectrum, 'min_coherence': self.min_coherence,
                'loss': self.loss, 'band_hz': list(self.band_hz),
                'band_source': self.band_source, 'band_notes': list(self.band_notes),
                'targets': list(self.targets), 'free': list(self.free),
                'bounds': f'start / {self.bound_factor:g} .. start * {self.bound_factor:g}',
                'nperseg': spectra.nperseg, 'noverlap': spectra.noverlap,
                'detrend': spectra.detrend, 'fine_nperseg': spectra.fine_nperseg,
                'bins_in_band': self.bins_in_band, 'bins_used': self.bins_used,
            },
            'sample_rate_hz': spectra.fs, 'samples': spectra.samples,
            'duration_s': spectra.duration_s,
            'status': self.status, 'status_line': self.status_line,
            'noise_ratio': finite_or_none(self.noise_ratio),
            'noise_ratio_start': finite_or_none(self.noise_ratio_start),
            'wald_distance_from_start': finite_or_none(self.start_distance),
            'noise_db': self.noise_db, 'minima_found': self.minima_found,
            'start_fit_was_local': self.start_fit_was_local,
            'correlated_pairs': [{'names': [a, b], 'correlation': rho}
                                 for a, b, rho in self.correlated_pairs],
            'success': self.success, 'message': self.message, 'nfev': self.nfev,
            'runtime_s': self.runtime_s, 'warnings': list(self.warnings),
            'parameters_start': self.start.as_dict(),
            'parameters_fitted': self.fitted.as_dict(),
            'free_parameters': [e.as_json_dict() for e in self.estimates],
            'held_at_start': [e.as_json_dict() for e in self.held],
            'not_identifiable': list(self.not_identifiable),
            'correlation': {'names': list(self.fitted_names),
                            'matrix': [[finite_or_none(v) for v in row]
                                       for row in np.round(self.correlation, 6)]},
            'weakest_direction': self.weakest_direction,
            'condition_number': finite_or_none(self.condition),
            'residual_rms_db': self.residual_rms_db,
            'rmse_db': {t: {'start': self.rmse_db_start[t], 'fitted': self.rmse_db_fitted[t]}
                        for t in self.targets},
            'mean_coherence_in_band': self.mean_coherence,
            'modes_start': modal_analysis(self.start).as_json_dict(),
            'modes_fitted': modal_analysis(self.fitted).as_json_dict(),
        }

    def summary(self) -> str:
        """A printable summary: RMSE, parameters with confidence, flags, modes."""
        lines = [f'fit of {", ".join(self.free)} to {", ".join(self.targets)} '
                 f'({self.criterion}, {self.band_hz[0]:g}-{self.band_hz[1]:g} Hz '
                 f'{"from the data" if self.band_source == "default" else "as given"}, '
                 f'{self.bins_in_band} bins per target): '
                 f'{"converged" if self.success else "NOT converged"} after {self.nfev} '
                 f'evaluations in {self.runtime_s:.2f} s',
                 f'status: {self.status_line}',
                 '', f'{"target":<8} {"RMSE start dB":>13} {"RMSE fitted dB":>14} '
                 f'{"noise dB":>8} {"coherence":>9} {"bins":>5}']
        for t in self.targets:
            lines.append(f'{t:<8} {self.rmse_db_start[t]:>13.2f} {self.rmse_db_fitted[t]:>14.2f}'
                         f' {self.noise_db.get(t, float("nan")):>8.2f}'
                         f' {self.mean_coherence[t]:>9.3f} {self.bins_used[t]:>5}')
        lines += ['', f'{"param":<6} {"start":>11} {"fitted":>11} {"ratio":>6} {"+-1 s.e.":>9} '
                  f'{"dB/10%":>7}  note']
        for e in self.estimates:
            se = f'{100 * e.rel_std_error:.2g} %' if e.rel_std_error <= 10 else '> 1000 %'
            verdict = self.status if self.status != 'no significant change' else 'kept at start'
            note = ('; '.join(e.problems) if e.problems else
                    verdict + (f' (corr. {e.correlation:+.2f} with {e.correlated_with})'
                               if e.correlated_with and abs(e.correlation) > CORRELATED
                               else ''))
            lines.append(f'{e.name:<6} {e.start:>11.5g} {e.value:>11.5g} {e.ratio:>6.3f} '
                         f'{se:>9} {e.sensitivity_db:>7.3f}  {note}')
        for e in self.held:
            lines.append(f'{e.name:<6} {e.start:>11.5g} {"(held)":>11} {"":>6} {"":>9} '
                         f'{e.sensitivity_db:>7.3f}  held at start: {"; ".join(e.problems)}')
        if self.correlated_pairs:
            lines.append('correlated estimates: ' + ', '.join(
                f'{a}-{b} ({rho:+.2f})' for a, b, rho in self.correlated_pairs))
        before, after = modal_analysis(self.start), modal_analysis(self.fitted)
        lines += ['', 'natural frequencies (Hz): start '
                  + ', '.join(f'{v:.2f}' for v in before.natural_frequencies_hz)
                  + ' -> fitted ' + ', '.join(f'{v:.2f}' for v in after.natural_frequencies_hz),
                  'damping ratios: start '
                  + ', '.join(f'{v:.3f}' for v in before.damping_ratios)
                  + ' -> fitted ' + ', '.join(f'{v:.3f}' for v in after.damping_ratios)]
        if self.band_notes:
            lines += [''] + [f'note: {n}' for n in self.band_notes]
        if self.warnings:
            lines += [''] + [f'warning: {w}' for w in self.warnings]
        return '\n'.join(lines)
