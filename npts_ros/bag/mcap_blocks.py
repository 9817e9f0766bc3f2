"""
Messages of an indexed MCAP file read chunk by chunk, as numpy arrays: no Python per message.

rosbags' MCAP storage yields one ``(connection, time, bytes)`` tuple per message through a
generator per chunk merged by ``heapq`` (~10 us a message in Python). :func:`mcap_blocks` reads
the same files, with rosbags' own chunk index and decompression (same checksum and size checks,
same errors), and turns each chunk into one :class:`Block` per topic: the bag times and the
payloads as a 2-D byte array (one row per message) when they all have the same length.

Each topic's messages come in rosbags' order exactly: storage files one after the other (as
rosbags' rosbag2 reader reads them), and within a file, chunks in file order with a chunk's
messages sorted by log time (stable). rosbags merges all chunks by log time; chunk after chunk
gives the same order for a topic as long as its messages in two chunks do not overlap in time
(checked on the message index before anything is read), which is how recorders (and this
project's bulk writer, a topic's chunks after one another) write.
:func:`mcap_blocks` returns None (use rosbags' iterator) for any bag it cannot read so:
unindexed or overlapping chunks, per-message compression, another storage. Topics are
interleaved per chunk, not per message.
"""

from __future__ import annotations

import struct
from collections.abc import Collection, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, BinaryIO

import numpy as np
import numpy.typing as npt
from numpy.lib.stride_tricks import sliding_window_view
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection
from rosbags.rosbag2.storage_mcap import ChunkInfo, McapReader, decompress, read_exact

__all__ = ['Block', 'PendingBlocks', 'mcap_blocks']

_MESSAGE_OPCODE = 0x05
_INDEX_OPCODE = 0x07
_INDEX_ENTRY = np.dtype([('log_time', '<u8'), ('offset', '<u8')])
#: Message record: opcode u1, length u8, then channel u2, sequence u4, log time u8,
#: publish time u8 (22 bytes) and the payload.
_HEAD = 1 + 8
_MESSAGE_FIELDS = 22
_PAYLOAD_AT = _HEAD + _MESSAGE_FIELDS
_RECORD_HEAD = np.dtype({'names': ['opcode', 'length'], 'formats': ['u1', '<u8'],
                         'offsets': [0, 1], 'itemsize': _HEAD})
_MESSAGE_HEAD = np.dtype({'names': ['channel', 'log_time'], 'formats': ['<u2', '<u8'],
                          'offsets': [_HEAD, _HEAD + 6], 'itemsize': _PAYLOAD_AT})
_LENGTH = struct.Struct('<Q')


@dataclass(frozen=True)
class Block:
    """
    The messages of one topic in one MCAP chunk, in order.

    :param topic: the topic (the rosbags connection's).
    :param positions: each message's position among the chunk's selected messages (all
        topics), in rosbags' order: where the topics interleave.
    :param time_ns: bag (log) times, ns.
    :param payloads: the serialised messages: a (n, size) uint8 array when they all have one
        size, else a list of bytes.
    """

    topic: str
    positions: npt.NDArray[np.intp]
    time_ns: npt.NDArray[np.int64]
    payloads: npt.NDArray[np.uint8] | list[bytes]

    def __len__(self) -> int:
        return len(self.time_ns)


class PendingBlocks:
    """One topic's messages read but not yet yielded: (times, payloads) parts, in order."""

    def __init__(self) -> None:
        self.parts: list[tuple[npt.NDArray[np.int64], npt.NDArray[np.uint8] | list[bytes]]] = []
        self.count = 0

    def add(self, block: Block) -> None:
        self.parts.append((block.time_ns, block.payloads))
        self.count += len(block)

    def take(self, count: int) -> tuple[npt.NDArray[np.int64],
                                        npt.NDArray[np.uint8] | list[bytes]]:
        """The first ``count`` messages; the rest stays."""
        times = np.concatenate([t for t, _ in self.parts])
        loads = [p for _, p in self.parts]
        payloads: npt.NDArray[np.uint8] | list[bytes]
        if all(isinstance(p, np.ndarray) for p in loads) and len(
                {p.shape[1] for p in loads}) == 1:
            payloads = np.concatenate(loads) if len(loads) > 1 else loads[0]
            rest: npt.NDArray[np.uint8] | list[bytes] = payloads[count:]
        else:
            payloads = [bytes(row) if isinstance(row, np.ndarray) else row
                        for p in loads for row in p]
            rest = payloads[count:]
        self.parts = [(times[count:], rest)] if len(times) > count else []
        self.count = len(times) - min(count, len(times))
        return times[:count], payloads[:count]


def _storages(source: object) -> list[McapReader] | None:
    """rosbags' MCAP storages behind ``source``, in reading order, if they are indexed."""
    if not isinstance(source, AnyReader) or not source.is2 or len(source.readers) != 1:
        return None
    storage: Any = source.readers[0].storage
    metadata = getattr(storage, 'metadata', None)
    if getattr(metadata, 'compression_mode', '') == 'message':
        return None
    storages = list(getattr(storage, 'storages', [storage]))
    if not storages or not all(isinstance(s, McapReader) and s.chunks for s in storages):
        return None
    return storages


def _chunk_order(storage: McapReader, topics: dict[int, str]) -> list[ChunkInfo] | None:
    """
    The chunks holding ``topics`` (channel id -> topic) in file order, or None.

    rosbags merges a file's chunks by (log time, chunk offset) and skips chunks whose message
    index lists none of the channels. Read chunk after chunk in file order, each topic's
    messages come out in that same order when, for each topic, its chunks in file order have
    non-overlapping log-time ranges: checked here on the message index records (each topic's
    first and last log time per chunk), None otherwise.
    """
    chunks = sorted((c for c in storage.chunks
                     if any(c.channel_count.get(cid, 0) for cid in topics)),
                    key=lambda c: c.chunk_start_offset)
    bio = storage.bio
    assert bio is not None
    last: dict[str, int] = {}
    for chunk in chunks:
        spans: dict[str, tuple[int, int]] = {}
        for cid, topic in topics.items():
            offset = chunk.message_index_offsets.get(cid)
            if not chunk.channel_count.get(cid, 0):
                continue
            if offset is None:
                return None
            times = _index_times(bio, offset)
            if not len(times):
                continue
            low, high = spans.get(topic, (int(times.min()), int(times.max())))
            spans[topic] = (min(low, int(times.min())), max(high, int(times.max())))
        for topic, (low, high) in spans.items():
            if low < last.get(topic, low):
                return None
            last[topic] = high
    return chunks


def _index_times(bio: BinaryIO, offset: int) -> npt.NDArray[np.uint64]:
    """The log times listed by the Message Index record at ``offset``."""
    bio.seek(offset)
    head = read_exact(bio, _HEAD + 6)
    if head[0] != _INDEX_OPCODE:
        msg = f'no message index record at byte {offset}'
        raise ValueError(msg)
    size = int.from_bytes(head[_HEAD + 2:_HEAD + 6], 'little')
    entries = np.frombuffer(read_exact(bio, size), _INDEX_ENTRY)
    return entries['log_time']


def _record_starts(raw: bytes) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Start offsets and content lengths of the Message records in an uncompressed chunk.

    Damage is met as rosbags' chunk reader meets it: a Message record running past the chunk
    end is an error (with its words), any other record running past it ends the chunk.

    :raises ValueError: a Message record runs past the chunk's end.
    """
    size = len(raw)
    if size >= _HEAD and raw[0] == _MESSAGE_OPCODE:
        stride = _HEAD + _LENGTH.unpack_from(raw, 1)[0]
        count = size // stride
        if count * stride == size:   # one record length throughout, the usual case: a view
            heads = np.ndarray((count,), _RECORD_HEAD, raw, 0, (stride,))
            if np.all(heads['opcode'] == _MESSAGE_OPCODE) and np.all(
                    heads['length'] == stride - _HEAD):
                return (np.arange(count, dtype=np.int64) * stride,
                        np.full(count, stride - _HEAD, np.int64))
    starts: list[int] = []
    lengths: list[int] = []
    position = 0
    unpack = _LENGTH.unpack_from
    while position < size:
        if position + _HEAD > size:
            msg = (f'Truncated record at offset {position + 1}: expected 8 bytes, got '
                   f'{size - position - 1}.')
            raise ValueError(msg)
        (length,) = unpack(raw, position + 1)
        if raw[position] == _MESSAGE_OPCODE:
            if position + _HEAD + length > size:
                msg = (f'Truncated record at offset {position + _HEAD}: expected {length} '
                       f'bytes, got {size - position - _HEAD}.')
                raise ValueError(msg)
            starts.append(position)
            lengths.append(length)
        position += _HEAD + length     # another record past the end ends the chunk, as there
    return np.array(starts, np.int64), np.array(lengths, np.int64)


def _chunk_blocks(raw: bytes, topics: dict[int, str]) -> list[Block]:
    """The selected channels' messages of one uncompressed chunk, one Block per topic."""
    starts, lengths = _record_starts(raw)
    if not len(starts):
        return []
    data = np.frombuffer(raw, np.uint8)
    if np.any(lengths < _MESSAGE_FIELDS):
        msg = 'a message record is shorter than its fixed fields'
        raise ValueError(msg)
    # rows gathered from a sliding-window view: one copy of each row, no per-byte index
    heads = sliding_window_view(data, _PAYLOAD_AT)[starts].view(_MESSAGE_HEAD)[:, 0]
    channel = heads['channel'].astype(np.int64)
    log_time = heads['log_time'].astype(np.int64)
    wanted = np.flatnonzero(np.isin(channel, list(topics)))
    order = wanted[np.argsort(log_time[wanted], kind='stable')]
    blocks = []
    by_topic: dict[str, list[int]] = {}
    for cid, topic in topics.items():
        by_topic.setdefault(topic, []).append(cid)
    for topic, cids in by_topic.items():
        mine = np.flatnonzero(np.isin(channel[order], cids))
        if not len(mine):
            continue
        picked = order[mine]
        begin = starts[picked] + _PAYLOAD_AT
        size = lengths[picked] - _MESSAGE_FIELDS
        payloads: npt.NDArray[np.uint8] | list[bytes]
        if np.all(size == size[0]):
            payloads = sliding_window_view(data, int(size[0]))[begin]
        else:
            payloads = [raw[b:b + n] for b, n in zip(begin.tolist(), size.tolist())]
        blocks.append(Block(topic, mine, log_time[picked], payloads))
    return blocks


def mcap_blocks(source: object,
                connections: Collection[Connection]) -> Iterator[list[Block]] | None:
    """
    The messages of ``connections`` one MCAP chunk at a time, or None if not readable so.

    Each item is one chunk's blocks (one per topic present in it). Damage in a chunk (bad
    checksum, size, record) raises there, after the chunks before it: the same exceptions
    rosbags raises (its :func:`~rosbags.rosbag2.storage_mcap.decompress`), or ValueError.
    """
    storages = _storages(source)
    if storages is None:
        return None
    wanted = {(c.topic, c.msgtype) for c in connections}
    plan = []
    for storage in storages:
        topics = {c.id: c.topic for c in storage.connections if (c.topic, c.msgtype) in wanted}
        chunks = _chunk_order(storage, topics) if topics else []
        if chunks is None:
            return None
        plan.append((storage, topics, chunks))
    return _iterate(plan)


def _iterate(plan: Sequence[tuple[McapReader, dict[int, str], list[ChunkInfo]]],
             ) -> Iterator[list[Block]]:
    for storage, topics, chunks in plan:
        bio = storage.bio
        assert bio is not None
        for chunk in chunks:
            # the layout rosbags' msgsrc reads: CRC at +33, records after the compression name
            bio.seek(chunk.chunk_start_offset + _HEAD + 24)
            crc = int.from_bytes(read_exact(bio, 4), 'little')
            bio.seek(chunk.chunk_start_offset + _HEAD + 40 + len(chunk.compression))
            raw = decompress(read_exact(bio, chunk.compressed_size), chunk.compression,
                             chunk.uncompressed_size, crc)
            blocks = _chunk_blocks(raw, topics)
            if blocks:
                yield blocks
