"""
Parameter identification: fit stiffness and damping to measured acceleration PSDs.

The paper tuned ``K1, K2, k, C1, C2, c`` (Table III) by hand "to drive the peak values of the
vertical PSDs toward the objective values and reduce the root-mean-square error between the
curves" (Sec. V) and names automatic optimisation as future work. This module does it by
log-PSD least squares (:func:`scipy.optimize.least_squares`) over a band.

Prediction, not simulation. For a linear model ``Y(f) = H(f) U(f)`` driven by the floor
(inputs :data:`npts_ros.physics.model.INPUT_NAMES`), the output spectral matrix is
``S_yy = H S_uu H^H`` with ``S_uu`` the 3 x 3 cross-spectral matrix of the measured floor
inputs. ``S_uu`` is estimated once (:func:`measured_spectra`); each evaluation of the
objective then costs one frequency response of the model (:func:`npts_ros.physics.model.state_space`)
and some matrix products: no re-simulation, so a 278 s bag fits in well under a second.

Welch-consistent prediction. A Welch estimate is not the spectrum at a bin but the spectrum
smoothed by the window's kernel (about +-2 bins for Hann). The model's resonances are only a
few bins wide at the paper's 1000-point segments (a 1 kHz IMU gives 1 Hz bins and a 2.5 Hz
wide heave mode), so ``H(f_k) S_uu(f_k) H(f_k)^H`` from the smoothed ``S_uu`` is not the
expectation of the measured output PSD, and a fit absorbs the difference into the damping
and the mattress stiffness (on synthetic records: ``k`` +7 % at 1 kHz, +1.6 % at 500 Hz).
:class:`SpectrumPredictor` keeps that product, whose random error largely cancels against
the measured spectra (same segments), and corrects its leakage bias with the estimator
applied to the model: with ``a_k[n]`` the detrended, windowed DFT weights of bin ``k``
(scipy's ``detrend`` then ``window``), the expected Welch estimate of any spectrum ``S`` is
``sum_m |A_k(nu_m)|^2 S(nu_m)`` over a grid ``fine_factor`` times finer (``A_k`` the DTFT of
``a_k``), evaluated for the model spectrum ``H S_f H^H`` with ``S_f`` an input matrix
estimated with ``fine_factor`` times longer segments. This also reproduces the leakage a
``'constant'`` detrend puts into the first bin above DC. The expected spectra then match
``scipy.signal.welch`` of simulated outputs to 0.03 dB r.m.s. (0.05-0.4 dB without the
correction); the recovery bias vanishes and the r.m.s. recovery error halves.

Targets (measured counterparts, ARCHITECTURE.md): ``npts`` (vertical acceleration at the
NPTS centre of mass, ``npts/imu``, gravity removed), ``pitch`` (NPTS pitch acceleration,
from the ``npts/imu`` gyro: ``S_pitch_acc = (2 pi f)^2 S_pitch_rate``, no differentiation
in time; the model side uses its pitch-rate state, so both sides are rate spectra and the dB
residual is the same), ``neonate`` (vertical acceleration of the neonate, ``neonate/imu``).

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

Confidence (:class:`ParameterEstimate`): from the Jacobian ``J`` of the dB residuals with
respect to the log-parameters at the solution, ``cov = s^2 (J^T J)^-1 * ENBW`` where ``s^2`` is
the residual variance and ``ENBW`` (1.5 for Hann) the window's equivalent noise bandwidth in
bins, which accounts for the correlation of neighbouring Welch bins. The square roots of its
diagonal are approximate relative standard errors; they assume the misfit is random, which a
model error is not, so read them as orders of magnitude. A parameter is flagged as not
identifiable from the chosen targets when the targets barely see it (+10 % changes the dB
residuals by less than 0.05 dB r.m.s.), when its standard error exceeds 20 %, when it is
almost perfectly correlated with another free parameter (|rho| > 0.98: only their
combination is determined), or when it ends on a bound. By default such parameters are held
at their start values and the others refitted, so a fitted file never carries a value the
data did not determine.

Coherence. Bins where a target's multiple coherence with the three floor inputs is below
``min_coherence`` (default 0.5) are left out for that target, and the report warns where it
is below 0.9: there the measured PSD holds power the floor does not explain (sensor noise on
either IMU, roll, other paths), which no PSD criterion can fit without bias. On a synthetic
ISO 8608 road the floor's content falls below the IMUs' noise above about 20 Hz; a band
ending there recovers the parameters to 1.5 %, the default 0.5-30 Hz band to 12 %.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from typing import Literal

import numpy as np
import scipy.optimize
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError, ParameterError
from npts_ros.msgs.topics import NEONATE_IMU_TOPIC, NPTS_IMU_TOPIC
from npts_ros.physics.model import STATE_NAMES, LinearSystem, modal_analysis, state_space
from npts_ros.physics.params import PAPER_PARAMETERS, PARAMETER_INFO, STIFFNESS_DAMPING, NptsParameters
from npts_ros.vibration.psd import Detrend, Window, welch_psd

Spectrum = Literal['auto', 'coherent']
Loss = Literal['linear', 'soft_l1', 'huber', 'cauchy', 'arctan']

#: Target names, in the model's output order.
TARGETS = ('npts', 'pitch', 'neonate')


@dataclasses.dataclass(frozen=True)
class TargetInfo:
    """
    One measured target: what it is, its topic and units.

    ``measured`` is the time series :func:`measured_spectra` takes for it, in
    ``measured_unit``; ``quantity``/``psd_unit`` describe the PSD that is reported and
    plotted (for ``pitch`` the acceleration PSD, ``(2 pi f)^2`` times the rate PSD).
    """

    quantity: str
    measured: str
    measured_unit: str
    psd_unit: str
    topic: str


TARGET_INFO: Mapping[str, TargetInfo] = {
    'npts': TargetInfo('NPTS vertical acceleration', 'npts_z_acc', 'm/s^2',
                       '(m/s^2)^2/Hz', NPTS_IMU_TOPIC),
    'pitch': TargetInfo('NPTS pitch acceleration', 'npts_pitch_rate', 'rad/s',
                        '(rad/s^2)^2/Hz', NPTS_IMU_TOPIC),
    'neonate': TargetInfo('neonate vertical acceleration', 'neonate_z_acc', 'm/s^2',
                          '(m/s^2)^2/Hz', NEONATE_IMU_TOPIC),
}

# A parameter is not identifiable when +10 % changes the residuals by less than this r.m.s.
# (dB), its relative standard error exceeds _MAX_REL_STD_ERROR, or it correlates with
# another free parameter beyond _MAX_CORRELATION.
_MIN_SENSITIVITY_DB = 0.05
_MAX_REL_STD_ERROR = 0.2
_MAX_CORRELATION = 0.98
# Coherence below which the report warns that a target's PSD holds unexplained power.
_GOOD_COHERENCE = 0.9
_PITCH_RATE_STATE = STATE_NAMES.index('npts_pitch_rate')


# --- measured spectra -----------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class MeasuredSpectra:
    """
    Welch spectra of the floor inputs and the measured targets, as :func:`measured_spectra`
    computes them.

    Conventions: one-sided densities with :func:`scipy.signal.welch`'s scaling; matrices are
    ``E[X X^H]``: ``s_uu[i, a, b] = csd(u_b, u_a)[i]`` (3 x 3 Hermitian, inputs
    :data:`npts_ros.physics.model.INPUT_NAMES`), ``s_yu[i, t, j] = csd(u_j, y_t)[i]``,
    ``s_yy[i, t] = welch(y_t)[i]`` with ``y_t`` the measured series of ``targets[t]``
    (:attr:`TargetInfo.measured`: the pitch target as pitch *rate*). ``fine_*`` hold the input
    matrix at ``fine_nperseg`` samples per segment for the Welch-consistent prediction.
    """

    fs: float
    nperseg: int
    noverlap: int
    window: NDArray[np.float64]
    detrend: Detrend
    targets: tuple[str, ...]
    samples: int
    f_hz: NDArray[np.float64]
    s_uu: NDArray[np.complex128]
    s_yu: NDArray[np.complex128]
    s_yy: NDArray[np.float64]
    fine_nperseg: int
    fine_f_hz: NDArray[np.float64]
    fine_s_uu: NDArray[np.complex128]

    @property
    def duration_s(self) -> float:
        """Length of the record, s."""
        return self.samples / self.fs

    @property
    def resolution_hz(self) -> float:
        """Bin spacing of the target spectra, ``fs / nperseg`` (Hz)."""
        return self.fs / self.nperseg

    def target_index(self, target: str) -> int:
        """Column of ``target`` in ``s_yy`` and ``s_yu``."""
        if target not in self.targets:
            raise InputError(f'target {target!r} was not measured; measured: '
                             f'{", ".join(self.targets) or "none"}')
        return self.targets.index(target)

    def coherent_psd(self) -> NDArray[np.float64]:
        """Floor-explained part of each target PSD, ``S_yu S_uu^-1 S_uy`` (n_f, n_targets)."""
        return _coherent(self.s_yu, self.s_uu)

    def coherence(self) -> NDArray[np.float64]:
        """Multiple coherence of each target with the three floor inputs (n_f, n_targets)."""
        with np.errstate(divide='ignore', invalid='ignore'):
            return np.clip(self.coherent_psd() / self.s_yy, 0.0, 1.0)


def measured_spectra(floor_inputs: ArrayLike, measured: Mapping[str, ArrayLike], fs: float, *,
                     nperseg: int = 1000, noverlap: int | None = None,
                     window: Window = 'hann', detrend: Detrend = 'constant',
                     fine_factor: int = 4) -> MeasuredSpectra:
    """
    Estimate the spectra the fit needs, once, from simultaneous samples.

    :param floor_inputs: (n, 3) model inputs ``[floor_z_acc (m/s^2), floor_pitch_rate
        (rad/s), floor_x_acc (m/s^2)]``, REP 103, gravity removed (:func:`npts_ros.imu.
        floor_inputs`).
    :param measured: target name -> (n,) series on the same sample times: ``'npts'`` NPTS
        vertical acceleration (m/s^2), ``'pitch'`` NPTS pitch *rate* (rad/s, gyro y in the
        vehicle frame), ``'neonate'`` neonate vertical acceleration (m/s^2); gravity removed.
    :param fs: sample rate, Hz.
    :param nperseg: samples per Welch segment (paper: 1000).
    :param noverlap: overlap; ``None`` for ``nperseg // 2`` (paper: 50 %).
    :param window: scipy window (name, tuple or ``nperseg`` samples; paper: Hann).
    :param detrend: per-segment detrend, ``'constant'``, ``'linear'`` or ``False``.
    :param fine_factor: the input matrix for the prediction is also estimated with segments
        this many times longer (reduced, down to 1, if the record has fewer than about 8
        such segments; 1 predicts from the target-resolution matrix directly).
    :raises InputError: wrong shapes, unequal lengths, unknown target, non-finite samples,
        or a record shorter than ``nperseg``.
    :raises ParameterError: bad Welch options.
    """
    u = np.asarray(floor_inputs, dtype=float)
    if u.ndim != 2 or u.shape[1] != 3:
        raise InputError(f'floor_inputs must have shape (n, 3), got {u.shape}')
    if not measured:
        raise InputError(f'no measured targets given; expected some of {", ".join(TARGETS)}')
    unknown = sorted(set(measured) - set(TARGETS))
    if unknown:
        raise InputError(f'unknown target(s) {", ".join(unknown)}; known: {", ".join(TARGETS)}')
    targets = tuple(t for t in TARGETS if t in measured)
    columns = []
    for target in targets:
        series = np.asarray(measured[target], dtype=float)
        if series.shape != (len(u),):
            raise InputError(f'measured {target} ({TARGET_INFO[target].measured}) has shape '
                             f'{series.shape}, expected ({len(u)},) like floor_inputs')
        columns.append(series)
    y = np.stack(columns)
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise InputError('floor inputs or measured targets contain NaN or infinite samples')
    if isinstance(fine_factor, bool) or int(fine_factor) != fine_factor or fine_factor < 1:
        raise ParameterError(f'fine_factor must be an integer >= 1, got {fine_factor!r}')

    f_hz, s_yy = welch_psd(y, fs, nperseg=nperseg, noverlap=noverlap, window=window,
                           detrend=detrend, axis=-1)
    noverlap = nperseg // 2 if noverlap is None else int(noverlap)
    win = (scipy.signal.get_window(window, nperseg) if isinstance(window, (str, tuple))
           else np.asarray(window, dtype=float))
    options = dict(fs=float(fs), window=win, nperseg=nperseg, noverlap=noverlap,
                   detrend=detrend)
    s_uu = _spectral_matrix(u.T, u.T, **options)
    s_yu = _spectral_matrix(u.T, y, **options)

    factor = int(fine_factor)
    while factor > 1 and len(u) < (8 + 1) * factor * nperseg // 2:
        factor -= 1
    fine_nperseg = factor * nperseg
    if factor == 1:
        fine_f, fine_s_uu = f_hz, s_uu
    else:
        fine_window = window if isinstance(window, (str, tuple)) else 'hann'
        fine_f, fine_s_uu = _spectral_matrix(
            u.T, u.T, fs=float(fs), window=fine_window, nperseg=fine_nperseg,
            noverlap=round(noverlap * factor), detrend=detrend, with_f=True)
    return MeasuredSpectra(
        fs=float(fs), nperseg=int(nperseg), noverlap=noverlap, window=win, detrend=detrend,
        targets=targets, samples=len(u), f_hz=f_hz, s_uu=s_uu, s_yu=s_yu,
        s_yy=np.ascontiguousarray(s_yy.T), fine_nperseg=fine_nperseg, fine_f_hz=fine_f,
        fine_s_uu=fine_s_uu)


def _spectral_matrix(x: NDArray[np.float64], y: NDArray[np.float64], *, with_f: bool = False,
                     **options: object):
    """``out[i, b, a] = csd(x_a, y_b)[i]`` for channel-major ``x``, ``y`` (E[Y X^H])."""
    f_hz, pxy = scipy.signal.csd(x[:, None, :], y[None, :, :], axis=-1, scaling='density',
                                 return_onesided=True, average='mean', **options)
    matrix = np.ascontiguousarray(np.transpose(pxy, (2, 1, 0)))
    return (np.asarray(f_hz, dtype=float), matrix) if with_f else matrix


def _coherent(s_yu: NDArray[np.complex128], s_uu: NDArray[np.complex128]) -> NDArray[np.float64]:
    """``diag(S_yu S_uu^+ S_yu^H)`` per frequency; pseudo-inverse for silent inputs."""
    inverse = np.linalg.pinv(s_uu, rcond=1e-10, hermitian=True)
    return np.einsum('fta,fab,ftb->ft', s_yu, inverse, np.conj(s_yu)).real


# --- prediction -----------------------------------------------------------------------------

class SpectrumPredictor:
    """
    Expected Welch spectra of the model's targets for given parameters, at chosen bins.

    The prediction is ``H Ŝ_uu H^H`` (auto) or ``H Ŝ_uu`` (cross) with the measured input
    matrix ``Ŝ_uu`` at the bins themselves: it comes from the same segments as the measured
    target spectra, so their random fluctuations largely cancel in the comparison. Its
    leakage bias is then corrected with the model on the fine grid: the auto-PSD is
    multiplied by ``K[H S_f H^H] / (H K[S_f] H^H)`` and ``K[H S_f] - H K[S_f]`` is added to
    the cross-spectra, where ``S_f`` is the fine-grid input matrix and ``K`` the Welch
    kernel of each bin (see the module docstring); numerator and denominator use the same
    ``S_f``, so the correction carries little of its noise. Kernels are built once; a call
    costs one frequency response on the fine grid.

    :param spectra: the measured spectra (their floor input matrix drives the model).
    :param bins: indices into ``spectra.f_hz`` (0 < bin < nperseg / 2).
    :param targets: targets to predict (default: all measured ones).
    """

    def __init__(self, spectra: MeasuredSpectra, bins: ArrayLike, *,
                 targets: Sequence[str] | None = None) -> None:
        """Build the bin kernels and the kernel-smoothed input matrix."""
        self._bins = np.asarray(bins, dtype=int)
        if self._bins.ndim != 1 or np.any(self._bins < 1) or np.any(
                self._bins >= spectra.nperseg / 2):
            raise InputError(f'bins must lie in 1 .. {(spectra.nperseg - 1) // 2} '
                             f'(between DC and Nyquist)')
        self._targets = tuple(spectra.targets if targets is None else targets)
        self._spectra = spectra
        self._s_uu = spectra.s_uu[self._bins]
        self._corrected = spectra.fine_nperseg > spectra.nperseg
        if self._corrected:
            self._f = spectra.fine_f_hz
            self._at_bins = self._bins * (spectra.fine_nperseg // spectra.nperseg)
            plus, minus = _welch_kernels(spectra, self._bins)
            # Real and imaginary parts separately: real matrix products, no complex copies.
            self._even, self._odd = plus + minus, plus - minus
            self._smoothed_s_uu = self._smooth(spectra.fine_s_uu)
        else:
            self._f = spectra.f_hz[self._bins]
            self._at_bins = np.arange(len(self._bins))
        self._rows = np.array([_output_row(t) for t in self._targets])

    @property
    def f_hz(self) -> NDArray[np.float64]:
        """Frequencies of the predicted bins, Hz."""
        return self._spectra.f_hz[self._bins]

    @property
    def targets(self) -> tuple[str, ...]:
        """Targets predicted, in column order."""
        return self._targets

    def _smooth(self, fine: NDArray[np.complex128]) -> NDArray[np.complex128]:
        """Expected Welch estimate at the bins of a one-sided fine-grid spectrum array."""
        flat = fine.reshape(len(fine), -1)
        out = _apply(self._even, flat.real) + 1j * _apply(self._odd, flat.imag)
        return out.reshape((len(self._bins),) + fine.shape[1:])

    def _response(self, params: NptsParameters) -> NDArray[np.complex128]:
        system = state_space(params)
        c_matrix = np.vstack([system.C, np.eye(system.A.shape[0])[_PITCH_RATE_STATE]])
        d_matrix = np.vstack([system.D, np.zeros((1, system.B.shape[1]))])
        targets = LinearSystem(system.A, system.B, c_matrix[self._rows], d_matrix[self._rows])
        return targets.frequency_response(self._f)

    def auto_psd(self, params: NptsParameters) -> NDArray[np.float64]:
        """Expected Welch auto-PSDs (n_bins, n_targets); pitch as pitch *rate*, (rad/s)^2/Hz."""
        h = self._response(params)
        h_bins = h[self._at_bins]
        naive = np.einsum('fta,fab,ftb->ft', h_bins, self._s_uu, np.conj(h_bins)).real
        if not self._corrected:
            return naive
        fine = np.einsum('fta,fab,ftb->ft', h, self._spectra.fine_s_uu, np.conj(h)).real
        smoothed = _apply(self._even, fine)
        expected = np.einsum('fta,fab,ftb->ft', h_bins, self._smoothed_s_uu,
                             np.conj(h_bins)).real
        return naive * smoothed / np.maximum(expected, 1e-300)

    def cross_spectra(self, params: NptsParameters) -> NDArray[np.complex128]:
        """Expected Welch cross-spectra ``E[Y U^H]`` (n_bins, n_targets, 3)."""
        h = self._response(params)
        h_bins = h[self._at_bins]
        naive = np.einsum('fta,fab->ftb', h_bins, self._s_uu)
        if not self._corrected:
            return naive
        smoothed = self._smooth(np.einsum('fta,fab->ftb', h, self._spectra.fine_s_uu))
        return naive + smoothed - np.einsum('fta,fab->ftb', h_bins, self._smoothed_s_uu)

    def psd(self, params: NptsParameters, spectrum: Spectrum) -> NDArray[np.float64]:
        """The fitted quantity: ``'auto'`` PSD or ``'coherent'`` (floor-explained) PSD."""
        if spectrum == 'auto':
            return self.auto_psd(params)
        return _coherent(self.cross_spectra(params), self._s_uu)

    def measured(self, spectrum: Spectrum) -> NDArray[np.float64]:
        """The measured counterpart of :meth:`psd` at the same bins and targets."""
        columns = [self._spectra.target_index(t) for t in self._targets]
        if spectrum == 'auto':
            return self._spectra.s_yy[self._bins][:, columns]
        return _coherent(self._spectra.s_yu[self._bins][:, columns], self._s_uu)


def _apply(kernel: NDArray[np.float64], columns: NDArray[np.float64]) -> NDArray[np.float64]:
    """``kernel @ columns`` one column at a time: matrix-vector products avoid the
    thread start-up of a multithreaded BLAS matrix product, which for these few columns
    costs more than the arithmetic (5-50 times, more on a busy machine)."""
    return np.column_stack([kernel @ np.ascontiguousarray(columns[:, i])
                            for i in range(columns.shape[1])])


def _output_row(target: str) -> int:
    """Row of the augmented output matrix (model outputs, then the pitch-rate state)."""
    return {'npts': 0, 'neonate': 2, 'pitch': 3}[target]


def _welch_kernels(spectra: MeasuredSpectra,
                   bins: NDArray[np.int64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """
    Kernels mapping one-sided fine-grid spectra to expected Welch estimates at ``bins``.

    ``E[P(f_k)] = plus[k] @ S1 + minus[k] @ conj(S1)`` for any one-sided fine-grid spectrum
    ``S1`` (the second term carries the negative frequencies, ``S(-nu) = conj(S(nu))``).
    """
    length, n_fine = spectra.nperseg, spectra.fine_nperseg
    n = np.arange(length)
    weights = spectra.window[None, :] * np.exp(-2j * np.pi * bins[:, None] * n[None, :] / length)
    if spectra.detrend == 'constant':
        weights = weights - weights.mean(axis=1, keepdims=True)
    elif spectra.detrend == 'linear':
        basis, _ = np.linalg.qr(np.column_stack([np.ones(length), n]))
        weights = weights - (weights @ basis) @ basis.T
    # |A_k(nu_m)|^2, A_k(nu) = sum_n a_k[n] exp(+2 pi i nu n / fs), on the N-point grid.
    power = np.abs(np.fft.ifft(weights, n=n_fine, axis=1) * n_fine) ** 2
    onesided = np.where((bins == 0) | (2 * bins == length), 1.0, 2.0)[:, None]
    kernel = onesided * power / (n_fine * np.sum(spectra.window ** 2))
    half = n_fine // 2
    # One-sided fine spectra are doubled except at DC and (even N) Nyquist: undo it.
    scale = np.full(half + 1, 0.5)
    scale[0] = 1.0
    if n_fine % 2 == 0:
        scale[-1] = 1.0
    plus = kernel[:, :half + 1] * scale
    minus = np.zeros_like(plus)
    negative = np.arange(1, (n_fine + 1) // 2)          # fine bins with a distinct -nu
    minus[:, negative] = kernel[:, n_fine - negative] * scale[negative]
    return plus, minus


# --- the fit --------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class ParameterEstimate:
    """
    One free parameter after the fit.

    ``rel_std_error``: approximate relative standard error (1 sigma; ``inf`` if the Jacobian
    is singular in its direction). ``sensitivity_db``: r.m.s. change of the dB residuals over
    the band for a +10 % change of this parameter alone. ``correlated_with``/``correlation``:
    the free parameter its estimate correlates with most, and that correlation.
    ``identifiable`` is False with the reasons in ``problems``.
    """

    name: str
    unit: str
    start: float
    value: float
    rel_std_error: float
    sensitivity_db: float
    correlated_with: str | None
    correlation: float
    at_bound: bool
    problems: tuple[str, ...]

    @property
    def ratio(self) -> float:
        """Fitted over start value."""
        return self.value / self.start

    @property
    def identifiable(self) -> bool:
        """Whether the chosen targets determine this parameter (no problem found)."""
        return not self.problems

    def as_json_dict(self) -> dict[str, object]:
        """JSON-ready fields (``inf`` becomes None)."""
        return {
            'name': self.name, 'unit': self.unit, 'start': self.start, 'value': self.value,
            'ratio': self.ratio, 'rel_std_error': _finite_or_none(self.rel_std_error),
            'sensitivity_db_per_10pct': self.sensitivity_db,
            'correlated_with': self.correlated_with,
            'correlation': _finite_or_none(self.correlation), 'at_bound': self.at_bound,
            'identifiable': self.identifiable, 'problems': list(self.problems),
        }


@dataclasses.dataclass(frozen=True)
class FitResult:
    """
    Outcome of :func:`fit_parameters`.

    ``free`` are the parameters asked for; ``fitted_names`` those finally fitted, with
    ``estimates``; ``held`` the estimates (from the pass that flagged them) of those put back
    to their start values as not identifiable. ``rmse_db_start``/``rmse_db_fitted`` are per
    target over the bins used (``bins_used`` of ``bins_in_band``; see ``min_coherence``).
    ``weakest_direction`` is the least determined combination of log-parameters (unit
    vector of the smallest singular value of the Jacobian) and ``condition`` the ratio of
    the largest to the smallest singular value. ``plot_f_hz`` with ``measured``,
    ``predicted_start`` and ``predicted_fitted`` (n_plot, n_targets) are the fitted quantity
    over twice the band, in each target's PSD unit (pitch as acceleration);
    ``fitted_bins`` marks the bins each target was fitted on.
    """

    start: NptsParameters
    fitted: NptsParameters
    free: tuple[str, ...]
    fitted_names: tuple[str, ...]
    targets: tuple[str, ...]
    band_hz: tuple[float, float]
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
                    f'{target}: coherence with the floor below {_GOOD_COHERENCE:g} in {count} '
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
                'criterion': 'log-PSD least squares (dB residuals), scipy.optimize.'
                             'least_squares over log(p / p_start)',
                'prediction': 'S_yy = H S_uu H^H from the measured floor cross-spectral '
                              'matrix, Welch-consistent (window kernel applied)',
                'spectrum': self.spectrum, 'min_coherence': self.min_coherence,
                'loss': self.loss, 'band_hz': list(self.band_hz),
                'targets': list(self.targets), 'free': list(self.free),
                'bounds': f'start / {self.bound_factor:g} .. start * {self.bound_factor:g}',
                'nperseg': spectra.nperseg, 'noverlap': spectra.noverlap,
                'detrend': spectra.detrend, 'fine_nperseg': spectra.fine_nperseg,
                'bins_in_band': self.bins_in_band, 'bins_used': self.bins_used,
            },
            'sample_rate_hz': spectra.fs, 'samples': spectra.samples,
            'duration_s': spectra.duration_s,
            'success': self.success, 'message': self.message, 'nfev': self.nfev,
            'runtime_s': self.runtime_s, 'warnings': list(self.warnings),
            'parameters_start': self.start.as_dict(),
            'parameters_fitted': self.fitted.as_dict(),
            'free_parameters': [e.as_json_dict() for e in self.estimates],
            'held_at_start': [e.as_json_dict() for e in self.held],
            'not_identifiable': list(self.not_identifiable),
            'correlation': {'names': list(self.fitted_names),
                            'matrix': [[_finite_or_none(v) for v in row]
                                       for row in np.round(self.correlation, 6)]},
            'weakest_direction': self.weakest_direction,
            'condition_number': _finite_or_none(self.condition),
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
                 f'({self.spectrum} PSD, {self.band_hz[0]:g}-{self.band_hz[1]:g} Hz, '
                 f'{self.bins_in_band} bins per target): '
                 f'{"converged" if self.success else "NOT converged"} after {self.nfev} '
                 f'evaluations in {self.runtime_s:.2f} s',
                 '', f'{"target":<8} {"RMSE start dB":>13} {"RMSE fitted dB":>14} '
                 f'{"coherence":>9} {"bins":>5}']
        for t in self.targets:
            lines.append(f'{t:<8} {self.rmse_db_start[t]:>13.2f} {self.rmse_db_fitted[t]:>14.2f}'
                         f' {self.mean_coherence[t]:>9.3f} {self.bins_used[t]:>5}')
        lines += ['', f'{"param":<6} {"start":>11} {"fitted":>11} {"ratio":>6} {"+-1 s.e.":>9} '
                  f'{"dB/10%":>7}  note']
        for e in self.estimates:
            se = f'{100 * e.rel_std_error:.2g} %' if e.rel_std_error <= 10 else '> 1000 %'
            note = ('; '.join(e.problems) if e.problems else
                    'ok' + (f' (corr. {e.correlation:+.2f} with {e.correlated_with})'
                            if e.correlated_with and abs(e.correlation) > 0.8 else ''))
            lines.append(f'{e.name:<6} {e.start:>11.5g} {e.value:>11.5g} {e.ratio:>6.3f} '
                         f'{se:>9} {e.sensitivity_db:>7.3f}  {note}')
        for e in self.held:
            lines.append(f'{e.name:<6} {e.start:>11.5g} {"(held)":>11} {"":>6} {"":>9} '
                         f'{e.sensitivity_db:>7.3f}  held at start: {"; ".join(e.problems)}')
        before, after = modal_analysis(self.start), modal_analysis(self.fitted)
        lines += ['', 'natural frequencies (Hz): start '
                  + ', '.join(f'{v:.2f}' for v in before.natural_frequencies_hz)
                  + ' -> fitted ' + ', '.join(f'{v:.2f}' for v in after.natural_frequencies_hz),
                  'damping ratios: start '
                  + ', '.join(f'{v:.3f}' for v in before.damping_ratios)
                  + ' -> fitted ' + ', '.join(f'{v:.3f}' for v in after.damping_ratios)]
        if self.warnings:
            lines += [''] + [f'warning: {w}' for w in self.warnings]
        return '\n'.join(lines)


def check_band(band_hz: Sequence[float], *, fs: float, nperseg: int) -> tuple[float, float]:
    """
    Check a fit band against what the sample rate and segment length support.

    :returns: ``(f_lo, f_hi)`` in Hz.
    :raises ParameterError: reversed or non-finite band, ``f_hi`` at or above Nyquist
        (``fs / 2``), or ``f_lo`` below the PSD resolution ``fs / nperseg``.
    """
    if len(band_hz) != 2:
        raise ParameterError(f'band must be two frequencies (f_lo, f_hi) in Hz, got {band_hz!r}')
    f_lo, f_hi = (float(v) for v in band_hz)
    if not (math.isfinite(f_lo) and math.isfinite(f_hi) and 0.0 < f_lo < f_hi):
        raise ParameterError(f'band must satisfy 0 < f_lo < f_hi, got {f_lo:g} .. {f_hi:g} Hz')
    if f_hi >= fs / 2.0:
        raise ParameterError(f'band upper edge {f_hi:g} Hz must be below the Nyquist frequency '
                             f'{fs / 2.0:g} Hz of the {fs:g} Hz data')
    resolution = fs / nperseg
    if f_lo < resolution * (1.0 - 1e-9):
        raise ParameterError(f'band lower edge {f_lo:g} Hz is below the PSD resolution '
                             f'fs/nperseg = {fs:g}/{nperseg} = {resolution:g} Hz; raise f_lo '
                             f'or use longer segments (nperseg)')
    return f_lo, f_hi


def fit_parameters(spectra: MeasuredSpectra, *, start: NptsParameters = PAPER_PARAMETERS,
                   free: Sequence[str] = STIFFNESS_DAMPING,
                   targets: Sequence[str] | None = None,
                   band_hz: Sequence[float] = (0.5, 30.0), spectrum: Spectrum = 'auto',
                   min_coherence: float = 0.5, bound_factor: float = 10.0,
                   loss: Loss = 'linear',
                   unidentifiable: Literal['hold', 'keep'] = 'hold') -> FitResult:
    """
    Fit the free stiffness and damping parameters to measured PSDs (log-PSD least squares).

    Minimises ``sum_targets sum_bins (10 log10(P_model / P_measured))^2`` over the bins of
    ``band_hz`` (closed band) with :func:`scipy.optimize.least_squares` (``'trf'``, bounds),
    varying ``log(p / p_start)`` within ``[1/bound_factor, bound_factor]`` of the start.

    :param spectra: from :func:`measured_spectra`.
    :param start: starting (and fixed, for the others) parameters; default the paper's.
    :param free: parameters to fit, from :data:`npts_ros.physics.params.STIFFNESS_DAMPING`.
    :param targets: targets to fit (default: all in ``spectra``).
    :param band_hz: ``(f_lo, f_hi)``, Hz (see :func:`check_band`).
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
    :raises ParameterError: unknown or non-fittable free parameter, zero start value,
        bad band, coherence threshold, bound factor, spectrum or loss.
    :raises InputError: a requested target was not measured, has no power in the band, or
        keeps fewer than 3 bins above ``min_coherence``.
    """
    t_start = time.perf_counter()
    free = check_free(free, start)
    targets = _check_targets(spectra, targets)
    _check_options(spectrum, loss, unidentifiable, bound_factor, min_coherence)
    band = check_band(band_hz, fs=spectra.fs, nperseg=spectra.nperseg)
    bins = _band_bins(spectra.f_hz, band)
    if len(bins) * len(targets) <= len(free) or len(bins) < 3:
        raise ParameterError(f'band {band[0]:g}-{band[1]:g} Hz holds {len(bins)} PSD bins of '
                             f'{spectra.resolution_hz:g} Hz; need at least 3 and more '
                             f'residuals than the {len(free)} free parameters')
    objective = _Objective(spectra, bins, targets, start, spectrum, min_coherence)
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
        estimates, correlation, weakest, condition = _confidence(
            fitting, objective.base(fitting), fitted,
            _central_jacobian(residuals, theta, limit), solution.fun, theta, limit,
            _enbw_bins(spectra.window))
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
    plot_bins = np.flatnonzero((f > 0) & (f <= 2.0 * band[1]) & (2 * np.arange(len(f))
                                                                  < spectra.nperseg))
    plot = SpectrumPredictor(spectra, plot_bins, targets=targets)
    display = _display_scale(plot.f_hz, targets)
    used = np.zeros((len(plot_bins), len(targets)), dtype=bool)
    used[np.searchsorted(plot_bins, bins)] = objective.mask
    return FitResult(
        start=start, fitted=fitted, free=free, fitted_names=fitting, targets=targets,
        band_hz=band, spectrum=spectrum, min_coherence=float(min_coherence), loss=loss,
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
                 min_coherence: float) -> None:
        self._predictor = SpectrumPredictor(spectra, bins, targets=targets)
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

    def residuals_for(self, names: tuple[str, ...]):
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
            low = self._predictor.f_hz[self._coherence[:, i] < _GOOD_COHERENCE]
            found[target] = ((len(low), float(low[0]), float(low[-1])) if len(low)
                             else (0, math.nan, math.nan))
        return found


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


def _enbw_bins(window: NDArray[np.float64]) -> float:
    """Equivalent noise bandwidth of the window in bins, ``N sum w^2 / (sum w)^2``."""
    return float(len(window) * np.sum(window ** 2) / np.sum(window) ** 2)


def _central_jacobian(function, theta: NDArray[np.float64], limit: float,
                      step: float = 1e-4) -> NDArray[np.float64]:
    """Central-difference Jacobian in log-parameters (one-sided at a bound)."""
    columns = []
    for i in range(len(theta)):
        up, down = theta.copy(), theta.copy()
        up[i] = min(theta[i] + step, limit)
        down[i] = max(theta[i] - step, -limit)
        columns.append((function(up) - function(down)) / (up[i] - down[i]))
    return np.column_stack(columns)


def _confidence(free: tuple[str, ...], base: NDArray[np.float64], fitted: NptsParameters,
                jacobian: NDArray[np.float64], residual: NDArray[np.float64],
                theta: NDArray[np.float64], limit: float, enbw: float):
    """Standard errors, sensitivities, correlations and identifiability flags."""
    m, n = jacobian.shape
    sensitivity = np.linalg.norm(jacobian, axis=0) / math.sqrt(m) * math.log(1.1)
    variance = float(np.sum(residual ** 2)) / max(m - n, 1) * enbw
    _, singular, vt = np.linalg.svd(jacobian, full_matrices=False)
    # (J^T J)^-1 through the SVD; a direction the data do not see at all (singular value
    # ~0) gets a huge but finite variance, so standard errors and correlations stay defined
    # (+-1 between the parameters that only move together) instead of becoming NaN.
    floor = max(singular[0], 1e-300) * 1e-8
    covariance = variance * np.einsum('ki,k,kj->ij', vt, 1.0 / np.maximum(singular, floor) ** 2,
                                      vt)
    std = np.sqrt(np.diag(covariance))
    correlation = np.clip(covariance / np.outer(std, std), -1.0, 1.0)
    np.fill_diagonal(correlation, 1.0)
    estimates = []
    for i, name in enumerate(free):
        others = [j for j in range(n) if j != i]
        partner, rho = None, 0.0
        if others:
            j = max(others, key=lambda k: abs(correlation[i, k]))
            partner, rho = free[j], float(correlation[i, j])
        problems = []
        if sensitivity[i] < _MIN_SENSITIVITY_DB:
            problems.append(f'targets barely see it ({sensitivity[i]:.3f} dB r.m.s. per +10 %)')
        if not std[i] <= _MAX_REL_STD_ERROR:
            problems.append(f'poorly determined (s.e. {_percent(std[i])})')
        if partner is not None and not abs(rho) <= _MAX_CORRELATION:
            problems.append(f'correlated with {partner} (rho {rho:+.3f}): only their '
                            'combination is determined')
        at_bound = bool(abs(abs(theta[i]) - limit) < 1e-6)
        if at_bound:
            problems.append('ended on a bound')
        estimates.append(ParameterEstimate(
            name=name, unit=PARAMETER_INFO[name][0], start=float(base[i]),
            value=float(getattr(fitted, name)), rel_std_error=float(std[i]),
            sensitivity_db=float(sensitivity[i]), correlated_with=partner, correlation=rho,
            at_bound=at_bound, problems=tuple(problems)))
    weakest = {name: float(v) for name, v in zip(free, vt[-1] * np.sign(vt[-1][np.argmax(
        np.abs(vt[-1]))]))}
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else math.inf
    return tuple(estimates), correlation, weakest, condition


def _percent(value: float) -> str:
    return f'{100 * value:.0f} %' if value <= 10.0 else 'over 1000 %'


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None
