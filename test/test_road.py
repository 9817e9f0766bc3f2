"""Tests of npts_ros.sim.road against ISO 8608 numbers, analytic mechanics and scipy."""

import numpy as np
import pytest
from scipy import linalg, signal

from npts_ros.errors import InputError, ParameterError
from npts_ros.sim import halfcar, road

# ISO 8608:2016 class geometric means of Gd(n0), typed here from the standard (m^3).
ISO_CLASSES_M3 = {'A': 16e-6, 'B': 64e-6, 'C': 256e-6, 'D': 1024e-6, 'E': 4096e-6,
                  'F': 16384e-6, 'G': 65536e-6, 'H': 262144e-6}
VAN = halfcar.AMBULANCE_VAN


def iso_gd(n, road_class):
    """ISO 8608 fitted PSD, typed independently: Gd(n0) (n / 0.1)^-2 (m^3)."""
    return ISO_CLASSES_M3[road_class] * (np.asarray(n) / 0.1) ** -2.0


def log_errors(measured, expected):
    """Return (mean, rms) of log10(measured / expected)."""
    error = np.log10(measured / expected)
    return float(np.mean(error)), float(np.sqrt(np.mean(error ** 2)))


def test_class_table_is_iso_8608():
    assert dict(road.ISO8608_GD_N0_M3) == pytest.approx(ISO_CLASSES_M3, rel=1e-12)
    assert road.ISO8608_N0_CYCLES_PER_M == 0.1
    assert road.ISO8608_WAVINESS == 2.0
    # Gd(1 cycle/m) of class C: 256e-6 * (1/0.1)^-2 = 2.56e-6 m^3.
    assert road.iso8608_psd(1.0, 'C') == pytest.approx(2.56e-6, rel=1e-12)
    assert road.iso8608_psd([0.1], 'b')[0] == pytest.approx(64e-6, rel=1e-12)


def test_unknown_class_and_bad_frequency_are_parameter_errors():
    with pytest.raises(ParameterError, match="road_class: expected one of A, B.*got 'Z'"):
        road.iso8608_psd(1.0, 'Z')
    with pytest.raises(ParameterError, match='n_cycles_per_m'):
        road.iso8608_psd(0.0, 'A')


@pytest.mark.parametrize('road_class', ['B', 'C'])
def test_spatial_profile_psd_matches_iso_class(road_class):
    profile = road.road_profile(road_class=road_class, length_m=4000.0, seed=3)
    n, psd = signal.welch(profile.elevation_m, fs=1.0 / profile.dx_m, nperseg=2 ** 14)
    band = (n >= 0.05) & (n <= 2.0)
    mean_error, rms_error = log_errors(psd[band], iso_gd(n[band], road_class))
    assert abs(mean_error) < 0.02  # < 5 % bias over 0.05..2 cycles/m
    assert rms_error < 0.08
    # Variance = integral of Gd over the 0.011..2.83 cycles/m band (analytic, w = 2).
    low, high = road.ISO8608_BAND_CYCLES_PER_M
    variance = ISO_CLASSES_M3[road_class] * 0.01 * (1.0 / low - 1.0 / high)
    assert np.var(profile.elevation_m) == pytest.approx(variance, rel=0.02)


def test_profile_interpolation_is_exact_on_grid_and_bounded():
    profile = road.road_profile(road_class='C', length_m=100.0, seed=1)
    np.testing.assert_allclose(profile.at(profile.x_m[10:20]), profile.elevation_m[10:20],
                               atol=1e-15)
    with pytest.raises(InputError, match='position_m'):
        profile.at([profile.x_m[-1] + 1.0])


def test_tyre_input_psd_in_time_is_gd_of_f_over_v_over_v():
    fs, speed_kmh = 200.0, 70.0
    motion = halfcar.synthesize_floor_motion(duration_s=200.0, fs=fs, road_class='C',
                                          speed_kmh=speed_kmh, seed=5)
    v = speed_kmh / 3.6
    f, psd = signal.welch(motion.road_front_m, fs=fs, nperseg=4096)
    band = (f >= 0.5) & (f <= 40.0)
    mean_error, rms_error = log_errors(psd[band], iso_gd(f[band] / v, 'C') / v)
    assert abs(mean_error) < 0.02
    assert rms_error < 0.08
    np.testing.assert_allclose(motion.speed_mps, v, rtol=1e-12)


def test_rear_tyre_sees_front_profile_delayed_by_wheelbase_over_speed():
    fs, delay_samples = 200.0, 40
    v = VAN.wheelbase_m * fs / delay_samples  # the delay L / v is 40 samples exactly
    motion = halfcar.synthesize_floor_motion(duration_s=10.0, fs=fs, speed_kmh=3.6 * v,
                                          seed=2)
    np.testing.assert_allclose(motion.road_rear_m[delay_samples:],
                               motion.road_front_m[:-delay_samples], atol=1e-9)
    assert np.std(motion.road_front_m) > 1e-3


def test_road_band_is_capped_below_nyquist():
    fs = 50.0
    motion = halfcar.synthesize_floor_motion(duration_s=60.0, fs=fs, speed_kmh=70.0, seed=1)
    f, psd = signal.welch(motion.road_front_m, fs=fs, nperseg=1024)
    # No road content above 0.4 fs (= 20 Hz): spline leakage only, > 5 decades down.
    assert psd[f > 0.45 * fs].max() < 1e-5 * psd[(f > 1.0) & (f < 15.0)].min()


def half_car_energy(q, r, params):
    """Potential energy (J) of the half-car written from its geometry (second formulation).

    q = [body z (m), pitch (rad, REP 103 nose down +), front axle z, rear axle z],
    r = [road front, road rear]. A body point at x forward of the CoM is at z - x pitch.
    """
    z, pitch, z_front, z_rear = q
    front_body = z - params.cg_to_front_axle_m * pitch
    rear_body = z + params.cg_to_rear_axle_m * pitch
    return 0.5 * (params.front_spring_n_per_m * (front_body - z_front) ** 2
                  + params.rear_spring_n_per_m * (rear_body - z_rear) ** 2
                  + params.front_tyre_n_per_m * (z_front - r[0]) ** 2
                  + params.rear_tyre_n_per_m * (z_rear - r[1]) ** 2)


def hessian(func, x, step=1e-3):
    """Central-difference Hessian (exact up to rounding for a quadratic form)."""
    x = np.asarray(x, dtype=float)
    size = x.size
    result = np.empty((size, size))
    eye = np.eye(size) * step
    for i in range(size):
        for j in range(size):
            result[i, j] = (func(x + eye[i] + eye[j]) - func(x + eye[i] - eye[j])
                            - func(x - eye[i] + eye[j]) + func(x - eye[i] - eye[j]))
    return result / (4.0 * step ** 2)


def test_half_car_matrices_match_the_energy_formulation():
    full = hessian(lambda v: half_car_energy(v[:4], v[4:], VAN), np.zeros(6))
    np.testing.assert_allclose(VAN.stiffness_matrix(), full[:4, :4], rtol=1e-6, atol=1e-3)
    # Road forcing: generalised force -dV/dq = -(d2V/dq dr) r.
    np.testing.assert_allclose(VAN.input_matrix()[:, :2], -full[:4, 4:], rtol=1e-6,
                               atol=1e-3)
    # Dampers: same deflection geometry as the springs, dissipation instead of energy.
    dampers = halfcar.HalfCar(front_spring_n_per_m=VAN.front_damper_ns_per_m,
                           rear_spring_n_per_m=VAN.rear_damper_ns_per_m,
                           front_tyre_n_per_m=1.0, rear_tyre_n_per_m=1.0)
    dissipation = hessian(lambda v: half_car_energy(v, [0.0, 0.0], dampers), np.zeros(4))
    dissipation -= np.diag([0.0, 0.0, 1.0, 1.0])
    np.testing.assert_allclose(VAN.damping_matrix(), dissipation, rtol=1e-6, atol=1e-3)
    # Braking pitch moment about +y of the body: -m h a_x (nose down for a_x < 0).
    assert VAN.input_matrix()[:, 2] == pytest.approx([0.0, -3500.0, 0.0, 0.0])


def test_half_car_modal_frequencies_are_in_the_documented_ranges():
    undamped = np.sqrt(linalg.eigh(VAN.stiffness_matrix(), VAN.mass_matrix(),
                                   eigvals_only=True)) / (2 * np.pi)
    np.testing.assert_allclose(VAN.undamped_frequencies_hz(), undamped, rtol=1e-12)
    assert np.all((undamped[:2] > 1.2) & (undamped[:2] < 2.0))  # body bounce / pitch
    assert np.all((undamped[2:] > 10.0) & (undamped[2:] < 12.0))  # wheel hop
    eigenvalues = linalg.eigvals(VAN.state_space().A)
    eigenvalues = eigenvalues[eigenvalues.imag > 0]
    order = np.argsort(np.abs(eigenvalues))
    natural = np.abs(eigenvalues[order]) / (2 * np.pi)
    zeta = -eigenvalues[order].real / np.abs(eigenvalues[order])
    assert np.all((natural[:2] > 1.2) & (natural[:2] < 2.0))
    assert np.all((natural[2:] > 10.0) & (natural[2:] < 12.0))
    assert np.all((zeta[:2] > 0.15) & (zeta[:2] < 0.3))  # typical body damping
    assert np.all((zeta[2:] > 0.25) & (zeta[2:] < 0.45))  # wheel hop, damped by the dampers
    # Quarter-car estimate of the rear wheel hop: sqrt((k_s + k_t) / m_u) / 2 pi.
    hop_rear = np.sqrt((300e3 + 1.2e6) / 330.0) / (2 * np.pi)
    assert undamped[2:] == pytest.approx(sorted([hop_rear, undamped[2]]), rel=0.05)


def transfer(system, output, input_index, frequency_hz):
    """Frequency response of one SISO channel with scipy.signal.ss2tf + freqs."""
    num, den = signal.ss2tf(system.A, system.B, system.C, system.D, input=input_index)
    _, response = signal.freqs(num[output], den, worN=[2 * np.pi * frequency_hz])
    return response[0]


def test_floor_follows_the_road_at_low_frequency():
    system = VAN.state_space(stretcher_x_m=-1.0)
    outputs = halfcar.HALF_CAR_OUTPUTS
    f = 0.02  # Hz, far below the 1.5 Hz body modes
    heave = sum(transfer(system, outputs.index('floor_z_m'), k, f) for k in (0, 1))
    assert heave == pytest.approx(1.0, abs=1e-3)
    # Acceleration out per road acceleration in: H / (j w)^2 of displacement input.
    acc = sum(transfer(system, outputs.index('floor_z_acc'), k, f) for k in (0, 1))
    assert acc / (2j * np.pi * f) ** 2 == pytest.approx(1.0, abs=1e-3)
    pitch = sum(transfer(system, outputs.index('floor_pitch_rad'), k, f) for k in (0, 1))
    assert abs(pitch) < 1e-4


@pytest.mark.parametrize('frequency_hz', [0.7, 3.0, 11.0])
def test_floor_rates_and_accelerations_are_derivatives_of_its_motion(frequency_hz):
    # Output rows checked against each other: for any input, acc = (j w)^2 displacement
    # and rate = j w angle; the floor surge from a road input is -0.3 m * theta''.
    system = VAN.state_space(stretcher_x_m=-1.0, floor_below_cg_m=0.3)
    out = halfcar.HALF_CAR_OUTPUTS
    jw = 2j * np.pi * frequency_hz
    for k in (0, 1):  # front and rear road input
        z = transfer(system, out.index('floor_z_m'), k, frequency_hz)
        pitch = transfer(system, out.index('floor_pitch_rad'), k, frequency_hz)
        z_acc = transfer(system, out.index('floor_z_acc'), k, frequency_hz)
        rate = transfer(system, out.index('floor_pitch_rate'), k, frequency_hz)
        x_acc = transfer(system, out.index('floor_x_acc'), k, frequency_hz)
        assert z_acc == pytest.approx(jw ** 2 * z, rel=1e-6)
        assert rate == pytest.approx(jw * pitch, rel=1e-6)
        assert x_acc == pytest.approx(-0.3 * jw ** 2 * pitch, rel=1e-6)


def test_static_front_lift_tilts_the_body_nose_up():
    # Raising the front tyre by 1 cm: all springs relax, the body tilts rigidly about the
    # rear axle, nose up, i.e. pitch = -0.01 / L (REP 103, nose down positive).
    system = VAN.state_space(stretcher_x_m=-1.0)
    dc_gain = system.D - system.C @ linalg.solve(system.A, system.B)
    out = halfcar.HALF_CAR_OUTPUTS
    lift = 0.01
    assert dc_gain[out.index('floor_pitch_rad'), 0] * lift == pytest.approx(
        -lift / VAN.wheelbase_m, rel=1e-9)
    # Floor point 1 m behind the CoM, i.e. b - 1 m ahead of the rear axle.
    assert dc_gain[out.index('floor_z_m'), 0] * lift == pytest.approx(
        lift * (VAN.cg_to_rear_axle_m - 1.0) / VAN.wheelbase_m, rel=1e-9)


def test_front_bump_first_gives_negative_pitch_rate_first():
    # A 2 cm, 0.5 m long raised-cosine bump at 36 km/h. The front tyre meets it first and
    # lifts the nose: the body turns nose up, a negative rotation about +y in REP 103, so
    # the first pitch rate is negative; the rear tyre meets it L / v later.
    fs, v = 1000.0, 10.0
    t = np.arange(int(5.0 * fs)) / fs

    def bump(time_s):
        x = (time_s - 0.5) * v  # bump starts at t = 0.5 s
        return np.where((x >= 0) & (x <= 0.5), 0.01 * (1 - np.cos(2 * np.pi * x / 0.5)), 0.0)

    front, rear = bump(t), bump(t - VAN.wheelbase_m / v)
    motion = halfcar.simulate_floor_motion(t, front, rear)
    rate = motion.floor_pitch_rate
    first = np.flatnonzero(np.abs(rate) > 0.01 * np.abs(rate).max())[0]
    assert rate[first] < 0.0
    pitch = motion.floor_pitch_rad
    first = np.flatnonzero(np.abs(pitch) > 0.01 * np.abs(pitch).max())[0]
    assert pitch[first] < 0.0  # nose up first
    assert t[np.argmin(pitch)] < 0.5 + VAN.wheelbase_m / v  # before the rear tyre's turn
    assert abs(pitch[-1]) < 0.01 * abs(pitch).max()  # settles back level


def test_braking_pitches_the_nose_down_by_the_static_amount():
    fs = 200.0
    t = np.arange(int(12.0 * fs)) / fs
    accel = np.where(t > 1.0, -2.0, 0.0) * np.clip(t - 1.0, 0.0, 1.0)  # ramp to -2 m/s^2
    zeros = np.zeros_like(t)
    motion = halfcar.simulate_floor_motion(t, zeros, zeros, longitudinal_acc_mps2=accel)
    # Second formulation: body on the two axles' series springs k_s kt / (k_s + kt), moment
    # balance about the CoM with the inertial moment m h (-a_x) about +y.
    k_front = 165e3 * 700e3 / (165e3 + 700e3)
    k_rear = 300e3 * 1.2e6 / (300e3 + 1.2e6)
    a, b = VAN.cg_to_front_axle_m, VAN.cg_to_rear_axle_m
    # Forces up on the body: -k_front (z - a th), -k_rear (z + b th); moments -x F about +y.
    matrix = np.array([[k_front + k_rear, -a * k_front + b * k_rear],
                       [-a * k_front + b * k_rear, a * a * k_front + b * b * k_rear]])
    z, pitch = np.linalg.solve(matrix, [0.0, 3500.0 * 1.0 * 2.0])
    assert pitch > 0.0  # nose down
    assert motion.floor_pitch_rad[-1] == pytest.approx(pitch, rel=1e-3)
    assert motion.floor_z_m[-1] == pytest.approx(z + 1.0 * pitch, rel=1e-3)
    assert motion.floor_x_acc[-1] == pytest.approx(-2.0, rel=1e-4)
    # While the nose dives (pitch accelerating nose down), the floor below the CoM is
    # thrown backwards: x'' = a_x - 0.3 m * theta''.
    theta_acc = np.gradient(motion.floor_pitch_rate, t)
    np.testing.assert_allclose(motion.floor_x_acc - accel, -0.3 * theta_acc, atol=2e-3)


def test_floor_psd_shows_body_and_wheel_hop_peaks():
    fs = 200.0
    motion = halfcar.synthesize_floor_motion(duration_s=200.0, fs=fs, road_class='C',
                                          speed_kmh=70.0, seed=11)
    f, psd = signal.welch(motion.floor_z_acc, fs=fs, nperseg=1000)  # paper's Welch

    def peak(low, high):
        band = (f >= low) & (f <= high)
        return f[band][np.argmax(psd[band])], psd[band].max()

    body_hz, body_psd = peak(0.8, 4.0)
    hop_hz, hop_psd = peak(7.0, 15.0)
    valley = psd[(f >= 4.0) & (f <= 9.0)].min()
    modes = VAN.undamped_frequencies_hz()
    assert abs(body_hz - modes[:2].mean()) < 0.5
    assert abs(hop_hz - modes[2:].mean()) < 1.5
    assert body_psd > 5.0 * valley
    assert hop_psd > 1.3 * valley


def test_floor_response_scales_with_the_square_root_of_the_class():
    # Same seed, same phases: class C is class B times sqrt(4) (linear system).
    kwargs = dict(duration_s=20.0, fs=200.0, speed_kmh=60.0, seed=4)
    b = halfcar.synthesize_floor_motion(road_class='B', **kwargs)
    c = halfcar.synthesize_floor_motion(road_class='C', **kwargs)
    np.testing.assert_allclose(c.floor_z_acc, 2.0 * b.floor_z_acc, rtol=1e-9, atol=1e-12)


def test_synthesis_is_deterministic_for_a_seed():
    kwargs = dict(duration_s=5.0, fs=200.0, road_class='C', speed_kmh=70.0,
                  surge_rms_mps2=0.3)
    first = halfcar.synthesize_floor_motion(seed=7, **kwargs)
    again = halfcar.synthesize_floor_motion(seed=7, **kwargs)
    other = halfcar.synthesize_floor_motion(seed=8, **kwargs)
    for name in ('floor_z_acc', 'floor_pitch_rate', 'floor_x_acc', 'speed_mps'):
        np.testing.assert_array_equal(getattr(first, name), getattr(again, name))
        assert not np.allclose(getattr(first, name), getattr(other, name))
    assert first.t_s.size == 1000 and first.t_s[0] == 0.0
    assert first.fs == pytest.approx(200.0)


def test_speed_event_changes_speed_smoothly_by_delta():
    t = np.arange(0.0, 30.0, 0.01)
    event = road.SpeedEvent(start_s=5.0, duration_s=8.0, delta_speed_kmh=-20.0)
    speed, accel = road.speed_profile(t, speed_kmh=70.0, events=[event])
    assert speed[0] * 3.6 == pytest.approx(70.0)
    assert speed[-1] * 3.6 == pytest.approx(50.0, abs=1e-6)
    assert accel.min() == pytest.approx(2 * (-20.0 / 3.6) / 8.0, rel=1e-4)  # 2 dv / T
    assert accel[0] == 0.0 and accel[-1] == 0.0


def test_random_surge_has_the_requested_rms_and_band():
    fs = 50.0
    t = np.arange(0.0, 2000.0, 1.0 / fs)
    speed, accel = road.speed_profile(t, speed_kmh=70.0, surge_rms_mps2=0.3, seed=1)
    assert np.sqrt(np.mean(accel ** 2)) == pytest.approx(0.3, rel=1e-9)
    f, psd = signal.welch(accel, fs=fs, nperseg=4096)
    in_band = (f >= 0.05) & (f <= 0.5)
    assert np.trapezoid(psd[in_band], f[in_band]) > 0.6 * np.trapezoid(psd, f)
    assert speed.min() > 0.0


def test_reversing_and_bad_inputs_are_rejected():
    t = np.arange(0.0, 20.0, 0.01)
    stop = road.SpeedEvent(start_s=1.0, duration_s=5.0, delta_speed_kmh=-80.0)
    with pytest.raises(ParameterError, match='speed must stay >= 0'):
        road.speed_profile(t, speed_kmh=70.0, events=[stop])
    with pytest.raises(ParameterError, match='duration_s'):
        road.SpeedEvent(start_s=0.0, duration_s=0.0, delta_speed_kmh=1.0)
    with pytest.raises(InputError, match='uniform sampling'):
        halfcar.simulate_floor_motion([0.0, 0.1, 0.3], [0, 0, 0], [0, 0, 0])
    with pytest.raises(InputError, match='road_rear_m'):
        halfcar.simulate_floor_motion([0.0, 0.1, 0.2], [0, 0, 0], [0, 0])
    with pytest.raises(ParameterError, match='HalfCar.sprung_mass_kg'):
        halfcar.HalfCar(sprung_mass_kg=-1.0)
