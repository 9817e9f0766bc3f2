"""Tests of npts_ros.bag (reader, sources, summary) against bags written by other code.

Truth comes from outside the reader: messages built and serialised by rosbags' typestore (CDR
and ROS 1, :mod:`imu_truth`), bags written by rosbags' writers and by the mcap +
mcap-ros2-support writer, and the counts published with the external bags (their README) for
bags recorded by ros2 bag and ROS 1 rosbag.
"""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
from external import EXTERNAL
from imu_truth import (
    T0_NS,
    TS2,
    assert_matches_truth,
    assert_same_arrays,
    bag_times,
    imu_message,
    make_truth,
    serialized,
)
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from npts_ros.bag import (
    BagDamagedError,
    BagEmptyError,
    BagError,
    BagFormatError,
    BagNotFoundError,
    BagReader,
    BagTopicError,
    read_imu,
)
from npts_ros.bag.summary import TopicStamps
from npts_ros.errors import InputError
from npts_ros.imu.samples import ImuArrays
from npts_ros.msgs.cdr import decode_imu_cdr
from npts_ros.msgs.topics import IMU_TYPE

TS1 = get_typestore(Stores.ROS1_NOETIC)


def write_rosbag2(path: Path, topics: dict, *, storage: str = 'mcap') -> Path:
    """rosbags Writer: topics maps name -> (msgtype, [(bag time, raw)]), interleaved by time."""
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns = {name: writer.add_connection(name, msgtype, typestore=TS2)
                 for name, (msgtype, _) in topics.items()}
        merged = sorted((t, name, raw) for name, (_, items) in topics.items() for t, raw in items)
        for time_ns, name, raw in merged:
            writer.write(conns[name], time_ns, raw)
    return path


def imu_bag(path: Path, truth, *, topic: str = '/floor/imu', storage: str = 'mcap') -> Path:
    items = list(zip(bag_times(truth).tolist(), serialized(truth), strict=True))
    return write_rosbag2(path, {topic: (IMU_TYPE, items)}, storage=storage)


def assert_one_line_naming(exc: BaseException, path: Path):
    text = str(exc)
    assert '\n' not in text
    assert str(path) in text


# --- the fast CDR decoder against rosbags' deserialiser ------------------------------------


def test_mixed_byte_orders_fall_back_to_the_typestore(tmp_path):
    truth = make_truth(30, seed=8)
    raws = [bytes(TS2.serialize_cdr(imu_message(TS2, truth, i, 'imu_link'), IMU_TYPE,
                                    little_endian=i % 2 == 0)) for i in range(30)]
    with pytest.raises(InputError):
        decode_imu_cdr(raws, bag_times(truth))
    items = list(zip(bag_times(truth).tolist(), raws, strict=True))
    write_rosbag2(tmp_path / 'bag', {'/floor/imu': (IMU_TYPE, items)})
    with BagReader(tmp_path / 'bag') as reader:
        assert_matches_truth(reader.read_imu(), truth)


# --- storages and writers --------------------------------------------------------------------


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_rosbag2_folder_and_bare_file_read_the_same_values(tmp_path, storage):
    truth = make_truth(300, seed=1)
    bag = imu_bag(tmp_path / 'bag', truth, storage=storage)
    suffix = '.mcap' if storage == 'mcap' else '.db3'
    for path in (bag, bag / f'bag{suffix}'):
        with BagReader(path) as reader:
            summary = reader.summary
            assert summary.storage == storage
            assert summary.message_count == 300
            assert summary.start_ns == bag_times(truth)[0]
            assert summary.end_ns == bag_times(truth)[-1]
            span_ns = bag_times(truth)[-1] - bag_times(truth)[0]
            assert summary.duration_s == pytest.approx(span_ns / 1e9)
            (topic,) = summary.topics
            assert (topic.name, topic.msgtype) == ('/floor/imu', IMU_TYPE)
            assert topic.message_count == 300
            assert_matches_truth(reader.read_imu(), truth)


def test_ros1_bag_reads_through_the_typestore(tmp_path):
    truth = make_truth(120, seed=2)
    path = tmp_path / 'ros1.bag'
    with Writer1(path) as writer:
        conn = writer.add_connection('/floor/imu', IMU_TYPE, typestore=TS1)
        for i, time_ns in enumerate(bag_times(truth).tolist()):
            raw = TS1.serialize_ros1(imu_message(TS1, truth, i, 'imu_link', ros1=True), IMU_TYPE)
            writer.write(conn, time_ns, raw)
    with BagReader(path) as reader:
        assert reader.summary.storage == 'rosbag1'
        imu = reader.read_imu()
        assert_matches_truth(imu, truth)
        raw = next(reader.iter_raw(['/floor/imu']))
        assert reader.deserialize(raw).header.frame_id == 'imu_link'


def test_mcap_written_by_the_mcap_ros2_library(tmp_path):
    from mcap_ros2.writer import Writer as McapRos2Writer

    msgdef = '\n'.join([
        'std_msgs/Header header', 'geometry_msgs/Quaternion orientation',
        'float64[9] orientation_covariance', 'geometry_msgs/Vector3 angular_velocity',
        'float64[9] angular_velocity_covariance', 'geometry_msgs/Vector3 linear_acceleration',
        'float64[9] linear_acceleration_covariance',
        '=' * 80, 'MSG: std_msgs/Header', 'builtin_interfaces/Time stamp', 'string frame_id',
        '=' * 80, 'MSG: builtin_interfaces/Time', 'int32 sec', 'uint32 nanosec',
        '=' * 80, 'MSG: geometry_msgs/Quaternion',
        'float64 x', 'float64 y', 'float64 z', 'float64 w',
        '=' * 80, 'MSG: geometry_msgs/Vector3', 'float64 x', 'float64 y', 'float64 z',
    ])
    truth = make_truth(500, seed=4)
    path = tmp_path / 'other.mcap'
    with path.open('wb') as stream:
        writer = McapRos2Writer(stream)
        schema = writer.register_msgdef(IMU_TYPE, msgdef)
        for i, time_ns in enumerate(bag_times(truth).tolist()):
            sec, nanosec = divmod(int(truth['stamp_ns'][i]), 1_000_000_000)

            def vec(name, i=i):
                return dict(zip('xyz', truth[name][i].tolist(), strict=True))

            def cov(k, i=i):
                return [float(truth['cov'][i, k]), *map(float, range(1, 9))]

            writer.write_message('/floor/imu', schema, {
                'header': {'stamp': {'sec': sec, 'nanosec': nanosec}, 'frame_id': 'imu_link'},
                'orientation': dict(zip('xyzw', truth['quat'][i].tolist(), strict=True)),
                'orientation_covariance': cov(0),
                'angular_velocity': vec('gyro'), 'angular_velocity_covariance': cov(1),
                'linear_acceleration': vec('acc'), 'linear_acceleration_covariance': cov(2),
            }, log_time=time_ns)
        writer.finish()
    with BagReader(path) as reader:
        assert reader.summary.storage == 'mcap'
        fast = reader.read_imu()
        assert_matches_truth(fast, truth)
        assert_same_arrays(fast, reader.read_imu(decoder='typestore'))


# --- topics -------------------------------------------------------------------------------


def other_message(i: int) -> bytes:
    msgtype = 'std_msgs/msg/Float64'
    return bytes(TS2.serialize_cdr(TS2.types[msgtype](float(i)), msgtype))


def several_topics_bag(path: Path, imu_topics: dict[str, int]) -> dict[str, dict]:
    truths = {name: make_truth(n, seed=k, t0_ns=T0_NS + 137 * k)
              for k, (name, n) in enumerate(imu_topics.items())}
    topics = {name: (IMU_TYPE, list(zip(bag_times(t).tolist(), serialized(t), strict=True)))
              for name, t in truths.items()}
    topics['/speed'] = ('std_msgs/msg/Float64', [(T0_NS + i, other_message(i)) for i in range(4)])
    write_rosbag2(path, topics)
    return truths


def test_imu_topic_choice(tmp_path):
    several_topics_bag(tmp_path / 'a', {'/floor/imu': 5, '/imu/data': 5})
    several_topics_bag(tmp_path / 'b', {'/imu/data': 5, '/npts/imu': 5, '/neonate/imu': 5})
    several_topics_bag(tmp_path / 'c', {'/imu/left': 5, '/imu/right': 6})
    with BagReader(tmp_path / 'a') as reader:
        assert reader.find_imu_topic() == '/floor/imu'
        assert reader.find_imu_topic('imu/data') == '/imu/data'
        assert reader.measured_imu_topics() == {}
    with BagReader(tmp_path / 'b') as reader:
        assert reader.find_imu_topic() == '/imu/data'
        assert reader.measured_imu_topics() == {'npts/imu': '/npts/imu',
                                                'neonate/imu': '/neonate/imu'}
    with BagReader(tmp_path / 'c') as reader, pytest.raises(BagTopicError) as info:
        reader.find_imu_topic()
    assert '/imu/left (5 messages)' in str(info.value)
    assert '/imu/right (6 messages)' in str(info.value)
    assert_one_line_naming(info.value, tmp_path / 'c')


def test_missing_topic_lists_the_topics_and_wrong_type_names_it(tmp_path):
    several_topics_bag(tmp_path / 'bag', {'/imu/data': 3})
    with BagReader(tmp_path / 'bag') as reader:
        with pytest.raises(BagTopicError) as info:
            reader.read_imu('floor/imu')
        assert f'/imu/data:{IMU_TYPE}' in str(info.value)
        assert '/speed:std_msgs/msg/Float64' in str(info.value)
        assert_one_line_naming(info.value, tmp_path / 'bag')
        wrong = 'has type std_msgs/msg/Float64, expected sensor_msgs/msg/Imu'
        with pytest.raises(BagTopicError, match=wrong):
            reader.read_imu('/speed')


def test_no_imu_topic_at_all(tmp_path):
    speed = ('std_msgs/msg/Float64', [(T0_NS, other_message(0))])
    write_rosbag2(tmp_path / 'bag', {'/speed': speed})
    with BagReader(tmp_path / 'bag') as reader:
        with pytest.raises(BagTopicError, match='/speed:std_msgs/msg/Float64'):
            reader.find_imu_topic()


def test_empty_bag_and_empty_topic(tmp_path):
    with Writer(tmp_path / 'empty', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.add_connection('/floor/imu', IMU_TYPE, typestore=TS2)
    with BagReader(tmp_path / 'empty') as reader:
        assert reader.summary.message_count == 0
        with pytest.raises(BagEmptyError, match='is empty') as info:
            reader.read_imu()
        assert_one_line_naming(info.value, tmp_path / 'empty')
    truth = make_truth(3)
    with Writer(tmp_path / 'half', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.add_connection('/npts/imu', IMU_TYPE, typestore=TS2)
        conn = writer.add_connection('/floor/imu', IMU_TYPE, typestore=TS2)
        for t, raw in zip(bag_times(truth).tolist(), serialized(truth), strict=True):
            writer.write(conn, t, raw)
    with BagReader(tmp_path / 'half') as reader:
        assert reader.measured_imu_topics() == {}
        with pytest.raises(BagEmptyError, match="'/npts/imu' .* has no messages"):
            reader.read_imu('npts/imu')


def test_chunks_of_several_topics_agree_with_the_whole_read(tmp_path):
    counts = {'/floor/imu': 53, '/npts/imu': 31, '/neonate/imu': 29}
    truths = several_topics_bag(tmp_path / 'bag', counts)
    names = ['floor/imu', 'npts/imu', 'neonate/imu']
    with BagReader(tmp_path / 'bag') as reader:
        chunks = list(reader.iter_imu(names, chunk_size=7))
        whole = reader.read_imu_topics(names)
    assert all(1 <= len(c) <= 7 for c in chunks)
    for name, truth in truths.items():
        mine = [c for c in chunks if c.topic == name]
        assert [c.first_index for c in mine] == list(np.cumsum([0] + [len(c) for c in mine[:-1]]))
        joined = ImuArrays.concatenate(mine)
        assert_same_arrays(joined, whole[name])
        assert_matches_truth(joined, truth)


def test_typestore_fallback_when_a_custom_definition_is_broken(tmp_path):
    truth = make_truth(10)
    path = tmp_path / 'bag'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        custom = writer.add_connection('/custom', 'acme_msgs/msg/Widget',
                                       msgdef='this is not a msg !!', rihs01='RIHS01_' + '0' * 64)
        conn = writer.add_connection('/floor/imu', IMU_TYPE, typestore=TS2)
        writer.write(custom, T0_NS, b'\x00\x01\x00\x00garbage!')
        for t, raw in zip(bag_times(truth).tolist(), serialized(truth), strict=True):
            writer.write(conn, t, raw)
    with BagReader(path) as reader:
        assert any('rosbags rejected the types' in note for note in reader.summary.notes)
        assert_matches_truth(reader.read_imu(), truth)


# --- header stamps -------------------------------------------------------------------------


def test_stamp_check():
    ns = np.arange(0, 100) * 10_000_000 + 5 * 10**9
    check = TopicStamps.from_stamps(ns, ns + 3_000_000)
    assert (check.header_stamps_zero, check.time_source) == (False, 'header')
    assert check.header_minus_bag_s == pytest.approx(-0.003)
    assert check.rate_hz == pytest.approx(100.0)
    zero = TopicStamps.from_stamps(np.zeros(100, np.int64), ns)
    assert (zero.header_stamps_zero, zero.time_source) == (True, 'receive')
    assert np.isnan(zero.header_minus_bag_s) and zero.rate_hz == pytest.approx(100.0)
    stuck = TopicStamps.from_stamps(np.repeat(ns[:50], 2), ns)
    assert stuck.time_source == 'receive', stuck.time_source_reason


# --- damaged bags ----------------------------------------------------------------------------


def test_unknown_path_and_not_a_bag(tmp_path):
    with pytest.raises(BagNotFoundError) as info:
        BagReader(tmp_path / 'nope')
    assert_one_line_naming(info.value, tmp_path / 'nope')
    text = tmp_path / 'notes.txt'
    text.write_text('hello')
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'definitely not an mcap file' * 10)
    empty_dir = tmp_path / 'folder'
    empty_dir.mkdir()
    not_sqlite = tmp_path / 'x.db3'
    not_sqlite.write_bytes(b'\x00' * 100)
    not_ros1 = tmp_path / 'x.bag'
    not_ros1.write_bytes(b'#ROSBAG V1.2\n' + b'\x00' * 50)
    for path in (text, junk, empty_dir, not_sqlite, not_ros1):
        with pytest.raises(BagFormatError) as info:
            BagReader(path)
        assert_one_line_naming(info.value, path)


def big_imu_bag(path: Path, count: int = 9000):
    """About 2.9 MB: three rosbags MCAP chunks of 1 MiB."""
    truth = make_truth(count, seed=9)
    return imu_bag(path, truth), truth


def intact_messages(mcap: Path, cut: int, times: np.ndarray) -> int:
    """Messages in the chunks that end before byte ``cut``, from the mcap library's index."""
    from mcap.reader import make_reader

    with mcap.open('rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    return sum(
        int(np.count_nonzero((times >= c.message_start_time) & (times <= c.message_end_time)))
        for c in chunks if c.chunk_start_offset + c.chunk_length <= cut
    )


def test_truncated_mcap_yields_what_precedes_the_damage_then_raises(tmp_path):
    bag, truth = big_imu_bag(tmp_path / 'bag')
    mcap = bag / 'bag.mcap'
    data = mcap.read_bytes()
    cut = int(len(data) * 0.6)
    intact = intact_messages(mcap, cut, bag_times(truth))
    mcap.write_bytes(data[:cut])
    with BagReader(bag) as reader:
        assert reader.summary.damage is not None and 'truncated' in reader.summary.damage
        (topic,) = reader.summary.topics
        assert 0 < topic.message_count < len(truth['stamp_ns'])
        chunks = []
        with pytest.raises(BagDamagedError) as info:
            for chunk in reader.iter_imu(chunk_size=1000):
                chunks.append(chunk)
        assert_one_line_naming(info.value, bag)
        # The reason is the salvage's own words, no exception class name in front.
        assert str(info.value).startswith(f'bag {bag} is damaged: file ends inside a record')
        got = ImuArrays.concatenate(chunks)
        # Everything before the damage came out: all messages of the chunks before the cut.
        assert len(got) == topic.message_count == info.value.messages_read['/floor/imu']
        assert len(got) == intact > 0
        assert_matches_truth(got, truth)
        with pytest.raises(BagDamagedError) as info:
            reader.read_imu()
        assert_same_arrays(info.value.partial['/floor/imu'], got)


def test_corrupted_record_in_the_middle(tmp_path):
    bag, truth = big_imu_bag(tmp_path / 'bag')
    mcap = bag / 'bag.mcap'
    data = bytearray(mcap.read_bytes())
    # The message record of sample 6000: opcode 0x05, uint64 length, channel, sequence, times.
    stamp = struct.pack('<QQ', bag_times(truth)[6000], bag_times(truth)[6000])
    at = data.index(stamp) - 15
    assert data[at] == 0x05
    data[at + 1:at + 9] = struct.pack('<Q', 2**40)  # an impossible record length
    mcap.write_bytes(bytes(data))
    with BagReader(bag) as reader:
        chunks = []
        with pytest.raises(BagDamagedError) as info:
            for chunk in reader.iter_imu(chunk_size=500):
                chunks.append(chunk)
    assert_one_line_naming(info.value, bag)
    got = ImuArrays.concatenate(chunks)
    # The chunks before the damaged one come out whole (rosbags reads a chunk at once).
    assert len(got) == intact_messages(mcap, at, bag_times(truth)) > 0
    assert_matches_truth(got, truth)


def test_interrupted_recording_without_metadata_or_index(tmp_path):
    truth = make_truth(9000, seed=5)
    path = tmp_path / 'bag'
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conn = writer.add_connection('/floor/imu', IMU_TYPE, typestore=TS2)
    for t, raw in zip(bag_times(truth).tolist(), serialized(truth), strict=True):
        writer.write(conn, t, raw)
    writer.abort()  # what a killed recorder leaves: no summary, no footer, no metadata.yaml
    assert not (path / 'metadata.yaml').exists()
    with BagReader(path) as reader:
        assert any('metadata.yaml' in note for note in reader.summary.notes)
        with pytest.raises(BagDamagedError) as info:
            reader.read_imu()
    got = info.value.partial['/floor/imu']
    assert len(got) > 6000
    assert_matches_truth(got, truth)


def test_truncated_sqlite_and_ros1_bags_give_one_line_errors(tmp_path):
    truth = make_truth(3000, seed=6)
    bag = imu_bag(tmp_path / 'sql', truth, storage='sqlite3')
    db = bag / 'sql.db3'
    db.write_bytes(db.read_bytes()[:int(db.stat().st_size * 0.6)])
    with pytest.raises(BagError) as info:
        with BagReader(bag) as reader:
            reader.read_imu()
    assert_one_line_naming(info.value, bag)
    path = tmp_path / 'ros1.bag'
    with Writer1(path) as writer:
        conn = writer.add_connection('/floor/imu', IMU_TYPE, typestore=TS1)
        raw = TS1.serialize_ros1(imu_message(TS1, truth, 0, 'imu', ros1=True), IMU_TYPE)
        for t in bag_times(truth).tolist():
            writer.write(conn, t, raw)
    path.write_bytes(path.read_bytes()[:int(path.stat().st_size * 0.6)])
    with pytest.raises(BagFormatError) as info:
        BagReader(path)
    assert_one_line_naming(info.value, path)


def test_read_imu_convenience_and_raw_messages(tmp_path):
    truths = several_topics_bag(tmp_path / 'bag', {'/floor/imu': 4})
    assert_matches_truth(read_imu(tmp_path / 'bag'), truths['/floor/imu'])
    with BagReader(tmp_path / 'bag') as reader:
        raws = list(reader.iter_raw())
        assert [r.topic for r in raws].count('/speed') == 4
        speed = [reader.deserialize(r).data for r in raws if r.topic == '/speed']
        assert speed == [0.0, 1.0, 2.0, 3.0]
        assert [r.bag_time_ns for r in raws] == sorted(r.bag_time_ns for r in raws)


# --- bags recorded by other people's software ---------------------------------------------

external = pytest.mark.skipif(not EXTERNAL.exists(), reason='external bags not present')


def gravity_median(imu: ImuArrays) -> float:
    return float(np.median(np.linalg.norm(imu.linear_acceleration, axis=1)))


@external
def test_abitobot_mcap_sim_time_stamps():
    with BagReader(EXTERNAL / 'abitobot' / 'rosbag') as reader:
        assert reader.summary.storage == 'mcap'
        assert reader.find_imu_topic() == '/imu/data'
        stamps = reader.topic('/imu/data').stamps
        imu = reader.read_imu()
        assert_same_arrays(imu, reader.read_imu(decoder='typestore'))
    assert len(imu) == 4712
    assert 9.6 < gravity_median(imu) < 10.0
    assert imu.header_stamp_ns[0] == 100_600_000_000  # simulation time, starts at 100.6 s
    assert stamps.time_source == 'header' and not stamps.header_stamps_zero
    assert stamps.header_minus_bag_s < -1e9  # wall-clock bag times
    assert stamps.rate_hz == pytest.approx(50.0, rel=0.01)
    assert imu.frame_ids == ('abitobot/base_footprint/imu_sensor',)


@external
def test_cougars_zero_stamps_and_custom_types():
    with BagReader(EXTERNAL / 'cougars' / 'SO_bag') as reader:
        summary = reader.summary
        imu = reader.read_imu()
        assert_same_arrays(imu, reader.read_imu(decoder='typestore'))
    assert len(summary.topics) == 33
    assert summary.topic('/coug2/modem_imu').message_count == 161
    assert len(imu) == 161
    assert 9.5 < gravity_median(imu) < 10.2
    stamps = summary.topic('/coug2/modem_imu').stamps
    assert stamps.header_stamps_zero and stamps.time_source == 'receive'
    assert not np.any(imu.header_stamp_ns)
    assert imu.frame_ids == ('',)


@external
def test_robot_localization_ros1_bz2_rotated_mount():
    with BagReader(EXTERNAL / 'robot_localization' / 'test1.bag') as reader:
        assert reader.summary.storage == 'rosbag1'
        stamps = reader.topic('/imu/data').stamps
        imu = reader.read_imu()
    assert len(imu) == 11865
    assert 9.6 < gravity_median(imu) < 10.0
    assert np.median(imu.linear_acceleration[:, 1]) > 9.0  # gravity on +y
    assert stamps.time_source == 'header'
    assert -0.06 < stamps.header_minus_bag_s < -0.01  # stamps ~36 ms before bag time
    assert stamps.rate_hz == pytest.approx(30.0, rel=0.02)


def test_copy_of_external_bag_dir_is_still_readable(tmp_path):
    if not EXTERNAL.exists():
        pytest.skip('external bags not present')
    copy = tmp_path / 'abitobot'
    shutil.copytree(EXTERNAL / 'abitobot' / 'rosbag', copy)
    (copy / 'metadata.yaml').unlink()  # bare storage file inside a folder
    with BagReader(copy) as reader:
        assert reader.read_imu().header_stamp_ns.size == 4712
