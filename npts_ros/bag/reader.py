"""Read IMU data and raw messages from rosbag2 (mcap, sqlite3) and ROS 1 bags.

Everything goes through rosbags: :class:`rosbags.highlevel.AnyReader` opens the bag (a rosbag2
folder with ``metadata.yaml``, a bare ``.mcap`` or ``.db3`` file, or a ROS 1 ``.bag``) and builds
the typestore from the definitions stored in the bag (ROS 2 Jazzy types when it has none; ROS 1
messages come out with ROS 2 type names, as AnyReader gives them).

IMU messages (sensor_msgs/msg/Imu) become arrays, chunk by chunk, so an hour of 1 kHz data never
needs to be in memory at once. Two decoders give the same numbers:

- :func:`decode_imu_messages`, the baseline: rosbags deserialises every message;
- :func:`decode_imu_cdr`, the fast path: in plain CDR an Imu message is a 4-byte encapsulation
  header, ``stamp.sec`` (int32), ``stamp.nanosec`` (uint32), the ``frame_id`` string (uint32
  length with terminator, bytes), padding to 8, then 37 float64 at fixed offsets (orientation,
  its covariance, angular velocity, covariance, linear acceleration, covariance). numpy reads
  whole chunks at once; anything else (XCDR2, malformed data) falls back to rosbags.

Damaged bags: a truncated or corrupted MCAP that rosbags refuses to open is read record by
record with the ``mcap`` library up to the damage; damage met while reading (any storage) ends
the stream. Either way :meth:`BagReader.iter_imu` first yields every message read before the
damage, then raises :class:`~npts_ros.bag.errors.BagDamagedError`, so a caller can write out
what it computed. A damaged sqlite3 or ROS 1 file that rosbags cannot open gives a one-line
:class:`~npts_ros.bag.errors.BagFormatError` (no partial data: neither format can be read past
a broken index by rosbags).
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Collection, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Literal, Protocol

import numpy as np
import numpy.typing as npt
from mcap.exceptions import EndOfFile
from mcap.records import Channel, Chunk, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.highlevel import AnyReader
from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    MessageDefinition,
    MessageDefinitionFormat,
    Qos,
)
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosbags.rosbag2.metadata import parse_qos
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from npts_ros.bag.errors import (
    BagDamagedError,
    BagEmptyError,
    BagFormatError,
    BagNotFoundError,
    BagTopicError,
    one_line,
)
from npts_ros.errors import InputError

__all__ = [
    'FLOOR_IMU_TOPIC',
    'IMU_TYPE',
    'MEASURED_IMU_TOPICS',
    'BagReader',
    'BagSummary',
    'ImuArrays',
    'RawMessage',
    'StampCheck',
    'TopicSummary',
    'decode_imu_cdr',
    'decode_imu_messages',
    'open_bag',
    'read_imu',
]

IMU_TYPE = 'sensor_msgs/msg/Imu'
#: The estimator's input topic (ARCHITECTURE.md); preferred when the IMU topic is chosen.
FLOOR_IMU_TOPIC = 'floor/imu'
#: Measured counterparts of the predictions (IMUs at the stretcher CoM and the manikin chest).
MEASURED_IMU_TOPICS = ('npts/imu', 'neonate/imu')

Storage = Literal['mcap', 'sqlite3', 'rosbag1']
TimeSource = Literal['header', 'bag']
Decoder = Literal['auto', 'typestore']

_NS_PER_S = 1_000_000_000
_MCAP_MAGIC = b'\x89MCAP0\r\n'
_STORAGE_SUFFIXES = ('.mcap', '.db3')
# Imu CDR layout: 37 float64 after the frame_id; the first 29 run up to
# linear_acceleration_covariance[0]. Offsets are counted from the start of the float block.
_IMU_FLOAT_BYTES = 37 * 8
_IMU_USED_FLOATS = 29
# Columns taken, in the order of ImuArrays' value table: orientation x y z w (0-3),
# orientation_covariance[0] (4), angular_velocity (13-15), its covariance[0] (16),
# linear_acceleration (25-27), its covariance[0] (28).
_USED_COLUMNS = np.array([0, 1, 2, 3, 4, 13, 14, 15, 16, 25, 26, 27, 28])
# Shortest plain-CDR Imu: encapsulation 4, stamp 8, string length 4, terminator 1, padding 3.
_IMU_MIN_BYTES = 4 + 16 + _IMU_FLOAT_BYTES

Int64Array = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]
IndexArray = npt.NDArray[np.intp]


@dataclass(frozen=True)
class StampCheck:
    """How usable the header stamps of an IMU topic are as sample times.

    :param messages_checked: number of messages the figures come from.
    :param header_stamps_zero: every checked header stamp is exactly 0 (the recorder never set
        them): use the bag receive times instead.
    :param header_minus_bag_s: median of header stamp minus bag receive time, s (NaN when the
        stamps are zero). Large values mean another clock (e.g. simulation time); small
        negative ones are the transport latency.
    :param header_nonincreasing_steps: count of steps where the header stamp does not increase.
    :param time_source: the recommended sample-time source: ``'header'`` unless the stamps are
        all zero or more than 1 % of their steps do not increase.
    :param rate_hz: sample rate from the median step of the recommended source, Hz (NaN if
        fewer than two samples).
    """

    messages_checked: int
    header_stamps_zero: bool
    header_minus_bag_s: float
    header_nonincreasing_steps: int
    time_source: TimeSource
    rate_hz: float

    @classmethod
    def from_stamps(cls, header_stamp_ns: Int64Array, bag_time_ns: Int64Array) -> StampCheck:
        """Check header stamps against bag receive times (both int64 ns)."""
        count = len(header_stamp_ns)
        zero = bool(count) and not np.any(header_stamp_ns)
        steps = np.diff(header_stamp_ns)
        nonincreasing = int(np.count_nonzero(steps <= 0))
        source: TimeSource = 'bag' if zero or nonincreasing > 0.01 * len(steps) else 'header'
        times = header_stamp_ns if source == 'header' else bag_time_ns
        median_step = float(np.median(np.diff(times))) if count > 1 else 0.0
        offset = float('nan')
        if count and not zero:
            offset = float(np.median(header_stamp_ns - bag_time_ns)) / _NS_PER_S
        return cls(
            messages_checked=count,
            header_stamps_zero=zero,
            header_minus_bag_s=offset,
            header_nonincreasing_steps=nonincreasing,
            time_source=source,
            rate_hz=_NS_PER_S / median_step if median_step > 0 else float('nan'),
        )


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a bag.

    :param name: topic name as stored (rosbag2 recorders store absolute names, ``/floor/imu``).
    :param msgtype: ROS 2 message type name; several types on one topic are joined with ``|``.
    :param message_count: messages on the topic (from the bag's index or metadata).
    :param offered_qos: QoS profiles the publishers offered (rosbag2 only).
    :param stamps: for IMU topics, the header-stamp check of the first messages.
    """

    name: str
    msgtype: str
    message_count: int
    offered_qos: tuple[Qos, ...] = ()
    stamps: StampCheck | None = None


@dataclass(frozen=True)
class BagSummary:
    """What a bag holds.

    :param path: the path given to the reader.
    :param storage: ``'mcap'``, ``'sqlite3'`` or ``'rosbag1'``.
    :param ros_distro: as recorded in rosbag2 metadata (None if unknown).
    :param message_count: messages on all topics.
    :param start_ns: bag receive time of the first message, ns (0 for an empty bag).
    :param end_ns: bag receive time of the last message, ns (0 for an empty bag).
    :param topics: the topics, sorted by name.
    :param damage: set when the bag could only be read up to a damage (truncated MCAP).
    :param notes: how the bag was read when it needed a fallback (one line each).
    """

    path: Path
    storage: Storage
    ros_distro: str | None
    message_count: int
    start_ns: int
    end_ns: int
    topics: tuple[TopicSummary, ...]
    damage: str | None = None
    notes: tuple[str, ...] = ()

    @property
    def duration_s(self) -> float:
        """Time from the first to the last message, s (bag receive times)."""
        return (self.end_ns - self.start_ns) / _NS_PER_S

    @property
    def imu_topics(self) -> tuple[str, ...]:
        """Names of the sensor_msgs/msg/Imu topics."""
        return tuple(t.name for t in self.topics if t.msgtype == IMU_TYPE)

    def topic(self, name: str) -> TopicSummary | None:
        """Find a topic by name, with or without the leading slash."""
        by_name = {t.name: t for t in self.topics}
        for candidate in (name, '/' + name.lstrip('/'), name.lstrip('/')):
            if candidate in by_name:
                return by_name[candidate]
        return None

    def topic_list(self) -> str:
        """The topics as ``name:type``, comma separated (for one-line messages)."""
        return ', '.join(f'{t.name}:{t.msgtype}' for t in self.topics) or 'no topics'


@dataclass(frozen=True, eq=False)
class ImuArrays:
    """sensor_msgs/msg/Imu samples of one topic, as arrays; field names as in the message.

    :param topic: topic name as stored in the bag.
    :param header_stamp_ns: ``header.stamp`` in ns, int64, shape (n,).
    :param bag_time_ns: bag receive time in ns, int64, shape (n,).
    :param linear_acceleration: specific force, gravity included (REP 145), m/s^2, (n, 3).
    :param angular_velocity: rad/s, (n, 3).
    :param orientation: quaternion x, y, z, w, (n, 4).
    :param orientation_covariance0: ``orientation_covariance[0]``, -1 = no orientation, (n,).
    :param angular_velocity_covariance0: ``angular_velocity_covariance[0]``, (n,).
    :param linear_acceleration_covariance0: ``linear_acceleration_covariance[0]``, (n,).
    :param frame_ids: the distinct ``header.frame_id`` values, in order of appearance.
    :param frame_index: index into ``frame_ids`` per sample, (n,).
    :param first_index: position of the first sample in the topic's message stream.
    """

    topic: str
    header_stamp_ns: Int64Array
    bag_time_ns: Int64Array
    linear_acceleration: FloatArray
    angular_velocity: FloatArray
    orientation: FloatArray
    orientation_covariance0: FloatArray
    angular_velocity_covariance0: FloatArray
    linear_acceleration_covariance0: FloatArray
    frame_ids: tuple[str, ...]
    frame_index: IndexArray
    first_index: int = 0

    def __len__(self) -> int:
        """Return the number of samples."""
        return len(self.header_stamp_ns)

    @property
    def header_stamp_s(self) -> FloatArray:
        """``header.stamp`` in s (float64: 0.24 us resolution at today's epoch times)."""
        return self.header_stamp_ns / _NS_PER_S

    @property
    def bag_time_s(self) -> FloatArray:
        """Bag receive time in s."""
        return self.bag_time_ns / _NS_PER_S

    def time_ns(self, source: TimeSource) -> Int64Array:
        """Sample times from the header stamps or from the bag receive times, int64 ns."""
        if source == 'header':
            return self.header_stamp_ns
        if source == 'bag':
            return self.bag_time_ns
        msg = f"time source must be 'header' or 'bag', got {source!r}"
        raise InputError(msg)

    def frame_id(self, index: int) -> str:
        """``header.frame_id`` of sample ``index``."""
        return self.frame_ids[int(self.frame_index[index])]

    def stamp_check(self) -> StampCheck:
        """Check these samples' header stamps against their bag times."""
        return StampCheck.from_stamps(self.header_stamp_ns, self.bag_time_ns)

    @classmethod
    def empty(cls, topic: str, *, first_index: int = 0) -> ImuArrays:
        """Zero samples."""
        return _imu_arrays(
            topic, np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 13)), (),
            np.zeros(0, np.intp), first_index,
        )

    @classmethod
    def concatenate(cls, parts: Sequence[ImuArrays], *, topic: str | None = None) -> ImuArrays:
        """Join consecutive chunks of one topic into one array set."""
        if not parts:
            return cls.empty(topic or '')
        frame_ids: dict[str, int] = {}
        indices = []
        for part in parts:
            remap = np.array(
                [frame_ids.setdefault(f, len(frame_ids)) for f in part.frame_ids], np.intp,
            )
            indices.append(remap[part.frame_index] if len(part) else part.frame_index)

        def cat(name: str) -> npt.NDArray[np.generic]:
            return np.concatenate([getattr(p, name) for p in parts])

        return cls(
            topic=parts[0].topic if topic is None else topic,
            header_stamp_ns=cat('header_stamp_ns'),
            bag_time_ns=cat('bag_time_ns'),
            linear_acceleration=cat('linear_acceleration'),
            angular_velocity=cat('angular_velocity'),
            orientation=cat('orientation'),
            orientation_covariance0=cat('orientation_covariance0'),
            angular_velocity_covariance0=cat('angular_velocity_covariance0'),
            linear_acceleration_covariance0=cat('linear_acceleration_covariance0'),
            frame_ids=tuple(frame_ids),
            frame_index=np.concatenate(indices),
            first_index=parts[0].first_index,
        )


@dataclass(frozen=True)
class RawMessage:
    """One message as stored: CDR for rosbag2, ROS 1 serialisation for ROS 1 bags.

    :param topic: topic name as stored.
    :param msgtype: ROS 2 message type name.
    :param bag_time_ns: bag receive time, ns.
    :param data: serialised message.
    """

    topic: str
    msgtype: str
    bag_time_ns: int
    data: bytes = field(repr=False)


def _imu_arrays(
    topic: str,
    stamp_ns: Int64Array,
    bag_time_ns: Int64Array,
    values: FloatArray,
    frame_ids: Sequence[str],
    frame_index: IndexArray,
    first_index: int,
) -> ImuArrays:
    """Build ImuArrays from the 13 used values per sample (orientation, gyro, accel, cov0s)."""
    return ImuArrays(
        topic=topic,
        header_stamp_ns=stamp_ns,
        bag_time_ns=bag_time_ns,
        linear_acceleration=np.ascontiguousarray(values[:, 9:12]),
        angular_velocity=np.ascontiguousarray(values[:, 5:8]),
        orientation=np.ascontiguousarray(values[:, 0:4]),
        orientation_covariance0=np.ascontiguousarray(values[:, 4]),
        angular_velocity_covariance0=np.ascontiguousarray(values[:, 8]),
        linear_acceleration_covariance0=np.ascontiguousarray(values[:, 12]),
        frame_ids=tuple(frame_ids),
        frame_index=frame_index,
        first_index=first_index,
    )


def _bag_times(bag_time_ns: npt.ArrayLike, count: int) -> Int64Array:
    times = np.asarray(bag_time_ns, dtype=np.int64).reshape(-1)
    if len(times) != count:
        msg = f'bag_time_ns has {len(times)} values, expected one per message ({count})'
        raise InputError(msg)
    return times


def _decode_rows(
    buffer: bytes, count: int, size: int,
) -> tuple[Int64Array, FloatArray, list[bytes] | bytes]:
    """Decode ``count`` plain-CDR Imu messages of ``size`` bytes each, joined in ``buffer``.

    :returns: header stamps (ns), the 13 used values per message, and the frame_id bytes (one
        ``bytes`` when every message has the same frame_id, else a list per message).
    :raises InputError: the messages are not plain-CDR Imu messages with a consistent layout.
    """
    if size < _IMU_MIN_BYTES:
        msg = f'{size} bytes is too short for a CDR Imu message ({_IMU_MIN_BYTES} at least)'
        raise InputError(msg)
    rows = np.frombuffer(buffer, dtype=np.uint8).reshape(count, size)
    little = rows[0, 1]
    if little > 1 or np.any(rows[:, 0]) or np.any(rows[:, 1] != little):
        msg = 'CDR encapsulation is not plain CDR of one byte order'
        raise InputError(msg)
    order = '<' if little else '>'
    # The float block starts 4 + align8(12 + len) bytes in; at most 3 bytes may trail it.
    floats_at = 4 + (size - 4 - _IMU_FLOAT_BYTES) // 8 * 8
    if size - floats_at - _IMU_FLOAT_BYTES > 3:
        msg = f'{size} bytes does not fit the Imu layout'
        raise InputError(msg)
    layout = np.dtype({
        'names': ['sec', 'nanosec', 'len', 'floats'],
        'formats': [order + 'i4', order + 'u4', order + 'u4', (order + 'f8', _IMU_USED_FLOATS)],
        'offsets': [4, 8, 12, floats_at],
        'itemsize': size,
    })
    records = np.frombuffer(buffer, dtype=layout)
    lengths = records['len'].astype(np.int64)
    ends = 15 + lengths
    if (
        np.any(lengths < 1)
        or np.any(4 + (12 + lengths + 7) // 8 * 8 != floats_at)
        or np.any(rows[np.arange(count), np.minimum(ends, size - 1)])
    ):
        msg = 'frame_id length or terminator does not fit the Imu layout'
        raise InputError(msg)
    stamp_ns = records['sec'].astype(np.int64) * _NS_PER_S + records['nanosec']
    values = records['floats'][:, _USED_COLUMNS].astype(np.float64)
    names = rows[:, 16:int(ends[0])]
    if np.all(lengths == lengths[0]) and np.all(names == names[0]):
        return stamp_ns, values, names[0].tobytes()
    return stamp_ns, values, [
        rows[i, 16:end].tobytes() for i, end in enumerate(ends.tolist())
    ]


def decode_imu_cdr(
    raws: Sequence[bytes | memoryview],
    bag_time_ns: npt.ArrayLike,
    *,
    topic: str = '',
    first_index: int = 0,
) -> ImuArrays:
    """Bulk-decode plain-CDR sensor_msgs/msg/Imu messages with numpy (the fast path).

    Messages are grouped by length (the frame_id length sets the padding before the float
    block); each group is joined into one buffer and read as a 2-D byte array. Little- and
    big-endian CDR are both read.

    :param raws: serialised messages, each starting with the 4-byte CDR encapsulation header.
    :param bag_time_ns: bag receive time per message, ns.
    :param topic: topic name to record in the result.
    :param first_index: position of the first message in the topic's stream.
    :raises InputError: a message is not a plain-CDR Imu (the caller should fall back to
        :func:`decode_imu_messages`, which names the bad message).
    """
    count = len(raws)
    times = _bag_times(bag_time_ns, count)
    if not count:
        return ImuArrays.empty(topic, first_index=first_index)
    sizes = np.fromiter(map(len, raws), dtype=np.int64, count=count)
    stamp_ns = np.empty(count, np.int64)
    values = np.empty((count, 13))
    frame_index = np.empty(count, np.intp)
    frame_ids: dict[bytes, int] = {}
    if np.all(sizes == sizes[0]):
        groups = [(slice(None), raws, int(sizes[0]))]
    else:
        groups = []
        for size in np.unique(sizes).tolist():
            where = np.flatnonzero(sizes == size)
            groups.append((where, [raws[i] for i in where.tolist()], size))
    for where, group, size in groups:
        stamp_ns[where], values[where], names = _decode_rows(b''.join(group), len(group), size)
        if isinstance(names, bytes):
            frame_index[where] = frame_ids.setdefault(names, len(frame_ids))
        else:
            frame_index[where] = [frame_ids.setdefault(n, len(frame_ids)) for n in names]
    try:
        decoded = [name.decode() for name in frame_ids]
    except UnicodeDecodeError as exc:
        msg = f'frame_id is not UTF-8: {exc}'
        raise InputError(msg) from exc
    return _imu_arrays(topic, stamp_ns, times, values, decoded, frame_index, first_index)


def _decode_with_typestore(
    raws: Sequence[bytes | memoryview],
    times: Int64Array,
    *,
    typestore: Typestore,
    ros1: bool,
    topic: str,
    first_index: int,
) -> tuple[ImuArrays, str | None]:
    """Deserialise Imu messages one by one; stop at the first bad one and say why."""
    deserialize = typestore.deserialize_ros1 if ros1 else typestore.deserialize_cdr
    stamps: list[int] = []
    rows: list[tuple[float, ...]] = []
    frame_ids: dict[str, int] = {}
    frame_index: list[int] = []
    problem = None
    for i, raw in enumerate(raws):
        try:
            msg: Any = deserialize(raw, IMU_TYPE)
        except Exception as exc:  # noqa: BLE001 - rosbags raises SerdeError and others
            problem = f'message {first_index + i} of {topic} cannot be decoded: {exc}'
            break
        stamp, o = msg.header.stamp, msg.orientation
        w, a = msg.angular_velocity, msg.linear_acceleration
        stamps.append(stamp.sec * _NS_PER_S + stamp.nanosec)
        rows.append((
            o.x, o.y, o.z, o.w, msg.orientation_covariance[0],
            w.x, w.y, w.z, msg.angular_velocity_covariance[0],
            a.x, a.y, a.z, msg.linear_acceleration_covariance[0],
        ))
        frame_index.append(frame_ids.setdefault(msg.header.frame_id, len(frame_ids)))
    count = len(stamps)
    arrays = _imu_arrays(
        topic, np.array(stamps, np.int64), times[:count],
        np.array(rows, np.float64).reshape(count, 13), tuple(frame_ids),
        np.array(frame_index, np.intp), first_index,
    )
    return arrays, problem


def decode_imu_messages(
    raws: Sequence[bytes | memoryview],
    bag_time_ns: npt.ArrayLike,
    *,
    typestore: Typestore | None = None,
    ros1: bool = False,
    topic: str = '',
    first_index: int = 0,
) -> ImuArrays:
    """Decode Imu messages by deserialising each one with a rosbags typestore (the baseline).

    :param raws: serialised messages (CDR, or ROS 1 when ``ros1``).
    :param bag_time_ns: bag receive time per message, ns.
    :param typestore: typestore holding sensor_msgs/msg/Imu (default: ROS 2 Jazzy).
    :param ros1: the messages are ROS 1 serialised.
    :param topic: topic name to record in the result.
    :param first_index: position of the first message in the topic's stream.
    :raises InputError: a message cannot be deserialised (the message says which one).
    """
    times = _bag_times(bag_time_ns, len(raws))
    arrays, problem = _decode_with_typestore(
        raws, times, typestore=typestore or _jazzy(), ros1=ros1, topic=topic,
        first_index=first_index,
    )
    if problem:
        raise InputError(problem)
    return arrays


_JAZZY: list[Typestore] = []


def _jazzy() -> Typestore:
    """The ROS 2 Jazzy typestore, built once."""
    if not _JAZZY:
        _JAZZY.append(get_typestore(Stores.ROS2_JAZZY))
    return _JAZZY[0]


class _Source(Protocol):
    """What BagReader needs of an opened bag; AnyReader has it, the fallbacks mimic it."""

    is2: bool
    typestore: Typestore
    connections: list[Connection]

    def messages(
        self, connections: Collection[Connection] = (),
    ) -> Iterator[tuple[Connection, int, bytes]]: ...

    def close(self) -> None: ...


def _typestore_for(
    connections: Sequence[Connection], default: Typestore,
) -> tuple[Typestore, list[str]]:
    """Typestore with the default's types plus every bag definition rosbags can parse."""
    typs = dict(default.fielddefs)
    problems = []
    for msgtype, msgdef in {(c.msgtype, c.msgdef) for c in connections}:
        try:
            if msgdef.format == MessageDefinitionFormat.MSG:
                typs.update(get_types_from_msg(msgdef.data, msgtype))
            elif msgdef.format == MessageDefinitionFormat.IDL:
                sep = '=' * 80 + '\n'
                for part in msgdef.data.split(sep)[1:] or [msgdef.data]:
                    typs.update(get_types_from_idl(part.split('\n', 1)[-1]))
        except Exception as exc:  # noqa: BLE001 - any parse failure only loses that type
            problems.append(f'{msgtype} ({one_line(str(exc))})')
    store = get_typestore(Stores.EMPTY)
    store.register(typs)
    return store, problems


class _LenientRosbag2:
    """A rosbag2 opened without AnyReader's all-or-nothing type checks."""

    is2 = True

    def __init__(self, target: Path, default: Typestore) -> None:
        self.reader = Rosbag2Reader(target)
        self.reader.open()
        self.connections = self.reader.connections
        self.typestore, self.type_problems = _typestore_for(self.connections, default)

    def messages(
        self, connections: Collection[Connection] = (),
    ) -> Iterator[tuple[Connection, int, bytes]]:
        return self.reader.messages(connections)

    def close(self) -> None:
        self.reader.close()


class _Damage(Exception):
    """The MCAP salvage scan met the damage."""


class _McapSalvage:
    """The intact records of a damaged MCAP file, read in file order with the mcap library."""

    is2 = True

    def __init__(self, path: Path, default: Typestore) -> None:
        self.path = path
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        counts: dict[int, int] = defaultdict(int)
        self.start_time, self.end_time = 2**63 - 1, 0
        self.damage: str | None = None
        try:
            for channel_id, log_time, _ in self._scan():
                counts[channel_id] += 1
                self.start_time = min(self.start_time, log_time)
                self.end_time = max(self.end_time, log_time)
        except _Damage as exc:
            self.damage = str(exc)
        self.message_count = sum(counts.values())
        self.connections = [
            Connection(
                id=cid,
                topic=ch.topic,
                msgtype=schema.name if (schema := self._schemas.get(ch.schema_id)) else '',
                msgdef=MessageDefinition(
                    MessageDefinitionFormat.IDL if schema and 'idl' in schema.encoding
                    else MessageDefinitionFormat.MSG if schema else MessageDefinitionFormat.NONE,
                    schema.data.decode(errors='replace') if schema else '',
                ),
                digest='',
                msgcount=counts.get(cid, 0),
                ext=ConnectionExtRosbag2(
                    ch.message_encoding, parse_qos(ch.metadata.get('offered_qos_profiles', '')),
                ),
                owner=self,
            )
            for cid, ch in sorted(self._channels.items())
        ]
        self.typestore, self.type_problems = _typestore_for(self.connections, default)

    def _note(self, record: object) -> Message | None:
        if isinstance(record, Schema):
            self._schemas[record.id] = record
        elif isinstance(record, Channel):
            self._channels[record.id] = record
        elif isinstance(record, Message):
            return record
        return None

    def _scan(self) -> Iterator[tuple[int, int, bytes]]:
        """Yield (channel id, log time, data) up to the damage, then raise _Damage."""
        size = self.path.stat().st_size
        try:
            with self.path.open('rb') as stream:
                for record in StreamReader(stream, emit_chunks=True,
                                           record_size_limit=size).records:
                    if isinstance(record, Chunk):
                        if not record.compression and len(record.data) != record.uncompressed_size:
                            raise EndOfFile
                        inner = [self._note(r) for r in breakup_chunk(record, validate_crc=True)]
                        messages = sorted((m for m in inner if m), key=lambda m: m.log_time)
                    else:
                        messages = [m] if (m := self._note(record)) else []
                    for message in messages:
                        yield message.channel_id, message.log_time, message.data
                    if isinstance(record, Footer):
                        return
        except EndOfFile:
            msg = f'file ends inside a record at {size} bytes (truncated)'
            raise _Damage(msg) from None
        except Exception as exc:  # noqa: BLE001 - mcap, zstd, lz4, struct errors on bad bytes
            msg = f'unreadable record ({type(exc).__name__}: {one_line(str(exc))})'
            raise _Damage(msg) from None

    def messages(
        self, connections: Collection[Connection] = (),
    ) -> Iterator[tuple[Connection, int, bytes]]:
        wanted = {c.id: c for c in connections or self.connections}
        for channel_id, log_time, data in self._scan():
            if (conn := wanted.get(channel_id)) is not None:
                yield conn, log_time, data

    def close(self) -> None:
        """Nothing stays open between scans."""


def _describe(exc: Exception) -> str:
    """One line for an exception; rosbags' own errors speak for themselves."""
    text = one_line(str(exc))
    if type(exc).__module__.startswith('rosbags') and text:
        return text
    return f'{type(exc).__name__}: {text}' if text else type(exc).__name__


def _storage_target(path: Path, notes: list[str]) -> Path:
    """The path rosbags should open: the folder, or its single storage file."""
    if path.is_dir():
        if (path / 'metadata.yaml').exists():
            return path
        files = sorted(p for p in path.iterdir() if p.suffix in _STORAGE_SUFFIXES)
        if len(files) == 1:
            notes.append(f'no metadata.yaml (recording interrupted?): read {files[0].name}')
            return files[0]
        found = ', '.join(p.name for p in files) or 'none'
        msg = (
            f'not a bag: {path} has no metadata.yaml and not exactly one .mcap/.db3 file '
            f'(found: {found})'
        )
        raise BagFormatError(msg)
    if path.suffix in (*_STORAGE_SUFFIXES, '.bag'):
        return path
    msg = (
        f'not a bag: {path} (expected a rosbag2 folder with metadata.yaml, an .mcap or .db3 '
        f'file, or a ROS 1 .bag file)'
    )
    raise BagFormatError(msg)


def _single_mcap(target: Path) -> Path | None:
    """The one MCAP file behind target, if it starts with the MCAP magic."""
    files = [target] if target.is_file() else sorted(target.glob('*.mcap'))
    if len(files) != 1 or files[0].suffix != '.mcap':
        return None
    try:
        with files[0].open('rb') as stream:
            return files[0] if stream.read(8) == _MCAP_MAGIC else None
    except OSError:
        return None


def _open_source(path: Path, typestore: Typestore, notes: list[str]) -> _Source:
    """Open with AnyReader; fall back to lenient types, then to MCAP salvage."""
    if not path.exists():
        msg = f'bag not found: {path} does not exist'
        raise BagNotFoundError(msg)
    target = _storage_target(path, notes)
    try:
        reader = AnyReader([target], default_typestore=typestore)
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises several types on bad files
        problem = _describe(exc)
    else:
        return reader
    if target.suffix != '.bag':
        try:
            lenient = _LenientRosbag2(target, typestore)
        except Exception:  # noqa: BLE001 - the storage itself is unreadable: try salvage
            pass
        else:
            skipped = '; '.join(lenient.type_problems) or 'none'
            notes.append(f'rosbags rejected the types ({problem}); unparsed types: {skipped}')
            return lenient
        if (mcap := _single_mcap(target)) is not None:
            salvage = _McapSalvage(mcap, typestore)
            if not salvage.message_count:
                raise BagDamagedError(path, salvage.damage or problem)
            notes.append(f'rosbags cannot open it ({problem}); read up to the damage')
            if salvage.damage is None:
                salvage.damage = problem
            return salvage
    msg = f'cannot read bag {path}: {problem}'
    raise BagFormatError(msg)


def _storage_name(source: _Source) -> Storage:
    """Storage of the opened bag (a rosbag2 folder holds one kind of storage file)."""
    if not source.is2:
        return 'rosbag1'
    if isinstance(source, AnyReader):
        reader: Any = source.readers[0]
    elif isinstance(source, _LenientRosbag2):
        reader = source.reader
    else:
        return 'mcap'
    storage = reader.storage
    storage = getattr(storage, 'storages', [storage])[0]
    return 'sqlite3' if isinstance(storage, Sqlite3Reader) else 'mcap'


class BagReader:
    """An opened bag: summary, IMU arrays, raw messages.

    Use as a context manager::

        with BagReader('road.mcap') as bag:
            topic = bag.find_imu_topic()
            for chunk in bag.iter_imu([topic, *bag.measured_imu_topics().values()]):
                ...

    :param path: rosbag2 folder, ``.mcap``/``.db3`` file, or ROS 1 ``.bag`` file.
    :param typestore: types for bags that store no definitions (default ROS 2 Jazzy).
    :param stamp_probe: messages per IMU topic read at opening for the header-stamp check.
    :raises BagError: the path is missing, not a bag, or unreadable (one-line message).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        typestore: Typestore | None = None,
        stamp_probe: int = 1000,
    ) -> None:
        self.path = Path(path)
        notes: list[str] = []
        self._source = _open_source(self.path, typestore or _jazzy(), notes)
        try:
            self._fast_ok = self._source.is2 and self._imu_is_standard()
            self.summary = self._summarise(notes, stamp_probe)
        except BaseException:
            self._source.close()
            raise
        self._closed = False

    def _imu_is_standard(self) -> bool:
        """True when the bag's Imu definition has the layout the fast path decodes."""
        try:
            theirs = self._source.typestore.hash_rihs01(IMU_TYPE)
        except Exception:  # noqa: BLE001 - no Imu type in this bag, or an odd definition
            return False
        return theirs == _jazzy().hash_rihs01(IMU_TYPE)

    def _summarise(self, notes: list[str], stamp_probe: int) -> BagSummary:
        source = self._source
        by_topic: dict[str, list[Connection]] = defaultdict(list)
        for conn in source.connections:
            by_topic[conn.topic].append(conn)
        topics = []
        for name in sorted(by_topic):
            conns = by_topic[name]
            msgtype = '|'.join(sorted({c.msgtype for c in conns}))
            count = sum(c.msgcount for c in conns)
            qos = tuple(
                q for c in conns if isinstance(c.ext, ConnectionExtRosbag2)
                for q in c.ext.offered_qos_profiles
            )
            stamps = self._probe(name, stamp_probe) if msgtype == IMU_TYPE and count else None
            topics.append(TopicSummary(name, msgtype, count, qos, stamps))
        count = sum(t.message_count for t in topics)
        if isinstance(source, AnyReader):
            first, after = source.start_time, source.end_time
            reader: Any = source.readers[0]
            distro = reader.ros_distro if source.is2 else None
        elif isinstance(source, _LenientRosbag2):
            first, after = source.reader.start_time, source.reader.end_time
            distro = source.reader.ros_distro
        else:
            first, after, distro = source.start_time, source.end_time + 1, None
        return BagSummary(
            path=self.path,
            storage=_storage_name(source),
            ros_distro=distro,
            message_count=count,
            start_ns=first if count else 0,
            end_ns=after - 1 if count else 0,
            topics=tuple(topics),
            damage=source.damage if isinstance(source, _McapSalvage) else None,
            notes=tuple(notes),
        )

    def _probe(self, topic: str, limit: int) -> StampCheck | None:
        """Header-stamp check of the first ``limit`` messages of ``topic``."""
        raws: list[bytes] = []
        times: list[int] = []
        messages = self._messages(self._connections([topic]))
        try:
            for _, time_ns, raw in messages:
                raws.append(raw)
                times.append(time_ns)
                if len(raws) >= limit:
                    break
        except BagDamagedError:
            pass
        finally:
            messages.close()
        arrays, _ = self._decode(topic, raws, times, 0, 'auto')
        return arrays.stamp_check() if len(arrays) else None

    def __enter__(self) -> BagReader:
        """Return self; the bag is already open."""
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        """Close the bag."""
        self.close()

    @property
    def typestore(self) -> Typestore:
        """The bag's own types (from its stored definitions, else ROS 2 Jazzy)."""
        return self._source.typestore

    @property
    def is_ros2(self) -> bool:
        """True for rosbag2 (CDR messages), False for ROS 1 bags."""
        return bool(self._source.is2)

    def close(self) -> None:
        """Close the bag (idempotent)."""
        if not self._closed:
            self._closed = True
            self._source.close()

    def topic(self, name: str) -> TopicSummary:
        """The topic called ``name`` (with or without leading slash).

        :raises BagTopicError: no such topic (the message lists the bag's topics).
        """
        found = self.summary.topic(name)
        if found is None:
            msg = (
                f'no topic {name!r} in bag {self.path}; it has: {self.summary.topic_list()}'
            )
            raise BagTopicError(msg)
        return found

    def resolve_imu_topic(self, name: str) -> str:
        """The stored name of IMU topic ``name``, checked to be a non-empty Imu topic.

        :raises BagTopicError: missing topic or another message type.
        :raises BagEmptyError: the bag or the topic has no messages.
        """
        self._check_not_empty()
        found = self.topic(name)
        if found.msgtype != IMU_TYPE:
            msg = (
                f'topic {found.name!r} in bag {self.path} has type {found.msgtype}, '
                f'expected {IMU_TYPE}'
            )
            raise BagTopicError(msg)
        if not found.message_count:
            msg = f'topic {found.name!r} in bag {self.path} has no messages'
            raise BagEmptyError(msg)
        return found.name

    def _check_not_empty(self) -> None:
        if not self.summary.message_count:
            msg = f'bag {self.path} is empty (no messages)'
            raise BagEmptyError(msg)

    def find_imu_topic(self, imu_topic: str | None = None) -> str:
        """The floor IMU topic: ``imu_topic`` if given, else chosen from the bag.

        Automatic choice: ``floor/imu`` if present, else the single Imu topic that is not a
        measured topic (``npts/imu``, ``neonate/imu``), preferring topics with messages.

        :raises BagTopicError: no Imu topic, or several to choose from (all listed).
        :raises BagEmptyError: the bag or the topic has no messages.
        """
        if imu_topic is not None:
            return self.resolve_imu_topic(imu_topic)
        self._check_not_empty()
        if self.summary.topic(FLOOR_IMU_TOPIC) is not None:
            return self.resolve_imu_topic(FLOOR_IMU_TOPIC)
        measured = {t.lstrip('/') for t in MEASURED_IMU_TOPICS}
        candidates = [
            t for t in self.summary.topics
            if t.msgtype == IMU_TYPE and t.name.lstrip('/') not in measured
        ]
        if len(candidates) > 1:
            candidates = [t for t in candidates if t.message_count] or candidates
        if len(candidates) == 1:
            return self.resolve_imu_topic(candidates[0].name)
        if not candidates:
            msg = f'no {IMU_TYPE} topic in bag {self.path}; it has: {self.summary.topic_list()}'
            raise BagTopicError(msg)
        listed = ', '.join(f'{t.name} ({t.message_count} messages)' for t in candidates)
        msg = f'several {IMU_TYPE} topics in bag {self.path}: {listed}; choose one with imu_topic'
        raise BagTopicError(msg)

    def measured_imu_topics(self) -> dict[str, str]:
        """The measured IMU topics present with messages: requested name -> stored name."""
        present = {}
        for name in MEASURED_IMU_TOPICS:
            found = self.summary.topic(name)
            if found is not None and found.msgtype == IMU_TYPE and found.message_count:
                present[name] = found.name
        return present

    def _connections(self, names: Collection[str]) -> list[Connection]:
        return [c for c in self._source.connections if c.topic in names]

    def _messages(
        self, connections: Collection[Connection],
    ) -> Iterator[tuple[Connection, int, bytes]]:
        """The source's messages; any failure of the storage becomes BagDamagedError."""
        if not connections:
            return
        iterator = iter(self._source.messages(connections=connections))
        try:
            while True:
                try:
                    item = next(iterator)
                except StopIteration:
                    return
                except Exception as exc:  # noqa: BLE001 - damaged storage raises many types
                    raise BagDamagedError(self.path, _describe(exc)) from exc
                yield item
        finally:
            close = getattr(iterator, 'close', None)
            if close is not None:
                close()

    def _decode(
        self, topic: str, raws: list[bytes], times: list[int], first: int, decoder: Decoder,
    ) -> tuple[ImuArrays, BagDamagedError | None]:
        bag_ns = np.array(times, np.int64)
        if decoder == 'auto' and self._fast_ok:
            try:
                return decode_imu_cdr(raws, bag_ns, topic=topic, first_index=first), None
            except InputError:
                pass
        arrays, problem = _decode_with_typestore(
            raws, bag_ns, typestore=self._source.typestore, ros1=not self._source.is2,
            topic=topic, first_index=first,
        )
        return arrays, BagDamagedError(self.path, problem) if problem else None

    def iter_imu(
        self,
        topics: Sequence[str] | None = None,
        *,
        chunk_size: int = 10_000,
        decoder: Decoder = 'auto',
    ) -> Iterator[ImuArrays]:
        """Read IMU topics lazily, in one pass, as chunks of at most ``chunk_size`` samples.

        Each chunk holds one topic (``chunk.topic``, the stored name); chunks of one topic come
        in order. Memory stays at about ``len(topics) * chunk_size`` messages.

        :param topics: IMU topics (default: :meth:`find_imu_topic`).
        :param chunk_size: samples per chunk.
        :param decoder: ``'auto'`` (numpy fast path for standard CDR Imu, rosbags otherwise)
            or ``'typestore'`` (rosbags deserialises every message: the baseline).
        :raises BagDamagedError: after the chunks read before the damage were yielded.
        """
        if chunk_size < 1:
            msg = f'chunk_size must be at least 1, got {chunk_size}'
            raise InputError(msg)
        names = [self.resolve_imu_topic(t) for t in topics] if topics else [self.find_imu_topic()]
        buffers: dict[str, tuple[list[bytes], list[int]]] = {n: ([], []) for n in names}
        done = dict.fromkeys(names, 0)
        damage: BagDamagedError | None = None
        bad_topic = None
        messages = self._messages(self._connections(names))
        while damage is None:
            try:
                conn, time_ns, raw = next(messages)
            except StopIteration:
                break
            except BagDamagedError as exc:
                damage = exc
                break
            raws, times = buffers[conn.topic]
            raws.append(raw)
            times.append(time_ns)
            if len(raws) >= chunk_size:
                buffers[conn.topic] = ([], [])
                arrays, damage = self._decode(conn.topic, raws, times, done[conn.topic], decoder)
                bad_topic = conn.topic if damage else None
                done[conn.topic] += len(arrays)
                if len(arrays):
                    yield arrays
        messages.close()
        for name in names:
            raws, times = buffers[name]
            if raws and name != bad_topic:
                arrays, bad = self._decode(name, raws, times, done[name], decoder)
                done[name] += len(arrays)
                damage = damage or bad
                if len(arrays):
                    yield arrays
        if damage is not None:
            raise damage.with_progress(done)

    def read_imu_topics(
        self, topics: Sequence[str], *, chunk_size: int = 10_000, decoder: Decoder = 'auto',
    ) -> dict[str, ImuArrays]:
        """Read IMU topics whole: stored name -> arrays.

        :raises BagDamagedError: with ``partial`` holding what was read before the damage.
        """
        names = [self.resolve_imu_topic(t) for t in topics]
        parts: dict[str, list[ImuArrays]] = {n: [] for n in names}
        try:
            for chunk in self.iter_imu(names, chunk_size=chunk_size, decoder=decoder):
                parts[chunk.topic].append(chunk)
        except BagDamagedError as exc:
            partial = {n: ImuArrays.concatenate(p, topic=n) for n, p in parts.items()}
            raise exc.with_progress(exc.messages_read, partial) from None
        return {n: ImuArrays.concatenate(p, topic=n) for n, p in parts.items()}

    def read_imu(self, imu_topic: str | None = None, *, decoder: Decoder = 'auto') -> ImuArrays:
        """Read one IMU topic whole (default: :meth:`find_imu_topic`).

        :raises BagDamagedError: with ``partial`` holding what was read before the damage.
        """
        name = self.find_imu_topic(imu_topic)
        return self.read_imu_topics([name], decoder=decoder)[name]

    def iter_raw(self, topics: Collection[str] | None = None) -> Iterator[RawMessage]:
        """Messages as stored, in bag-time order (all topics when ``topics`` is None).

        :raises BagTopicError: a requested topic is missing.
        :raises BagDamagedError: after the messages read before the damage.
        """
        names = {self.topic(t).name for t in topics} if topics is not None else None
        conns = [c for c in self._source.connections if names is None or c.topic in names]
        for conn, time_ns, data in self._messages(conns):
            yield RawMessage(conn.topic, conn.msgtype, time_ns, data)

    def deserialize(self, message: RawMessage) -> object:
        """Deserialise a raw message with the bag's typestore (rosbags message dataclass)."""
        store = self._source.typestore
        if self._source.is2:
            return store.deserialize_cdr(message.data, message.msgtype)
        return store.deserialize_ros1(message.data, message.msgtype)


def open_bag(
    path: str | os.PathLike[str], *, typestore: Typestore | None = None,
) -> BagReader:
    """Open a bag for reading (see :class:`BagReader`)."""
    return BagReader(path, typestore=typestore)


def read_imu(
    path: str | os.PathLike[str],
    *,
    imu_topic: str | None = None,
    decoder: Decoder = 'auto',
) -> ImuArrays:
    """Read the floor IMU topic of a bag at once (see :meth:`BagReader.read_imu`)."""
    with BagReader(path) as bag:
        return bag.read_imu(imu_topic, decoder=decoder)

