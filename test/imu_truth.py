"""Truth shared by the codec, reader and writer tests: IMU values and messages from rosbags.

Messages are built and serialised by rosbags' typestore (independent of the codec under test).
"""

from __future__ import annotations

import numpy as np
from rosbags.typesys import Stores, get_typestore

from npts_ros.imu.samples import ImuArrays
from npts_ros.msgs.topics import IMU_TYPE

TS2 = get_typestore(Stores.ROS2_JAZZY)
T0_NS = 1_700_000_000_000_000_000
ARRAYS_T0_NS = 1_700_000_000_123_456_789


def make_truth(count: int, seed: int = 0, *, t0_ns: int = T0_NS, period_ns: int = 1_000_000):
    """Random IMU values (the truth) with increasing stamps."""
    rng = np.random.default_rng(seed)
    return {
        'stamp_ns': (t0_ns + period_ns * np.arange(count, dtype=np.int64)
                     + rng.integers(0, 999, count)),
        'acc': rng.normal([0.0, 0.0, 9.81], 0.5, (count, 3)),
        'gyro': rng.normal(0.0, 0.1, (count, 3)),
        'quat': rng.normal(0.0, 1.0, (count, 4)),
        'cov': rng.normal(0.0, 1.0, (count, 3)),
    }


def imu_message(store, truth, i: int, frame_id: str, *, ros1: bool = False):
    """A rosbags Imu message object for sample i of the truth."""
    t = store.types
    sec, nanosec = divmod(int(truth['stamp_ns'][i]), 1_000_000_000)
    stamp = t['builtin_interfaces/msg/Time'](sec, nanosec)
    fields = (i, stamp, frame_id) if ros1 else (stamp, frame_id)  # ROS 1 headers have a seq
    header = t['std_msgs/msg/Header'](*fields)

    def cov(k):
        return np.array([truth['cov'][i, k], *range(1, 9)], dtype=np.float64)

    return t[IMU_TYPE](
        header, t['geometry_msgs/msg/Quaternion'](*truth['quat'][i]), cov(0),
        t['geometry_msgs/msg/Vector3'](*truth['gyro'][i]), cov(1),
        t['geometry_msgs/msg/Vector3'](*truth['acc'][i]), cov(2),
    )


def serialized(truth, frame_id: str = 'imu_link', *, little_endian: bool = True) -> list[bytes]:
    return [
        bytes(TS2.serialize_cdr(imu_message(TS2, truth, i, frame_id), IMU_TYPE,
                                little_endian=little_endian))
        for i in range(len(truth['stamp_ns']))
    ]


def bag_times(truth) -> np.ndarray:
    return truth['stamp_ns'] + 2_000_000  # received 2 ms after the stamp


def assert_matches_truth(imu: ImuArrays, truth, *, frame_id: str = 'imu_link', start: int = 0):
    n = len(imu)
    sel = slice(start, start + n)
    np.testing.assert_array_equal(imu.header_stamp_ns, truth['stamp_ns'][sel])
    np.testing.assert_array_equal(imu.receive_time_ns, bag_times(truth)[sel])
    np.testing.assert_array_equal(imu.linear_acceleration, truth['acc'][sel])
    np.testing.assert_array_equal(imu.angular_velocity, truth['gyro'][sel])
    np.testing.assert_array_equal(imu.orientation, truth['quat'][sel])
    np.testing.assert_array_equal(imu.orientation_covariance0, truth['cov'][sel, 0])
    np.testing.assert_array_equal(imu.angular_velocity_covariance0, truth['cov'][sel, 1])
    np.testing.assert_array_equal(imu.linear_acceleration_covariance0, truth['cov'][sel, 2])
    assert [imu.frame_id(i) for i in range(n)] == [frame_id] * n


def assert_same_arrays(a: ImuArrays, b: ImuArrays):
    for name in ('header_stamp_ns', 'receive_time_ns', 'linear_acceleration', 'angular_velocity',
                 'orientation', 'orientation_covariance0', 'angular_velocity_covariance0',
                 'linear_acceleration_covariance0'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert [a.frame_id(i) for i in range(len(a))] == [b.frame_id(i) for i in range(len(b))]


def arrays(count: int, seed: int = 0):
    """Stamps (ns, 5 ms apart), and two random (count, 3) vector series."""
    rng = np.random.default_rng(seed)
    stamps = ARRAYS_T0_NS + 5_000_000 * np.arange(count, dtype=np.int64)
    return stamps, rng.normal(0.0, 3.0, (count, 3)), rng.normal(0.0, 0.2, (count, 3))
