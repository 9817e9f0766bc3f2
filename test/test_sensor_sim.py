"""Tests of npts_ros.sim.sensor against REP 145 facts, scipy rotations and Welch PSDs."""

import numpy as np
import pytest
from scipy import signal
from scipy.spatial.transform import Rotation

from npts_ros.errors import InputError, ParameterError
from npts_ros.sim.sensor import gravity_in_vehicle_frame, simulate_imu

G = 9.80665
QUIET = dict(accel_noise_density=0.0, gyro_noise_density=0.0)


def still(n, fs=200.0):
    """Times and zero motion for n samples at fs."""
    return np.arange(n) / fs, np.zeros((n, 3)), np.zeros((n, 3))


def test_sensor_at_rest_z_up_reads_plus_g_on_z():
    t, acc, gyro = still(20000)
    imu = simulate_imu(t, acc, gyro, seed=1)  # typical MEMS noise by default
    sigma = np.sqrt(imu.linear_acceleration_covariance0[0] / t.size)
    np.testing.assert_allclose(imu.linear_acceleration.mean(axis=0), [0.0, 0.0, G],
                               atol=5 * sigma)
    np.testing.assert_allclose(imu.angular_velocity.mean(axis=0), 0.0,
                               atol=5 * np.sqrt(imu.angular_velocity_covariance0[0] / t.size))
    np.testing.assert_array_equal(imu.header_stamp_s, t)


def test_mounting_with_sensor_y_up_puts_gravity_on_plus_y():
    # Sensor turned +90 deg about the vehicle x axis: sensor y points up, sensor z right.
    mount = Rotation.from_euler('x', 90, degrees=True).as_matrix()
    t, acc, gyro = still(10)
    gyro[:, 1] = 0.1  # vehicle pitch rate (about vehicle +y = sensor -z)
    imu = simulate_imu(t, acc, gyro, vehicle_from_sensor=mount, **QUIET)
    np.testing.assert_allclose(imu.linear_acceleration, np.tile([0.0, G, 0.0], (10, 1)),
                               atol=1e-12)
    np.testing.assert_allclose(imu.angular_velocity, np.tile([0.0, 0.0, -0.1], (10, 1)),
                               atol=1e-12)


def test_arbitrary_mounting_matches_scipy_rotation():
    rotation = Rotation.from_euler('zyx', [30.0, -20.0, 50.0], degrees=True)
    rng = np.random.default_rng(0)
    t = np.arange(50) / 100.0
    acc, gyro = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    imu = simulate_imu(t, acc, gyro, vehicle_from_sensor=rotation.as_matrix(), **QUIET)
    # Sensor-frame vector = inverse mounting rotation applied to the vehicle-frame vector.
    expected_force = rotation.inv().apply(acc + [0.0, 0.0, G])
    np.testing.assert_allclose(imu.linear_acceleration, expected_force, atol=1e-12)
    np.testing.assert_allclose(imu.angular_velocity, rotation.inv().apply(gyro), atol=1e-12)


def test_vehicle_tilt_tilts_gravity_rep_103_signs():
    roll, pitch = 0.05, 0.1  # left side up, nose down
    # Reaction to gravity is +g up in the world; in the vehicle frame it is R^T [0, 0, g]
    # with R = Rz Ry(pitch) Rx(roll), scipy's intrinsic 'ZYX'.
    attitude = Rotation.from_euler('ZYX', [0.0, pitch, roll])
    expected = attitude.inv().apply([0.0, 0.0, G])
    assert expected[0] < 0  # nose down: the x axis points partly down
    t, acc, gyro = still(4)
    imu = simulate_imu(t, acc, gyro, roll_rad=np.full(4, roll), pitch_rad=np.full(4, pitch),
                       **QUIET)
    np.testing.assert_allclose(imu.linear_acceleration, np.tile(expected, (4, 1)), atol=1e-12)
    np.testing.assert_allclose(gravity_in_vehicle_frame(roll, pitch), -expected, atol=1e-12)


def test_biases_add_in_the_sensor_frame():
    mount = Rotation.from_euler('z', 90, degrees=True).as_matrix()
    t, acc, gyro = still(5)
    acc[:, 0] = 1.0  # 1 m/s^2 forward -> sensor -y when sensor x points left
    imu = simulate_imu(t, acc, gyro, vehicle_from_sensor=mount, accel_bias=[0.1, 0.2, 0.3],
                       gyro_bias=0.01, **QUIET)
    np.testing.assert_allclose(imu.linear_acceleration, np.tile([0.1, -0.8, G + 0.3], (5, 1)),
                               atol=1e-12)
    np.testing.assert_allclose(imu.angular_velocity, 0.01, atol=1e-15)


@pytest.mark.parametrize('fs', [200.0, 400.0])
def test_noise_density_is_the_one_sided_welch_level(fs):
    accel_density, gyro_density = 2e-3, 3e-4
    t, acc, gyro = still(2 ** 17, fs)
    imu = simulate_imu(t, acc, gyro, accel_noise_density=accel_density,
                       gyro_noise_density=gyro_density, seed=3)
    for data, density, variance in (
            (imu.linear_acceleration, accel_density, imu.linear_acceleration_covariance0[0]),
            (imu.angular_velocity, gyro_density, imu.angular_velocity_covariance0[0])):
        f, psd = signal.welch(data, fs=fs, nperseg=1024, axis=0)
        inner = (f > 0) & (f < 0.5 * fs)
        # ~255 averaged segments x ~500 bins: the mean level is known to < 1 %.
        np.testing.assert_allclose(psd[inner].mean(axis=0), density ** 2, rtol=0.03)
        low, high = inner & (f < 0.25 * fs), inner & (f >= 0.25 * fs)
        np.testing.assert_allclose(psd[low].mean(axis=0), psd[high].mean(axis=0), rtol=0.05)
        # Per-sample variance density^2 fs / 2 (white over 0..fs/2).
        assert variance == pytest.approx(density ** 2 * fs / 2, rel=1e-12)
        np.testing.assert_allclose(data.var(axis=0), variance, rtol=0.03)


def test_stamp_jitter_has_the_requested_std():
    fs, jitter = 200.0, 2e-4
    t, acc, gyro = still(100000, fs)
    imu = simulate_imu(t, acc, gyro, stamp_jitter_s=jitter, seed=4, **QUIET)
    error = imu.header_stamp_s - t
    assert np.std(error) == pytest.approx(jitter, rel=0.02)
    assert abs(np.mean(error)) < 5 * jitter / np.sqrt(t.size)
    assert np.all(np.diff(imu.header_stamp_s) > 0)
    np.testing.assert_allclose(imu.linear_acceleration[:, 2], G)  # values untouched


def test_sample_jitter_samples_the_motion_at_the_true_instants():
    fs, jitter = 400.0, 2e-4
    t = np.arange(40000) / fs
    acc = np.zeros((t.size, 3))
    acc[:, 2] = 0.5 * np.sin(2 * np.pi * 10.0 * t)  # 10 Hz heave, 0.5 m/s^2
    imu = simulate_imu(t, acc, np.zeros_like(acc), sample_jitter_s=jitter, seed=5, **QUIET)
    assert np.std(imu.header_stamp_s - t) == pytest.approx(jitter, rel=0.02)
    # The stamps are the true instants here: the reading is the sine at the stamp.
    expected = G + 0.5 * np.sin(2 * np.pi * 10.0 * imu.header_stamp_s)
    np.testing.assert_allclose(imu.linear_acceleration[:, 2], expected, atol=1e-6)
    # and not the sine at the nominal time (error ~ 0.5 * 2 pi 10 * jitter = 6e-3 m/s^2).
    assert np.abs(imu.linear_acceleration[:, 2] - G - acc[:, 2]).max() > 1e-3


def test_seed_is_deterministic_and_streams_are_independent():
    t, acc, gyro = still(1000)
    first = simulate_imu(t, acc, gyro, stamp_jitter_s=1e-4, seed=9)
    again = simulate_imu(t, acc, gyro, stamp_jitter_s=1e-4, seed=9)
    np.testing.assert_array_equal(first.linear_acceleration, again.linear_acceleration)
    np.testing.assert_array_equal(first.header_stamp_s, again.header_stamp_s)
    # Switching the gyro noise off leaves the accelerometer draws unchanged.
    quiet_gyro = simulate_imu(t, acc, gyro, stamp_jitter_s=1e-4, gyro_noise_density=0.0,
                              seed=9)
    np.testing.assert_array_equal(first.linear_acceleration, quiet_gyro.linear_acceleration)
    np.testing.assert_array_equal(quiet_gyro.angular_velocity, 0.0)
    other = simulate_imu(t, acc, gyro, seed=10)
    assert not np.allclose(first.linear_acceleration, other.linear_acceleration)


def test_bad_inputs_and_parameters_are_rejected():
    t, acc, gyro = still(10)
    with pytest.raises(ParameterError, match='vehicle_from_sensor: expected a rotation'):
        simulate_imu(t, acc, gyro, vehicle_from_sensor=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ParameterError, match='vehicle_from_sensor: expected a finite'):
        simulate_imu(t, acc, gyro, vehicle_from_sensor=np.eye(2))
    with pytest.raises(InputError, match=r'linear_acc: expected finite values of shape'):
        simulate_imu(t, acc[:5], gyro)
    with pytest.raises(InputError, match='t_s'):
        simulate_imu(t[::-1], acc, gyro)
    with pytest.raises(ParameterError, match='stamp_jitter_s: expected <= 0.1'):
        simulate_imu(t, acc, gyro, stamp_jitter_s=1e-3)
    with pytest.raises(ParameterError, match='accel_noise_density'):
        simulate_imu(t, acc, gyro, accel_noise_density=-1.0)
