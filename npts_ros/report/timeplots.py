"""
The report's time figures as PNG bytes: acceleration histories, running r.m.s., spectrogram.

Times in s from the first prediction; accelerations in m/s^2 (vertical, gravity removed);
the running r.m.s. is ISO 2631-1 6.3.1's (Wk weighted, linear, tau = 1 s) with the Annex B
caution zone for the stated exposure drawn as bands (below / caution / above). The PNGs
carry no metadata (no software name or address), so a report embedding them stays free of
any link. matplotlib is imported by the first figure drawn (its import takes ~0.5 s), so
importing this module costs nothing.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from npts_ros.vibration import running_rms, weighted
from npts_ros.vibration.display import duration_text

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Zone band colours: below, in and above the caution zone.
ZONE_COLOURS = ('#d8f0d8', '#fbe8b8', '#f6cccc')
_MAX_POINTS = 20_000


def _figure(**kwargs: Any) -> Figure:
    """A matplotlib Figure on the Agg canvas (no pyplot: nothing global to close)."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure
    return Figure(**kwargs)


def _png(fig: Figure) -> bytes:
    """The figure as PNG bytes, without metadata.

    The figures' margins are fixed (``subplots_adjust``): ``tight_layout`` measures every
    text to place them, about half of a figure's time.
    """
    buffer = io.BytesIO()
    fig.savefig(buffer, format='png', dpi=100, metadata={'Software': None})
    return buffer.getvalue()


def _thin(t: NDArray[np.float64], y: NDArray[np.float64],
          ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """At most about :data:`_MAX_POINTS` points: min and max of each bucket (keeps peaks)."""
    if t.size <= _MAX_POINTS:
        return t, y
    step = int(np.ceil(2 * t.size / _MAX_POINTS))
    n = t.size // step * step
    tb, yb = t[:n].reshape(-1, step), y[:n].reshape(-1, step)
    lo, hi = yb.argmin(axis=1), yb.argmax(axis=1)
    rows = np.arange(len(tb))
    first, second = np.minimum(lo, hi), np.maximum(lo, hi)
    return (np.column_stack([tb[rows, first], tb[rows, second]]).ravel(),
            np.column_stack([yb[rows, first], yb[rows, second]]).ravel())


def time_history_png(t: ArrayLike, channels: Mapping[str, ArrayLike]) -> bytes:
    """One panel per channel (name -> vertical acceleration, m/s^2) against time, s."""
    t = np.asarray(t, dtype=float)
    fig = _figure(figsize=(10, 2.0 * len(channels)))
    axes = fig.subplots(len(channels), 1, sharex=True, squeeze=False)
    for ax, (name, y) in zip(axes[:, 0], channels.items()):
        ax.plot(*_thin(t, np.asarray(y, dtype=float)), linewidth=0.5, color='C0')
        ax.set_ylabel(f'{name}\n(m/s²)')
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel('time from start (s)')
    fig.suptitle('Vertical acceleration (gravity removed)')
    fig.subplots_adjust(left=0.09, right=0.98, top=0.93, bottom=0.22 / len(channels))
    return _png(fig)


def running_rms_png(t: ArrayLike, channels: Mapping[str, ArrayLike], fs: float, *,
                    zone_bounds: Sequence[float] | None, exposure_h: float,
                    tau_s: float = 1.0) -> bytes:
    """
    The 1 s running r.m.s. of each channel's Wk-weighted acceleration, m/s^2, with zones.

    :param zone_bounds: the caution zone (lower, upper), m/s^2, for ``exposure_h`` hours.
    """
    t = np.asarray(t, dtype=float)
    fig = _figure(figsize=(10, 3.2))
    ax = fig.subplots()
    top = 0.0
    m = max(1, int(round(tau_s * fs)))
    for i, (name, y) in enumerate(channels.items()):
        rr = running_rms(weighted(np.asarray(y, dtype=float), fs), fs, tau_s=tau_s)
        if rr.size:
            ax.plot(*_thin(t[m - 1:], rr), linewidth=0.8, color=f'C{i}', label=name)
            top = max(top, float(rr.max()))
    if zone_bounds is not None:
        low, high = zone_bounds
        top = max(top, high) * 1.1
        for (a, b), colour, label in zip(((0.0, low), (low, high), (high, top)), ZONE_COLOURS,
                                         ('below caution zone', 'caution zone',
                                          'above caution zone')):
            ax.axhspan(a, b, color=colour, zorder=0,
                       label=f'{label} ({duration_text(exposure_h * 3600.0)}, exposure index)')
        ax.set_ylim(0.0, top)
    ax.set_xlabel('time from start (s)')
    ax.set_ylabel('running r.m.s. (m/s²)')
    ax.set_title(f'ISO 2631-1 running r.m.s. (Wk, {tau_s:g} s); MTVV is its maximum')
    ax.legend(fontsize=7, loc='upper left', ncol=2)
    ax.grid(alpha=0.3)
    fig.subplots_adjust(left=0.07, right=0.98, top=0.88, bottom=0.16)
    return _png(fig)


def spectrogram_png(y: ArrayLike, fs: float, *, f_max_hz: float = 50.0,
                    title: str = 'Neonate vertical acceleration') -> bytes:
    """Spectrogram (Hann, 2 s segments, 50 % overlap), dB re 1 (m/s^2)^2/Hz, to f_max."""
    y = np.asarray(y, dtype=float)
    nperseg = int(min(max(16, round(2.0 * fs)), max(16, y.size)))
    f, t, sxx = scipy.signal.spectrogram(y, fs=fs, window='hann', nperseg=nperseg,
                                         noverlap=nperseg // 2, detrend='constant')
    band = f <= min(f_max_hz, fs / 2.0)
    fig = _figure(figsize=(10, 3.2))
    ax = fig.subplots()
    mesh = ax.pcolormesh(t, f[band], 10.0 * np.log10(np.maximum(sxx[band], 1e-12)),
                         shading='auto', cmap='viridis')
    fig.colorbar(mesh, ax=ax, label='dB re 1 (m/s²)²/Hz')
    ax.set_xlabel('time from start (s)')
    ax.set_ylabel('frequency (Hz)')
    ax.set_title(f'{title}: spectrogram (Hann, {nperseg / fs:g} s segments, 50 % overlap)')
    fig.subplots_adjust(left=0.07, right=1.0, top=0.88, bottom=0.16)
    return _png(fig)
