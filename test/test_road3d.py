"""The 3-D road: two coherent ISO 8608 tracks, the full car, corners, bumps and potholes."""

import numpy as np
import pytest
from scipy import signal, special

from npts_ros.errors import ParameterError
from npts_ros.imu.gravity import STANDARD_GRAVITY_MPS2 as G
from npts_ros.sim.fullcar import AMBULANCE_VAN_3D, synthesize_floor_motion_3d
from npts_ros.sim.halfcar import AMBULANCE_VAN
from npts_ros.sim.road import iso8608_psd
from npts_ros.sim.road3d import Corner, RoadEvent, two_track_profiles
from npts_ros.sim.synth3d import synthesize_recording_3d

TRACK = 1.72


@pytest.fixture(scope='module')
def tracks():
    return two_track_profiles(road_class='C', length_m=20_000.0, track_m=TRACK, seed=11)


def _octave_means(n, values, edges):
    return np.array([values[(n >= lo) & (n < hi)].mean() for lo, hi in zip(edges, edges[1:])])


def test_each_track_has_the_iso_8608_psd(tracks):
    edges = 0.05 * 2.0 ** np.arange(6)               # 0.05 .. 1.6 cycles/m, octaves
    for profile in tracks:
        fs = 1.0 / profile.dx_m
        n, psd = signal.welch(profile.elevation_m, fs=fs, nperseg=2**15)
        ratio = _octave_means(n, psd / iso8608_psd(np.maximum(n, 1e-9), 'C'), edges)
        # Welch scatter: >= 100 bins an octave times ~ 35 segments (measured within 1.3 %)
        np.testing.assert_allclose(ratio, 1.0, rtol=0.05)


def test_the_tracks_have_the_isotropic_road_coherence(tracks):
    left, right = tracks
    fs = 1.0 / left.dx_m
    n, coherence = signal.coherence(left.elevation_m, right.elevation_m, fs=fs, nperseg=2**14)
    # Dodds and Robson 1973, w = 2: rho = x K_1(x), x = 2 pi n B; scipy gives rho^2.
    x = 2.0 * np.pi * n * TRACK
    expected = (x * special.kv(1, np.maximum(x, 1e-12))) ** 2
    edges = 0.03 * 2.0 ** np.arange(7)               # 0.03 .. 1.9 cycles/m
    measured = _octave_means(n, coherence, edges)
    model = _octave_means(n, expected, edges)
    assert model[0] > 0.4 and model[-1] < 0.01       # the range the check spans
    # ~35 segments: the estimator's bias is about (1 - gamma^2)^2 / segments
    np.testing.assert_allclose(measured, model, atol=0.04)
    # zero-phase cross-spectrum: its imaginary part is noise
    _, cross = signal.csd(left.elevation_m, right.elevation_m, fs=fs, nperseg=2**14)
    band = (n > 0.03) & (n < 0.3)
    assert np.abs(cross[band].imag).mean() < 0.1 * np.abs(cross[band].real).mean()


def test_equal_tracks_give_the_half_car_bounce_and_pitch_exactly():
    # A second formulation: the half-car's axles, split into left and right corners.
    full = AMBULANCE_VAN_3D.state_space(stretcher_x_m=-0.7)
    half = AMBULANCE_VAN.state_space(stretcher_x_m=-0.7)
    f_hz = np.array([0.3, 1.5, 4.0, 10.7, 25.0])
    w = 2 * np.pi * f_hz

    def response(system, columns, rows):
        out = []
        for omega in w:
            x = np.linalg.solve(1j * omega * np.eye(system.A.shape[0]) - system.A,
                                system.B[:, columns].sum(axis=1))
            out.append(system.C[rows] @ x + system.D[rows][:, columns].sum(axis=1))
        return np.array(out)
    for full_cols, half_col in (([0, 1], [0]), ([2, 3], [1]), ([4], [2])):
        a = response(full, full_cols, [0, 4])          # floor z'', pitch rate
        b = response(half, half_col, [0, 1])
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
        roll = response(full, full_cols, [3])          # symmetric input: no roll
        assert np.abs(roll).max() < 1e-12


def _roll_per_lateral_acc():
    """Steady roll per m/s^2, by hand: each axle's suspension (springs, bar) in series
    with its tyres, both axles in parallel, less gravity's pendulum."""
    car, t = AMBULANCE_VAN, TRACK
    front = car.front_spring_n_per_m * t**2 / 4 + AMBULANCE_VAN_3D.anti_roll_front_nm_per_rad
    rear = car.rear_spring_n_per_m * t**2 / 4 + AMBULANCE_VAN_3D.anti_roll_rear_nm_per_rad
    tyre_f, tyre_r = car.front_tyre_n_per_m * t**2 / 4, car.rear_tyre_n_per_m * t**2 / 4
    series = front * tyre_f / (front + tyre_f) + rear * tyre_r / (rear + tyre_r)
    mh = car.sprung_mass_kg * AMBULANCE_VAN_3D.roll_arm_m
    return mh / (series - mh * G)


def test_steady_left_turn_rolls_outward_and_the_floor_reads_v2_kappa_plus_g_sin_roll():
    speed, radius = 10.0, 40.0                         # 36 km/h, 2.5 m/s^2
    rec = synthesize_recording_3d(duration_s=24, fs=200, road_class=None,
                                  speed_kmh=3.6 * speed, surge_rms_mps2=0.0, noise=False,
                                  corners=[Corner(start_s=2, duration_s=20, radius_m=radius)])
    steady = (rec.motion.t_s > 12) & (rec.motion.t_s < 16)
    lateral = speed**2 / radius
    roll = rec.motion.roll_rad[steady]
    expected_roll = _roll_per_lateral_acc() * lateral
    assert 0.5 < np.degrees(expected_roll) < 1.5       # 4.3 deg/g
    np.testing.assert_allclose(roll, expected_roll, rtol=1e-4)
    reading = rec.floor.linear_acceleration[steady]
    np.testing.assert_allclose(reading[:, 1], lateral + G * np.sin(expected_roll), rtol=1e-4)
    np.testing.assert_allclose(reading[:, 2], G * np.cos(expected_roll), rtol=1e-6)
    # 1 m behind the centre of mass the circle's centripetal pull has a forward share
    np.testing.assert_allclose(reading[:, 0], 1.0 * (speed / radius) ** 2, rtol=1e-4)
    np.testing.assert_allclose(rec.floor.angular_velocity[steady, 2], speed / radius,
                               rtol=1e-9)
    np.testing.assert_allclose(rec.floor.angular_velocity[steady, :2], 0.0, atol=1e-7)


def test_a_long_bump_at_walking_pace_is_followed_quasi_statically():
    # Both tracks: the body pivots rigidly on the two axles' roads, so the floor at x_P
    # rises by r_r + (x_P + b) / (a + b) (r_f - r_r); at 3 km/h over 10 m the bump's
    # 0.08 Hz is far below the 1.4-1.7 Hz body modes.
    v_kmh, height, length, at = 3.0, 0.05, 10.0, 2.0
    motion = synthesize_floor_motion_3d(
        duration_s=25, fs=100, road_class=None, speed_kmh=v_kmh, stretcher_x_m=-1.0,
        road_events=[RoadEvent(time_s=at, height_m=height, length_m=length)])
    v = v_kmh / 3.6
    a, b = AMBULANCE_VAN.cg_to_front_axle_m, AMBULANCE_VAN.cg_to_rear_axle_m
    s = v * (motion.t_s - at)
    k = 2 * np.pi / length

    def bump(d):
        inside = (d >= 0) & (d <= length)
        return (np.where(inside, 0.5 * height * (1 - np.cos(k * d)), 0.0),
                np.where(inside, 0.5 * height * (k * v) ** 2 * np.cos(k * d), 0.0))

    (front, front_acc), (rear, rear_acc) = bump(s), bump(s - (a + b))
    share = (-1.0 + b) / (a + b)
    z = rear + share * (front - rear)
    z_acc = rear_acc + share * (front_acc - rear_acc)
    assert np.abs(motion.floor_z_m - z).max() < 0.005 * height
    # The haversine's curvature jumps at its ends (each wheel's road acceleration steps by
    # H (k v)^2 / 2): the body rings there at its modes (damping ~0.2, decay ~0.5 s), so
    # the acceleration is compared 2 s clear of the four steps.
    steps = at + np.array([0.0, length, a + b, a + b + length]) / v
    clear = np.all((motion.t_s[:, None] < steps) | (motion.t_s[:, None] > steps + 2.0),
                   axis=1)
    error = np.abs(motion.floor_z_acc - z_acc)[clear]
    assert clear.mean() > 0.6
    assert error.max() < 0.02 * np.abs(z_acc).max()
    np.testing.assert_allclose(motion.roll_rad, 0.0, atol=1e-12)


def test_a_left_bump_rolls_the_body_left_side_up_and_a_right_pothole_too():
    for event in (RoadEvent(time_s=1.0, height_m=0.03, length_m=0.5, track='left'),
                  RoadEvent(time_s=1.0, height_m=-0.03, length_m=0.5, track='right')):
        motion = synthesize_floor_motion_3d(duration_s=3, fs=400, road_class=None,
                                            speed_kmh=20, road_events=[event])
        first = np.flatnonzero(np.abs(motion.angular_velocity[:, 0]) > 1e-4)[0]
        assert motion.angular_velocity[first, 0] > 0          # left side up first
        assert motion.road_m[:, 0 if event.track == 'left' else 1].max() == \
            pytest.approx(max(event.height_m, 0.0), abs=1e-3)


def test_an_event_placed_by_distance_is_the_event_at_the_time_the_wheels_get_there():
    speed = 36.0 / 3.6
    kwargs = dict(duration_s=4, fs=200, road_class='B', speed_kmh=36, seed=2)
    by_time = synthesize_floor_motion_3d(
        road_events=[RoadEvent(time_s=1.5, height_m=0.03, length_m=0.5, track='left')],
        **kwargs)
    by_distance = synthesize_floor_motion_3d(
        road_events=[RoadEvent(distance_m=1.5 * speed, height_m=0.03, length_m=0.5,
                               track='left')], **kwargs)
    np.testing.assert_allclose(by_distance.road_m, by_time.road_m, atol=1e-12)
    assert by_time.road_m[:, 0].max() > 0.03 and by_time.road_m[:, 1].max() < 0.03
    with pytest.raises(ParameterError, match='exactly one'):
        RoadEvent(height_m=0.1, length_m=1.0)


def test_road_events_and_corners_refuse_bad_values_in_one_line():
    with pytest.raises(ParameterError, match='track'):
        RoadEvent(time_s=1, height_m=0.1, length_m=1, track='middle')
    with pytest.raises(ParameterError, match='length_m'):
        RoadEvent(time_s=1, height_m=0.1, length_m=0)
    with pytest.raises(ParameterError, match='radius'):
        Corner(start_s=0, duration_s=10, radius_m=0)
    with pytest.raises(ParameterError, match='transitions'):
        Corner(start_s=0, duration_s=3, radius_m=20)
    with pytest.raises(ParameterError, match='within the record'):
        synthesize_floor_motion_3d(duration_s=2, fs=100, road_class=None,
                                   road_events=[RoadEvent(time_s=5, height_m=0.1, length_m=1)])
