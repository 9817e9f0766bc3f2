"""
Welch-consistent prediction of the targets' spectra from the measured floor input matrix.

Prediction, not simulation. For a linear model ``Y(f) = H(f) U(f)`` driven by the floor
(inputs :data:`npts_ros.physics.model.INPUT_NAMES`), the output spectral matrix is
``S_yy = H S_uu H^H`` with ``S_uu`` the 3 x 3 cross-spectral matrix of the measured floor
inputs (:func:`npts_ros.fit.spectra.measured_spectra`); each evaluation then costs one
frequency response of the model (:func:`npts_ros.physics.model.state_space`) and some matrix
products: no re-simulation, so a 278 s bag fits in well under a second.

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
``a_k``, :func:`welch_kernels`), evaluated for the model spectrum ``H S_f H^H`` with ``S_f``
an input matrix estimated with ``fine_factor`` times longer segments. This also reproduces
the leakage a ``'constant'`` detrend puts into the first bin above DC. The expected spectra
then match ``scipy.signal.welch`` of simulated outputs to 0.03 dB r.m.s. (0.05-0.4 dB
without the correction); the recovery bias vanishes and the r.m.s. recovery error halves.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError, ParameterError
from npts_ros.fit.spectra import MeasuredSpectra, Spectrum, coherent_output_psd
from npts_ros.physics.model import (
    DEFAULT_SURGE_MOMENT,
    STATE_NAMES,
    LinearSystem,
    SurgeMoment,
    state_space,
)
from npts_ros.physics.params import NptsParameters

#: Largest memory the Welch kernels of one predictor may take, bytes (1 GiB).
KERNEL_MEMORY_LIMIT_BYTES = 2 ** 30
# Peak bytes per (bin, fine-grid point) while the kernels are built (the complex transform of
# the padded DFT weights, its power, the kernels): 36 measured with tracemalloc, rounded up.
_KERNEL_BYTES_PER_POINT = 40

#: Fine-grid points where every bin's Welch kernel is below this fraction of the largest
#: kernel value are left out of the prediction: 611 of 2001 points for 1000-point segments
#: at 500 Hz over 0.5-30 Hz, changing the predicted spectra by 1e-6 dB (3x faster fits).
KERNEL_CUTOFF = 1e-6

_PITCH_RATE_STATE = STATE_NAMES.index('npts_pitch_rate')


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
    :param surge_moment: the model's surge moment (``model.surge_moment``).
    """

    def __init__(self, spectra: MeasuredSpectra, bins: ArrayLike, *,
                 targets: Sequence[str] | None = None,
                 surge_moment: SurgeMoment = DEFAULT_SURGE_MOMENT) -> None:
        """Build the bin kernels and the kernel-smoothed input matrix."""
        self._surge_moment: SurgeMoment = surge_moment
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
            _check_kernel_memory(spectra, len(self._bins))
            plus, minus = welch_kernels(spectra, self._bins)
            # Only the fine-grid points the kernels reach (above KERNEL_CUTOFF of their
            # peak) are evaluated: the model's response costs one 6 x 6 solve per point.
            reach = np.max(np.abs(plus) + np.abs(minus), axis=0)
            keep = np.flatnonzero(reach > KERNEL_CUTOFF * reach.max())
            self._f = spectra.fine_f_hz[keep]
            self._at_bins = np.searchsorted(
                keep, self._bins * (spectra.fine_nperseg // spectra.nperseg))
            # Real and imaginary parts separately: real matrix products, no complex copies.
            self._even = np.ascontiguousarray((plus + minus)[:, keep])
            self._odd = np.ascontiguousarray((plus - minus)[:, keep])
            self._fine_s_uu = spectra.fine_s_uu[keep]
            self._smoothed_s_uu = self._smooth(self._fine_s_uu)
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
        system = state_space(params, surge_moment=self._surge_moment)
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
        fine = np.einsum('fta,fab,ftb->ft', h, self._fine_s_uu, np.conj(h)).real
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
        smoothed = self._smooth(np.einsum('fta,fab->ftb', h, self._fine_s_uu))
        return naive + smoothed - np.einsum('fta,fab->ftb', h_bins, self._smoothed_s_uu)

    def psd(self, params: NptsParameters, spectrum: Spectrum) -> NDArray[np.float64]:
        """The fitted quantity: ``'auto'`` PSD or ``'coherent'`` (floor-explained) PSD."""
        if spectrum == 'auto':
            return self.auto_psd(params)
        return coherent_output_psd(self.cross_spectra(params), self._s_uu)

    def measured(self, spectrum: Spectrum) -> NDArray[np.float64]:
        """The measured counterpart of :meth:`psd` at the same bins and targets."""
        columns = [self._spectra.target_index(t) for t in self._targets]
        if spectrum == 'auto':
            return self._spectra.s_yy[self._bins][:, columns]
        return coherent_output_psd(self._spectra.s_yu[self._bins][:, columns], self._s_uu)


def _check_kernel_memory(spectra: MeasuredSpectra, n_bins: int) -> None:
    """Refuse kernels larger than :data:`KERNEL_MEMORY_LIMIT_BYTES` before building them."""
    needed = n_bins * spectra.fine_nperseg * _KERNEL_BYTES_PER_POINT
    if needed > KERNEL_MEMORY_LIMIT_BYTES:
        # Bins and fine grid both grow with nperseg: the memory goes as its square.
        most = int(spectra.nperseg * math.sqrt(KERNEL_MEMORY_LIMIT_BYTES / needed))
        msg = (f'nperseg {spectra.nperseg} needs {needed / 2 ** 30:.1f} GiB for the Welch '
               f'kernels of {n_bins} bins on a {spectra.fine_nperseg}-point grid, above the '
               f'{KERNEL_MEMORY_LIMIT_BYTES / 2 ** 30:g} GiB limit: use nperseg <= {most} '
               'or a narrower band')
        raise ParameterError(msg)


def _apply(kernel: NDArray[np.float64], columns: NDArray[np.float64]) -> NDArray[np.float64]:
    """``kernel @ columns`` one column at a time: matrix-vector products avoid the
    thread start-up of a multithreaded BLAS matrix product, which for these few columns
    costs more than the arithmetic (5-50 times, more on a busy machine)."""
    return np.column_stack([kernel @ np.ascontiguousarray(columns[:, i])
                            for i in range(columns.shape[1])])


def _output_row(target: str) -> int:
    """Row of the augmented output matrix (model outputs, then the pitch-rate state)."""
    return {'npts': 0, 'neonate': 2, 'pitch': 3}[target]


def welch_kernels(spectra: MeasuredSpectra,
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
