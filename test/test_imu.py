"""Tests of npts_ros.imu against hand-derived frames, analytic filter responses and numpy."""

import math
import subprocess
import sys
import types

import numpy as np
import pytest
import scipy.signal
from external import EXTERNAL

from npts_ros.errors import InputError, ParameterError
from npts_ros.imu import (
    FloorInputStream,
    GravityRemover,
    ImuArrays,
    ImuSample,
    analyse_stamps,
    estimate_mounting,
    floor_inputs,
    imu_arrays_from_msgs,
    imu_sample_from_msg,
    model_inputs,
    mounting_rotation,
    remove_gravity,
)
from npts_ros.imu.gravity import _gravity_sos

G = 9.80665
RL_BAG = EXTERNAL / 'robot_localization' / 'test1.bag'


def fake_imu(*, sec=1_700_000_000, nanosec=123_456_789, frame_id='imu_link',
             acc=(0.1, -0.2, 9.8), gyro=(0.01, 0.02, -0.03), orientation_cov0=-1.0):
    """A duck-typed sensor_msgs/Imu with only the fields the conversions read."""
    ns = types.SimpleNamespace
    return ns(header=ns(stamp=ns(sec=sec, nanosec=nanosec), frame_id=frame_id),
              linear_acceleration=ns(x=acc[0], y=acc[1], z=acc[2]),
              angular_velocity=ns(x=gyro[0], y=gyro[1], z=gyro[2]),
              orientation=ns(x=0.0, y=0.0, z=0.0, w=1.0),
              orientation_covariance=[orientation_cov0] + [0.0] * 8,
              angular_velocity_covariance=[0.0] * 9, linear_acceleration_covariance=[0.0] * 9)


def sample(*, stamp_ns=1, acc=(0.0, 0.0, G), gyro=(0.0, 0.0, 0.0)):
    return ImuSample(stamp_ns=stamp_ns, specific_force=np.array(acc, dtype=float),
                     angular_velocity=np.array(gyro, dtype=float), frame_id='imu')


def sine_fit(t, y, f_hz):
    """Least-squares amplitude and phase (rad, of a sine) of the f_hz component of y."""
    design = np.column_stack([np.sin(2 * np.pi * f_hz * t), np.cos(2 * np.pi * f_hz * t),
                              np.ones_like(t)])
    (s, c, _), *_ = np.linalg.lstsq(design, y, rcond=None)
    return math.hypot(s, c), math.atan2(c, s)


# --- messages -> samples -------------------------------------------------------------------

def test_sample_from_duck_typed_message():
    s = imu_sample_from_msg(fake_imu())
    assert s.stamp_ns == 1_700_000_000_123_456_789          # exact, no float rounding
    assert s.stamp_s == pytest.approx(1_700_000_000.123456789, abs=1e-6)
    np.testing.assert_array_equal(s.specific_force, [0.1, -0.2, 9.8])
    np.testing.assert_array_equal(s.angular_velocity, [0.01, 0.02, -0.03])
    assert s.frame_id == 'imu_link'
    assert s.has_orientation is False                        # covariance -1: REP 145
    assert imu_sample_from_msg(fake_imu(orientation_cov0=0.01)).has_orientation is True
    with pytest.raises(ValueError):
        s.specific_force[0] = 1.0                            # samples are immutable


def test_rclpy_and_rosbags_messages_give_the_same_sample():
    sensor_msgs = pytest.importorskip('sensor_msgs.msg')
    typesys = pytest.importorskip('rosbags.typesys')
    live = sensor_msgs.Imu()
    live.header.stamp.sec, live.header.stamp.nanosec = 1_700_000_001, 5
    live.header.frame_id = 'base_imu'
    live.linear_acceleration.x, live.linear_acceleration.y = 0.25, -9.5
    live.linear_acceleration.z = 1.5
    live.angular_velocity.x, live.angular_velocity.y, live.angular_velocity.z = 0.5, -0.25, 2.0
    live.orientation_covariance[0] = -1.0

    store = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    t = store.types
    bag = t['sensor_msgs/msg/Imu'](
        header=t['std_msgs/msg/Header'](
            stamp=t['builtin_interfaces/msg/Time'](sec=1_700_000_001, nanosec=5),
            frame_id='base_imu'),
        orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.array([-1.0] + [0.0] * 8),
        angular_velocity=t['geometry_msgs/msg/Vector3'](x=0.5, y=-0.25, z=2.0),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=t['geometry_msgs/msg/Vector3'](x=0.25, y=-9.5, z=1.5),
        linear_acceleration_covariance=np.zeros(9))

    for s in (imu_sample_from_msg(live), imu_sample_from_msg(bag)):
        assert s.stamp_ns == 1_700_000_001_000_000_005
        np.testing.assert_array_equal(s.specific_force, [0.25, -9.5, 1.5])
        np.testing.assert_array_equal(s.angular_velocity, [0.5, -0.25, 2.0])
        assert s.frame_id == 'base_imu' and s.has_orientation is False


def test_non_imu_message_is_refused():
    with pytest.raises(InputError, match='not a sensor_msgs/msg/Imu'):
        imu_sample_from_msg(types.SimpleNamespace(data=1.0))


def test_arrays_from_messages():
    msgs = [fake_imu(nanosec=k * 1_000_000, acc=(k, 0.0, G), gyro=(0.0, k, 0.0))
            for k in range(5)]
    arrays = imu_arrays_from_msgs(msgs)
    assert len(arrays) == 5 and arrays.header_stamp_ns.dtype == np.int64
    np.testing.assert_array_equal(np.diff(arrays.header_stamp_ns), 1_000_000)
    np.testing.assert_array_equal(arrays.linear_acceleration[:, 0], np.arange(5))
    np.testing.assert_array_equal(arrays.angular_velocity[:, 1], np.arange(5))
    empty = imu_arrays_from_msgs([])
    assert empty.linear_acceleration.shape == (0, 3) and len(empty) == 0


def test_arrays_refuse_bad_shapes_and_float_stamps():
    with pytest.raises(InputError, match='integer'):
        ImuArrays.create(np.array([0.1, 0.2]), np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(InputError, match='angular_velocity has 1 rows, expected 2'):
        ImuArrays.create(np.array([1, 2]), np.zeros((2, 3)), np.zeros((1, 3)))
    with pytest.raises(InputError, match=r'shape \(3,\) or \(n, 3\)'):
        ImuArrays.create(np.array([1, 2]), np.zeros((2, 2)), np.zeros((2, 3)))


def test_arrays_create_times_frames_and_concatenation():
    a = ImuArrays.create([3, 4], np.zeros((2, 3)), np.zeros((2, 3)), receive_time_ns=[13, 14],
                         topic='/imu', frame_id='imu_link')
    b = ImuArrays.create([5], [0.0, 0.0, G], [0.0, 0.0, 0.0], frame_id='other',
                         orientation=[0.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(a.time_ns('header'), [3, 4])
    np.testing.assert_array_equal(a.time_ns('receive'), [13, 14])
    np.testing.assert_array_equal(a.time_ns('bag'), [13, 14])       # a bag's receive time
    np.testing.assert_array_equal(b.receive_time_ns, [5])            # none given: the stamp
    with pytest.raises(InputError, match='time source'):
        a.time_ns('gps')
    assert not a.has_orientation.any() and b.has_orientation.all()   # REP 145: cov[0] = -1
    both = ImuArrays.concatenate([a, b])
    assert (both.topic, len(both), both.frame_ids) == ('/imu', 3, ('imu_link', 'other'))
    assert [both.frame_id(i) for i in range(3)] == ['imu_link', 'imu_link', 'other']
    assert both.frame_mismatches('imu_link') == 1 and both.frame_mismatches('') == 0
    with pytest.raises(InputError, match='frame_index'):
        ImuArrays(**{**{f: getattr(a, f) for f in a.__dataclass_fields__},
                     'frame_index': np.array([0, 1])})


def test_imu_module_imports_without_rclpy_or_rosbags():
    code = ('import sys; sys.modules["rclpy"] = None; sys.modules["rosbags"] = None\n'
            'import npts_ros.imu\n'
            'assert not any(m.startswith(("rclpy", "rosbags", "sensor_msgs"))\n'
            '               for m in sys.modules if sys.modules[m] is not None)\n')
    subprocess.run([sys.executable, '-c', code], check=True)


# --- mounting -------------------------------------------------------------------------------

def test_mounting_rotation_is_rz_ry_rx():
    def rx(a):
        return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])

    def ry(a):
        return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])

    def rz(a):
        return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])

    for roll, pitch, yaw in [(0.3, -0.2, 1.1), (-2.0, 0.7, -0.4), (math.pi / 2, 0.0, math.pi)]:
        np.testing.assert_allclose(mounting_rotation(roll, pitch, yaw),
                                   rz(yaw) @ ry(pitch) @ rx(roll), atol=1e-15)


def test_sensor_z_along_vehicle_left():
    # Sensor y up (vehicle +z), sensor z along vehicle +y (left), so sensor x = y_s x z_s
    # = z_v x y_v = -x_v (backwards). Columns of vehicle_from_sensor are the sensor axes.
    expected = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    r = mounting_rotation(math.pi / 2, 0.0, math.pi)
    np.testing.assert_allclose(r, expected, atol=1e-15)
    np.testing.assert_allclose(r @ [0.0, G, 0.0], [0.0, 0.0, G], atol=1e-14)


def test_yawed_sensor_sees_forward_acceleration_on_minus_y():
    # Sensor x points left (yaw +90 deg): a vehicle forward acceleration reads on sensor -y.
    r = mounting_rotation(0.0, 0.0, math.pi / 2)
    np.testing.assert_allclose(r @ [0.0, -2.0, G], [2.0, 0.0, G], atol=1e-14)
    # A nose-down pitch rate (+y vehicle, REP 103) reads on the sensor's +x.
    np.testing.assert_allclose(r @ [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], atol=1e-15)


def test_estimate_mounting_gravity_on_plus_y():
    # robot_localization's test bag: the IMU is rolled so gravity's reaction reads on +y.
    rng = np.random.default_rng(3)
    noise = 0.2
    forces = np.array([0.0, G, 0.0]) + rng.normal(0.0, noise, (5000, 3))
    est = estimate_mounting(forces)
    # Mean direction error ~ noise / G / sqrt(n) = 3e-4 rad.
    assert est.roll_rad == pytest.approx(math.pi / 2, abs=2e-3)
    assert est.pitch_rad == pytest.approx(0.0, abs=2e-3)
    assert est.yaw_rad == 0.0 and est.samples == 5000
    assert est.tilt_rad == pytest.approx(math.pi / 2, abs=2e-3)
    np.testing.assert_allclose(est.rotation @ forces.mean(axis=0), [0, 0, est.gravity_mps2],
                               atol=1e-12)
    assert est.gravity_mps2 == pytest.approx(G, abs=0.02)
    assert est.residual_rms_mps2 == pytest.approx(noise * math.sqrt(3), rel=0.03)
    assert f'roll {math.degrees(est.roll_rad):.2f} deg' in est.summary()
    assert 'not observable' in est.summary()


@pytest.mark.parametrize(('roll', 'pitch'), [(0.1, -0.05), (-2.5, 1.2), (3.0, -0.4)])
def test_estimate_mounting_recovers_roll_and_pitch(roll, pitch):
    truth = mounting_rotation(roll, pitch, 0.0)
    forces = np.tile(truth.T @ [0.0, 0.0, G], (10, 1))        # at rest, sensor frame
    est = estimate_mounting(forces, yaw_rad=0.7)
    assert (est.roll_rad, est.pitch_rad) == pytest.approx((roll, pitch), abs=1e-12)
    np.testing.assert_allclose(est.rotation, mounting_rotation(roll, pitch, 0.7), atol=1e-15)
    assert est.residual_rms_mps2 == pytest.approx(0.0, abs=1e-12)


def test_estimate_mounting_refuses_data_without_gravity():
    with pytest.raises(InputError, match='mean specific force is 1.000 m/s'):
        estimate_mounting(np.tile([0.0, 0.0, 1.0], (4, 1)))    # in g, not m/s^2
    with pytest.raises(InputError, match='finite'):
        estimate_mounting(np.zeros((0, 3)))


@pytest.mark.skipif(not RL_BAG.exists(), reason='external bag not present')
def test_robot_localization_bag_mounting_and_rate():
    from rosbags.highlevel import AnyReader
    with AnyReader([RL_BAG]) as reader:
        conns = [c for c in reader.connections if c.topic == '/imu/data']
        msgs = []
        for conn, _, raw in reader.messages(connections=conns):
            msgs.append(reader.deserialize(raw, conn.msgtype))
            if len(msgs) == 1500:
                break
    arrays = imu_arrays_from_msgs(msgs)
    est = estimate_mounting(arrays.linear_acceleration)
    assert math.degrees(est.roll_rad) == pytest.approx(90.0, abs=2.0)   # gravity on +y
    assert math.degrees(est.pitch_rad) == pytest.approx(0.0, abs=2.0)
    assert analyse_stamps(arrays.header_stamp_ns).rate_hz == pytest.approx(30.0, rel=0.01)


# --- gravity removal ------------------------------------------------------------------------

def analytic_gravity_response(f_hz, fc_hz):
    """1 - H_lowpass of the 2nd-order Butterworth analog prototype, at f_hz."""
    s = 2j * np.pi * f_hz
    wc = 2 * np.pi * fc_hz
    return 1.0 - wc ** 2 / (s ** 2 + math.sqrt(2) * wc * s + wc ** 2)


@pytest.mark.parametrize('f_hz', [0.5, 2.0, 10.0])
def test_sinusoid_on_gravity_follows_the_analytic_response(f_hz):
    fs, fc, amp = 200.0, 0.05, 0.5
    t = np.arange(int(120 * fs)) / fs
    forces = np.zeros((len(t), 3))
    forces[:, 2] = G + amp * np.sin(2 * np.pi * f_hz * t)
    out = remove_gravity(forces, fs=fs, cutoff_hz=fc)
    late = t > 60.0                        # start-up decays as exp(-2 pi fc t / sqrt 2): 1e-6
    gain, phase = sine_fit(t[late], out[late, 2], f_hz)
    expected = analytic_gravity_response(f_hz, fc)
    # The bilinear transform warps f by (pi f / fs)^2 / 3 (< 3e-3 at 10 Hz) relative, which
    # moves the small (fc/f)^2 deviation by < 1e-5 of the amplitude.
    assert gain / amp == pytest.approx(abs(expected), abs=1e-5)
    assert phase == pytest.approx(np.angle(expected), abs=1e-5)
    if f_hz >= 2.0:                        # "preserved": (fc/f)^2 <= 6.25e-4 above 2 Hz
        assert abs(gain / amp - 1.0) < 1e-3 and abs(phase) < 1e-4


def test_gravity_alone_gives_zero_from_the_first_sample():
    forces = np.tile([0.3, -0.4, G], (20000, 1))
    out = remove_gravity(forces, fs=100.0)
    # Rounding residue ~ 2e-16 G / (2 pi 0.05 / 100)^2 = 2e-10 m/s^2; no 9.81 start-up.
    np.testing.assert_allclose(out, 0.0, atol=1e-9)
    remover = GravityRemover(fs=100.0)
    np.testing.assert_allclose(remover.update(forces[0]), 0.0, atol=1e-12)
    np.testing.assert_allclose(remover.gravity, forces[0], atol=1e-12)


def test_streaming_gravity_equals_batch():
    rng = np.random.default_rng(7)
    forces = rng.normal(0.0, 1.0, (3000, 3)) + [0.2, 0.1, G]
    batch = remove_gravity(forces, fs=500.0, cutoff_hz=0.1)
    remover = GravityRemover(fs=500.0, cutoff_hz=0.1)
    one_by_one = np.array([remover.update(f) for f in forces[:1000]])
    blocks = [remover.update(forces[a:b]) for a, b in [(1000, 1001), (1001, 2500), (2500, 3000)]]
    np.testing.assert_array_equal(np.vstack([one_by_one, *blocks]), batch)


def test_gravity_tracker_is_scipys_butterworth_with_unit_dc_gain():
    # The closed-form design against scipy.signal.butter: the poles to rounding, and the
    # numerator scaled so that the stored coefficients pass DC exactly (sum b == sum a).
    for fs in np.geomspace(2.0, 5000.0, 300):
        for cutoff in (0.01, 0.05, 0.3):
            if cutoff >= min(0.5, fs / 2.0):
                continue
            sos = _gravity_sos(fs, cutoff)
            ref = scipy.signal.butter(2, cutoff, fs=fs, output='sos')
            np.testing.assert_allclose(sos[0, 3:], ref[0, 3:], rtol=0.0, atol=1e-15)
            np.testing.assert_allclose(sos[0, :3], ref[0, :3], rtol=1e-5)
            assert sos[0, :3].sum() == (1.0 + sos[0, 4]) + sos[0, 5]
    _, h = scipy.signal.freqz_sos(_gravity_sos(1000.0, 0.05), worN=[0.0, 0.05, 1.0], fs=1000.0)
    np.testing.assert_allclose(np.abs(h), [1.0, 1 / math.sqrt(2), (0.05 / 1.0) ** 2], rtol=1e-3)


def test_constant_specific_force_is_removed_exactly_at_any_rate():
    # The tracker runs on the deviation from the first sample: nothing to round.
    for fs in (100.0, 1000.0, 2000.0):
        forces = np.tile([0.3, -0.4, G], (int(120 * fs), 1))
        assert not remove_gravity(forces, fs=fs).any()
        remover = GravityRemover(fs=fs)
        assert not remover.update(forces[:5000]).any()
        assert not remover.update(forces[0]).any()


def test_rate_change_keeps_the_tracked_gravity():
    amp, f_hz = 0.5, 2.0
    remover = GravityRemover(fs=200.0)
    t1 = np.arange(0, 40, 1 / 200)
    t2 = np.arange(40, 60, 1 / 400)
    out = []
    for t, fs in ((t1, 200.0), (t2, 400.0)):
        remover.set_fs(fs)
        forces = np.column_stack([np.zeros_like(t), np.zeros_like(t),
                                  G + amp * np.sin(2 * np.pi * f_hz * t)])
        out.append(remover.update(forces)[:, 2] - amp * np.sin(2 * np.pi * f_hz * t))
    # Settled error is amp (fc/f)^2 = 3.1e-4; the new design takes over the estimate and its
    # slope, so no new transient (zeroing the slope instead would add about 6e-3).
    assert np.abs(out[0][t1 > 30]).max() < 3.5e-4
    assert np.abs(out[1]).max() < 3.5e-4
    assert remover.fs == 400.0


@pytest.mark.parametrize(('fs', 'cutoff'), [(200.0, 0.5), (200.0, 0.0), (0.6, 0.4),
                                            (-1.0, 0.05)])
def test_gravity_cutoff_is_checked(fs, cutoff):
    with pytest.raises(ParameterError):
        GravityRemover(fs=fs, cutoff_hz=cutoff)


# --- model inputs ---------------------------------------------------------------------------

def test_model_inputs_order_and_names():
    accel = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    rate = np.array([[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]])
    np.testing.assert_array_equal(model_inputs(accel, rate), [[3.0, 0.2, 1.0], [6.0, 0.5, 4.0]])
    np.testing.assert_array_equal(model_inputs(accel[0], rate[0]), [3.0, 0.2, 1.0])
    from npts_ros.physics.model import INPUT_NAMES
    assert INPUT_NAMES == ('floor_z_acc', 'floor_pitch_rate', 'floor_x_acc')
    with pytest.raises(InputError, match='expected'):
        model_inputs(accel, rate[0])


def vehicle_motion(t):
    """Floor acceleration (REP 103) and rates: surge 1 Hz, heave 3 Hz, nose-down pitch 2 Hz."""
    accel = np.column_stack([1.0 * np.sin(2 * np.pi * t), np.zeros_like(t),
                             0.5 * np.sin(2 * np.pi * 3 * t)])
    rate = np.column_stack([np.zeros_like(t), 0.1 * np.sin(2 * np.pi * 2 * t), np.zeros_like(t)])
    return accel, rate


def test_floor_inputs_from_a_rotated_sensor():
    fs = 200.0
    t = np.arange(int(80 * fs)) / fs
    accel, rate = vehicle_motion(t)
    r = mounting_rotation(math.pi / 2, 0.0, math.pi)           # sensor z along vehicle left
    forces = (accel + [0.0, 0.0, G]) @ r                       # sensor frame: R^T v
    rates = rate @ r
    u = floor_inputs(forces, rates, rotation=r, fs=fs)
    late = t > 50.0
    # Deviation of the gravity tracker at 1 Hz: |1 - H| - 1 = (0.05 / 1)^2 = 2.5e-3.
    np.testing.assert_allclose(u[late, 0], accel[late, 2], atol=0.5 * 1e-3)
    np.testing.assert_allclose(u[late, 1], rate[late, 1], atol=1e-12)   # gyro: rotated only
    np.testing.assert_allclose(u[late, 2], accel[late, 0], atol=1.0 * 3e-3)


def test_unknown_tilt_leaves_no_dc():
    fs = 100.0
    t = np.arange(int(100 * fs)) / fs
    accel, rate = vehicle_motion(t)
    tilt = mounting_rotation(0.0, math.radians(5.0), 0.0)      # sensor pitched 5 deg
    forces = (accel + [0.0, 0.0, G]) @ tilt
    u = floor_inputs(forces, rate @ tilt, rotation=np.eye(3), fs=fs)   # tilt not corrected
    late = t > 60.0
    # Left uncorrected, the tilt puts G sin 5 deg = 0.85 m/s^2 of DC on x; all of it goes.
    assert abs(u[late, 2].mean()) < 1e-3 and abs(u[late, 0].mean()) < 1e-3
    est = estimate_mounting(forces)
    assert est.pitch_rad == pytest.approx(math.radians(5.0), abs=2e-3)


def test_streaming_floor_inputs_equal_batch():
    rng = np.random.default_rng(9)
    forces = rng.normal(0.0, 0.5, (1500, 3)) + [0.0, G, 0.0]
    rates = rng.normal(0.0, 0.1, (1500, 3))
    r = mounting_rotation(math.pi / 2, 0.0, 0.0)
    batch = floor_inputs(forces, rates, rotation=r, fs=250.0)
    converter = FloorInputStream(rotation=r, fs=250.0)
    rows = [converter.update(f, w) for f, w in zip(forces[:700], rates[:700])]
    rows.append(converter.update(forces[700:], rates[700:]))
    np.testing.assert_allclose(np.vstack(rows), batch, rtol=0.0, atol=1e-12)
    converter.reset()
    np.testing.assert_allclose(converter.update(forces[0], rates[0]), batch[0], atol=1e-12)


def test_mounting_rotation_is_checked():
    with pytest.raises(ParameterError, match='orthonormal'):
        FloorInputStream(rotation=np.diag([1.0, 1.0, -1.0]), fs=100.0)
    with pytest.raises(ParameterError, match='finite'):
        mounting_rotation(math.nan, 0.0, 0.0)


def test_lever_arm_removes_the_roll_and_surge_levers_of_an_offset_imu():
    """
    Rigid floor: an IMU at p = (0, 0.5, 0.1) m reads a_ref + alpha x p + omega x (omega x p).
    LeverArm (the pitch lever -alpha_y x aside, which the model takes) must give back a_ref,
    up to the half-sample delay of its slope-of-the-rate angular acceleration.
    """
    from npts_ros.imu.inputs import LeverArm

    fs, p = 400.0, np.array([0.0, 0.5, 0.1])
    t = np.arange(4000) / fs
    wr, wp = 2 * np.pi * 3.0, 2 * np.pi * 2.0
    rates = np.column_stack([0.3 * np.cos(wr * t), 0.2 * np.cos(wp * t), np.full_like(t, 0.1)])
    alpha = np.column_stack([-0.3 * wr * np.sin(wr * t), -0.2 * wp * np.sin(wp * t),
                             np.zeros_like(t)])
    a_ref = np.column_stack([0.2 * np.sin(5.0 * t), 0.1 * np.cos(4.0 * t),
                             9.81 + np.sin(7.0 * t)])
    lever = np.cross(alpha, p) + np.cross(rates, np.cross(rates, p))
    corrected = LeverArm(tuple(p), fs=fs).update(a_ref + lever, rates)
    error = corrected[10:] - a_ref[10:]
    size = np.sqrt(np.mean(lever[10:] ** 2, axis=0))
    assert np.all(np.sqrt(np.mean(error ** 2, axis=0)) < 0.05 * size), (error, size)
    assert size[2] > 0.1 and size[0] > 0.01           # the levers were not negligible
