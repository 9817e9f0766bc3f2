"""Tests of npts_ros.bag.mcap_blocks: chunk-at-once MCAP reading against rosbags' iterator.

Truth: the same bag read through rosbags' per-message iterator (the reader's path for bags the
bulk reader declines), message by message, and the messages as serialised by rosbags'
typestore. Bags come from rosbags' writer (interleaved topics, 1 MiB chunks), the mcap
library's writer (other compressions, chunk sizes and orders), and this project's bulk
writer (a topic's chunks after one another).
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from external import EXTERNAL
from imu_truth import T0_NS, TS2, bag_times, make_truth, serialized
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.rosbag2 import StoragePlugin, Writer

import npts_ros.bag.reader as reader_module
from npts_ros.bag import BagDamagedError, BagReader
from npts_ros.bag.mcap_blocks import mcap_blocks
from npts_ros.imu.samples import ImuArrays
from npts_ros.msgs.topics import IMU_TYPE


def read_all(path: Path, topics: list[str] | None = None, *, chunk_size: int = 1000,
             bulk: bool = True) -> tuple[dict[str, list[ImuArrays]], str | None, bool]:
    """Every chunk per topic, the damage text (None), and whether the bulk reader was used."""
    original = reader_module.mcap_blocks
    used = []

    def spy(source, connections):
        blocks = original(source, connections) if bulk else None
        used.append(blocks is not None)
        return blocks

    reader_module.mcap_blocks = spy
    chunks: dict[str, list[ImuArrays]] = {}
    damage = None
    try:
        with BagReader(path) as bag:
            names = topics or [bag.find_imu_topic(), *bag.measured_imu_topics().values()]
            try:
                for chunk in bag.iter_imu(names, chunk_size=chunk_size):
                    chunks.setdefault(chunk.topic, []).append(chunk)
            except BagDamagedError as exc:
                damage = str(exc)
    finally:
        reader_module.mcap_blocks = original
    return chunks, damage, bool(used and used[0])


def assert_same_chunks(a: dict[str, list[ImuArrays]], b: dict[str, list[ImuArrays]]) -> None:
    """Per topic, the same chunks (boundaries, first indexes) with the same values."""
    assert a.keys() == b.keys()
    for topic in a:
        assert [len(c) for c in a[topic]] == [len(c) for c in b[topic]]
        for x, y in zip(a[topic], b[topic], strict=True):
            assert x.first_index == y.first_index
            for name in ('header_stamp_ns', 'receive_time_ns', 'linear_acceleration',
                         'angular_velocity', 'orientation', 'orientation_covariance0',
                         'angular_velocity_covariance0', 'linear_acceleration_covariance0'):
                np.testing.assert_array_equal(getattr(x, name), getattr(y, name), err_msg=name)
            assert [x.frame_id(i) for i in range(len(x))] == [y.frame_id(i) for i in
                                                              range(len(y))]


def interleaved_bag(path: Path) -> Path:
    """rosbags' writer: three Imu topics at other rates and frame ids, and a Float64 topic."""
    truths = {'/floor/imu': (make_truth(7000, seed=1), 'imu_link'),
              '/npts/imu': (make_truth(3500, seed=2, t0_ns=T0_NS + 311, period_ns=2_000_000),
                            'npts_imu_with_a_longer_frame'),
              '/neonate/imu': (make_truth(1400, seed=3, t0_ns=T0_NS + 7, period_ns=5_000_000),
                               'n')}
    items = []
    for name, (truth, frame) in truths.items():
        items += [(t, name, raw) for t, raw in zip(bag_times(truth).tolist(),
                                                    serialized(truth, frame), strict=True)]
    speed = bytes(TS2.serialize_cdr(TS2.types['std_msgs/msg/Float64'](1.5),
                                    'std_msgs/msg/Float64'))
    items += [(T0_NS + 10_000_000 * i, '/speed', speed) for i in range(500)]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {name: writer.add_connection(name, IMU_TYPE, typestore=TS2) for name in truths}
        conns['/speed'] = writer.add_connection('/speed', 'std_msgs/msg/Float64', typestore=TS2)
        for time_ns, name, raw in sorted(items):
            writer.write(conns[name], time_ns, raw)
    return path


def mcap_library_bag(path: Path, messages: list[tuple[str, int, bytes]], *,
                     compression: CompressionType, chunk_size: int) -> Path:
    """The mcap library's writer, ros2 profile, messages written in the order given."""
    msgdef = (TS2.generate_msgdef(IMU_TYPE)[0])
    with path.open('wb') as stream:
        writer = McapWriter(stream, compression=compression, chunk_size=chunk_size)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema(IMU_TYPE, 'ros2msg', msgdef.encode())
        channels: dict[str, int] = {}
        for topic, time_ns, raw in messages:
            if topic not in channels:
                channels[topic] = writer.register_channel(topic, 'cdr', schema)
            writer.add_message(channels[topic], time_ns, raw, time_ns)
        writer.finish()
    return path


def test_interleaved_topics_come_out_as_from_rosbags_iterator(tmp_path):
    bag = interleaved_bag(tmp_path / 'bag')
    for chunk_size in (1000, 333, 10_000):
        fast, damage, used = read_all(bag, chunk_size=chunk_size)
        slow, slow_damage, _ = read_all(bag, chunk_size=chunk_size, bulk=False)
        assert used and damage is None and slow_damage is None
        assert_same_chunks(fast, slow)
    assert sum(len(c) for c in fast['/floor/imu']) == 7000


@pytest.mark.parametrize('compression', [CompressionType.NONE, CompressionType.LZ4,
                                         CompressionType.ZSTD])
def test_other_compressions_and_small_chunks(tmp_path, compression):
    truth = make_truth(2000, seed=6)
    raws = serialized(truth)
    messages = [('/floor/imu', t, raw) for t, raw in zip(bag_times(truth).tolist(), raws,
                                                         strict=True)]
    bag = mcap_library_bag(tmp_path / 'lib.mcap', messages, compression=compression,
                           chunk_size=20_000)
    fast, _, used = read_all(bag, chunk_size=450)
    slow, _, _ = read_all(bag, chunk_size=450, bulk=False)
    assert used
    assert_same_chunks(fast, slow)


def test_chunks_that_overlap_for_a_topic_are_left_to_rosbags(tmp_path):
    """A topic's messages out of log-time order across chunks: rosbags' merge order is kept."""
    truth = make_truth(1200, seed=7)
    pairs = list(zip(bag_times(truth).tolist(), serialized(truth), strict=True))
    # the second half first, then the first half: the chunks overlap once merged by time
    order = pairs[600:] + pairs[:600]
    bag = mcap_library_bag(tmp_path / 'late.mcap', [('/floor/imu', t, r) for t, r in order],
                           compression=CompressionType.ZSTD, chunk_size=30_000)
    fast, _, used = read_all(bag, chunk_size=500)
    slow, _, _ = read_all(bag, chunk_size=500, bulk=False)
    assert not used
    assert_same_chunks(fast, slow)
    stamps = np.concatenate([c.receive_time_ns for c in fast['/floor/imu']])
    assert np.all(np.diff(stamps) > 0)     # rosbags' merge put them back in time order


def test_a_topic_whose_chunks_follow_each_other_with_others_overlapping(tmp_path):
    """The bulk writer's layout: each topic's chunks in a row, topics overlapping in time."""
    floor, npts = make_truth(3000, seed=8), make_truth(3000, seed=9, t0_ns=T0_NS + 5)
    messages = ([('/floor/imu', t, r) for t, r in zip(bag_times(floor).tolist(),
                                                        serialized(floor), strict=True)]
                + [('/npts/imu', t, r) for t, r in zip(bag_times(npts).tolist(),
                                                         serialized(npts), strict=True)])
    bag = mcap_library_bag(tmp_path / 'bulk.mcap', messages,
                           compression=CompressionType.ZSTD, chunk_size=50_000)
    fast, _, used = read_all(bag, ['/floor/imu', '/npts/imu'], chunk_size=700)
    slow, _, _ = read_all(bag, ['/floor/imu', '/npts/imu'], chunk_size=700, bulk=False)
    assert used
    assert_same_chunks(fast, slow)


def test_a_bad_chunk_checksum_gives_rosbags_words_after_the_chunks_before(tmp_path):
    bag = interleaved_bag(tmp_path / 'bag')
    mcap = bag / 'bag.mcap'
    data = bytearray(mcap.read_bytes())
    # Chunk records (opcode 0x06): spoil the uncompressed CRC of the second one.
    from mcap.reader import make_reader
    with mcap.open('rb') as stream:
        chunks = sorted(make_reader(stream).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    at = chunks[1].chunk_start_offset + 9 + 24
    (crc,) = struct.unpack_from('<I', data, at)
    data[at:at + 4] = struct.pack('<I', crc ^ 0xFFFF)
    mcap.write_bytes(bytes(data))
    fast, damage, used = read_all(bag)
    slow, slow_damage, _ = read_all(bag, bulk=False)
    assert used and damage is not None and 'checksum' in damage
    assert damage.splitlines() == [damage] and str(bag) in damage
    # the same message, and per topic the same messages before the damage
    assert damage == slow_damage
    for topic in slow:
        got = np.concatenate([c.receive_time_ns for c in fast.get(topic, [])] or [[]])
        want = np.concatenate([c.receive_time_ns for c in slow[topic]])
        np.testing.assert_array_equal(got, want)


def test_bags_that_are_not_indexed_mcap_go_through_rosbags(tmp_path):
    bag = interleaved_bag(tmp_path / 'bag')
    with BagReader(bag) as reader:
        floor = reader.find_imu_topic()
        assert mcap_blocks(reader.source, [c for c in reader.source.connections
                                           if c.topic == floor]) is not None
    truth = make_truth(100, seed=1)
    sqlite = tmp_path / 'sq'
    with Writer(sqlite, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conn = writer.add_connection('/floor/imu', IMU_TYPE, typestore=TS2)
        for t, raw in zip(bag_times(truth).tolist(), serialized(truth), strict=True):
            writer.write(conn, t, raw)
    with BagReader(sqlite) as reader:
        assert mcap_blocks(reader.source, reader.source.connections) is None


@pytest.mark.parametrize('name', ['abitobot/rosbag', 'cougars/SO_bag'])
def test_external_mcap_bags_read_as_by_rosbags(name):
    path = EXTERNAL / name
    if not path.exists():
        pytest.skip(f'external bag {path} not present')
    fast, damage, used = read_all(path, chunk_size=1000)
    slow, slow_damage, _ = read_all(path, chunk_size=1000, bulk=False)
    assert used and damage == slow_damage
    assert_same_chunks(fast, slow)
