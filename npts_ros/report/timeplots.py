"""
The report's time figures as PNG bytes: acceleration histories, running r.m.s., spectrogram.

Times in s from the first prediction; accelerations in m/s^2 (vertical, gravity removed);
the running r.m.s. is ISO 2631-1 6.3.1's (Wk weighted, linear, tau = 1 s) with the Annex B
caution zone for the stated exposure drawn as bands (below / caution / above). The PNGs
carry no metadata (no software name or address), so a report embedding them stays free of
any link. matplotlib is imported by the first figure drawn (its import takes ~0.5 s), so
importing this module costs nothing. The curves come from the decimated state of
:mod:`npts_ros.report.timeseries` (every sample of a short record; of a long one a min/max
envelope and averaged spectrogram columns, which the figure then says under its axes).
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from npts_ros.vibration.display import duration_text

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Zone band colours: below, in and above the caution zone.
ZONE_COLOURS = ('#d8f0d8', '#fbe8b8', '#f6cccc')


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


def _decimation_note(fig: Figure, what: str | None) -> None:
    """Say under the axes that the curves are decimated (None: every sample is drawn)."""
    if what:         # bottom right: clear of the centred axis label
        fig.text(0.99, 0.005, what, fontsize=6.5, color='0.3', ha='right', va='bottom')


def time_history_png(channels: Mapping[str, tuple[ArrayLike, ArrayLike]], *,
                     decimated: str | None = None) -> bytes:
    """
    One panel per channel (name -> (time s, vertical acceleration m/s^2)).

    :param channels: the points to draw (every sample, or a min/max envelope:
        :class:`~npts_ros.report.timeseries.Envelope`).
    :param decimated: the note saying how the envelope was decimated (None: not).
    """
    fig = _figure(figsize=(10, 2.0 * len(channels)))
    axes = fig.subplots(len(channels), 1, sharex=True, squeeze=False)
    for ax, (name, (t, y)) in zip(axes[:, 0], channels.items()):
        ax.plot(np.asarray(t, dtype=float), np.asarray(y, dtype=float), linewidth=0.5,
                color='C0')
        ax.set_ylabel(f'{name}\n(m/s²)')
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel('time from start (s)')
    fig.suptitle('Vertical acceleration (gravity removed)')
    fig.subplots_adjust(left=0.09, right=0.98, top=0.93, bottom=0.22 / len(channels))
    _decimation_note(fig, decimated)
    return _png(fig)


def running_rms_png(channels: Mapping[str, tuple[ArrayLike, ArrayLike]], *,
                    zone_bounds: Sequence[float] | None, exposure_h: float,
                    tau_s: float = 1.0, decimated: str | None = None) -> bytes:
    """
    The running r.m.s. (``tau_s``) of each channel's Wk-weighted acceleration, m/s^2, with
    zones.

    :param channels: name -> (time s, running r.m.s. m/s^2), the points to draw
        (:class:`~npts_ros.report.timeseries.RunningRms`).
    :param zone_bounds: the caution zone (lower, upper), m/s^2, for ``exposure_h`` hours.
    :param decimated: the note saying how the envelope was decimated (None: not).
    """
    fig = _figure(figsize=(10, 3.2))
    ax = fig.subplots()
    top = 0.0
    for i, (name, (t, rr)) in enumerate(channels.items()):
        rr = np.asarray(rr, dtype=float)
        if rr.size:
            ax.plot(np.asarray(t, dtype=float), rr, linewidth=0.8, color=f'C{i}', label=name)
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
    _decimation_note(fig, decimated)
    return _png(fig)


def spectrogram_png(f_hz: ArrayLike, t_s: ArrayLike, sxx: ArrayLike, *, segment_s: float,
                    title: str = 'Neonate vertical acceleration',
                    decimated: str | None = None) -> bytes:
    """
    Spectrogram (Hann, ``segment_s`` segments, 50 % overlap), dB re 1 (m/s^2)^2/Hz.

    :param f_hz: (nf,) the bins drawn, Hz; :param t_s: (nt,) column times, s;
    :param sxx: (nf, nt) density, (m/s^2)^2/Hz
        (:class:`~npts_ros.report.timeseries.Spectrogram`).
    :param decimated: the note saying how columns were averaged (None: not).
    """
    sxx = np.asarray(sxx, dtype=float)
    fig = _figure(figsize=(10, 3.2))
    ax = fig.subplots()
    mesh = ax.pcolormesh(np.asarray(t_s, dtype=float), np.asarray(f_hz, dtype=float),
                         10.0 * np.log10(np.maximum(sxx, 1e-12)), shading='auto',
                         cmap='viridis')
    fig.colorbar(mesh, ax=ax, label='dB re 1 (m/s²)²/Hz')
    ax.set_xlabel('time from start (s)')
    ax.set_ylabel('frequency (Hz)')
    ax.set_title(f'{title}: spectrogram (Hann, {segment_s:g} s segments, 50 % overlap)')
    fig.subplots_adjust(left=0.07, right=1.0, top=0.88, bottom=0.16)
    _decimation_note(fig, decimated)
    return _png(fig)
