"""Tests of npts_ros.bag.writer: bags readable by rosbags, copies byte for byte.

Independent truth: rosbags' AnyReader and the mcap library read the written bags; rclpy's own
QoS profiles define the offered QoS. (The message bytes are checked in test_cdr.py.)
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from external import EXTERNAL
from imu_truth import arrays
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from rosbags.rosbag1 import Writer as Writer1
from rosbags.typesys import Stores, get_typestore

from npts_ros.bag import BagDamagedError, BagFormatError, BagReader, BagTopicError
from npts_ros.bag.writer import (
    RELIABLE_QOS,
    SENSOR_DATA_QOS,
    BagWriter,
    diagnostic_array,
    float64_multi_array,
)
from npts_ros.errors import InputError
from npts_ros.msgs.cdr import accel_stamped_cdr, clock_cdr, imu_cdr
from npts_ros.msgs.topics import (
    ACCEL_STAMPED_TYPE,
    CLOCK_TYPE,
    DIAGNOSTIC_ARRAY_TYPE,
    FLOAT64_MULTI_ARRAY_TYPE,
    IMU_TYPE,
)

TS = get_typestore(Stores.ROS2_JAZZY)
TS1 = get_typestore(Stores.ROS1_NOETIC)


def test_float64_multi_array_layout_follows_the_message_convention():
    data = np.arange(6.0).reshape(2, 3)
    msg = float64_multi_array(TS, data, labels=['channel', 'frequency'])
    dims = msg.layout.dim
    assert [(d.label, d.size, d.stride) for d in dims] == [('channel', 2, 6), ('frequency', 3, 3)]
    # MultiArrayLayout.msg: element [i, j] is data[offset + dim[1].stride * i + j].
    assert msg.data[msg.layout.data_offset + dims[1].stride * 1 + 2] == data[1, 2]
    with pytest.raises(InputError):
        float64_multi_array(TS, data, labels=['only one'])


def test_offered_qos_matches_rclpy_profiles():
    qos = pytest.importorskip('rclpy.qos')
    for mine, theirs in ((SENSOR_DATA_QOS[0], qos.qos_profile_sensor_data),
                         (RELIABLE_QOS[0], qos.QoSProfile(depth=10))):
        assert mine.history.value == int(theirs.history)
        assert mine.depth == theirs.depth
        assert mine.reliability.value == int(theirs.reliability)
        assert mine.durability.value == int(theirs.durability)


def write_outputs(path: Path, *, storage: str = 'mcap') -> dict:
    stamps, acc, gyro = arrays(50, seed=3)
    bag_ns = stamps + 1_000
    with BagWriter(path, storage=storage) as bag:
        bag.add_topic('floor/imu', IMU_TYPE)
        bag.add_topic('npts/accel', ACCEL_STAMPED_TYPE)
        bag.add_topic('/clock', CLOCK_TYPE)
        bag.add_topic('npts/psd', FLOAT64_MULTI_ARRAY_TYPE)
        bag.add_topic('/diagnostics', DIAGNOSTIC_ARRAY_TYPE)
        bag.write_many('floor/imu', bag_ns, imu_cdr(stamps, acc, gyro, frame_id='floor'))
        bag.write_many('/npts/accel', bag_ns, accel_stamped_cdr(stamps, acc, gyro))
        bag.write_many('clock', bag_ns, clock_cdr(stamps))
        bag.write_message('npts/psd', bag_ns[-1],
                          float64_multi_array(bag.typestore, acc.T, labels=['axis', 'sample']))
        bag.write_message('/diagnostics', bag_ns[-1], diagnostic_array(
            bag.typestore, stamps[-1], name='npts', level=1, message='a_w high',
            values={'a_w': '0.51'}))
        counts = bag.message_counts
    return {'stamps': stamps, 'bag_ns': bag_ns, 'acc': acc, 'gyro': gyro, 'counts': counts}


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_written_bag_reads_back_with_rosbags(tmp_path, storage):
    truth = write_outputs(tmp_path / 'out', storage=storage)
    assert truth['counts'] == {'/floor/imu': 50, '/npts/accel': 50, '/clock': 50,
                               '/npts/psd': 1, '/diagnostics': 1}
    suffix = '.mcap' if storage == 'mcap' else '.db3'
    assert (tmp_path / 'out' / 'metadata.yaml').exists()
    assert (tmp_path / 'out' / f'out{suffix}').exists()
    with AnyReader([tmp_path / 'out']) as reader:
        topics = reader.topics
        assert {name: info.msgcount for name, info in topics.items()} == truth['counts']
        imu_qos = topics['/floor/imu'].connections[0].ext.offered_qos_profiles[0]
        assert imu_qos.reliability == QosReliability.BEST_EFFORT
        assert (imu_qos.history, imu_qos.depth) == (QosHistory.KEEP_LAST, 5)
        out_qos = topics['/npts/accel'].connections[0].ext.offered_qos_profiles[0]
        assert out_qos.reliability == QosReliability.RELIABLE
        assert out_qos.durability == QosDurability.VOLATILE
        got = {}
        for conn, time_ns, raw in reader.messages():
            got.setdefault(conn.topic, []).append((time_ns, reader.deserialize(raw, conn.msgtype)))
    imu = [m for _, m in got['/floor/imu']]
    np.testing.assert_array_equal([t for t, _ in got['/floor/imu']], truth['bag_ns'])
    np.testing.assert_array_equal([[m.linear_acceleration.x, m.linear_acceleration.y,
                                    m.linear_acceleration.z] for m in imu], truth['acc'])
    assert {m.header.frame_id for m in imu} == {'floor'}
    accel = [m.accel.angular for _, m in got['/npts/accel']]
    np.testing.assert_array_equal([[a.x, a.y, a.z] for a in accel], truth['gyro'])
    (_, psd), = got['/npts/psd']
    np.testing.assert_array_equal(np.reshape(psd.data, (3, 50)), truth['acc'].T)
    (_, diag), = got['/diagnostics']
    assert (diag.status[0].level, diag.status[0].values[0].value) == (1, '0.51')


@pytest.mark.parametrize('interrupt', [KeyboardInterrupt, RuntimeError])
def test_interrupted_writing_leaves_a_complete_bag(tmp_path, interrupt):
    stamps, acc, gyro = arrays(3000, seed=4)
    with pytest.raises(interrupt), BagWriter(tmp_path / 'out') as bag:
        bag.add_topic('floor/imu', IMU_TYPE)
        bag.write_many('floor/imu', stamps, imu_cdr(stamps, acc, gyro))
        raise interrupt
    assert (tmp_path / 'out' / 'metadata.yaml').exists()
    with AnyReader([tmp_path / 'out']) as reader:  # rosbags opens it: footer and index intact
        assert reader.message_count == 3000
    with BagReader(tmp_path / 'out') as reader:
        assert reader.summary.damage is None and not reader.summary.notes
        np.testing.assert_array_equal(reader.read_imu().linear_acceleration, acc)


def test_write_imu_round_trip(tmp_path):
    stamps, acc, gyro = arrays(40, seed=5)
    raws = imu_cdr(stamps[:20], acc[:20], gyro[:20], frame_id='a')
    raws += imu_cdr(stamps[20:], acc[20:], gyro[20:], frame_id='bb')
    with BagWriter(tmp_path / 'src') as bag:
        bag.add_topic('floor/imu', IMU_TYPE)
        bag.write_many('floor/imu', stamps + 7, raws)
    with BagReader(tmp_path / 'src') as reader:
        imu = reader.read_imu()
    with BagWriter(tmp_path / 'copy') as bag:
        bag.add_topic('npts/imu', IMU_TYPE)
        assert bag.write_imu('npts/imu', imu) == 40
    with AnyReader([tmp_path / 'copy']) as reader:
        again = [raw for _, _, raw in reader.messages()]
    assert again == raws  # covariances beyond [0] were zero, so nothing was lost


def test_copy_from_keeps_topics_types_qos_and_bytes(tmp_path):
    write_outputs(tmp_path / 'src')
    with BagReader(tmp_path / 'src') as reader, BagWriter(tmp_path / 'copy') as bag:
        copied = bag.copy_from(reader, exclude=['clock'])
    assert copied == {'/floor/imu': 50, '/npts/accel': 50, '/npts/psd': 1, '/diagnostics': 1}
    with AnyReader([tmp_path / 'src']) as src, AnyReader([tmp_path / 'copy']) as dst:
        want = [(c.topic, t, raw) for c, t, raw in src.messages() if c.topic != '/clock']
        assert [(c.topic, t, raw) for c, t, raw in dst.messages()] == want
        qos = {n: i.connections[0].ext.offered_qos_profiles for n, i in dst.topics.items()}
        assert qos['/floor/imu'] == list(SENSOR_DATA_QOS)


def test_copy_from_ros1_converts_to_cdr(tmp_path):
    stamps, acc, gyro = arrays(10, seed=6)
    t = TS1.types
    path = tmp_path / 'in.bag'
    with Writer1(path) as writer:
        conn = writer.add_connection('/floor/imu', IMU_TYPE, typestore=TS1)
        for i, ns in enumerate(stamps.tolist()):
            sec, nanosec = divmod(ns, 1_000_000_000)
            msg = t[IMU_TYPE](
                t['std_msgs/msg/Header'](i, t['builtin_interfaces/msg/Time'](sec, nanosec), 'imu'),
                t['geometry_msgs/msg/Quaternion'](0.0, 0.0, 0.0, 1.0), np.zeros(9),
                t['geometry_msgs/msg/Vector3'](*gyro[i]), np.zeros(9),
                t['geometry_msgs/msg/Vector3'](*acc[i]), np.zeros(9))
            writer.write(conn, ns, TS1.serialize_ros1(msg, IMU_TYPE))
    with BagReader(path) as reader, BagWriter(tmp_path / 'out') as bag:
        assert bag.copy_from(reader) == {'/floor/imu': 10}
    with BagReader(tmp_path / 'out') as reader:
        assert reader.summary.storage == 'mcap'
        imu = reader.read_imu()
    np.testing.assert_array_equal(imu.linear_acceleration, acc)
    np.testing.assert_array_equal(imu.header_stamp_ns, stamps)


def test_copy_from_a_bag_with_custom_types(tmp_path):
    if not EXTERNAL.exists():
        pytest.skip('external bags not present')
    with BagReader(EXTERNAL / 'cougars' / 'SO_bag') as reader, BagWriter(tmp_path / 'out') as bag:
        copied = bag.copy_from(reader, topics=['/coug2/modem_imu', '/coug2/controls/command'])
    assert copied == {'/coug2/modem_imu': 161, '/coug2/controls/command': 201}
    with BagReader(tmp_path / 'out') as reader:
        command = next(reader.iter_raw(['/coug2/controls/command']))
        assert command.msgtype == 'frost_interfaces/msg/UCommand'
        assert reader.deserialize(command).header is not None
        assert len(reader.read_imu()) == 161


def test_copy_from_a_truncated_bag_copies_up_to_the_damage(tmp_path):
    stamps, acc, gyro = arrays(9000, seed=7)
    with BagWriter(tmp_path / 'src') as bag:
        bag.add_topic('floor/imu', IMU_TYPE)
        bag.write_many('floor/imu', stamps, imu_cdr(stamps, acc, gyro))
    mcap = tmp_path / 'src' / 'src.mcap'
    mcap.write_bytes(mcap.read_bytes()[:2_000_000])
    with BagReader(tmp_path / 'src') as reader, BagWriter(tmp_path / 'out') as bag:
        readable = reader.summary.message_count
        with pytest.raises(BagDamagedError) as info:
            bag.copy_from(reader)
    assert info.value.messages_read == {'/floor/imu': readable}
    with BagReader(tmp_path / 'out') as reader:
        np.testing.assert_array_equal(reader.read_imu().linear_acceleration, acc[:readable])


def test_writer_errors(tmp_path):
    (tmp_path / 'exists').mkdir()
    with pytest.raises(BagFormatError, match='exists'):
        BagWriter(tmp_path / 'exists')
    with BagWriter(tmp_path / 'out') as bag:
        bag.add_topic('floor/imu', IMU_TYPE)
        with pytest.raises(BagTopicError, match='already'):
            bag.add_topic('/floor/imu', IMU_TYPE)
        with pytest.raises(BagTopicError, match='add_topic'):
            bag.write('npts/accel', 0, b'')
        with pytest.raises(BagTopicError, match='unknown message type'):
            bag.add_topic('x', 'acme_msgs/msg/Nothing')
        with pytest.raises(InputError, match='2 bag times for 1 messages'):
            bag.write_many('floor/imu', [1, 2], [b''])
    with pytest.raises(BagFormatError, match='closed'):
        bag.write('floor/imu', 0, b'')
    shutil.rmtree(tmp_path / 'out')
