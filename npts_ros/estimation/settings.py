"""
The Kalman correction's settings from the params file (``estimation.*``, config/schema.py).

Noise densities left at 0 come from the IMU messages' covariances when those are set (the
per-sample variance ``sigma^2`` at ``fs`` is the one-sided density ``sqrt(2 sigma^2 / fs)``),
else from a typical MEMS IMU (:mod:`npts_ros.sim.sensor`). The NPTS IMU's are taken by the
filter itself from its first rows, once their rate is known
(:attr:`~npts_ros.estimation.aligned.KalmanConfig.npts_noise_from_covariance`), so the live
node and the replay decide them alike.
"""

from __future__ import annotations

import math

import numpy as np

from npts_ros.config import Settings
from npts_ros.estimation.aligned import KalmanConfig
from npts_ros.estimation.kalman import NoiseLevels, density_from_variance
from npts_ros.imu.samples import ImuArrays

#: ``estimation.mode`` values.
MODES = ('open_loop', 'kalman')


def _density(given: float, covariance: np.ndarray | None, fs: float,
             typical: float) -> float:
    """The setting if > 0, else from the median positive covariance[0], else typical."""
    if given > 0.0:
        return given
    if covariance is not None and len(covariance) and math.isfinite(fs):
        positive = covariance[covariance > 0.0]
        if len(positive):
            return density_from_variance(float(np.median(positive)), fs)
    return typical


def kalman_config(settings: Settings, *, floor: ImuArrays | None = None,
                  floor_fs: float = math.nan) -> KalmanConfig:
    """
    The :class:`KalmanConfig` of ``settings``; the covariances of ``floor`` (samples at
    ``floor_fs`` Hz) fill the floor densities left at 0, the NPTS IMU's own covariances
    those of the NPTS IMU (in the filter).
    """
    v = settings.values()
    typical = NoiseLevels()
    noise = NoiseLevels(
        floor_accel=_density(float(v['estimation.floor_accel_noise']),
                             None if floor is None else floor.linear_acceleration_covariance0,
                             floor_fs, typical.floor_accel),
        floor_gyro=_density(float(v['estimation.floor_gyro_noise']),
                            None if floor is None else floor.angular_velocity_covariance0,
                            floor_fs, typical.floor_gyro),
        npts_accel=_density(float(v['estimation.npts_accel_noise']), None, math.nan,
                            typical.npts_accel),
        npts_gyro=_density(float(v['estimation.npts_gyro_noise']), None, math.nan,
                           typical.npts_gyro),
        model_heave=float(v['estimation.model_heave_noise']),
        model_pitch=float(v['estimation.model_pitch_noise']))
    e = settings.estimator
    return KalmanConfig(noise=noise, npts_rotation=e.mounting,
                        npts_position_m=(float(v['estimation.npts_x_m']), 0.0, 0.0),
                        max_wait_s=float(v['estimation.max_wait_s']),
                        gap_factor=e.gap_factor, gravity_cutoff_hz=e.gravity_cutoff_hz,
                        npts_noise_from_covariance=(
                            float(v['estimation.npts_accel_noise']) <= 0.0,
                            float(v['estimation.npts_gyro_noise']) <= 0.0))
