"""
The replay's three PSD figures, as the paper's Figs. 6, 7 and 8.

NPTS vertical, NPTS pitch and neonate vertical acceleration PSDs: the prediction, the
measured IMU when the bag has one (its pitch acceleration from the gyro), the floor input
for the vertical ones, and the Welch settings and the dB distance in the legend and a note.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from npts_ros.report.plots import PsdCurve, plot_psd
from npts_ros.report.spectra import (
    COMPARISON_BAND_HZ,
    RecordPsd,
    log_psd_rmse_db,
    pitch_acc_psd_from_rate,
)

#: Plot files and what they show (the paper's Figs. 6, 7, 8).
PLOTS = {
    'npts_vertical': 'psd_npts_vertical.png',
    'npts_pitch': 'psd_npts_pitch.png',
    'neonate_vertical': 'psd_neonate_vertical.png',
}
#: Right end of the plots' frequency axis, Hz (or Nyquist, if lower).
PLOT_MAX_HZ = 50.0

_VERTICAL = 'PSD ((m/s²)²/Hz)'
# name, predicted row, measured key, measured row, measured from the gyro rate, title, ylabel,
# with the floor input
_FIGURES = (
    ('npts_vertical', 1, 'npts', 0, False, 'NPTS acceleration PSD in vertical direction',
     _VERTICAL, True),
    ('npts_pitch', 2, 'npts', 1, True, 'NPTS angular acceleration PSD in pitch direction',
     'PSD ((rad/s²)²/Hz)', False),
    ('neonate_vertical', 3, 'neonate', 0, False,
     'Neonate acceleration PSD in vertical direction', _VERTICAL, True),
)


def plot_replay_psds(out: Path, spectra: RecordPsd, measured: Mapping[str, RecordPsd], *,
                     floor_topic: str, measured_topics: Mapping[str, str]) -> list[Path]:
    """
    Draw the three figures into ``out`` (:data:`PLOTS`); returns their paths.

    :param spectra: the predictions' record PSD (rows floor z, npts z, npts pitch, neonate z).
    :param measured: measured key -> its record PSD (rows vertical acc., pitch rate).
    :param floor_topic: the floor IMU topic, for the legend.
    :param measured_topics: measured key -> its topic, for the legend.
    """
    f_max = min(PLOT_MAX_HZ, spectra.fs / 2.0)
    note = (f'Welch: Hann, nperseg {spectra.nperseg}, 50 % overlap, {spectra.segments} '
            f'segments, fs {spectra.fs:.2f} Hz, resolution {spectra.resolution_hz:.3f} Hz; '
            f'RMSE of 10 log10 PSD over {COMPARISON_BAND_HZ[0]}-{COMPARISON_BAND_HZ[1]} Hz')
    floor = PsdCurve(spectra.f_hz, spectra.psd[0], f'floor input ({floor_topic})',
                     {'color': '0.6', 'linewidth': 0.8, 'linestyle': '--'})
    paths = []
    for name, index, key, m_index, from_rate, title, ylabel, with_floor in _FIGURES:
        curves = [PsdCurve(spectra.f_hz, spectra.psd[index], 'predicted (model)',
                           {'color': 'C0', 'linewidth': 1.3})]
        psd_m = measured.get(key)
        if psd_m is not None:
            density = psd_m.psd[m_index]
            if from_rate:
                density = pitch_acc_psd_from_rate(psd_m.f_hz, density)
            rmse = log_psd_rmse_db(spectra.f_hz, spectra.psd[index], psd_m.f_hz, density)
            curves.append(PsdCurve(
                psd_m.f_hz, density,
                f'measured ({measured_topics[key]}{", from gyro" if from_rate else ""}'
                f'), RMSE {rmse:.1f} dB', {'color': 'C3', 'linewidth': 1.0}))
        if with_floor:
            curves.append(floor)
        paths.append(plot_psd(out / PLOTS[name], curves, title=title, ylabel=ylabel,
                              f_max_hz=f_max, note=note))
    return paths
