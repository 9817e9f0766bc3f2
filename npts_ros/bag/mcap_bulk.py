"""
An MCAP file written in bulk: whole arrays of messages per call, chunks built with numpy.

:class:`McapBulkWriter` lays out the same records a per-message writer does (header, schema
and channel records, chunks of message records each followed by their message index records,
then the data end, metadata and summary sections with their index and offsets), but a block
of ``n`` equal-length messages becomes one numpy structured array of Message records and its
message index one array of (log time, offset) pairs: no Python work per message. Schema,
channel, metadata and summary records are :mod:`mcap.records` objects.

Chunks close once they exceed :data:`CHUNK_BYTES` (as rosbags' writer does); each closed chunk
goes to a second thread that compresses it (zstd releases the GIL) and writes it with its
message index, so building the next chunk overlaps the compression and the disk. At most
:data:`_QUEUED_CHUNKS` chunks wait for that thread: memory stays flat in the file's length.
"""

from __future__ import annotations

import queue
import struct
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

import numpy as np
import numpy.typing as npt
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

if TYPE_CHECKING:
    from zstandard import ZstdCompressor

__all__ = ['CHUNK_BYTES', 'MAGIC', 'McapBulkWriter']

#: The MCAP magic, at the start and the end of the file.
MAGIC = b'\x89MCAP0\r\n'
#: A chunk is closed once its uncompressed records exceed this (rosbags: 1 MiB).
CHUNK_BYTES = 1 << 20
_QUEUED_CHUNKS = 4
#: opcode u1, record length u8, channel id u2, sequence u4, log time u8, publish time u8.
_MESSAGE_HEAD = 1 + 8 + 2 + 4 + 8 + 8
_INDEX_ENTRY = np.dtype([('log_time', '<u8'), ('offset', '<u8')])
_NO_TIME = 2 ** 63 - 1


def _message_dtype(size: int) -> np.dtype:
    """A Message record of a ``size``-byte payload, packed."""
    return np.dtype({
        'names': ['opcode', 'length', 'channel', 'sequence', 'log_time', 'publish_time',
                  'data'],
        'formats': ['u1', '<u8', '<u2', '<u4', '<u8', '<u8', ('u1', size)],
        'offsets': [0, 1, 9, 11, 15, 23, 31],
        'itemsize': _MESSAGE_HEAD + size,
    })


def _record(record: Channel | ChunkIndex | DataEnd | Footer | Header | Metadata
            | MetadataIndex | Schema | Statistics | SummaryOffset) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


@dataclass
class _Chunk:
    """The chunk being built: its message records and, per channel, its index entries."""

    parts: list[bytes] = field(default_factory=list)
    size: int = 0
    start: int = _NO_TIME
    end: int = 0
    index: dict[int, list[npt.NDArray[np.void]]] = field(default_factory=dict)


class McapBulkWriter:
    """
    An MCAP file being written; :meth:`close` writes its summary, :meth:`abort` only stops.

    :param path: the ``.mcap`` file to create (it must not exist).
    :param profile: the header's profile (``'ros2'``).
    :param library: the header's writing library.
    :param compression: ``''`` (none) or ``'zstd'``, per chunk.
    :raises FileExistsError: the file exists.
    """

    def __init__(self, path: Path, *, profile: str, library: str,
                 compression: str = '') -> None:
        """Create the file and write its magic and header."""
        if compression not in ('', 'zstd'):
            msg = f"compression must be '' or 'zstd', got {compression!r}"
            raise ValueError(msg)
        self.path = path
        self.compression = compression
        self._file: BinaryIO = path.open('xb')
        self._file.write(MAGIC + _record(Header(profile=profile, library=library)))
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._counts: dict[int, int] = {}
        self._start, self._end = _NO_TIME, 0
        self._chunk = _Chunk()
        self._chunk_indexes: list[ChunkIndex] = []
        self._queue: queue.Queue[_Chunk | None] = queue.Queue(_QUEUED_CHUNKS)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._drain, name='mcap-chunks', daemon=True)
        self._thread.start()

    @property
    def message_counts(self) -> dict[int, int]:
        """Messages written per channel id."""
        return dict(self._counts)

    @property
    def time_range(self) -> tuple[int, int]:
        """Earliest and latest log time written, ns (2**63 - 1 and 0 before any message)."""
        return self._start, self._end

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Register a schema; returns its id."""
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._put_bytes(_record(schema))
        return schema.id

    def add_channel(self, topic: str, schema_id: int, message_encoding: str,
                    metadata: Mapping[str, str]) -> int:
        """Register a channel; returns its id."""
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, metadata=dict(metadata),
                          schema_id=schema_id)
        self._channels.append(channel)
        self._counts[channel.id] = 0
        self._put_bytes(_record(channel))
        return channel.id

    def write_fixed(self, channel_id: int, log_time_ns: npt.ArrayLike,
                    payloads: npt.NDArray[np.uint8]) -> None:
        """Write ``n`` messages of one length: ``payloads`` (n, size) bytes, log = publish time."""
        times = np.asarray(log_time_ns, dtype=np.int64).reshape(-1)
        if payloads.ndim != 2 or len(payloads) != len(times):
            msg = f'{len(times)} log times for payloads of shape {payloads.shape}'
            raise ValueError(msg)
        dtype = _message_dtype(payloads.shape[1])
        done = 0
        while done < len(times):
            room = max(1, -(-(CHUNK_BYTES - self._chunk.size) // dtype.itemsize))
            part = slice(done, min(len(times), done + room))
            self._add_block(channel_id, times[part], payloads[part], dtype)
            done = part.stop
            if self._chunk.size > CHUNK_BYTES:
                self._close_chunk()

    def write_many(self, channel_id: int, log_time_ns: npt.ArrayLike,
                   payloads: Sequence[bytes | memoryview]) -> None:
        """Write messages of any lengths, in order (runs of equal length go in bulk)."""
        times = np.asarray(log_time_ns, dtype=np.int64).reshape(-1)
        if len(times) != len(payloads):
            msg = f'{len(times)} log times for {len(payloads)} messages'
            raise ValueError(msg)
        lengths = [len(p) for p in payloads]
        begin = 0
        for stop in range(1, len(lengths) + 1):
            if stop == len(lengths) or lengths[stop] != lengths[begin]:
                block = np.frombuffer(b''.join(payloads[begin:stop]), np.uint8)
                self.write_fixed(channel_id, times[begin:stop],
                                 block.reshape(stop - begin, lengths[begin]))
                begin = stop

    def _add_block(self, channel_id: int, times: npt.NDArray[np.int64],
                   payloads: npt.NDArray[np.uint8], dtype: np.dtype) -> None:
        if not len(times):
            return
        records = np.empty(len(times), dtype)
        records['opcode'] = int(Opcode.MESSAGE)
        records['length'] = dtype.itemsize - 9
        records['channel'] = channel_id
        records['sequence'] = 0
        records['log_time'] = times
        records['publish_time'] = times
        records['data'] = payloads
        chunk = self._chunk
        index = np.empty(len(times), _INDEX_ENTRY)
        index['log_time'] = times
        index['offset'] = chunk.size + dtype.itemsize * np.arange(len(times), dtype=np.uint64)
        chunk.index.setdefault(channel_id, []).append(index)
        chunk.parts.append(records.tobytes())
        chunk.size += records.nbytes
        chunk.start = min(chunk.start, int(times.min()))
        chunk.end = max(chunk.end, int(times.max()))
        self._start, self._end = min(self._start, chunk.start), max(self._end, chunk.end)
        self._counts[channel_id] += len(times)

    def _close_chunk(self) -> None:
        if self._chunk.size:
            self._put(self._chunk)
            self._chunk = _Chunk()

    def _put_bytes(self, data: bytes) -> None:
        """Records outside chunks, written in order with them by the second thread."""
        self._close_chunk()
        self._put(_Chunk(parts=[data], size=-1))

    def _put(self, chunk: _Chunk | None) -> None:
        if self._error is not None:
            raise self._error
        self._queue.put(chunk)

    # --- the second thread -----------------------------------------------------------------

    def _drain(self) -> None:
        compressor: ZstdCompressor | None = None
        if self.compression == 'zstd':
            import zstandard
            compressor = zstandard.ZstdCompressor()
        while (chunk := self._queue.get()) is not None:
            if self._error is not None:
                continue
            try:
                self._write_chunk(chunk, compressor)
            except BaseException as exc:  # noqa: BLE001 - raised in the writing thread
                self._error = exc

    def _write_chunk(self, chunk: _Chunk, compressor: ZstdCompressor | None) -> None:
        out = self._file
        if chunk.size < 0:
            out.write(chunk.parts[0])
            return
        data = b''.join(chunk.parts)
        body = compressor.compress(data) if compressor is not None else data
        chunk_start = out.tell()
        compression = self.compression.encode()
        out.write(struct.pack('<BQQQQI', int(Opcode.CHUNK), 8 * 3 + 4 + 4 + len(compression)
                              + 8 + len(body), chunk.start, chunk.end, len(data), 0))
        out.write(struct.pack('<I', len(compression)) + compression
                  + struct.pack('<Q', len(body)))
        out.write(body)
        chunk_end = out.tell()
        offsets: dict[int, int] = {}
        for channel_id, parts in chunk.index.items():
            entries = np.concatenate(parts)
            offsets[channel_id] = out.tell()
            out.write(struct.pack('<BQHI', int(Opcode.MESSAGE_INDEX), 2 + 4 + entries.nbytes,
                                  channel_id, entries.nbytes))
            out.write(entries.tobytes())
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=chunk.start, message_end_time=chunk.end,
            chunk_start_offset=chunk_start, chunk_length=chunk_end - chunk_start,
            message_index_offsets=offsets, message_index_length=out.tell() - chunk_end,
            compression=self.compression, compressed_size=len(body),
            uncompressed_size=len(data)))

    # --- the end ---------------------------------------------------------------------------

    def _join(self) -> None:
        self._queue.put(None)
        self._thread.join()

    def close(self, metadata: Mapping[str, Mapping[str, str]]) -> None:
        """Flush the chunks, then write the metadata records and the summary (idempotent)."""
        if self._file.closed:
            return
        try:
            self._close_chunk()
            self._join()
            if self._error is not None:
                raise self._error
            self._write_summary(metadata)
        finally:
            self._file.close()

    def abort(self) -> None:
        """Stop writing and close the file without a summary (a truncated MCAP)."""
        if self._file.closed:
            return
        self._join()
        self._file.close()

    def _write_summary(self, metadata: Mapping[str, Mapping[str, str]]) -> None:
        out = self._file
        out.write(_record(DataEnd(data_section_crc=0)))
        metadata_indexes = []
        for name, values in metadata.items():
            offset = out.tell()
            out.write(_record(Metadata(name=name, metadata=dict(values))))
            metadata_indexes.append(MetadataIndex(offset=offset, length=out.tell() - offset,
                                                  name=name))
        summary_start = out.tell()
        groups: list[tuple[Opcode, Sequence[Schema | Channel | ChunkIndex | MetadataIndex
                                            | Statistics]]] = [
            (Opcode.SCHEMA, self._schemas), (Opcode.CHANNEL, self._channels),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.METADATA_INDEX, metadata_indexes),
            (Opcode.STATISTICS, [Statistics(
                message_count=sum(self._counts.values()), schema_count=len(self._schemas),
                channel_count=len(self._channels), attachment_count=0,
                metadata_count=len(metadata_indexes), chunk_count=len(self._chunk_indexes),
                message_start_time=self._start,
                message_end_time=self._end, channel_message_counts=dict(self._counts))]),
        ]
        offsets = []
        for opcode, records in groups:
            if records:
                start = out.tell()
                out.write(b''.join(_record(r) for r in records))
                offsets.append(SummaryOffset(group_opcode=int(opcode), group_start=start,
                                             group_length=out.tell() - start))
        summary_offset_start = out.tell()
        out.write(b''.join(_record(o) for o in offsets))
        out.write(_record(Footer(summary_start=summary_start,
                                 summary_offset_start=summary_offset_start, summary_crc=0)))
        out.write(MAGIC)
