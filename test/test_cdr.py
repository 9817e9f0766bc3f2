"""Tests of npts_ros.msgs.cdr against rosbags' serialiser and deserialiser.

Truth: messages built and serialised by rosbags' typestore (:mod:`imu_truth`), and rosbags'
message-by-message decoder (:func:`npts_ros.bag.reader.decode_imu_messages`). Batch sizes on
both sides of :data:`~npts_ros.msgs.cdr.SMALL_BATCH` exercise both decoders (struct for a
few messages, numpy for blocks).
"""

from __future__ import annotations

import struct

import numpy as np
import pytest
from imu_truth import (
    TS2,
    arrays,
    assert_matches_truth,
    assert_same_arrays,
    bag_times,
    imu_message,
    make_truth,
    serialized,
)

from npts_ros.bag.reader import decode_imu_messages
from npts_ros.errors import InputError
from npts_ros.imu.samples import ImuArrays
from npts_ros.msgs.cdr import (
    accel_stamped_cdr,
    clock_cdr,
    SMALL_BATCH,
    decode_imu_cdr,
    imu_arrays_cdr,
    imu_cdr,
)
from npts_ros.msgs.topics import ACCEL_STAMPED_TYPE, CLOCK_TYPE, IMU_TYPE

# --- decoding: the fast Imu decoder against rosbags' deserialiser ----------------------------


@pytest.mark.parametrize('count', [1, SMALL_BATCH, SMALL_BATCH + 4])
@pytest.mark.parametrize('little_endian', [True, False])
@pytest.mark.parametrize('frame_len', [0, 1, 2, 3, 4, 5, 7, 8])
def test_fast_decoder_equals_typestore_for_every_padding(frame_len, little_endian, count):
    truth = make_truth(count, seed=frame_len)
    frame_id = 'abcdefgh'[:frame_len]
    raws = serialized(truth, frame_id, little_endian=little_endian)
    assert raws[0][1] == int(little_endian)  # the encapsulation says which byte order
    fast = decode_imu_cdr(raws, bag_times(truth), topic='/x')
    slow = decode_imu_messages(raws, bag_times(truth), topic='/x')
    assert_same_arrays(fast, slow)
    assert_matches_truth(fast, truth, frame_id=frame_id)


@pytest.mark.parametrize('count', [10, 40])
def test_fast_decoder_mixed_frame_id_lengths_in_one_chunk(count):
    truth = make_truth(count, seed=3)
    names = ['', 'a', 'abcdefg', 'abcdefgh', 'base_link/imu']
    frames = [names[i % 5] for i in range(count)]
    raws = [bytes(TS2.serialize_cdr(imu_message(TS2, truth, i, frames[i]), IMU_TYPE))
            for i in range(count)]
    fast = decode_imu_cdr(raws, bag_times(truth))
    assert_same_arrays(fast, decode_imu_messages(raws, bag_times(truth)))
    assert fast.frame_ids == tuple(names)
    assert [fast.frame_id(i) for i in range(count)] == frames


@pytest.mark.parametrize('count', [6, SMALL_BATCH + 6])
def test_byte_orders_mixed_across_message_sizes_decode_as_in_a_block(count):
    """Each size's messages in one byte order is readable; one size in two orders is not."""
    truth = make_truth(count, seed=5)
    little = serialized(truth, 'ab')
    big = serialized(truth, 'abcdefghij', little_endian=False)   # another size
    raws = [little[i] if i % 2 else big[i] for i in range(count)]
    fast = decode_imu_cdr(raws, bag_times(truth))
    assert_same_arrays(fast, decode_imu_messages(raws, bag_times(truth)))
    same_size = [little[i] if i % 2 else serialized(truth, 'ab', little_endian=False)[i]
                 for i in range(count)]
    with pytest.raises(InputError, match='one byte order'):
        decode_imu_cdr(same_size, bag_times(truth))


@pytest.mark.parametrize('count', [5, SMALL_BATCH + 5])
@pytest.mark.parametrize('damage', ['xcdr2', 'short', 'bad_length', 'no_terminator'])
def test_fast_decoder_refuses_what_it_cannot_read_and_typestore_names_the_message(damage, count):
    truth = make_truth(count)
    raws = serialized(truth, 'imu')
    bad = bytearray(raws[3])
    if damage == 'xcdr2':
        bad[1] = 0x07
    elif damage == 'short':
        del bad[-8:]
    elif damage == 'bad_length':
        bad[12:16] = struct.pack('<I', 200)
    else:
        bad[19] = ord('x')  # 'imu' + terminator at bytes 16..19
    raws[3] = bytes(bad)
    with pytest.raises(InputError):
        decode_imu_cdr(raws, bag_times(truth))
    with pytest.raises(InputError, match='message 3 of /t'):
        decode_imu_messages(raws, bag_times(truth), topic='/t')


def test_decoder_rejects_mismatched_receive_times():
    truth = make_truth(3)
    with pytest.raises(InputError, match='receive_time_ns has 2 values'):
        decode_imu_cdr(serialized(truth), bag_times(truth)[:2])


# --- encoding: bytes equal to rosbags' serialiser --------------------------------------------


def time_msg(ns: int):
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return TS2.types['builtin_interfaces/msg/Time'](sec, nanosec)


def vector(values):
    return TS2.types['geometry_msgs/msg/Vector3'](*map(float, values))


def rosbags_imu(ns, acc, gyro, frame_id, quat, covs):
    t = TS2.types
    return t[IMU_TYPE](
        t['std_msgs/msg/Header'](time_msg(ns), frame_id), t['geometry_msgs/msg/Quaternion'](*quat),
        np.asarray(covs[0], float), vector(gyro), np.asarray(covs[1], float), vector(acc),
        np.asarray(covs[2], float),
    )


@pytest.mark.parametrize('frame_len', [0, 1, 2, 3, 4, 5, 7, 8, 13])
def test_imu_cdr_is_byte_identical_to_rosbags(frame_len):
    stamps, acc, gyro = arrays(6, seed=frame_len)
    frame_id = 'imu_link/abcdef'[:frame_len]
    rng = np.random.default_rng(1)
    quat, covs = rng.normal(size=(6, 4)), rng.normal(size=(6, 3, 9))
    mine = imu_cdr(stamps, acc, gyro, frame_id=frame_id, orientation=quat,
                   orientation_covariance=covs[:, 0], angular_velocity_covariance=covs[:, 1],
                   linear_acceleration_covariance=covs[:, 2])
    for i, raw in enumerate(mine):
        msg = rosbags_imu(stamps[i], acc[i], gyro[i], frame_id, quat[i], covs[i])
        assert raw == bytes(TS2.serialize_cdr(msg, IMU_TYPE, little_endian=True))


def test_imu_cdr_without_orientation_marks_it_unknown():
    stamps, acc, gyro = arrays(2)
    (raw, _) = imu_cdr(stamps, acc, gyro)
    msg = TS2.deserialize_cdr(raw, IMU_TYPE)
    assert msg.orientation_covariance[0] == -1.0  # sensor_msgs/Imu: "no orientation estimate"
    assert not np.any(msg.angular_velocity_covariance)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_000, 123_456_789)


def test_imu_cdr_rejects_bad_shapes():
    stamps, acc, gyro = arrays(4)
    with pytest.raises(InputError, match='angular_velocity has shape'):
        imu_cdr(stamps, acc, gyro[:, :2])


def test_accel_stamped_and_clock_are_byte_identical_to_rosbags():
    stamps, lin, ang = arrays(5, seed=2)
    stamps = np.concatenate([stamps, [0, -1]])  # -1 ns is sec -1, nanosec 999999999 in ROS
    lin, ang = np.vstack([lin, lin[:2]]), np.vstack([ang, ang[:2]])
    accel = TS2.types['geometry_msgs/msg/Accel']
    for i, raw in enumerate(accel_stamped_cdr(stamps, lin, ang, frame_id='npts')):
        header = TS2.types['std_msgs/msg/Header'](time_msg(stamps[i]), 'npts')
        msg = TS2.types[ACCEL_STAMPED_TYPE](header, accel(vector(lin[i]), vector(ang[i])))
        assert raw == bytes(TS2.serialize_cdr(msg, ACCEL_STAMPED_TYPE, little_endian=True))
    for ns, raw in zip(stamps.tolist(), clock_cdr(stamps), strict=True):
        msg = TS2.types[CLOCK_TYPE](time_msg(ns))
        assert raw == bytes(TS2.serialize_cdr(msg, CLOCK_TYPE, little_endian=True))
    assert TS2.deserialize_cdr(clock_cdr([-1])[0], CLOCK_TYPE).clock.nanosec == 999_999_999


def test_imu_arrays_encode_and_decode_back_unchanged():
    truth = make_truth(30, seed=11)
    frames = ['a', 'bb', 'a', 'ccc', 'bb'] * 6
    raws = [bytes(TS2.serialize_cdr(imu_message(TS2, truth, i, frames[i]), IMU_TYPE))
            for i in range(30)]
    imu = decode_imu_cdr(raws, bag_times(truth), topic='/x', first_index=4)
    again = decode_imu_cdr(imu_arrays_cdr(imu), imu.receive_time_ns, topic='/x', first_index=4)
    assert_same_arrays(again, imu)
    assert again.frame_ids == imu.frame_ids and (again.topic, again.first_index) == ('/x', 4)
    assert imu_arrays_cdr(ImuArrays.empty()) == []



def test_accel_stamped_one_is_the_block_serialiser():
    # struct (one message) against numpy (a block): the same bytes, awkward values included
    from npts_ros.msgs.cdr import accel_stamped_one

    rng = np.random.default_rng(9)
    stamps = [0, 1, 999_999_999, 1_000_000_000, 1_700_000_000_123_456_789, -1]
    linear = rng.normal(size=(len(stamps), 3))
    angular = rng.normal(size=(len(stamps), 3))
    linear[0], angular[1, 2], linear[2, 1] = -0.0, np.inf, 1e-310
    for frame_id in ('', 'a', 'base_link', 'x' * 7, 'x' * 8, 'ünï'):
        block = accel_stamped_cdr(stamps, linear, angular, frame_id=frame_id)
        one = [accel_stamped_one(t, lin.tolist(), ang.tolist(), frame_id=frame_id)
               for t, lin, ang in zip(stamps, linear, angular, strict=True)]
        assert one == block
