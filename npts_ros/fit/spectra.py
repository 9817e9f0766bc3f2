"""
Measured spectra for the fit: Welch auto- and cross-spectra of the floor inputs and targets.

The fit (:mod:`npts_ros.fit.identify`) compares the model with measured PSDs through the
linear relation ``S_yy = H S_uu H^H`` of a model ``Y(f) = H(f) U(f)`` driven by the floor
(inputs :data:`npts_ros.physics.model.INPUT_NAMES`). :func:`measured_spectra` estimates,
once, the 3 x 3 cross-spectral matrix ``S_uu`` of the measured floor inputs, the
cross-spectra ``S_yu`` of each target with them and the targets' auto-PSDs ``S_yy``
(:func:`scipy.signal.csd` / :func:`scipy.signal.welch` conventions, one-sided densities),
plus ``S_uu`` on a grid ``fine_factor`` times finer for the Welch-consistent prediction
(:mod:`npts_ros.fit.predictor`).

Targets (measured counterparts, :data:`TARGET_INFO`): ``npts`` (vertical acceleration at the
NPTS centre of mass, ``npts/imu``, gravity removed), ``pitch`` (NPTS pitch acceleration,
from the ``npts/imu`` gyro: ``S_pitch_acc = (2 pi f)^2 S_pitch_rate``, no differentiation
in time; the model side uses its pitch-rate state, so both sides are rate spectra and the dB
residual is the same), ``neonate`` (vertical acceleration of the neonate, ``neonate/imu``).

Coherence. The multiple coherence of a target with the three floor inputs,
``S_yu S_uu^-1 S_uy / S_yy`` (0..1), is the fraction of its measured PSD the floor explains
linearly; :data:`GOOD_COHERENCE` is the level below which the fit warns that a target's PSD
holds power the floor does not explain (sensor noise on either IMU, roll, other paths).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Literal

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError, ParameterError
from npts_ros.msgs.topics import NEONATE_IMU_TOPIC, NPTS_IMU_TOPIC
from npts_ros.vibration.psd import Detrend, Window, welch_psd

#: What is fitted: the complex frequency response from the floor (H1, magnitude and phase),
#: the measured auto-PSD (the paper's criterion), or its floor-coherent part.
Spectrum = Literal['frf', 'auto', 'coherent']

#: Target names, in the model's output order.
TARGETS = ('npts', 'pitch', 'neonate')

#: Coherence below which the fit warns that a target's PSD holds unexplained power.
GOOD_COHERENCE = 0.9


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
    fine_s_yu: NDArray[np.complex128] | None = None
    fine_s_yy: NDArray[np.float64] | None = None

    @property
    def fine_segments(self) -> int:
        """Number of Welch segments of the fine-grid estimates."""
        factor = self.fine_nperseg // self.nperseg
        step = factor * (self.nperseg - self.noverlap)
        return max(1 + (self.samples - self.fine_nperseg) // step, 1)

    def unexplained_psd(self) -> NDArray[np.float64]:
        """
        Each target's PSD the floor does not explain, ``N = S_yy - S_yu S_uu^-1 S_uy``, at the
        target bins (n_f, n_targets), from the fine grid when there is one: at the coarse
        bins a resonance narrower than the window's kernel lowers the estimated coherence
        (leakage) without any noise; ``fine_factor`` times longer segments cut that bias
        by its square. Corrected for the three inputs' degrees of freedom (``E[N^] = N (K -
        3) / K``) and averaged over the fine bins of each coarse bin.
        """
        if self.fine_s_yu is None or self.fine_s_yy is None:
            segments = max(1 + (self.samples - self.nperseg) // (self.nperseg - self.noverlap),
                           1)
            raw = np.maximum(self.s_yy - self.coherent_psd(), 0.0)
            return raw * segments / max(segments - 3, 1)
        segments = self.fine_segments
        fine = np.maximum(self.fine_s_yy - coherent_output_psd(self.fine_s_yu, self.fine_s_uu),
                          0.0) * segments / max(segments - 3, 1)
        factor = self.fine_nperseg // self.nperseg
        kernel = np.ones(factor + 1)
        kernel[[0, -1]] = 0.5
        kernel /= kernel.sum()
        padded = np.pad(fine, ((factor // 2, factor // 2), (0, 0)), mode='edge')
        smooth = np.stack([np.convolve(padded[:, t], kernel, mode='valid')
                           for t in range(fine.shape[1])], axis=1)
        return smooth[::factor][:len(self.f_hz)]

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
        return coherent_output_psd(self.s_yu, self.s_uu)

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
        or a record shorter than ``nperseg`` (checked before anything of that length is
        allocated).
    :raises ParameterError: bad Welch options.
    """
    u = np.asarray(floor_inputs, dtype=float)
    if u.ndim != 2 or u.shape[1] != 3:
        raise InputError(f'floor_inputs must have shape (n, 3), got {u.shape}')
    if isinstance(nperseg, (int, np.integer)) and not isinstance(nperseg, bool) \
            and nperseg > len(u):
        msg = (f'nperseg {nperseg} is longer than the record, {len(u)} samples: use '
               f'nperseg <= {len(u)}')
        raise InputError(msg)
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
    fine_s_yu, fine_s_yy = None, None
    if factor == 1:
        fine_f, fine_s_uu = f_hz, s_uu
    else:
        fine_window = window if isinstance(window, (str, tuple)) else 'hann'
        fine_options = dict(fs=float(fs), window=fine_window, nperseg=fine_nperseg,
                            noverlap=round(noverlap * factor), detrend=detrend)
        fine_f, fine_s_uu = _spectral_matrix(u.T, u.T, with_f=True, **fine_options)
        fine_s_yu = _spectral_matrix(u.T, y, **fine_options)
        _, fine_s_yy = welch_psd(y, fs, nperseg=fine_nperseg, noverlap=round(noverlap * factor),
                                 window=fine_window, detrend=detrend, axis=-1)
        fine_s_yy = np.ascontiguousarray(fine_s_yy.T)
    return MeasuredSpectra(
        fs=float(fs), nperseg=int(nperseg), noverlap=noverlap, window=win, detrend=detrend,
        targets=targets, samples=len(u), f_hz=f_hz, s_uu=s_uu, s_yu=s_yu,
        s_yy=np.ascontiguousarray(s_yy.T), fine_nperseg=fine_nperseg, fine_f_hz=fine_f,
        fine_s_uu=fine_s_uu, fine_s_yu=fine_s_yu, fine_s_yy=fine_s_yy)


def _spectral_matrix(x: NDArray[np.float64], y: NDArray[np.float64], *, with_f: bool = False,
                     **options: object):
    """``out[i, b, a] = csd(x_a, y_b)[i]`` for channel-major ``x``, ``y`` (E[Y X^H])."""
    f_hz, pxy = scipy.signal.csd(x[:, None, :], y[None, :, :], axis=-1, scaling='density',
                                 return_onesided=True, average='mean', **options)
    matrix = np.ascontiguousarray(np.transpose(pxy, (2, 1, 0)))
    return (np.asarray(f_hz, dtype=float), matrix) if with_f else matrix


def coherent_output_psd(s_yu: NDArray[np.complex128],
                        s_uu: NDArray[np.complex128]) -> NDArray[np.float64]:
    """
    Floor-explained output spectrum ``diag(S_yu S_uu^+ S_yu^H)`` per frequency (real).

    :param s_yu: (n_f, n_targets, 3) cross-spectra ``E[Y U^H]``.
    :param s_uu: (n_f, 3, 3) input matrix; a pseudo-inverse copes with silent inputs.
    """
    inverse = np.linalg.pinv(s_uu, rcond=1e-10, hermitian=True)
    return np.einsum('fta,fab,ftb->ft', s_yu, inverse, np.conj(s_yu)).real
