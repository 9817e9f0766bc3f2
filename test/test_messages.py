"""
ROS-side conversions of the node, checked against rclpy's own (de)serialisers, scipy and
the documented message layouts; no graph needed.
"""


import numpy as np
import pytest
import scipy.signal

pytest.importorskip('rclpy')

from geometry_msgs.msg import AccelStamped  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from npts_ros.errors import InputError  # noqa: E402
from npts_ros.estimator import Estimator, EstimatorConfig, Predictions  # noqa: E402
from npts_ros.node import messages  # noqa: E402
from npts_ros.physics.params import PAPER_PARAMETERS  # noqa: E402

NS = 1_000_000_000


def _imu(stamp_ns, accel, gyro, frame_id='imu_link', orientation_covariance0=0.0):
    msg = Imu()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, NS)
    msg.header.frame_id = frame_id
    msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = accel
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = gyro
    msg.orientation_covariance[0] = orientation_covariance0
    return msg


def _sample_messages():
    rng = np.random.default_rng(1)
    stamps = [1_700_000_000 * NS + i * 1_000_000 for i in range(6)]
    stamps[3] = 0
    frames = ['imu_link', 'imu_link', 'imu', 'a_much_longer_frame_name', 'imu_link', '']
    accel = rng.standard_normal((6, 3)) + [0, 0, 9.81]
    gyro = 0.1 * rng.standard_normal((6, 3))
    covariance = [0.0, -1.0, 0.0, -1.0, 0.0, 0.01]
    msgs = [_imu(s, tuple(a), tuple(g), f, c)
            for s, a, g, f, c in zip(stamps, accel, gyro, frames, covariance)]
    return msgs, np.array(stamps), accel, gyro, frames, np.array(covariance)


# --- IMU in ---------------------------------------------------------------------------------

def test_imu_arrays_read_what_rclpy_serialises():
    msgs, stamps, accel, gyro, frames, covariance = _sample_messages()
    receive = np.arange(6, dtype=np.int64) + 42
    raws = [serialize_message(m) for m in msgs]
    batch = messages.imu_arrays_from_raw(raws, receive)
    np.testing.assert_array_equal(batch.header_stamp_ns, stamps)
    np.testing.assert_array_equal(batch.receive_time_ns, receive)
    np.testing.assert_array_equal(batch.linear_acceleration, accel)
    np.testing.assert_array_equal(batch.angular_velocity, gyro)
    assert [batch.frame_ids[i] for i in batch.frame_index] == frames
    np.testing.assert_array_equal(batch.has_orientation, covariance != -1.0)
    assert len(raws) - len(batch) == 0 and len(batch) == 6


def test_undecodable_messages_are_counted_and_the_rest_kept():
    msgs, stamps, accel, *_ = _sample_messages()
    raws = [serialize_message(m) for m in msgs]
    raws.insert(2, b'\x00\x01\x00\x00not an imu')
    batch = messages.imu_arrays_from_raw(raws, np.zeros(7, dtype=np.int64))
    assert len(raws) - len(batch) == 1
    np.testing.assert_array_equal(batch.header_stamp_ns, stamps)
    np.testing.assert_array_equal(batch.linear_acceleration, accel)
    with pytest.raises(InputError, match='receive_time_ns has 3 values'):
        messages.imu_arrays_from_raw(raws, np.zeros(3, dtype=np.int64))


def test_frame_mismatches():
    msgs, stamps, *_ = _sample_messages()
    batch = messages.imu_arrays_from_raw([serialize_message(m) for m in msgs], stamps + 5)
    np.testing.assert_array_equal(batch.header_stamp_ns, stamps)
    np.testing.assert_array_equal(batch.receive_time_ns, stamps + 5)
    assert batch.frame_mismatches('imu_link') == 3
    assert batch.frame_mismatches('') == 0


# --- predictions out ------------------------------------------------------------------------

def test_accel_stamped_messages_carry_the_predictions():
    rng = np.random.default_rng(2)
    stamps = 1_700_000_000 * NS + np.arange(4, dtype=np.int64) * 1_000_123
    outputs = rng.standard_normal((4, 3))   # npts_z_acc, npts_pitch_acc, neonate_z_acc
    predictions = Predictions(stamp_ns=stamps, floor=np.zeros((4, 3)), outputs=outputs)
    npts, neonate = messages.accel_stamped_raw(predictions, frame_id='base_link')
    for i, (a, b) in enumerate(zip(npts, neonate)):
        msg_a = deserialize_message(a, AccelStamped)
        msg_b = deserialize_message(b, AccelStamped)
        for msg in (msg_a, msg_b):
            assert msg.header.stamp.sec * NS + msg.header.stamp.nanosec == stamps[i]
            assert msg.header.frame_id == 'base_link'
        assert msg_a.accel.linear.z == outputs[i, 0] and msg_a.accel.angular.y == outputs[i, 1]
        assert (msg_a.accel.linear.x, msg_a.accel.angular.x, msg_a.accel.angular.z) == (0, 0, 0)
        assert msg_b.accel.linear.z == outputs[i, 2]
        assert (msg_b.accel.linear.x, msg_b.accel.angular.y) == (0, 0)


def test_accel_stamped_messages_of_few_and_many_predictions_are_the_same_bytes():
    # a few predictions are serialised with struct, more with numpy
    rng = np.random.default_rng(3)
    stamps = 1_700_000_000 * NS + np.arange(12, dtype=np.int64) * 999_983
    predictions = Predictions(stamp_ns=stamps, floor=np.zeros((12, 3)),
                              outputs=rng.standard_normal((12, 3)))
    many = messages.accel_stamped_raw(predictions, frame_id='base_link')
    for start in range(0, 12, 3):
        part = Predictions(stamp_ns=stamps[start:start + 3], floor=np.zeros((3, 3)),
                           outputs=predictions.outputs[start:start + 3])
        few = messages.accel_stamped_raw(part, frame_id='base_link')
        assert few == (many[0][start:start + 3], many[1][start:start + 3])


# --- PSD ----------------------------------------------------------------------------------

def _run_estimator(n=6000, fs=500.0):
    rng = np.random.default_rng(4)
    t = np.arange(n) / fs
    stamps = 1_700_000_000 * NS + np.arange(n, dtype=np.int64) * int(1e9 / fs)
    accel = np.column_stack([0.1 * rng.standard_normal(n), 0.1 * rng.standard_normal(n),
                             9.81 + np.sin(2 * np.pi * 8 * t) + 0.2 * rng.standard_normal(n)])
    gyro = np.column_stack([np.zeros(n), 0.02 * rng.standard_normal(n), np.zeros(n)])
    config = EstimatorConfig(psd_nperseg=500, psd_segments=4)
    estimator = Estimator(PAPER_PARAMETERS, config)
    predictions = estimator.process(stamps, accel, gyro)
    return estimator, predictions, fs


def _readme_decoder(msg):
    """The README's subscriber example, verbatim in spirit: layout only, no npts_ros."""
    rows, bins = msg.layout.dim
    offset = msg.layout.data_offset
    sec, nanosec, fs_hz, nperseg, noverlap, segments, n_segments, duration_s = msg.data[:offset]
    table = np.asarray(msg.data[offset:]).reshape(rows.size, bins.size)
    names = [item.split(' [')[0] for item in rows.label.split(', ')]
    return dict(zip(names, table)), int(sec) * NS + int(nanosec), fs_hz


def test_psd_message_is_welch_of_each_channel_over_its_data_window():
    estimator, predictions, fs = _run_estimator()
    snapshot = messages.psd_snapshot(estimator, window='hann', detrend='constant')
    msg = deserialize_message(serialize_message(messages.psd_message(snapshot)),
                              Float64MultiArray)
    psd, stamp_ns, fs_hz = _readme_decoder(msg)
    assert stamp_ns == predictions.stamp_ns[-1] and fs_hz == fs
    start, stop = estimator.psd_estimator.data_window
    series = {'floor_z_acc': predictions.floor[:, 0], 'npts_z_acc': predictions.outputs[:, 0],
              'neonate_z_acc': predictions.outputs[:, 2],
              'npts_pitch_acc': predictions.outputs[:, 1]}
    for name, x in series.items():
        f, expected = scipy.signal.welch(x[start:stop], fs=fs, window='hann', nperseg=500,
                                         noverlap=250, detrend='constant')
        np.testing.assert_allclose(psd['frequency_hz'], f, rtol=1e-12)
        np.testing.assert_allclose(psd[name], expected, rtol=1e-9, atol=1e-18 * expected.max())
    back = messages.psd_from_message(msg)
    assert back.stamp_ns == snapshot.stamp_ns and back.units == snapshot.units
    assert (back.nperseg, back.noverlap, back.segments, back.n_segments) == (500, 250, 4, 4)
    assert back.duration_s == pytest.approx((500 + 3 * 250) / fs)
    assert (back.window, back.detrend) == ('hann', 'constant')
    assert back.units['npts_pitch_acc'] == '(rad/s^2)^2/Hz'
    band = back.f_hz >= 0.5
    assert back.peak_hz('floor_z_acc') == back.f_hz[band][np.argmax(psd['floor_z_acc'][band])]
    assert back.peak_hz('floor_z_acc') == 8.0


def test_psd_layout_errors_and_foxglove_paths():
    estimator, _, _ = _run_estimator()
    snapshot = messages.psd_snapshot(estimator, window='hann', detrend='constant')
    msg = messages.psd_message(snapshot)
    msg.layout.data_offset = 0
    with pytest.raises(InputError, match='data_offset'):
        messages.psd_from_message(msg)
    nfreq = len(snapshot.f_hz)
    paths = messages.foxglove_psd_paths('/psd', nfreq)
    spans = []
    for row, path in paths.items():
        first, last = (int(v) for v in path.split('[')[1].rstrip(']').split(':'))
        spans.append((first, last))
        assert last - first + 1 == nfreq        # Foxglove slices include both ends
    assert spans[0][0] == 8 and spans[-1][1] == 8 + 5 * nfreq - 1
    assert all(b[0] == a[1] + 1 for a, b in zip(spans, spans[1:]))
    assert Estimator(PAPER_PARAMETERS).psd() is None
