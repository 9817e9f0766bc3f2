"""
The whole-record PSD of an offline replay's predictions, or why there is none.

:class:`PredictedRecord` takes the predictions block by block as the replay makes them and
keeps only what the report needs of the whole record (counts, first and last stamp, the
pitch acceleration's sums and peak, :class:`~npts_ros.report.spectra.StreamingRecordPsd`):
memory bounded for any record length. :func:`predicted_spectra` is the same for a record in
hand.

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
from npts_ros.imu.samples import NS_PER_S
from npts_ros.report.metrics import PredictedPsd
from npts_ros.report.spectra import RecordPsd, StreamingRecordPsd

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


class PredictedRecord:
    """
    What the report needs of all the predictions, taken as they come (module docstring).

    ``samples`` predictions so far; :attr:`duration_s`, :attr:`pitch_rms`,
    :attr:`pitch_peak` the whole record's (the pitch acceleration ``outputs[:, 1]``,
    rad/s^2: the r.m.s. from a running sum of squares, equal to ``sqrt(mean(x^2))`` to
    rounding); :meth:`spectra` the record PSD of :data:`CHANNELS`.
    """

    def __init__(self) -> None:
        self.samples = 0
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self._pitch_sum2 = 0.0
        self._pitch_peak = 0.0
        self._psd = StreamingRecordPsd(len(CHANNELS))

    def push(self, pred: Predictions) -> None:
        """Take the next predictions of the record."""
        if not len(pred):
            return
        if self.first_ns is None:
            self.first_ns = int(pred.stamp_ns[0])
        self.last_ns = int(pred.stamp_ns[-1])
        self.samples += len(pred)
        pitch = pred.outputs[:, 1]
        self._pitch_sum2 += float(np.sum(pitch ** 2))
        self._pitch_peak = max(self._pitch_peak, float(np.max(np.abs(pitch))))
        self._psd.push(pred.stamp_ns, np.column_stack(
            [pred.floor[:, 0], pred.outputs[:, 0], pred.outputs[:, 1], pred.outputs[:, 2]]))

    @property
    def duration_s(self) -> float:
        """First to last prediction, s (0 for fewer than two)."""
        if self.samples < 2 or self.first_ns is None or self.last_ns is None:
            return 0.0
        return float(self.last_ns - self.first_ns) / NS_PER_S

    @property
    def pitch_rms(self) -> float | None:
        """R.m.s. of the predicted pitch acceleration, rad/s^2 (None: no prediction)."""
        return math.sqrt(self._pitch_sum2 / self.samples) if self.samples else None

    @property
    def pitch_peak(self) -> float | None:
        """Largest ``|pitch acceleration|``, rad/s^2 (None: no prediction)."""
        return self._pitch_peak if self.samples else None

    @property
    def stamp_rate_hz(self) -> float:
        """The stamps' long-run rate (:func:`~npts_ros.imu.stamps.analyse_stamps`'s), Hz."""
        return self._psd.stamp_rate_hz if self.samples > 2 else math.nan

    def spectra(self, fs: float, top_mode_hz: float) -> PredictedSpectra:
        """
        Record PSD of the predictions: rows :data:`CHANNELS`.

        :param fs: their sample rate, Hz.
        :param top_mode_hz: the model's highest natural frequency, Hz.
        """
        info = PredictedPsd(shown=False, channels=CHANNELS, units=UNITS)
        if not self.samples or not math.isfinite(fs):
            return PredictedSpectra(dataclasses.replace(info, reason='no predictions'), None,
                                    ())
        nyquist = fs / 2.0
        if nyquist <= top_mode_hz:
            reason = (
                f'sample rate {fs:.2f} Hz: the Nyquist frequency {nyquist:.2f} Hz is below the '
                f"model's natural frequencies (up to {top_mode_hz:.2f} Hz), so the record "
                'cannot contain the band where the NPTS and the neonate respond (e.g. the ~9 '
                'Hz mode); no spectrum or PSD peak is given rather than a misleading one')
            return PredictedSpectra(dataclasses.replace(info, reason=reason), None, (reason,))
        warnings: tuple[str, ...] = ()
        choice = self._psd.choice()
        if choice.note:
            info = dataclasses.replace(info, note=choice.note)
            warnings = (f'PSD: {choice.note}',)
        if choice.nperseg is None:
            return PredictedSpectra(dataclasses.replace(info, reason=choice.note), None,
                                    warnings)
        spectra = self._psd.result(fs)
        if spectra is None:
            reason = 'no contiguous run at the sample rate is long enough'
            return PredictedSpectra(dataclasses.replace(info, reason=reason), None, warnings)
        return PredictedSpectra(dataclasses.replace(info, shown=True,
                                                    settings=spectra.settings()),
                                spectra, warnings)


def predicted_spectra(pred: Predictions, fs: float, top_mode_hz: float) -> PredictedSpectra:
    """:meth:`PredictedRecord.spectra` of the predictions ``pred`` (all of a record)."""
    record = PredictedRecord()
    record.push(pred)
    return record.spectra(fs, top_mode_hz)
