"""
The replay's ``report.html``: the time figures of its predictions, its PSD plots, metrics.

:func:`replay_time_figures` draws, from the decimated state the replay kept
(:class:`~npts_ros.report.timeseries.TimeRecord`: bounded for any record length), the
acceleration histories, the 1 s running r.m.s. with
the caution zone bands of the neonate's exposure (m/s^2) and the neonate's spectrogram
(:mod:`npts_ros.report.timeplots`); :func:`write_replay_report` embeds them and the PSD plots
already written (:mod:`npts_ros.offline.figures`) in :func:`npts_ros.report.html.render_report`,
with the metrics document the replay wrote. Times count from the first prediction, s.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from npts_ros.report.html import REPORT_HTML, Figure, write_report
from npts_ros.report.metrics import ReplayMetrics
from npts_ros.report.timeplots import running_rms_png, spectrogram_png, time_history_png
from npts_ros.report.timeseries import Envelope, TimeRecord
from npts_ros.vibration.display import duration_text

_PSD_TITLES = {
    'psd_npts_vertical.png': 'PSD: NPTS vertical acceleration (paper Fig. 6)',
    'psd_npts_pitch.png': 'PSD: NPTS pitch acceleration (paper Fig. 7)',
    'psd_neonate_vertical.png': 'PSD: neonate vertical acceleration (paper Fig. 8)',
}


def write_replay_report(out: Path, metrics: ReplayMetrics, time_figures: Sequence[Figure],
                        psd_plots: Sequence[Path]) -> Path:
    """Write ``out/report.html`` with :func:`replay_time_figures` and the PSD plots."""
    figures = list(time_figures)
    for path in psd_plots:
        title = _PSD_TITLES.get(path.name, path.stem)
        figures.append(Figure(path.stem, title, f'{title}: Welch PSD ({path.name}).',
                              path.read_bytes()))
    return write_report(out / REPORT_HTML, metrics.to_json(), figures)


def _basis(metrics: ReplayMetrics) -> str:
    """', the transport as recorded' or ', a stated daily exposure' (the zones' basis)."""
    return (', a stated daily exposure' if metrics.exposure_indices.basis == 'stated'
            else ', the transport as recorded')


#: The report's time figures, in their order.
TIME_FIGURES = ('time', 'running_rms', 'spectrogram')


def replay_time_figures(metrics: ReplayMetrics, record: TimeRecord | None, *,
                        which: tuple[str, ...] = TIME_FIGURES) -> list[Figure]:
    """
    The report's time figures ``which`` of the predictions' decimated state ``record``
    (none for fewer than two predictions, or without a rate).
    """
    figures: list[Figure] = []
    if record is None or record.samples < 2 or not np.isfinite(record.fs):
        return figures
    if 'time' in which:
        envelope = record.history
        figures.append(Figure('time', 'Acceleration time histories',
                              'Vertical acceleration of the floor (the IMU, gravity removed) '
                              'and as predicted for the NPTS and the neonate, m/s^2.',
                              time_history_png(record.histories(),
                                               decimated=_envelope_note(envelope))))
    neonate = metrics.exposure_indices.channels.get('neonate')
    exposure_h = metrics.exposure_indices.exposure_s / 3600.0
    if 'running_rms' in which:
        figures.append(Figure(
            'running_rms', 'Running r.m.s. (1 s) and caution zones',
            f'ISO 2631-1 6.3.1 running r.m.s. of the Wk-weighted acceleration; the bands '
            f'are the Annex B caution zone for {duration_text(exposure_h * 3600.0)}'
            f'{_basis(metrics)} (exposure indices for the neonate, not a health verdict).',
            running_rms_png(record.running_rms(), exposure_h=exposure_h,
                            zone_bounds=neonate.rms_bounds if neonate else None,
                            tau_s=record.tau_s,
                            decimated=_envelope_note(record.running.envelope))))
    spectrogram = record.spectrogram.result() if 'spectrogram' in which \
        and record.samples >= 32 else None
    if spectrogram is not None:
        f_hz, t_s, sxx, nperseg = spectrogram
        width = record.spectrogram.width
        hop_s = (nperseg - nperseg // 2) / record.fs
        note = (f'drawn decimated: each column the mean of {width} segments (one every '
                f'{width * hop_s:.3g} s)' if width > 1 else None)
        figures.append(Figure('spectrogram', 'Spectrogram of the neonate acceleration',
                              'Power spectral density over time, dB re 1 (m/s^2)^2/Hz.',
                              spectrogram_png(f_hz, t_s, sxx, segment_s=nperseg / record.fs,
                                              decimated=note)))
    return figures


def _envelope_note(envelope: Envelope) -> str | None:
    """What the figure says of a decimated envelope (None: every sample drawn)."""
    if not envelope.decimated:
        return None
    return (f'drawn decimated: min and max of each {envelope.width} samples '
            f'(of {envelope.samples}), peaks kept')
