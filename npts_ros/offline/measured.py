"""
Measured against predicted: the bag's ``npts/imu`` and ``neonate/imu`` beside the model.

When a bag has IMUs at the stretcher's centre of mass and the manikin's chest (the paper's
road test), each is rotated into the vehicle frame (the floor IMU's mounting, or its own from
gravity with ``--mounting auto``), gravity is removed as for the floor IMU, and its vertical
channel gets the ISO 2631-1 figures, the r.m.s. difference in time from the prediction and
a whole-record PSD compared with the predicted one (dB distance of the log PSDs over
:data:`~npts_ros.report.spectra.COMPARISON_BAND_HZ`); the gyro's pitch rate is compared with
the predicted pitch acceleration as ``(2 pi f)^2 S_rate``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from npts_ros.config import Settings
from npts_ros.estimator import Predictions
from npts_ros.imu import GRAVITY_CUTOFF_HZ, estimate_mounting, remove_gravity
from npts_ros.imu.samples import NS_PER_S, ImuArrays
from npts_ros.imu.stamps import analyse_stamps
from npts_ros.report.metrics import (
    Comparison,
    MeasuredChannel,
    MeasuredTooShort,
    PitchComparison,
    VerticalComparison,
)
from npts_ros.report.spectra import (
    COMPARISON_BAND_HZ,
    RecordPsd,
    choose_nperseg,
    contiguous_runs,
    log_psd_rmse_db,
    pitch_acc_psd_from_rate,
    psd_peak_hz,
    record_psd,
)
from npts_ros.vibration import wbv_metrics

#: Measured IMU topic -> key in the report, with the default settings (:func:`measured_roles`).
MEASURED_KEYS = {'npts/imu': 'npts', 'neonate/imu': 'neonate'}


def measured_roles(settings: Settings) -> dict[str, str]:
    """The measured IMU topics of the settings, as the node subscribes them: topic -> key
    (``estimation.npts_topic`` -> ``npts``, ``validation.neonate_topic`` -> ``neonate``;
    an empty topic is none)."""
    used = settings.values()
    names = {str(used['estimation.npts_topic']).lstrip('/'): 'npts',
             str(used['validation.neonate_topic']).lstrip('/'): 'neonate'}
    names.pop('', None)
    return names
#: Column of ``Predictions.outputs`` each measured key is compared with (vertical acc.).
_PREDICTED_OUTPUT = {'npts': 0, 'neonate': 2}
#: Row of the predicted record PSD (floor z, npts z, npts pitch, neonate z) for each key.
_PREDICTED_PSD_ROW = {'npts': 1, 'neonate': 3}
_PITCH_PSD_ROW = 2



class MeasuredTopic:
    """A measured IMU topic being read: its chunks, kept whole for its PSD."""

    def __init__(self, key: str, topic: str) -> None:
        """``key`` ``'npts'`` or ``'neonate'``; ``topic`` the stored name."""
        self.key, self.topic = key, topic
        self.chunks: list[ImuArrays] = []


@dataclasses.dataclass(frozen=True)
class MeasuredAnalysis:
    """Per measured key its figures, the comparison with the predictions, and its PSD."""

    measured: dict[str, MeasuredChannel | MeasuredTooShort]
    comparison: Comparison
    psds: dict[str, RecordPsd]


def analyse_measured(topics: Sequence[MeasuredTopic], pred: Predictions,
                     spectra: RecordPsd | None, *, time_source: str,
                     rotation: NDArray[np.float64] | None) -> MeasuredAnalysis:
    """
    Figures of each measured topic read and their comparison with the predictions.

    :param topics: the measured topics (those without samples are left out).
    :param pred: all predictions of the replay.
    :param spectra: the predictions' record PSD (rows floor z, npts z, npts pitch, neonate
        z), None when none is shown: then no measured PSD is compared either.
    :param time_source: sample times of the measured topics.
    :param rotation: vehicle_from_sensor of the floor IMU, used for every topic; None: each
        topic's own mounting from gravity (``--mounting auto``).
    """
    measured: dict[str, MeasuredChannel | MeasuredTooShort] = {}
    entries: dict[str, VerticalComparison | PitchComparison] = {}
    psds: dict[str, RecordPsd] = {}
    for item in topics:
        if not item.chunks:
            continue
        arrays = ImuArrays.concatenate(item.chunks)
        times = arrays.time_ns(time_source)
        fs_m = analyse_stamps(times).rate_hz if len(times) > 2 else math.nan
        if len(arrays) < 3 or not math.isfinite(fs_m):
            measured[item.key] = MeasuredTooShort(item.topic, len(arrays),
                                                  'too few increasing stamps')
            continue
        if rotation is None:
            estimate = estimate_mounting(item.chunks[0].linear_acceleration)
            used, mount = estimate.rotation, estimate.summary()
        else:
            used, mount = rotation, 'as the floor IMU'
        forces = remove_gravity(arrays.linear_acceleration @ used.T, fs=fs_m,
                                cutoff_hz=GRAVITY_CUTOFF_HZ)
        vertical = forces[:, 2]
        pitch_rate = (arrays.angular_velocity @ used.T)[:, 1]
        time_rmse = _time_rmse(pred.stamp_ns, pred.outputs[:, _PREDICTED_OUTPUT[item.key]],
                               times, vertical)
        psd_m = (None if spectra is None else
                 _measured_psd(times, np.column_stack([vertical, pitch_rate]), fs_m, spectra))
        peak: float | None = None
        pitch_peak: float | None = None
        if psd_m is not None and spectra is not None:
            psds[item.key] = psd_m
            peak = psd_peak_hz(psd_m.f_hz, psd_m.psd[0])
            entries[f'{item.key}_z_acc'] = VerticalComparison(
                measured_topic=item.topic,
                psd_rmse_db=log_psd_rmse_db(spectra.f_hz,
                                            spectra.psd[_PREDICTED_PSD_ROW[item.key]],
                                            psd_m.f_hz, psd_m.psd[0]),
                time_rmse=time_rmse)
            if item.key == 'npts':
                pitch_acc = pitch_acc_psd_from_rate(psd_m.f_hz, psd_m.psd[1])
                pitch_peak = psd_peak_hz(psd_m.f_hz, pitch_acc)
                entries['npts_pitch_acc'] = PitchComparison(
                    measured_topic=item.topic, measured_from='gyro pitch rate PSD x (2 pi f)^2',
                    psd_rmse_db=log_psd_rmse_db(spectra.f_hz, spectra.psd[_PITCH_PSD_ROW],
                                                psd_m.f_hz, pitch_acc))
        measured[item.key] = MeasuredChannel(
            topic=item.topic, samples=len(arrays), sample_rate_hz=fs_m, mounting=mount,
            channel='vertical acceleration, gravity removed as for the floor IMU',
            iso=wbv_metrics(vertical, fs_m, weighting='k'), time_rmse=time_rmse,
            psd_peak_hz=peak, psd=psd_m.settings() if psd_m is not None else None,
            pitch_psd_peak_hz=pitch_peak)
    return MeasuredAnalysis(measured, Comparison(COMPARISON_BAND_HZ, entries), psds)


def _measured_psd(times: NDArray[np.int64], series: NDArray[np.float64], fs: float,
                  spectra: RecordPsd) -> RecordPsd | None:
    """The measured record PSD, with the predicted one's segment length at the same rate."""
    longest = max(b - a for a, b, _ in contiguous_runs(times))
    same_rate = abs(fs / spectra.fs - 1.0) <= 0.01
    nperseg = spectra.nperseg if same_rate else choose_nperseg(longest).nperseg
    if nperseg is None or longest < nperseg:
        return None
    return record_psd(times, series, fs=fs, nperseg=nperseg)


def _time_rmse(pred_ns: NDArray[np.int64], predicted: NDArray[np.float64],
               meas_ns: NDArray[np.int64], measured: NDArray[np.float64]) -> float | None:
    """R.m.s. of predicted minus measured (interpolated to the prediction times), m/s^2."""
    if not len(pred_ns) or len(meas_ns) < 2:
        return None
    order = np.argsort(meas_ns, kind='stable')
    t0 = int(pred_ns[0])
    tp = (pred_ns - t0) / NS_PER_S
    tm = (meas_ns[order] - t0) / NS_PER_S
    inside = (tp >= tm[0]) & (tp <= tm[-1])
    if not np.any(inside):
        return None
    values = np.interp(tp[inside], tm, measured[order])
    return float(np.sqrt(np.mean((predicted[inside] - values) ** 2)))


def validate_measured(topics: Sequence[MeasuredTopic], pred: Predictions, settings: Settings,
                      *, period_s: float, time_source: str) -> dict[str, object] | None:
    """
    The model validation of the live node (:mod:`npts_ros.estimation.validation`) over the
    whole record: the NPTS IMU (``estimation.npts_topic``) and the neonate IMU
    (``validation.neonate_topic``) against the *open-loop* predictions ``pred`` at
    ``period_s``; None when the bag has neither. The figures for ``metrics.json``.
    """
    from npts_ros.estimation.validation import ModelValidation, validation_config
    names = measured_roles(settings)
    found = [(names[item.topic.lstrip('/')], item) for item in topics
             if item.chunks and item.topic.lstrip('/') in names]
    if not found or not len(pred) or not math.isfinite(period_s):
        return None
    from npts_ros.estimation.offline import measured_clock
    config = validation_config(settings)
    clocks, rows = {}, []
    for source, item in found:
        arrays = ImuArrays.concatenate(item.chunks)
        times = arrays.time_ns(time_source)  # type: ignore[arg-type]
        clocks[source] = clock = measured_clock(source, arrays, times, pred, settings)
        rows.append((source, times[clock.kept], arrays.linear_acceleration[clock.kept],
                     arrays.angular_velocity[clock.kept]))
    check = ModelValidation(dataclasses.replace(
        config, offsets_s={s: c.applied_s for s, c in clocks.items()}))
    for source, times, acc, gyro in rows:
        check.push_measured(source, times, acc, gyro)
    check.push_predictions(pred.stamp_ns, pred.outputs, period_s)
    check.flush()
    summary = check.summary()
    summary['topics'] = {source: item.topic for source, item in found}
    summary['clock_offsets'] = {s: c.summary(config.offset_warn_s) for s, c in clocks.items()}
    summary['offset_warn_s'] = config.offset_warn_s
    return summary
