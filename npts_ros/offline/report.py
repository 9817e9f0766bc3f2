"""
The replay's ``report.html``: the time figures of its predictions, its PSD plots, metrics.

:func:`replay_time_figures` draws the acceleration histories, the 1 s running r.m.s. with
the caution zone bands of the neonate's exposure (m/s^2) and the neonate's spectrogram
(:mod:`npts_ros.report.timeplots`); :func:`write_replay_report` embeds them and the PSD plots
already written (:mod:`npts_ros.offline.figures`) in :func:`npts_ros.report.html.render_report`,
with the metrics document the replay wrote. Times count from the first prediction, s.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from npts_ros.estimator import Predictions
from npts_ros.imu.samples import NS_PER_S
from npts_ros.report.html import REPORT_HTML, Figure, write_report
from npts_ros.report.metrics import ReplayMetrics
from npts_ros.report.timeplots import running_rms_png, spectrogram_png, time_history_png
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


def replay_time_figures(metrics: ReplayMetrics, predictions: Predictions, *,
                        which: tuple[str, ...] = TIME_FIGURES) -> list[Figure]:
    """The report's time figures ``which`` of ``predictions`` (none for fewer than two)."""
    figures: list[Figure] = []
    fs = metrics.sample_rate_hz
    if len(predictions) > 1 and np.isfinite(fs):
        t = (predictions.stamp_ns - predictions.stamp_ns[0]).astype(float) / NS_PER_S
        channels = {'floor': predictions.floor[:, 0], 'NPTS': predictions.outputs[:, 0],
                    'neonate': predictions.outputs[:, 2]}
        if 'time' in which:
            figures.append(Figure('time', 'Acceleration time histories',
                                  'Vertical acceleration of the floor (the IMU, gravity removed) '
                                  'and as predicted for the NPTS and the neonate, m/s^2.',
                                  time_history_png(t, channels)))
        neonate = metrics.exposure_indices.channels.get('neonate')
        exposure_h = metrics.exposure_indices.exposure_s / 3600.0
        if 'running_rms' in which:
            figures.append(Figure(
                'running_rms', 'Running r.m.s. (1 s) and caution zones',
                f'ISO 2631-1 6.3.1 running r.m.s. of the Wk-weighted acceleration; the bands '
                f'are the Annex B caution zone for {duration_text(exposure_h * 3600.0)}'
                f'{_basis(metrics)} (exposure indices for the neonate, not a health verdict).',
                running_rms_png(t, channels, fs, exposure_h=exposure_h,
                                zone_bounds=neonate.rms_bounds if neonate else None,
                                tau_s=float(metrics.settings.get('metrics.tau_s', 1.0)))))
        if 'spectrogram' in which and len(predictions) >= 32:
            figures.append(Figure('spectrogram', 'Spectrogram of the neonate acceleration',
                                  'Power spectral density over time, dB re 1 (m/s^2)^2/Hz.',
                                  spectrogram_png(predictions.outputs[:, 2], fs)))
    return figures
