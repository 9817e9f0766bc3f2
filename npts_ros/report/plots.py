"""
PSD figures in the style of the paper's Figs. 6-8 (matplotlib, Agg backend).

matplotlib is imported inside :func:`plot_psd`, so importing this module (or
:mod:`npts_ros.report`) does not load it: a replay with ``--no-plots`` never pays for it.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from npts_ros.atomic import write_atomically


@dataclasses.dataclass(frozen=True)
class PsdCurve:
    """One curve of a PSD plot: axis (Hz), density, legend label, matplotlib style."""

    f_hz: NDArray[np.float64]
    psd: NDArray[np.float64]
    label: str
    style: Mapping[str, Any] = dataclasses.field(default_factory=dict)


def plot_psd(path: str | os.PathLike[str], curves: Sequence[PsdCurve], *, title: str,
             ylabel: str, f_max_hz: float, f_min_hz: float = 0.0,
             note: str | None = None) -> Path:
    """
    Draw PSD curves like the paper's Figs. 6-8: linear frequency, logarithmic density.

    :param path: PNG to write.
    :param curves: curves in legend order (zero or negative densities are not drawn).
    :param title: figure title.
    :param ylabel: density axis label with its unit.
    :param f_max_hz: right end of the frequency axis, Hz.
    :param f_min_hz: left end, Hz.
    :param note: small text under the axes (settings, caveats).
    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 4.2), dpi=110)
    ax = fig.add_subplot()
    for curve in curves:
        keep = (curve.f_hz >= f_min_hz) & (curve.f_hz <= f_max_hz) & (curve.psd > 0)
        ax.semilogy(curve.f_hz[keep], curve.psd[keep], label=curve.label, **dict(curve.style))
    ax.set_xlim(f_min_hz, f_max_hz)
    ax.set_xlabel('frequency (Hz)')
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which='both', alpha=0.3)
    if curves:
        ax.legend(fontsize='small')
    if note:
        fig.text(0.01, 0.01, note, fontsize=6.5, color='0.3')
    # fixed margins: tight_layout measured every text to place them, half the figure's time
    fig.subplots_adjust(left=0.13, right=0.97, top=0.92, bottom=0.17 if note else 0.12)
    path = Path(path)
    kind = path.suffix.lstrip('.').lower()
    return write_atomically(path, lambda temporary: fig.savefig(
        temporary, format=kind if kind in ('png', 'svg', 'pdf') else 'png'))
