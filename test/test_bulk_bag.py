"""Tests of npts_ros.bag.bulk and npts_ros.bag.mcap_bulk: the bulk bag is rosbags' bag.

Independent truth: the same messages written by rosbags' own per-message writer (through
BagWriter), read back by rosbags' AnyReader and by the mcap library's reader.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from npts_ros.bag import BagFormatError, BagTopicError
from npts_ros.bag.bulk import BulkBagWriter
from npts_ros.bag.mcap_bulk import CHUNK_BYTES
from npts_ros.bag.writer import BagWriter
from npts_ros.msgs.cdr import accel_stamped_records, imu_records, split_records
from npts_ros.msgs.topics import ACCEL_STAMPED_TYPE, IMU_TYPE

N = 9000      # several chunks: 9000 Imu messages are about 3 MiB


def _messages() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(3)
    times = 1_700_000_000_000_000_000 + np.cumsum(rng.integers(900_000, 1_100_000, N))
    imu = imu_records(times, rng.normal(size=(N, 3)), rng.normal(size=(N, 3)),
                      frame_id='imu_link')
    accel = accel_stamped_records(times, rng.normal(size=(N, 3)), np.zeros((N, 3)),
                                  frame_id='base_link')
    return {'/floor/imu': (times, imu), '/npts/accel': (times + 5, accel)}


def _write(path: Path, writer: type[BagWriter] | type[BulkBagWriter], *,
           compress: bool = False) -> None:
    messages = _messages()
    with writer(path, compress=compress) as bag:
        bag.add_topic('/floor/imu', IMU_TYPE)
        bag.add_topic('npts/accel', ACCEL_STAMPED_TYPE)
        for start in range(0, N, 2500):        # interleaved blocks, as the replay writes
            for topic, (times, records) in messages.items():
                part = slice(start, start + 2500)
                if isinstance(bag, BulkBagWriter):
                    bag.write_records(topic, times[part], records[part])
                else:
                    bag.write_many(topic, times[part], split_records(records[part]))
        bag.set_custom_data('key', 'value')


def _anyreader(path: Path) -> tuple[list[tuple], list[tuple]]:
    with AnyReader([path]) as reader:
        messages = [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]
        connections = sorted((c.topic, c.msgtype, c.digest, c.msgdef, str(c.ext))
                             for c in reader.connections)
    return messages, connections


def _mcap(path: Path) -> tuple[list[tuple], list[tuple], list[tuple]]:
    with (path / f'{path.name}.mcap').open('rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None
        messages = [(c.topic, m.log_time, m.publish_time, m.data)
                    for _, c, m in reader.iter_messages(log_time_order=True)]
        channels = sorted((c.topic, c.message_encoding, tuple(c.metadata.items()),
                           summary.schemas[c.schema_id].name,
                           summary.schemas[c.schema_id].data)
                          for c in summary.channels.values())
        metadata = [(m.name, m.metadata) for m in reader.iter_metadata()]
        assert summary.statistics is not None
        assert summary.statistics.message_count == 2 * N
        assert summary.statistics.chunk_count >= 4
    return messages, channels, metadata


@pytest.mark.parametrize('compress', [False, True])
def test_bulk_bag_is_the_bag_rosbags_writes(tmp_path, compress):
    bulk_bag, their_bag = tmp_path / 'bulk' / 'bag', tmp_path / 'rosbags' / 'bag'
    _write(bulk_bag, BulkBagWriter, compress=compress)
    _write(their_bag, BagWriter, compress=compress)
    bulk, theirs = _anyreader(bulk_bag), _anyreader(their_bag)
    assert len(bulk[0]) == 2 * N
    assert bulk == theirs
    assert _mcap(bulk_bag) == _mcap(their_bag)
    assert (bulk_bag / 'metadata.yaml').read_text() == (their_bag / 'metadata.yaml').read_text()
    if compress:
        size = (bulk_bag / 'bag.mcap').stat().st_size
        payload = sum(records.nbytes for _, records in _messages().values())
        assert size < payload / 2      # zstd chunks: the zero covariances at least shrink


def test_messages_of_several_lengths_and_chunk_splitting(tmp_path):
    payloads = [bytes([i % 251]) * (10 + i % 3) for i in range(3000)]
    times = np.arange(3000, dtype=np.int64) * 1000 + 1
    big = np.zeros((40, CHUNK_BYTES // 8), np.uint8)     # 40 messages of 128 KiB
    with BulkBagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/x', ACCEL_STAMPED_TYPE)
        bag.add_topic('/y', ACCEL_STAMPED_TYPE)
        assert bag.write_many('/x', times, payloads) == 3000
        assert bag.write_records('/y', np.full(40, 5), big) == 40
        assert bag.message_counts == {'/x': 3000, '/y': 40}
    messages, _ = _anyreader(tmp_path / 'bag')
    assert [d for topic, _, d in messages if topic == '/x'] == payloads
    assert len([t for topic, t, _ in messages if topic == '/y']) == 40
    assert bag.message_counts == {'/x': 3000, '/y': 40}


def test_bulk_writer_errors(tmp_path):
    (tmp_path / 'exists').mkdir()
    with pytest.raises(BagFormatError, match='cannot create bag'):
        BulkBagWriter(tmp_path / 'exists')
    bag = BulkBagWriter(tmp_path / 'bag')
    bag.add_topic('/x', IMU_TYPE)
    with pytest.raises(BagTopicError, match='already'):
        bag.add_topic('x', IMU_TYPE)
    with pytest.raises(BagTopicError, match='unknown message type'):
        bag.add_topic('/y', 'no_msgs/msg/Nothing')
    with pytest.raises(BagTopicError, match='add_topic first'):
        bag.write_records('/y', [1], np.zeros((1, 4), np.uint8))
    bag.close()
    bag.close()
    with pytest.raises(BagFormatError, match='closed'):
        bag.set_custom_data('a', 'b')
    assert _anyreader(tmp_path / 'bag')[0] == []
