"""Welch power spectral densities: one batch function and one rolling estimator.

The paper compares model and road test by acceleration PSDs estimated with Welch's method,
1000-point segments and 50 % overlap (paper, Section IV, Figs. 6-8). Every PSD in npts_ros
(the live node, replay plots, the fit tool) comes from this module, with the scaling of
:func:`scipy.signal.welch`: one-sided density, ``(unit)^2/Hz`` (``(m/s^2)^2/Hz`` for
accelerations), frequency axis ``numpy.fft.rfftfreq(nperseg, 1/fs)``.

:func:`welch_psd` wraps :func:`scipy.signal.welch` for whole arrays. :class:`RollingWelch`
is its streaming twin: it keeps the periodograms of the last ``n_segments`` segments in a
ring with their running sum, so each completed hop costs one FFT of one segment, and
:meth:`RollingWelch.psd` equals ``welch_psd`` on the same data window (the last
``nperseg + (n_segments - 1) * hop`` samples).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal, Union

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError, ParameterError
from npts_ros.vibration.checks import check_fs

#: Detrending applied to each segment before windowing (scipy's ``detrend`` vocabulary).
Detrend = Literal['constant', 'linear', False]
#: A scipy window name, a (name, parameter) tuple or the window samples themselves.
Window = Union[str, tuple, ArrayLike]

#: Re-add the running sum when a bin drops below 1/this of the segment leaving it.
_CANCELLATION_RATIO = 1e3


def _check_segmenting(nperseg: int, noverlap: int | None) -> tuple[int, int]:
    """Validate ``nperseg``/``noverlap``; return them with scipy's default overlap."""
    if isinstance(nperseg, bool) or int(nperseg) != nperseg or nperseg < 2:
        raise ParameterError(f'nperseg must be an integer >= 2, got {nperseg!r}')
    nperseg = int(nperseg)
    if noverlap is None:
        noverlap = nperseg // 2
    if isinstance(noverlap, bool) or int(noverlap) != noverlap or not 0 <= noverlap < nperseg:
        raise ParameterError(
            f'noverlap must be an integer in [0, nperseg={nperseg}), got {noverlap!r}')
    return nperseg, int(noverlap)


def _check_detrend(detrend: Detrend) -> Detrend:
    """Return ``detrend`` if it is one of 'constant', 'linear' or False, else raise."""
    if detrend is False or (isinstance(detrend, str) and detrend in ('constant', 'linear')):
        return detrend
    raise ParameterError(f"detrend must be 'constant', 'linear' or False, got {detrend!r}")


def _window_samples(window: Window, nperseg: int) -> NDArray[np.float64]:
    """Window samples as scipy.signal.welch builds them (``get_window``, periodic)."""
    if isinstance(window, (str, tuple)):
        try:
            win = scipy.signal.get_window(window, nperseg)
        except ValueError as err:
            raise ParameterError(f'window {window!r} is not a scipy window: {err}') from err
    else:
        win = np.asarray(window, dtype=float)
        if win.shape != (nperseg,):
            raise ParameterError(
                f'window array must have shape ({nperseg},) = (nperseg,), got {win.shape}')
    if not np.all(np.isfinite(win)) or not np.any(win):
        raise ParameterError('window must be finite and not all zero')
    return np.asarray(win, dtype=float)


def welch_psd(
    x: ArrayLike,
    fs: float,
    *,
    nperseg: int = 1000,
    noverlap: int | None = None,
    window: Window = 'hann',
    detrend: Detrend = 'constant',
    axis: int = -1,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """
    One-sided Welch power spectral density of ``x``, as :func:`scipy.signal.welch`.

    Defaults are the paper's (Section IV): Hann window, 1000-point segments, 50 % overlap
    (``noverlap=None`` means ``nperseg // 2``), mean of the segment periodograms.

    :param x: samples, SI units (m/s^2 for accelerations), time along ``axis``.
    :param fs: sample rate in Hz.
    :param nperseg: samples per segment.
    :param noverlap: samples shared by consecutive segments; ``None`` for ``nperseg // 2``.
    :param window: scipy window name or tuple, or ``nperseg`` window samples.
    :param detrend: ``'constant'`` (remove each segment's mean), ``'linear'`` or ``False``.
    :param axis: time axis of ``x``.
    :returns: ``(f_hz, psd)``: ``f_hz = rfftfreq(nperseg, 1/fs)``; ``psd`` has ``x``'s
        shape with ``axis`` replaced by the frequency axis, in (unit of x)^2/Hz.
    :raises InputError: if ``x`` has fewer than ``nperseg`` samples along ``axis`` or
        non-finite values.
    :raises ParameterError: for a bad ``fs``, ``nperseg``, ``noverlap``, window or detrend.
    """
    fs = check_fs(fs)
    nperseg, noverlap = _check_segmenting(nperseg, noverlap)
    detrend = _check_detrend(detrend)
    win = _window_samples(window, nperseg)
    data = np.asarray(x, dtype=float)
    if data.ndim == 0:
        raise InputError('x must have a time axis, got a scalar')
    n = data.shape[axis]
    if n < nperseg:
        raise InputError(f'x has {n} samples along axis {axis}; need at least '
                         f'nperseg={nperseg}')
    if not np.all(np.isfinite(data)):
        raise InputError('x contains NaN or infinite samples')
    f_hz, psd = scipy.signal.welch(
        data, fs=fs, window=win, nperseg=nperseg, noverlap=noverlap, detrend=detrend,
        return_onesided=True, scaling='density', axis=axis, average='mean')
    return np.asarray(f_hz, dtype=float), np.asarray(psd, dtype=float)


def band_rms(
    f_hz: ArrayLike, psd: ArrayLike, f_lo: float, f_hi: float,
) -> float | NDArray[np.float64]:
    """
    R.m.s. value in the band ``[f_lo, f_hi]`` Hz from a one-sided density (Parseval).

    The sum of the density over the bins whose centre frequency lies in the closed band,
    times the bin width ``f_hz[1] - f_hz[0]`` (rectangle rule: over the whole axis this
    reproduces a periodogram's Parseval identity exactly, and for Welch densities the
    window-weighted mean square of the data).

    :param f_hz: uniform frequency axis, Hz, as returned by :func:`welch_psd`.
    :param psd: density, (unit)^2/Hz, frequency along the last axis.
    :param f_lo: lower band edge, Hz.
    :param f_hi: upper band edge, Hz, ``> f_lo``.
    :returns: r.m.s. in the unit of the data (m/s^2 for accelerations); a float for a 1-D
        ``psd``, otherwise an array of ``psd``'s leading shape.
    :raises InputError: if the axis is not uniform or does not match ``psd``.
    :raises ParameterError: if the band is empty or reversed.
    """
    f = np.asarray(f_hz, dtype=float)
    p = np.asarray(psd, dtype=float)
    if f.ndim != 1 or f.size < 2:
        raise InputError(f'f_hz must be 1-D with >= 2 bins, got shape {f.shape}')
    if p.ndim == 0 or p.shape[-1] != f.size:
        raise InputError(f'psd last axis must have {f.size} bins like f_hz, got shape {p.shape}')
    df = f[1] - f[0]
    if df <= 0.0 or not np.allclose(np.diff(f), df, rtol=1e-9, atol=0.0):
        raise InputError('f_hz must be uniform and increasing (an rfftfreq axis)')
    if not (math.isfinite(f_lo) and math.isfinite(f_hi) and f_lo < f_hi):
        raise ParameterError(f'band needs finite f_lo < f_hi, got [{f_lo}, {f_hi}] Hz')
    in_band = (f >= f_lo) & (f <= f_hi)
    mean_square = p[..., in_band].sum(axis=-1) * df
    rms = np.sqrt(mean_square)
    return float(rms) if rms.ndim == 0 else rms


class RollingWelch:
    """
    Streaming Welch PSD over the last ``n_segments`` segments, several channels at once.

    Samples arrive in any chunking (:meth:`push`). Each time a hop of
    ``hop = nperseg - noverlap`` new samples completes a segment, that one segment is
    detrended, windowed and transformed (one real FFT per channel), its one-sided
    periodogram enters a ring of ``n_segments`` and a running sum, and the oldest leaves.
    The sum is re-added from the ring once per ring turn, and at once when a loud segment
    leaving would otherwise leave its rounding in a quiet bin, so rounding cannot build up.
    :meth:`psd` is then the mean of the ring: ``welch_psd`` of the same data window, the
    ``nperseg + (segments_ready - 1) * hop`` samples ending at the newest segment
    (:attr:`data_window`), to rounding (~1e-12 relative).

    Policy for gaps and rate changes: :meth:`push` treats its samples as contiguous and
    equally spaced at ``fs``. A gap in the stamps is the caller's decision: call
    :meth:`reset` (and wait for ``nperseg`` samples), or push filler samples. A new sample
    rate goes through :meth:`set_fs`: a change beyond ``rtol`` resets the estimator (old
    segments describe another frequency axis); a smaller one (a drifting period estimate)
    is adopted in place, since the ring stores unscaled periodograms and the density
    scale ``1 / (fs * sum(w^2))`` and the axis are applied in :meth:`psd`.
    """

    def __init__(
        self,
        fs: float,
        *,
        n_channels: int = 1,
        nperseg: int = 1000,
        noverlap: int | None = None,
        n_segments: int = 8,
        window: Window = 'hann',
        detrend: Detrend = 'constant',
        cross: tuple[tuple[int, int], ...] = (),
        on_segment: Callable[[NDArray[np.float64]], None] | None = None,
    ) -> None:
        """
        Build an empty estimator.

        :param fs: sample rate in Hz.
        :param n_channels: channels per sample (e.g. floor, NPTS, neonate, pitch).
        :param nperseg: samples per segment (paper: 1000).
        :param noverlap: overlap in samples; ``None`` for ``nperseg // 2`` (paper: 50 %).
        :param n_segments: segments averaged (the ring length), >= 1.
        :param window: scipy window name or tuple, or ``nperseg`` window samples.
        :param detrend: ``'constant'``, ``'linear'`` or ``False``, per segment.
        :param cross: channel pairs ``(i, j)`` whose cross-spectral density :meth:`csd`
            keeps too (``scipy.signal.csd(x_i, x_j)``: ``conj(X_i) X_j``), for coherence.
        :param on_segment: called with each completed segment's unscaled one-sided
            periodogram ``(n_channels, nfreq)`` (times :attr:`density_scale`: that
            segment's density), for whole-record sums and spectrograms; it must not keep
            the array without copying it.
        :raises ParameterError: for any invalid option.
        """
        self._fs = check_fs(fs)
        self._nperseg, self._noverlap = _check_segmenting(nperseg, noverlap)
        self._detrend = _check_detrend(detrend)
        self._window = _window_samples(window, self._nperseg)
        if isinstance(n_channels, bool) or int(n_channels) != n_channels or n_channels < 1:
            raise ParameterError(f'n_channels must be an integer >= 1, got {n_channels!r}')
        if isinstance(n_segments, bool) or int(n_segments) != n_segments or n_segments < 1:
            raise ParameterError(f'n_segments must be an integer >= 1, got {n_segments!r}')
        self._n_channels = int(n_channels)
        self._n_segments = int(n_segments)
        self._hop = self._nperseg - self._noverlap
        self._nfreq = self._nperseg // 2 + 1
        # One-sided doubling as scipy.signal.csd: all bins but DC (and Nyquist if even).
        self._onesided = np.full(self._nfreq, 2.0)
        self._onesided[0] = 1.0
        if self._nperseg % 2 == 0:
            self._onesided[-1] = 1.0
        self._buffer = np.zeros((self._n_channels, self._nperseg))
        self._ring = np.zeros((self._n_segments, self._n_channels, self._nfreq))
        self._sum = np.zeros((self._n_channels, self._nfreq))
        self._cross = tuple((int(i), int(j)) for i, j in cross)
        if any(not (0 <= i < self._n_channels and 0 <= j < self._n_channels)
               for i, j in self._cross):
            raise ParameterError(f'cross pairs must be channel indices < {self._n_channels}, '
                                 f'got {cross!r}')
        self._cross_i = np.array([i for i, _ in self._cross], dtype=int)
        self._cross_j = np.array([j for _, j in self._cross], dtype=int)
        self._ring_cross = np.zeros((self._n_segments, len(self._cross), self._nfreq),
                                    dtype=complex)
        self._sum_cross = np.zeros((len(self._cross), self._nfreq), dtype=complex)
        self._on_segment = on_segment
        self.reset()

    def reset(self) -> None:
        """Forget all samples and segments (after a gap, or on a sample-rate change)."""
        self._buffer.fill(0.0)
        self._ring.fill(0.0)
        self._sum.fill(0.0)
        self._ring_cross.fill(0.0)
        self._sum_cross.fill(0.0)
        self._write = 0              # next write position in the circular sample buffer
        self._to_next = self._nperseg  # samples still needed to complete the next segment
        self._samples = 0            # samples pushed since reset
        self._segments_total = 0     # segments completed since reset
        self._segments_ready = 0     # segments in the ring, <= n_segments
        self._slot = 0               # ring slot the next periodogram goes to

    @property
    def fs(self) -> float:
        """Sample rate in Hz."""
        return self._fs

    @property
    def n_channels(self) -> int:
        """Channels per sample."""
        return self._n_channels

    @property
    def nperseg(self) -> int:
        """Samples per segment."""
        return self._nperseg

    @property
    def noverlap(self) -> int:
        """Samples shared by consecutive segments."""
        return self._noverlap

    @property
    def hop(self) -> int:
        """New samples per segment, ``nperseg - noverlap``."""
        return self._hop

    @property
    def n_segments(self) -> int:
        """Segments averaged once the ring is full."""
        return self._n_segments

    @property
    def segments_ready(self) -> int:
        """Segments currently averaged, from 0 up to :attr:`n_segments`."""
        return self._segments_ready

    @property
    def ready(self) -> bool:
        """Whether the ring is full, so :meth:`psd` averages :attr:`n_segments` segments."""
        return self._segments_ready == self._n_segments

    @property
    def samples(self) -> int:
        """Samples pushed since construction or the last :meth:`reset`."""
        return self._samples

    @property
    def to_next_segment(self) -> int:
        """Samples still to push before the next segment completes."""
        return self._to_next

    @property
    def window_length(self) -> int:
        """Samples a full ring covers, ``nperseg + (n_segments - 1) * hop``."""
        return self._nperseg + (self._n_segments - 1) * self._hop

    @property
    def data_window(self) -> tuple[int, int]:
        """``(start, stop)`` sample indices since reset of the data :meth:`psd` covers."""
        if self._segments_ready == 0:
            return (0, 0)
        stop = self._nperseg + (self._segments_total - 1) * self._hop
        return (stop - self._nperseg - (self._segments_ready - 1) * self._hop, stop)

    @property
    def density_scale(self) -> float:
        """``1 / (fs sum(w^2))``: a stored periodogram times this is a density, (unit)^2/Hz."""
        return 1.0 / (self._fs * float(np.sum(self._window ** 2)))

    @property
    def f_hz(self) -> NDArray[np.float64]:
        """Frequency axis, Hz: ``rfftfreq(nperseg, 1/fs)``."""
        return np.fft.rfftfreq(self._nperseg, 1.0 / self._fs)

    def set_fs(self, fs: float, *, rtol: float = 1e-3) -> bool:
        """
        Adopt a new sample rate; reset if it differs from the current one by more than rtol.

        :param fs: new sample rate in Hz.
        :param rtol: relative change tolerated without a reset.
        :returns: ``True`` if the estimator was reset.
        """
        fs = check_fs(fs)
        changed = abs(fs - self._fs) > rtol * self._fs
        self._fs = fs
        if changed:
            self.reset()
        return changed

    def push(self, samples: ArrayLike) -> int:
        """
        Append samples, contiguous with the previous ones.

        :param samples: one sample ``(n_channels,)`` or a block ``(n, n_channels)``
            (a 1-D block ``(n,)`` is accepted when ``n_channels == 1``), SI units.
        :returns: number of segments this push completed (FFTs computed).
        :raises InputError: on a shape mismatch or non-finite samples.
        """
        block = np.asarray(samples, dtype=float)
        c = self._n_channels
        if block.ndim == 1 and block.shape == (c,):
            block = block.reshape(1, c)
        elif block.ndim == 1 and c == 1:
            block = block.reshape(-1, 1)
        elif block.ndim == 0 and c == 1:
            block = block.reshape(1, 1)
        if block.ndim != 2 or block.shape[1] != c:
            raise InputError(
                f'samples must have shape ({c},) or (n, {c}), got {np.shape(samples)}')
        if block.shape[0] == 1:             # one sample (the live path): no block machinery
            return self._push_one(block[0])
        if not np.all(np.isfinite(block)):
            raise InputError('samples contain NaN or infinite values')
        done = 0
        pos = 0
        n = block.shape[0]
        while pos < n:
            take = min(n - pos, self._to_next)
            self._write_samples(block[pos:pos + take])
            pos += take
            self._to_next -= take
            if self._to_next == 0:
                self._add_segment()
                self._to_next = self._hop
                done += 1
        self._samples += n
        return done

    def psd(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """
        Current Welch estimate: mean of the periodograms in the ring.

        :returns: ``(f_hz, psd)`` with ``psd`` of shape ``(n_channels, nfreq)`` in
            (unit)^2/Hz, equal to ``welch_psd`` of :attr:`data_window` (same options).
        :raises InputError: if no segment is complete yet.
        """
        if self._segments_ready == 0:
            raise InputError(f'no complete segment yet: {self._samples} of '
                             f'nperseg={self._nperseg} samples pushed since reset')
        scale = 1.0 / (self._fs * float(np.sum(self._window ** 2)))
        return self.f_hz, self._sum * (scale / self._segments_ready)

    def csd(self) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
        """
        Cross-spectral densities of the ``cross`` pairs, as :meth:`psd` for the auto spectra.

        :returns: ``(f_hz, csd)`` with ``csd`` (n_pairs, nfreq) complex, (unit_i unit_j)/Hz,
            equal to ``scipy.signal.csd`` of :attr:`data_window` (same options).
        :raises InputError: if no segment is complete yet.
        """
        if self._segments_ready == 0:
            raise InputError(f'no complete segment yet: {self._samples} of '
                             f'nperseg={self._nperseg} samples pushed since reset')
        scale = 1.0 / (self._fs * float(np.sum(self._window ** 2)))
        return self.f_hz, self._sum_cross * (scale / self._segments_ready)

    def _push_one(self, sample: NDArray[np.float64]) -> int:
        """Append one sample (n_channels,): :meth:`push` for a block of one row."""
        values = sample.tolist()
        if not all(map(math.isfinite, values)):
            raise InputError('samples contain NaN or infinite values')
        self._buffer[:, self._write] = values
        self._write = (self._write + 1) % self._nperseg
        self._samples += 1
        self._to_next -= 1
        if self._to_next:
            return 0
        self._add_segment()
        self._to_next = self._hop
        return 1

    def _write_samples(self, block: NDArray[np.float64]) -> None:
        """Copy ``block`` (at most nperseg rows) into the circular sample buffer."""
        n = block.shape[0]
        first = min(n, self._nperseg - self._write)
        self._buffer[:, self._write:self._write + first] = block[:first].T
        if first < n:
            self._buffer[:, :n - first] = block[first:].T
        self._write = (self._write + n) % self._nperseg

    def _add_segment(self) -> None:
        """Periodogram of the newest nperseg samples into the ring and the running sum."""
        seg = np.roll(self._buffer, -self._write, axis=1)  # oldest sample first
        if self._detrend is not False:
            seg = scipy.signal.detrend(seg, type=self._detrend, axis=-1)
        spectrum = np.fft.rfft(seg * self._window, axis=-1)
        periodogram = (spectrum.real ** 2 + spectrum.imag ** 2) * self._onesided
        slot = self._slot
        resum = False
        if self._cross:
            cross = np.conj(spectrum[self._cross_i]) * spectrum[self._cross_j] * self._onesided
            if self._segments_ready == self._n_segments:
                self._sum_cross -= self._ring_cross[slot]
            self._ring_cross[slot] = cross
            self._sum_cross += cross
        if self._segments_ready == self._n_segments:
            oldest = self._ring[slot]
            self._sum -= oldest
            # A bin that lost nearly all its power (a loud segment leaving) keeps the
            # rounding of the large values: re-add that sum from the ring instead.
            resum = bool(np.any(oldest > _CANCELLATION_RATIO * self._sum))
        else:
            self._segments_ready += 1
        self._ring[slot] = periodogram
        self._sum += periodogram
        if self._on_segment is not None:
            self._on_segment(periodogram)
        self._slot = (slot + 1) % self._n_segments
        self._segments_total += 1
        if resum or self._slot == 0:
            # Also once per ring turn, so add/subtract rounding cannot build up.
            self._sum = self._ring[:self._segments_ready].sum(axis=0)
            if self._cross:
                self._sum_cross = self._ring_cross[:self._segments_ready].sum(axis=0)
