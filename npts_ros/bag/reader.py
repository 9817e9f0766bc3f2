"""Read IMU data and raw messages from rosbag2 (mcap, sqlite3) and ROS 1 bags.

:class:`BagReader` opens the bag through :mod:`npts_ros.bag.sources` (rosbags' AnyReader, with
fallbacks for rejected types and damaged MCAP files) and summarises it
(:mod:`npts_ros.bag.summary`).

IMU messages (sensor_msgs/msg/Imu) become :class:`~npts_ros.imu.samples.ImuArrays`, chunk by
chunk, so an hour of 1 kHz data never needs to be in memory at once; their receive times are
the bag receive times. Two decoders give the same numbers:

- :func:`decode_imu_messages`, the baseline: rosbags deserialises every message;
- :func:`~npts_ros.msgs.cdr.decode_imu_cdr`, the fast path: numpy reads whole chunks of
  plain-CDR messages at once; anything else (XCDR2, malformed data) falls back to rosbags.

Damaged bags: damage met while reading (any storage) ends the stream. :meth:`BagReader.iter_imu`
first yields every message read before the damage, then raises
:class:`~npts_ros.bag.errors.BagDamagedError`, so a caller can write out what it computed.
"""

from __future__ import annotations

import os
from collections.abc import Collection, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from rosbags.interfaces import Connection
from rosbags.typesys.store import Typestore

from npts_ros.bag.errors import (
    BagDamagedError,
    BagEmptyError,
    BagTopicError,
    describe,
)
from npts_ros.bag.mcap_blocks import Block, PendingBlocks, mcap_blocks
from npts_ros.bag.sources import BagSource, jazzy_typestore, open_source
from npts_ros.bag.summary import BagSummary, TopicStamps, TopicSummary, summarise
from npts_ros.errors import InputError
from npts_ros.imu.samples import ImuArrays, imu_arrays_from_msgs
from npts_ros.msgs.cdr import decode_imu_cdr, decode_imu_rows, receive_times
from npts_ros.msgs.topics import FLOOR_IMU_TOPIC, IMU_TYPE, MEASURED_IMU_TOPICS

__all__ = [
    'BagReader',
    'RawMessage',
    'decode_imu_messages',
    'open_bag',
    'read_imu',
]

Decoder = Literal['auto', 'typestore']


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


def _decode_with_typestore(
    raws: Sequence[bytes | memoryview],
    times: npt.NDArray[np.int64],
    *,
    typestore: Typestore,
    ros1: bool,
    topic: str,
    first_index: int,
) -> tuple[ImuArrays, str | None]:
    """Deserialise Imu messages one by one; stop at the first bad one and say why."""
    deserialize = typestore.deserialize_ros1 if ros1 else typestore.deserialize_cdr
    msgs: list[Any] = []
    problem = None
    for i, raw in enumerate(raws):
        try:
            msgs.append(deserialize(raw, IMU_TYPE))
        except Exception as exc:  # noqa: BLE001 - rosbags raises SerdeError and others
            problem = f'message {first_index + i} of {topic} cannot be decoded: {exc}'
            break
    arrays = imu_arrays_from_msgs(
        msgs, times[:len(msgs)], topic=topic, first_index=first_index,
    )
    return arrays, problem


def decode_imu_messages(
    raws: Sequence[bytes | memoryview],
    receive_time_ns: npt.ArrayLike,
    *,
    typestore: Typestore | None = None,
    ros1: bool = False,
    topic: str = '',
    first_index: int = 0,
) -> ImuArrays:
    """Decode Imu messages by deserialising each one with a rosbags typestore (the baseline).

    :param raws: serialised messages (CDR, or ROS 1 when ``ros1``).
    :param receive_time_ns: bag receive time per message, ns.
    :param typestore: typestore holding sensor_msgs/msg/Imu (default: ROS 2 Jazzy).
    :param ros1: the messages are ROS 1 serialised.
    :param topic: topic name to record in the result.
    :param first_index: position of the first message in the topic's stream.
    :raises InputError: a message cannot be deserialised (the message says which one).
    """
    times = receive_times(receive_time_ns, len(raws))
    arrays, problem = _decode_with_typestore(
        raws, times, typestore=typestore or jazzy_typestore(), ros1=ros1, topic=topic,
        first_index=first_index,
    )
    if problem:
        raise InputError(problem)
    return arrays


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
        opened = open_source(self.path, typestore)
        self._source = opened.source
        try:
            self._fast_ok = self._source.is2 and self._imu_is_standard()
            self.summary: BagSummary = summarise(
                self.path, opened, lambda topic: self._probe(topic, stamp_probe),
            )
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
        return theirs == jazzy_typestore().hash_rihs01(IMU_TYPE)

    def _probe(self, topic: str, limit: int) -> TopicStamps | None:
        """Header-stamp check of the first ``limit`` messages of ``topic``."""
        raws: list[bytes] = []
        times: list[int] = []
        messages = self.messages(self._connections([topic]))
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
        return TopicStamps.from_arrays(arrays) if len(arrays) else None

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

    @property
    def source(self) -> BagSource:
        """The opened bag as rosbags sees it (connections, types), e.g. for its converters.

        Read its messages with :meth:`messages`, which reports damage as BagDamagedError.
        """
        return self._source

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

    def find_imu_topic(self, imu_topic: str | None = None,
                       measured: Collection[str] = MEASURED_IMU_TOPICS) -> str:
        """The floor IMU topic: ``imu_topic`` if given, else chosen from the bag.

        Automatic choice: ``floor/imu`` if present, else the single Imu topic that is not a
        measured topic (``measured``: by default ``npts/imu``, ``neonate/imu``; the settings'
        ``estimation.npts_topic`` and ``validation.neonate_topic`` in a replay), preferring
        topics with messages.

        :raises BagTopicError: no Imu topic, or several to choose from (all listed).
        :raises BagEmptyError: the bag or the topic has no messages.
        """
        if imu_topic is not None:
            return self.resolve_imu_topic(imu_topic)
        self._check_not_empty()
        if self.summary.topic(FLOOR_IMU_TOPIC) is not None:
            return self.resolve_imu_topic(FLOOR_IMU_TOPIC)
        measured = {t.lstrip('/') for t in measured if t}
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

    def measured_imu_topics(self, names: Collection[str] = MEASURED_IMU_TOPICS
                            ) -> dict[str, str]:
        """The measured IMU topics ``names`` present with messages: name -> stored name."""
        present = {}
        for name in names:
            if not name:
                continue
            found = self.summary.topic(name)
            if found is not None and found.msgtype == IMU_TYPE and found.message_count:
                present[name] = found.name
        return present

    def _connections(self, names: Collection[str]) -> list[Connection]:
        return [c for c in self._source.connections if c.topic in names]

    def messages(
        self, connections: Collection[Connection],
    ) -> Iterator[tuple[Connection, int, bytes]]:
        """The messages of ``connections`` (of :attr:`source`) as stored, in bag-time order.

        :raises BagDamagedError: any failure of the storage, after the messages before it.
        """
        if not connections:
            return
        iterator = iter(self._source.messages(connections=connections))
        try:
            while True:
                try:
                    item = next(iterator)
                except StopIteration:
                    return
                except BagDamagedError as exc:
                    raise BagDamagedError(self.path, exc.reason) from exc
                except Exception as exc:  # noqa: BLE001 - damaged storage raises many types
                    raise BagDamagedError(self.path, describe(exc)) from exc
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
        blocks = (mcap_blocks(self._source, self._connections(names))
                  if decoder == 'auto' and self._fast_ok else None)
        if blocks is not None:
            yield from self._iter_imu_blocks(names, blocks, chunk_size)
            return
        buffers: dict[str, tuple[list[bytes], list[int]]] = {n: ([], []) for n in names}
        done = dict.fromkeys(names, 0)
        damage: BagDamagedError | None = None
        bad_topic = None
        messages = self.messages(self._connections(names))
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

    def _iter_imu_blocks(self, names: Sequence[str], blocks: Iterator[list[Block]],
                         chunk_size: int) -> Iterator[ImuArrays]:
        """:meth:`iter_imu` over an indexed MCAP's chunks (:mod:`npts_ros.bag.mcap_blocks`).

        The same chunks, in the same order, as the per-message path: each topic's messages are
        cut every ``chunk_size``, and the cuts are yielded in the order of the message that
        completes them.
        """
        pending = {n: PendingBlocks() for n in names}
        done = dict.fromkeys(names, 0)
        damage: BagDamagedError | None = None
        bad_topic = None
        while damage is None:
            try:
                chunk = next(blocks)
            except StopIteration:
                break
            except Exception as exc:  # noqa: BLE001 - damaged storage raises many types
                damage = BagDamagedError(self.path, describe(exc))
                break
            cuts = []
            for block in chunk:
                waiting = pending[block.topic]
                ends = range(chunk_size - waiting.count - 1, len(block), chunk_size)
                cuts.extend((int(block.positions[i]), block.topic) for i in ends)
                waiting.add(block)
            for _, topic in sorted(cuts):
                times, payloads = pending[topic].take(chunk_size)
                arrays, damage = self._decode_payloads(topic, payloads, times, done[topic])
                done[topic] += len(arrays)
                if len(arrays):
                    yield arrays
                if damage is not None:
                    bad_topic = topic
                    break
        for name in names:
            if name != bad_topic and pending[name].count:
                times, payloads = pending[name].take(pending[name].count)
                arrays, bad = self._decode_payloads(name, payloads, times, done[name])
                done[name] += len(arrays)
                damage = damage or bad
                if len(arrays):
                    yield arrays
        if damage is not None:
            raise damage.with_progress(done)

    def _decode_payloads(
        self, topic: str, payloads: npt.NDArray[np.uint8] | list[bytes],
        times: npt.NDArray[np.int64], first: int,
    ) -> tuple[ImuArrays, BagDamagedError | None]:
        """:meth:`_decode` of payload rows (one size) or a list of payloads."""
        if isinstance(payloads, np.ndarray):
            try:
                return decode_imu_rows(payloads, times, topic=topic, first_index=first), None
            except InputError:
                payloads = [row.tobytes() for row in payloads]
        return self._decode(topic, payloads, times.tolist(), first, 'auto')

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
        for conn, time_ns, data in self.messages(conns):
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

