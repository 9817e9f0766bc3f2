"""IMU model: what a strapdown IMU reports for a given true motion (for ``synth``).

:func:`simulate_imu` turns the true linear acceleration and angular velocity of the sensor
point, expressed in the REP 103 vehicle frame (x forward, y left, z up, gravity removed),
into the samples a MEMS IMU would publish in a sensor_msgs/Imu:

- specific force in the sensor frame, f = R^T (a - g_v) + b_a + n_a (m/s^2): the
  accelerometer measures the reaction to gravity, so a sensor at rest with z up reads
  +9.81 m/s^2 on z (REP 145). g_v is gravity in the vehicle frame for the vehicle's roll
  and pitch (REP 103 angles, level by default);
- angular velocity in the sensor frame, w = R^T w_v + b_g + n_g (rad/s);
- header stamps: the instants the samples were taken plus a stamping error, rounded to
  integer ns (the times in here are float seconds; the result is
  :class:`~npts_ros.imu.samples.ImuArrays`, whose receive times are the header stamps and
  whose covariances[0] are the white-noise variances).

R = ``vehicle_from_sensor`` (3, 3) is the mounting rotation: its columns are the sensor
axes written in the vehicle frame (a vector v_s in sensor axes is R v_s in vehicle axes).
Biases b are constant vectors in the sensor frame. Noise n is Gaussian, white and
independent per axis; its level is a noise density in the datasheet convention: the
one-sided PSD (as scipy.signal.welch, scaling='density') is density^2 from 0 to fs/2, so
the per-sample variance is density^2 fs / 2, fs = 1 / median period of ``t_s``. (Kalibr's
"continuous-time" densities sigma_c are two-sided, per-sample variance sigma_c^2 fs:
multiply those by sqrt(2) to use them here.)

Sample timing: the samples are nominally taken at ``t_s``. With ``sample_jitter_s`` > 0
the true instants are t_s + N(0, sample_jitter_s^2) and the true motion is interpolated
there (cubic spline); with ``stamp_jitter_s`` > 0 the header stamp is the true instant
plus N(0, stamp_jitter_s^2) (driver and transport latency). Both are limited to a tenth
of the shortest sample period so that stamps stay in order.

Left out on purpose: bias drift, scale-factor and cross-axis errors, quantisation,
saturation and the sensor's internal low-pass filter.

Example, from :mod:`npts_ros.sim.road` floor motion::

    imu = simulate_imu(motion.t_s, motion.linear_acceleration(), motion.angular_velocity(),
                       pitch_rad=motion.floor_pitch_rad, seed=1)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import interpolate

from npts_ros.errors import InputError, ParameterError
from npts_ros.imu.gravity import STANDARD_GRAVITY_MPS2
from npts_ros.imu.samples import NS_PER_S, ImuArrays

__all__ = [
    'TYPICAL_ACCEL_NOISE_DENSITY',
    'TYPICAL_GYRO_NOISE_DENSITY',
    'gravity_in_vehicle_frame',
    'simulate_imu',
]

#: Accelerometer noise density of a typical consumer MEMS IMU, (m/s^2)/sqrt(Hz):
#: 175 micro-g/sqrt(Hz), the order of e.g. the Bosch BMI088 datasheet figure.
TYPICAL_ACCEL_NOISE_DENSITY = 175e-6 * STANDARD_GRAVITY_MPS2
#: Gyroscope noise density of a typical consumer MEMS IMU, (rad/s)/sqrt(Hz):
#: 0.014 deg/s/sqrt(Hz), the order of e.g. the Bosch BMI088 datasheet figure.
TYPICAL_GYRO_NOISE_DENSITY = float(np.deg2rad(0.014))

# Largest timing jitter (std) allowed, as a fraction of the shortest sample period.
_MAX_JITTER_FRACTION = 0.1


def _rotation(name: str, matrix: ArrayLike | None) -> NDArray[np.float64]:
    """Validate a proper rotation matrix (orthonormal, det +1); identity if None."""
    if matrix is None:
        return np.eye(3)
    rotation = np.asarray(matrix, dtype=float)
    if rotation.shape != (3, 3) or not np.all(np.isfinite(rotation)):
        raise ParameterError(f'{name}: expected a finite (3, 3) matrix, got shape '
                             f'{rotation.shape}')
    error = np.abs(rotation.T @ rotation - np.eye(3)).max()
    if error > 1e-6 or np.linalg.det(rotation) < 0.0:
        raise ParameterError(
            f'{name}: expected a rotation (R^T R = I, det = +1), got max |R^T R - I| = '
            f'{error:.2g} and det = {np.linalg.det(rotation):.3g}')
    return rotation


def _vector3(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """Return a finite scalar or (3,) value as a (3,) vector."""
    vector = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(vector)):
        raise ParameterError(f'{name}: expected finite values, got {value!r}')
    return vector


def _non_negative(name: str, value: float) -> float:
    """Return ``value`` as float if finite and >= 0, else raise ParameterError."""
    number = float(value)
    if not np.isfinite(number) or number < 0.0:
        raise ParameterError(f'{name}: expected a finite value >= 0, got {value!r}')
    return number


def _samples(name: str, values: ArrayLike | None, shape: tuple[int, ...]) -> NDArray:
    """Validate an input array of a given shape (zeros if None)."""
    if values is None:
        return np.zeros(shape)
    array = np.asarray(values, dtype=float)
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise InputError(f'{name}: expected finite values of shape {shape}, got '
                         f'shape {array.shape}')
    return array


def gravity_in_vehicle_frame(
    roll_rad: ArrayLike,
    pitch_rad: ArrayLike,
    *,
    gravity_mps2: float = STANDARD_GRAVITY_MPS2,
) -> NDArray[np.float64]:
    """Return gravity (m/s^2) in the vehicle frame for its roll and pitch, (n, 3).

    Attitude world_from_vehicle = Rz(yaw) Ry(pitch) Rx(roll) (REP 103: roll about +x,
    pitch about +y, nose down positive), so g_v = R^T [0, 0, -g] =
    g [sin(pitch), -cos(pitch) sin(roll), -cos(pitch) cos(roll)]; yaw does not matter.

    :param roll_rad: roll angles (rad), left side up positive.
    :param pitch_rad: pitch angles (rad), nose down positive.
    :param gravity_mps2: magnitude of gravity (m/s^2).
    """
    roll, pitch = np.broadcast_arrays(np.asarray(roll_rad, dtype=float),
                                      np.asarray(pitch_rad, dtype=float))
    return float(gravity_mps2) * np.stack(
        [np.sin(pitch), -np.cos(pitch) * np.sin(roll), -np.cos(pitch) * np.cos(roll)],
        axis=-1)


def simulate_imu(
    t_s: ArrayLike,
    linear_acc: ArrayLike,
    angular_velocity: ArrayLike,
    *,
    vehicle_from_sensor: ArrayLike | None = None,
    gravity_mps2: float = STANDARD_GRAVITY_MPS2,
    roll_rad: ArrayLike | None = None,
    pitch_rad: ArrayLike | None = None,
    accel_noise_density: float = TYPICAL_ACCEL_NOISE_DENSITY,
    accel_bias: ArrayLike = 0.0,
    gyro_noise_density: float = TYPICAL_GYRO_NOISE_DENSITY,
    gyro_bias: ArrayLike = 0.0,
    sample_jitter_s: float = 0.0,
    stamp_jitter_s: float = 0.0,
    seed: int | np.random.Generator = 0,
    topic: str = '',
    frame_id: str = '',
) -> ImuArrays:
    """Return what an IMU reports for the given true motion (module docstring).

    :param t_s: nominal sample times (s), (n,), strictly increasing (regular or not).
    :param linear_acc: true linear acceleration of the sensor point, vehicle frame,
        gravity removed (m/s^2), (n, 3).
    :param angular_velocity: true angular velocity, vehicle frame (rad/s), (n, 3).
    :param vehicle_from_sensor: mounting rotation (3, 3); identity if None.
    :param gravity_mps2: magnitude of gravity (m/s^2), >= 0.
    :param roll_rad: vehicle roll angle (rad), (n,); level if None.
    :param pitch_rad: vehicle pitch angle (rad, nose down positive), (n,); level if None.
    :param accel_noise_density: accelerometer white noise density ((m/s^2)/sqrt(Hz)).
    :param accel_bias: accelerometer bias, sensor frame (m/s^2), scalar or (3,).
    :param gyro_noise_density: gyroscope white noise density ((rad/s)/sqrt(Hz)).
    :param gyro_bias: gyroscope bias, sensor frame (rad/s), scalar or (3,).
    :param sample_jitter_s: std of the true sampling instants about ``t_s`` (s).
    :param stamp_jitter_s: std of the header stamp about the true instant (s).
    :param seed: seed or numpy Generator; four independent streams (sample jitter, stamp
        jitter, accelerometer noise, gyroscope noise) are always drawn, so changing one
        level leaves the other draws unchanged.
    :param topic: topic name of the result.
    :param frame_id: ``header.frame_id`` of the result.
    :return: the IMU samples, in the order of ``t_s``: header stamps in integer ns, no
        orientation, the per-axis white-noise variances of the accelerometer and the
        gyroscope in ``linear_acceleration_covariance0`` and
        ``angular_velocity_covariance0`` (the diagonal of the covariances).
    """
    t = np.asarray(t_s, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise InputError(f't_s: expected >= 2 finite, strictly increasing times, got '
                         f'shape {t.shape}')
    n = t.size
    acc = _samples('linear_acc', linear_acc, (n, 3))
    gyro = _samples('angular_velocity', angular_velocity, (n, 3))
    roll = _samples('roll_rad', roll_rad, (n,))
    pitch = _samples('pitch_rad', pitch_rad, (n,))
    rotation = _rotation('vehicle_from_sensor', vehicle_from_sensor)
    gravity = _non_negative('gravity_mps2', gravity_mps2)
    accel_density = _non_negative('accel_noise_density', accel_noise_density)
    gyro_density = _non_negative('gyro_noise_density', gyro_noise_density)
    sample_jitter = _non_negative('sample_jitter_s', sample_jitter_s)
    stamp_jitter = _non_negative('stamp_jitter_s', stamp_jitter_s)
    shortest = float(np.diff(t).min())
    for name, jitter in (('sample_jitter_s', sample_jitter), ('stamp_jitter_s', stamp_jitter)):
        if jitter > _MAX_JITTER_FRACTION * shortest:
            raise ParameterError(
                f'{name}: expected <= {_MAX_JITTER_FRACTION:g} of the shortest sample '
                f'period ({_MAX_JITTER_FRACTION * shortest:.3g} s), got {jitter:g} s')

    sample_rng, stamp_rng, accel_rng, gyro_rng = np.random.default_rng(seed).spawn(4)
    instants = t + sample_jitter * sample_rng.standard_normal(n)
    truth = np.column_stack([acc, gyro, roll, pitch])
    if sample_jitter > 0.0:
        truth = interpolate.make_interp_spline(t, truth, k=3, axis=0)(instants)
    acc, gyro, roll, pitch = truth[:, :3], truth[:, 3:6], truth[:, 6], truth[:, 7]

    fs = 1.0 / float(np.median(np.diff(t)))   # the simulation's own uniform grid, not stamps
    accel_variance = accel_density ** 2 * fs / 2.0
    gyro_variance = gyro_density ** 2 * fs / 2.0
    specific_force_vehicle = acc - gravity_in_vehicle_frame(roll, pitch,
                                                            gravity_mps2=gravity)
    # Row vectors: v_s = R^T v_v is v_v @ R.
    specific_force = (specific_force_vehicle @ rotation + _vector3('accel_bias', accel_bias)
                      + np.sqrt(accel_variance) * accel_rng.standard_normal((n, 3)))
    angular = (gyro @ rotation + _vector3('gyro_bias', gyro_bias)
               + np.sqrt(gyro_variance) * gyro_rng.standard_normal((n, 3)))
    stamp_s = instants + stamp_jitter * stamp_rng.standard_normal(n)
    return ImuArrays.create(
        np.round(stamp_s * NS_PER_S).astype(np.int64), specific_force, angular, topic=topic,
        frame_id=frame_id, angular_velocity_covariance0=gyro_variance,
        linear_acceleration_covariance0=accel_variance)
