"""
Decimated state of a long record for the report's time figures, in bounded memory.

A time history of hours of samples cannot be drawn sample by sample anyway (a figure is
about 900 pixel columns wide), so the replay keeps, as the predictions stream past:

* :class:`Envelope`: the minimum and maximum (and when they occurred) of each bucket of
  consecutive samples, the standard decimation of long waveforms: every peak stays
  visible. Buckets start one sample wide (a short record is kept whole) and double in
  width (pairs merged) whenever there are ``2 * max_buckets`` of them;
* :class:`RunningRms`: ISO 2631-1 6.3.1's running r.m.s. (Wk weighted from rest, linear,
  ``tau``), computed sample by sample from the filter state and the last ``tau`` of
  squares, into an :class:`Envelope` (its maximum, the MTVV, is kept exactly);
* :class:`Spectrogram`: the segment periodograms of
  :func:`scipy.signal.spectrogram` (Hann, 2 s, 50 % overlap) from a
  :class:`~npts_ros.vibration.psd.RollingWelch`, only the bins drawn; past ``2 *
  max_columns`` columns, neighbouring pairs are averaged (a column is then the mean of 2,
  4, ... segments: Welch over its span);
* :class:`TimeRecord`: those three for the replay's floor, NPTS and neonate channels.

Each says how far it decimated (``width``), and the figures say so when it did.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from npts_ros.imu.samples import NS_PER_S
from npts_ros.vibration.psd import RollingWelch
from npts_ros.vibration.weighting import weighting_filter

#: Buckets an :class:`Envelope` keeps at least before it halves them (two points each).
MAX_BUCKETS = 10_000
#: Spectrogram columns kept at least before pairs are averaged.
MAX_COLUMNS = 1_000
#: The spectrogram's top frequency, Hz (or Nyquist, if lower).
SPECTROGRAM_MAX_HZ = 50.0
#: The spectrogram's segment length, s.
SPECTROGRAM_SEGMENT_S = 2.0


class Envelope:
    """
    Min/max of each bucket of ``width`` consecutive samples (module docstring).

    :param channels: channels of each sample.
    :param max_buckets: buckets kept at least (up to twice as many) before merging pairs.
    """

    def __init__(self, channels: int, *, max_buckets: int = MAX_BUCKETS) -> None:
        self.channels, self.max_buckets = int(channels), int(max_buckets)
        self.width = 1                   # samples per bucket
        self.samples = 0
        size = 2 * self.max_buckets
        # per bucket and channel: time (s) and value of the minimum and of the maximum
        self._t_min = np.empty((size, self.channels))
        self._y_min = np.empty((size, self.channels))
        self._t_max = np.empty((size, self.channels))
        self._y_max = np.empty((size, self.channels))
        self._count = 0
        self._rest_t = np.empty(0)
        self._rest_y = np.empty((0, self.channels))

    def push(self, t_s: ArrayLike, y: ArrayLike) -> None:
        """Take the next samples: times (n,), s, and values (n,) or (n, channels)."""
        t = np.concatenate([self._rest_t, np.asarray(t_s, dtype=float).reshape(-1)])
        y = np.concatenate([self._rest_y,
                            np.asarray(y, dtype=float).reshape(-1, self.channels)])
        self.samples += len(t) - len(self._rest_t)
        while True:
            w = self.width
            room = 2 * self.max_buckets - self._count
            full = min(len(t) // w, room)
            if full:
                self._add(t[:full * w].reshape(full, w), y[:full * w].reshape(full, w, -1))
                t, y = t[full * w:], y[full * w:]
            if self._count < 2 * self.max_buckets:
                break
            self._halve()
        self._rest_t, self._rest_y = t.copy(), y.copy()

    def points(self, channel: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """
        The channel to draw: every sample while one-sample buckets, else each bucket's
        minimum and maximum in time order; the last, partial bucket likewise.
        """
        n = self._count
        t_min, y_min = self._t_min[:n, channel], self._y_min[:n, channel]
        t_max, y_max = self._t_max[:n, channel], self._y_max[:n, channel]
        rest_t, rest_y = self._rest_t, self._rest_y[:, channel]
        if len(rest_t):
            lo, hi = int(np.argmin(rest_y)), int(np.argmax(rest_y))
            t_min, y_min = np.append(t_min, rest_t[lo]), np.append(y_min, rest_y[lo])
            t_max, y_max = np.append(t_max, rest_t[hi]), np.append(y_max, rest_y[hi])
        if self.width == 1 and len(rest_t) <= 1:
            return t_min.copy(), y_min.copy()
        first = t_min <= t_max
        t = np.column_stack([np.where(first, t_min, t_max), np.where(first, t_max, t_min)])
        v = np.column_stack([np.where(first, y_min, y_max), np.where(first, y_max, y_min)])
        return t.ravel(), v.ravel()

    @property
    def decimated(self) -> bool:
        """More than one sample per bucket."""
        return self.width > 1

    def _add(self, t: NDArray[np.float64], y: NDArray[np.float64]) -> None:
        """Whole buckets: ``t`` (k, w), ``y`` (k, w, channels)."""
        k = len(t)
        rows = np.arange(k)[:, None]
        lo, hi = y.argmin(axis=1), y.argmax(axis=1)       # (k, channels)
        cols = np.arange(self.channels)[None, :]
        a, b = self._count, self._count + k
        self._t_min[a:b], self._y_min[a:b] = t[rows, lo], y[rows, lo, cols]
        self._t_max[a:b], self._y_max[a:b] = t[rows, hi], y[rows, hi, cols]
        self._count = b

    def _halve(self) -> None:
        """Merge neighbouring buckets pairwise: twice as wide, half as many."""
        n = self._count // 2 * 2
        half = n // 2
        for t_arr, y_arr, pick in ((self._t_min, self._y_min, np.less_equal),
                                   (self._t_max, self._y_max, np.greater_equal)):
            y_a, y_b = y_arr[0:n:2], y_arr[1:n:2]
            first = pick(y_a, y_b)          # ties: the earlier one, as argmin/argmax do
            t_new = np.where(first, t_arr[0:n:2], t_arr[1:n:2])
            y_new = np.where(first, y_a, y_b)
            t_arr[:half], y_arr[:half] = t_new, y_new
        self._count = half
        self.width *= 2


class RunningRms:
    """
    The running r.m.s. (ISO 2631-1 6.3.1, linear, ``tau``) of Wk-weighted channels, into
    an :class:`Envelope` at the times of the samples that end each window: the twin of
    ``running_rms(weighted(x, fs), fs, tau_s=tau)`` (filtered from rest, over samples
    ``m - 1 ..``, ``m = round(tau fs)``), to rounding.
    """

    def __init__(self, fs: float, channels: int, *, tau_s: float = 1.0,
                 max_buckets: int = MAX_BUCKETS) -> None:
        self.fs, self.tau_s = float(fs), float(tau_s)
        self.m = max(1, int(round(tau_s * fs)))
        self._sos = weighting_filter(self.fs, weighting='k').sos
        self._zi = np.zeros((self._sos.shape[0], 2, channels))
        self._tail = np.zeros((0, channels))          # the last m - 1 squares
        self.envelope = Envelope(channels, max_buckets=max_buckets)
        self.maximum = np.full(channels, -np.inf)

    def push(self, t_s: NDArray[np.float64], x: NDArray[np.float64]) -> None:
        """Take the next samples: times (n,), s, and accelerations (n, channels), m/s^2."""
        aw, self._zi = scipy.signal.sosfilt(self._sos, x, axis=0, zi=self._zi)
        squares = np.concatenate([self._tail, aw ** 2])
        if len(squares) >= self.m:
            c = np.concatenate([np.zeros((1, squares.shape[1])), np.cumsum(squares, axis=0)])
            rms = np.sqrt(np.maximum(c[self.m:] - c[:-self.m], 0.0) / self.m)
            self.envelope.push(t_s[len(t_s) - len(rms):], rms)
            self.maximum = np.maximum(self.maximum, rms.max(axis=0))
        self._tail = squares[max(0, len(squares) - (self.m - 1)):] if self.m > 1 \
            else squares[:0]


class Spectrogram:
    """
    The columns of ``scipy.signal.spectrogram(x, fs, 'hann', nperseg, nperseg // 2,
    detrend='constant')`` up to ``f_max_hz``, column by column (module docstring).

    ``nperseg = round(2 s * fs)`` (at least 16); a record shorter than that is kept and
    given to :func:`scipy.signal.spectrogram` itself at the end, as the batch figure did.
    """

    def __init__(self, fs: float, *, f_max_hz: float = SPECTROGRAM_MAX_HZ,
                 max_columns: int = MAX_COLUMNS) -> None:
        self.fs = float(fs)
        self.nperseg = max(16, int(round(SPECTROGRAM_SEGMENT_S * fs)))
        self._welch = RollingWelch(self.fs, nperseg=self.nperseg, n_segments=1,
                                   on_segment=self._column)
        f = self._welch.f_hz
        self._band = f <= min(f_max_hz, fs / 2.0)
        self.f_hz = f[self._band]
        self.max_columns = int(max_columns)
        self.width = 1                     # segments per column
        self._columns = np.empty((2 * self.max_columns, int(self._band.sum())))
        self._count = 0
        self._partial = np.zeros(int(self._band.sum()))
        self._partial_n = 0
        self._segments = 0
        self._head: list[NDArray[np.float64]] = []   # the first nperseg samples
        self._head_n = 0

    def push(self, x: NDArray[np.float64]) -> None:
        """Take the next samples (n,), m/s^2."""
        if self._head_n < self.nperseg:
            self._head.append(x[:self.nperseg - self._head_n].copy())
            self._head_n += len(self._head[-1])
        self._welch.push(x)

    def result(self) -> tuple[NDArray[np.float64], NDArray[np.float64],
                              NDArray[np.float64], int] | None:
        """``(f_hz, t_s, sxx (f, t), nperseg)`` (times from the record's first sample);
        None for fewer than 16 samples."""
        if self._segments == 0:
            y = np.concatenate(self._head) if self._head else np.zeros(0)
            if y.size < 16:
                return None
            nperseg = int(min(self.nperseg, max(16, y.size)))
            f, t, sxx = scipy.signal.spectrogram(y, fs=self.fs, window='hann',
                                                 nperseg=nperseg, noverlap=nperseg // 2,
                                                 detrend='constant')
            band = f <= min(SPECTROGRAM_MAX_HZ, self.fs / 2.0)
            return f[band], t, sxx[band], nperseg
        columns = self._columns[:self._count]
        if self._partial_n:
            columns = np.vstack([columns, self._partial / self._partial_n])
        hop = self._welch.hop
        centres = (self.nperseg / 2 + hop * np.arange(self._segments)) / self.fs
        # each column's time: the mean centre of its segments
        n_full = self._count * self.width
        t = centres[:n_full].reshape(self._count, self.width).mean(axis=1)
        if self._partial_n:
            t = np.append(t, centres[n_full:].mean())
        return self.f_hz, t, columns.T * self._welch.density_scale, self.nperseg

    @property
    def decimated(self) -> bool:
        """Columns averaging more than one segment."""
        return self.width > 1

    def _column(self, periodogram: NDArray[np.float64]) -> None:
        self._segments += 1
        self._partial += periodogram[0, self._band]
        self._partial_n += 1
        if self._partial_n < self.width:
            return
        self._columns[self._count] = self._partial / self.width
        self._count += 1
        self._partial = np.zeros_like(self._partial)
        self._partial_n = 0
        if self._count == 2 * self.max_columns:
            half = self.max_columns
            self._columns[:half] = 0.5 * (self._columns[0::2] + self._columns[1::2])
            self._count = half
            self.width *= 2


#: The replay's channels for the time figures: name -> (array, column) of a prediction.
CHANNELS = {'floor': ('floor', 0), 'NPTS': ('outputs', 0), 'neonate': ('outputs', 2)}


class TimeRecord:
    """
    The decimated state of the replay's time figures (module docstring), fed with the
    predictions as they come; ``fs`` the sample rate (Hz) the weighting and the
    spectrogram use (the estimator's at the first prediction), ``tau_s`` the running
    r.m.s.'s integration time, s.
    """

    def __init__(self, fs: float, *, tau_s: float = 1.0, max_buckets: int = MAX_BUCKETS,
                 max_columns: int = MAX_COLUMNS) -> None:
        self.fs, self.tau_s = float(fs), float(tau_s)
        self.samples = 0
        self.origin_ns: int | None = None
        self.history = Envelope(len(CHANNELS), max_buckets=max_buckets)
        self.running = RunningRms(fs, len(CHANNELS), tau_s=tau_s, max_buckets=max_buckets)
        self.spectrogram = Spectrogram(fs, max_columns=max_columns)

    def push(self, stamp_ns: ArrayLike, floor: ArrayLike, outputs: ArrayLike) -> None:
        """Take the next predictions (the columns of :class:`~npts_ros.estimator.Predictions`)."""
        stamps = np.asarray(stamp_ns, dtype=np.int64)
        if not len(stamps):
            return
        if self.origin_ns is None:
            self.origin_ns = int(stamps[0])
        arrays = {'floor': np.asarray(floor, dtype=float),
                  'outputs': np.asarray(outputs, dtype=float)}
        t = (stamps - self.origin_ns).astype(float) / NS_PER_S
        y = np.column_stack([arrays[a][:, c] for a, c in CHANNELS.values()])
        self.samples += len(stamps)
        self.history.push(t, y)
        self.running.push(t, y)
        self.spectrogram.push(y[:, 2])

    def histories(self) -> Mapping[str, tuple[NDArray[np.float64], NDArray[np.float64]]]:
        """Channel -> the points to draw of its acceleration history."""
        return {name: self.history.points(i) for i, name in enumerate(CHANNELS)}

    def running_rms(self) -> Mapping[str, tuple[NDArray[np.float64], NDArray[np.float64]]]:
        """Channel -> the points to draw of its running r.m.s."""
        return {name: self.running.envelope.points(i) for i, name in enumerate(CHANNELS)}
