"""
Closed-loop estimation, ROS-free: the Kalman correction of the model by an NPTS IMU.

:mod:`~npts_ros.estimation.kalman` (the steady-state filter), :mod:`~npts_ros.estimation.
npts_imu` (the NPTS IMU through the input stage), :mod:`~npts_ros.estimation.aligned` (the
two streams aligned by stamp, bounded wait, open-loop fallback; batch twin), :mod:`~npts_ros.
estimation.clock` (the measured IMUs' stamps judged against the floor's clock, their clock
offsets estimated from the surge cross spectrum).
"""

from npts_ros.estimation.aligned import AlignedKalman, KalmanConfig, KalmanOutputs, kalman_batch
from npts_ros.estimation.kalman import (
    MEASUREMENT_NAMES,
    KalmanFilter,
    NoiseLevels,
    SteadyStateGain,
    density_from_variance,
    design_gain,
    measurement_rows,
)
from npts_ros.estimation.npts_imu import NptsImuStream

__all__ = [
    'AlignedKalman',
    'KalmanConfig',
    'KalmanFilter',
    'KalmanOutputs',
    'MEASUREMENT_NAMES',
    'NoiseLevels',
    'NptsImuStream',
    'SteadyStateGain',
    'density_from_variance',
    'design_gain',
    'kalman_batch',
    'measurement_rows',
]
