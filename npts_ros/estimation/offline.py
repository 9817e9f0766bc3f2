"""
The Kalman correction of an offline replay: the record's predictions and its NPTS IMU.

:func:`kalman_replay` runs :class:`~npts_ros.estimation.aligned.AlignedKalman` (the live filter,
as the node runs it) fed the whole record over the estimator's predictions and the NPTS IMU's
rows, and returns the filtered predictions (the same columns; the neonate column is the filtered
estimate) with the open-loop neonate beside them, and the figures for ``metrics.json``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from npts_ros.config import Settings
from npts_ros.estimation.aligned import AlignedKalman, KalmanOutputs
from npts_ros.estimation.kalman import innovation_statistics
from npts_ros.estimation.clock import GROSS_OFFSET_S, batch_offset, gated_record, surge_of
from npts_ros.estimation.live import offset_settings
from npts_ros.estimation.settings import kalman_config
from npts_ros.estimator import Predictions
from npts_ros.imu.samples import ImuArrays
from npts_ros.imu.stamps import analyse_stamps
from npts_ros.physics.model import mass_matrix, state_space

#: The column ``predicted.csv`` adds in kalman mode.
OPEN_LOOP_COLUMN = 'neonate_z_acc_open_loop'


@dataclasses.dataclass(frozen=True)
class MeasuredClock:
    """
    A measured IMU's clock over a record: the rows ``kept`` (stamps judged against the
    floor's), the ``refused`` count per reason, the offset ``estimate`` (None: too short or
    incoherent) and the offset ``applied_s`` (s).
    """

    kept: NDArray[np.bool_]
    refused: dict[str, int]
    estimate: object
    applied_s: float
    setting: float | None

    def summary(self, warn_s: float) -> dict[str, object]:
        """For ``metrics.json``: the setting, the estimate, what was applied, a warning."""
        est = self.estimate
        warning = None
        if est is not None:
            off = est.offset_s  # type: ignore[attr-defined]
            std = est.std_s  # type: ignore[attr-defined]
            if abs(off - self.applied_s) > max(warn_s, 3.0 * std):
                warning = f'{est.text("clock")}, not compensated'  # type: ignore[attr-defined]
            elif abs(off) > GROSS_OFFSET_S:
                warning = f'{est.text("clock")}: a gross offset, compensated'  # type: ignore
        return {'setting': 'auto' if self.setting is None else self.setting,
                'estimate': None if est is None else est.as_dict(),  # type: ignore
                'applied_s': self.applied_s, 'refused': self.refused, 'warning': warning,
                'note': 'offset_s: the IMU\'s stamps run this far ahead of the floor IMU\'s '
                        '(surge cross-spectral phase slope, docs/kalman_and_options.md)'}


def measured_clock(source: str, arrays: ImuArrays, times: NDArray[np.int64],
                   pred: Predictions, settings: Settings) -> MeasuredClock:
    """The clock of the ``source`` IMU (``npts``, ``neonate``) over a record at ``times``."""
    e = settings.estimator
    setting = offset_settings(settings)[source]
    kept, refused = gated_record(times, pred.stamp_ns)
    x_m = float(settings.values()['estimation.npts_x_m']) if source == 'npts' else 0.0
    if np.count_nonzero(kept) > 2 and len(pred):
        stamps, surge = surge_of(times[kept], arrays.linear_acceleration[kept],
                                 arrays.angular_velocity[kept], rotation=e.mounting,
                                 position_m=(x_m, 0.0, 0.0),
                                 gravity_cutoff_hz=e.gravity_cutoff_hz)
        estimate, applied = batch_offset(pred.stamp_ns, pred.floor[:, 2], stamps, surge,
                                         setting)
    else:
        estimate, applied = None, setting or 0.0
    return MeasuredClock(kept, refused, estimate, applied, setting)


@dataclasses.dataclass(frozen=True)
class KalmanReplay:
    """Filtered ``predictions``, the open-loop neonate (k,), and the ``summary`` figures."""

    predictions: Predictions
    open_loop_neonate: NDArray[np.float64]
    summary: dict[str, object]


def kalman_replay(pred: Predictions, npts: ImuArrays | None, settings: Settings, *,
                  period_s: float, floor: ImuArrays | None = None,
                  time_source: str = 'header') -> KalmanReplay:
    """
    Filter ``pred`` with the NPTS IMU ``npts`` (None: no such topic, open loop throughout).

    :param period_s: the estimator's period, s.
    :param floor: floor IMU rows (their covariances give default noise levels).
    """
    e = settings.estimator
    system = state_space(settings.params, imu_x_m=e.imu_position_m[0],
                         surge_moment=e.surge_moment)  # type: ignore[arg-type]
    floor_fs = 1.0 / period_s
    config = kalman_config(settings, floor=floor, floor_fs=floor_fs)
    noise = config.noise
    clock: dict[str, object] | None = None
    if npts is not None and len(npts) > 2:
        times = npts.time_ns(time_source)
        measured = measured_clock('npts', npts, times, pred, settings)
        clock = measured.summary(float(settings.values()['validation.offset_warn_s']))
        kept = measured.kept
        times = times[kept]
        npts_fs = analyse_stamps(times).rate_hz if len(times) > 2 else math.nan
        config = dataclasses.replace(config, npts_offset_s=measured.applied_s)
        # the live filter fed the whole record: the NPTS IMU first, then the floor
        filt = AlignedKalman(system, config, hold=e.hold, mass=mass_matrix(settings.params))
        filt.push_npts(times, npts.linear_acceleration[kept], npts.angular_velocity[kept],
                       accel_covariance=npts.linear_acceleration_covariance0[kept],
                       gyro_covariance=npts.angular_velocity_covariance0[kept])
        out = KalmanOutputs.concatenate([
            filt.push_floor(pred.stamp_ns, pred.floor, pred.outputs, period_s), filt.flush()])
        noise = filt.noise
        statistics = innovation_statistics(out.innovation[out.corrected],
                                           filt.innovation_covariance(period_s))
    else:
        statistics = None
        npts_fs = math.nan
        out = KalmanOutputs(pred.stamp_ns, pred.outputs, pred.outputs,
                            np.zeros(len(pred), dtype=bool), np.full((len(pred), 2), np.nan),
                            ('no NPTS IMU in the bag: open loop throughout',))
    innovation = out.innovation[out.corrected]
    summary: dict[str, object] = {
        'mode': 'kalman', 'npts_topic': settings.values()['estimation.npts_topic'],
        'npts_rate_hz': npts_fs if math.isfinite(npts_fs) else None,
        'corrected_samples': int(np.count_nonzero(out.corrected)),
        'uncorrected_samples': int(np.count_nonzero(~out.corrected)),
        'innovation_rms': ([float(x) for x in np.sqrt(np.mean(innovation ** 2, axis=0))]
                           if len(innovation) else None),
        'innovation_names': ['npts_z_acc', 'npts_pitch_rate'],
        'noise_densities': dataclasses.asdict(noise),
        'npts_clock': clock,
        'innovation_statistics': statistics,
        'events': list(out.events),
    }
    filtered = Predictions(stamp_ns=out.stamp_ns, floor=pred.floor, outputs=out.outputs)
    return KalmanReplay(filtered, out.open_loop[:, 2], summary)
