"""
The whole-record PSD of an offline replay's predictions, or why there is none.

The paper's Welch settings (1000-point Hann segments, 50 % overlap) over the record's
contiguous runs, or ``samples // 4`` points for a short record (noted); none when the
Nyquist frequency lies below the model's natural frequencies (the record cannot contain the
band where the NPTS and the neonate respond) or no run is long enough.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from npts_ros.estimator import Predictions
from npts_ros.report.metrics import PredictedPsd
from npts_ros.report.spectra import (
    RecordPsd,
    choose_nperseg,
    contiguous_runs,
    record_psd,
)

#: Rows of the predicted record PSD.
CHANNELS = ('floor_z_acc', 'npts_z_acc', 'npts_pitch_acc', 'neonate_z_acc')
#: Their density units.
UNITS = ('(m/s^2)^2/Hz', '(m/s^2)^2/Hz', '(rad/s^2)^2/Hz', '(m/s^2)^2/Hz')


@dataclasses.dataclass(frozen=True)
class PredictedSpectra:
    """What metrics.json says of the PSD, the PSD itself (None: none), and warnings."""

    info: PredictedPsd
    spectra: RecordPsd | None
    warnings: tuple[str, ...]


def predicted_spectra(pred: Predictions, fs: float, top_mode_hz: float) -> PredictedSpectra:
    """
    Record PSD of the predictions: rows :data:`CHANNELS`.

    :param pred: all predictions.
    :param fs: their sample rate, Hz.
    :param top_mode_hz: the model's highest natural frequency, Hz.
    """
    info = PredictedPsd(shown=False, channels=CHANNELS, units=UNITS)
    if not len(pred) or not math.isfinite(fs):
        return PredictedSpectra(dataclasses.replace(info, reason='no predictions'), None, ())
    nyquist = fs / 2.0
    if nyquist <= top_mode_hz:
        reason = (
            f'sample rate {fs:.2f} Hz: the Nyquist frequency {nyquist:.2f} Hz is below the '
            f"model's natural frequencies (up to {top_mode_hz:.2f} Hz), so the record cannot "
            'contain the band where the NPTS and the neonate respond (e.g. the ~9 Hz mode); '
            'no spectrum or PSD peak is given rather than a misleading one')
        return PredictedSpectra(dataclasses.replace(info, reason=reason), None, (reason,))
    warnings: tuple[str, ...] = ()
    runs = contiguous_runs(pred.stamp_ns)
    longest = max(b - a for a, b, _ in runs)
    choice = choose_nperseg(longest)
    if choice.note:
        info = dataclasses.replace(info, note=choice.note)
        warnings = (f'PSD: {choice.note}',)
    if choice.nperseg is None:
        return PredictedSpectra(dataclasses.replace(info, reason=choice.note), None, warnings)
    series = np.column_stack([pred.floor[:, 0], pred.outputs[:, 0], pred.outputs[:, 1],
                              pred.outputs[:, 2]])
    spectra = record_psd(pred.stamp_ns, series, fs=fs, nperseg=choice.nperseg, runs=runs)
    if spectra is None:
        reason = 'no contiguous run at the sample rate is long enough'
        return PredictedSpectra(dataclasses.replace(info, reason=reason), None, warnings)
    return PredictedSpectra(dataclasses.replace(info, shown=True, settings=spectra.settings()),
                            spectra, warnings)
