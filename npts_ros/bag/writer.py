"""Write rosbag2 bags (mcap storage by default) through rosbags.

:class:`BagWriter` records the estimator's topics with the QoS their publishers offer, so
``ros2 bag play`` republishes them as the live node would: sensor-data QoS (best effort,
volatile, keep last 5, as ``rclpy.qos.qos_profile_sensor_data``) for IMU input, reliable
(volatile, keep last 10, the rclpy default profile) for everything else. It is a context
manager that closes the bag properly on every exit, an exception or Ctrl-C
(KeyboardInterrupt) included, so an interrupted run leaves a readable bag with its index and
``metadata.yaml``.

The fixed-layout types (sensor_msgs/msg/Imu, geometry_msgs/msg/AccelStamped,
rosgraph_msgs/msg/Clock) are serialised in whole arrays by :mod:`npts_ros.msgs.cdr`; the
others (Float64MultiArray, DiagnosticArray) are built here as rosbags message objects and
serialised by rosbags.
"""

from __future__ import annotations

import io
import os
from collections.abc import Collection, Iterable, Mapping, Sequence
from contextlib import redirect_stdout, suppress
from pathlib import Path
from types import TracebackType
from typing import Literal

import numpy as np
import numpy.typing as npt
from rosbags.convert.converter import create_connections_converters
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from npts_ros.bag.errors import BagDamagedError, BagFormatError, BagTopicError, one_line
from npts_ros.bag.reader import BagReader
from npts_ros.errors import InputError
from npts_ros.imu.samples import NS_PER_S, ImuArrays
from npts_ros.msgs.cdr import imu_arrays_cdr
from npts_ros.msgs.topics import (
    DIAGNOSTIC_ARRAY_TYPE,
    FLOAT64_MULTI_ARRAY_TYPE,
    IMU_TYPE,
    absolute_name,
)

__all__ = [
    'INFINITE_DURATION',
    'RELIABLE_QOS',
    'SENSOR_DATA_QOS',
    'BagWriter',
    'diagnostic_array',
    'float64_multi_array',
]

#: RMW_DURATION_INFINITE, as ros2 bag record writes it for "no deadline/lifespan/lease".
INFINITE_DURATION = QosTime(9223372036, 854775807)


def _qos(reliability: QosReliability, depth: int) -> tuple[Qos, ...]:
    return (
        Qos(
            history=QosHistory.KEEP_LAST,
            depth=depth,
            reliability=reliability,
            durability=QosDurability.VOLATILE,
            deadline=INFINITE_DURATION,
            lifespan=INFINITE_DURATION,
            liveliness=QosLiveliness.AUTOMATIC,
            liveliness_lease_duration=INFINITE_DURATION,
            avoid_ros_namespace_conventions=False,
        ),
    )


#: rclpy.qos.qos_profile_sensor_data: best effort, volatile, keep last 5.
SENSOR_DATA_QOS = _qos(QosReliability.BEST_EFFORT, 5)
#: rclpy's default profile: reliable, volatile, keep last 10 (matches any subscriber).
RELIABLE_QOS = _qos(QosReliability.RELIABLE, 10)

Storage = Literal['mcap', 'sqlite3']
_PLUGINS: Mapping[str, StoragePlugin] = {
    'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3,
}


def float64_multi_array(
    typestore: Typestore, data: npt.ArrayLike, *, labels: Sequence[str],
) -> object:
    """A std_msgs/msg/Float64MultiArray holding ``data`` row-major, one dimension per label.

    Dimensions follow the message's documented convention: ``size`` is the length along the
    axis and ``stride`` the number of elements spanned by one step of the enclosing axis
    (``stride[0]`` = total size), ``data_offset`` 0.
    """
    array = np.ascontiguousarray(data, dtype=np.float64)
    if array.ndim != len(labels):
        msg = f'data has {array.ndim} dimensions but {len(labels)} labels were given'
        raise InputError(msg)
    types = typestore.types
    strides = np.cumprod(array.shape[::-1])[::-1] if array.ndim else []
    dims = [
        types['std_msgs/msg/MultiArrayDimension'](label, int(size), int(stride))
        for label, size, stride in zip(labels, array.shape, strides, strict=True)
    ]
    layout = types['std_msgs/msg/MultiArrayLayout'](dims, 0)
    return types[FLOAT64_MULTI_ARRAY_TYPE](layout, array.reshape(-1))


def diagnostic_array(
    typestore: Typestore,
    stamp_ns: int,
    *,
    name: str,
    level: int,
    message: str,
    values: Mapping[str, str] | None = None,
    hardware_id: str = '',
) -> object:
    """A diagnostic_msgs/msg/DiagnosticArray with one status (level 0 OK, 1 WARN, 2 ERROR)."""
    types = typestore.types
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    header = types['std_msgs/msg/Header'](types['builtin_interfaces/msg/Time'](sec, nanosec), '')
    pairs = [types['diagnostic_msgs/msg/KeyValue'](k, str(v)) for k, v in (values or {}).items()]
    status = types['diagnostic_msgs/msg/DiagnosticStatus'](
        level=np.uint8(level), name=name, message=message, hardware_id=hardware_id,
        values=pairs,
    )
    return types[DIAGNOSTIC_ARRAY_TYPE](header, [status])


class BagWriter:
    """A rosbag2 being written (rosbags Writer, format version 9).

    ::

        with BagWriter(out / 'bag') as bag:
            bag.add_topic(FLOOR_IMU_TOPIC, IMU_TYPE)
            bag.write_many(FLOOR_IMU_TOPIC, stamps_ns, imu_cdr(stamps_ns, acc, gyro))

    :param path: folder to create (must not exist).
    :param storage: ``'mcap'`` (default) or ``'sqlite3'``.
    :param typestore: types of the messages written (default ROS 2 Jazzy).
    :param compress: mcap only: zstd-compress each chunk inside the file (what
        ``ros2 bag record --storage-preset-profile zstd_small`` does); readers decompress
        transparently, and noisy IMU data shrink about sixfold.
    :raises BagFormatError: the folder exists or cannot be created.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        storage: Storage = 'mcap',
        typestore: Typestore | None = None,
        compress: bool = False,
    ) -> None:
        self.path = Path(path)
        if storage not in _PLUGINS:
            msg = f"storage must be 'mcap' or 'sqlite3', got {storage!r}"
            raise InputError(msg)
        self.typestore = typestore or get_typestore(Stores.ROS2_JAZZY)
        self._topics: dict[str, Connection] = {}
        self._counts: dict[str, int] = {}
        try:
            self._writer: Writer | None = Writer(
                self.path, version=Writer.VERSION_LATEST, storage_plugin=_PLUGINS[storage],
            )
            if compress and storage == 'mcap':
                self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
            self._writer.open()
        except Exception as exc:  # noqa: BLE001 - WriterError, OSError
            msg = f'cannot create bag {self.path}: {one_line(str(exc))}'
            raise BagFormatError(msg) from exc

    def __enter__(self) -> BagWriter:
        """Return self; the bag is already open."""
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        """Close the bag properly however the block ends (the exception still propagates)."""
        self.close()

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return dict(self._counts)

    def set_custom_data(self, key: str, value: str) -> None:
        """Store ``key: value`` in the bag's ``custom_data``, written when it is closed.

        rosbag2 metadata: metadata.yaml and, for mcap, the file's ``rosbag2`` metadata record.
        """
        self._open_writer().set_custom_data(key, value)

    def _open_writer(self) -> Writer:
        if self._writer is None:
            msg = f'bag {self.path} is closed'
            raise BagFormatError(msg)
        return self._writer

    def close(self) -> None:
        """Write the index and metadata.yaml (idempotent); abort only if that fails."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        try:
            writer.close()
        except Exception as exc:
            with suppress(Exception):
                writer.abort()
            from npts_ros.atomic import disk_error, is_disk_error
            if is_disk_error(exc):      # full or read-only disk: the one line of every tool
                raise disk_error(exc, path=self.path,  # type: ignore[arg-type]
                                 kept='no bag finished there') from None
            msg = f'cannot finish bag {self.path}: {one_line(str(exc))}'
            raise BagFormatError(msg) from exc
        except BaseException:
            with suppress(Exception):
                writer.abort()
            raise

    def add_topic(self, topic: str, msgtype: str, *, qos: Sequence[Qos] | None = None) -> None:
        """Register a topic; QoS defaults to sensor data for Imu, reliable otherwise.

        Names are stored absolute, as ``ros2 bag record`` stores them (``floor/imu`` is
        recorded as ``/floor/imu``); every method accepts either spelling.

        :raises BagTopicError: the topic is already registered or the type is unknown.
        """
        writer = self._open_writer()
        topic = new_topic_name(topic, msgtype, self._topics, self.typestore, self.path)
        if qos is None:
            qos = SENSOR_DATA_QOS if msgtype == IMU_TYPE else RELIABLE_QOS
        self._topics[topic] = writer.add_connection(
            topic, msgtype, typestore=self.typestore, offered_qos_profiles=list(qos),
        )
        self._counts[topic] = 0

    def _connection(self, topic: str) -> Connection:
        try:
            return self._topics[absolute_name(topic)]
        except KeyError:
            msg = f'topic {topic!r} was not added to bag {self.path} (call add_topic first)'
            raise BagTopicError(msg) from None

    def write(self, topic: str, bag_time_ns: int, data: bytes | memoryview) -> None:
        """Write one serialised (CDR) message at bag time ``bag_time_ns``."""
        conn = self._connection(topic)
        self._open_writer().write(conn, int(bag_time_ns), data)
        self._counts[conn.topic] += 1

    def write_many(
        self, topic: str, bag_time_ns: npt.ArrayLike, data: Sequence[bytes | memoryview],
    ) -> int:
        """Write serialised messages with their bag times; returns the number written."""
        times = np.asarray(bag_time_ns, dtype=np.int64).reshape(-1)
        if len(times) != len(data):
            msg = f'{len(times)} bag times for {len(data)} messages on {topic!r}'
            raise InputError(msg)
        writer, conn = self._open_writer(), self._connection(topic)
        for time_ns, raw in zip(times.tolist(), data, strict=True):
            writer.write(conn, time_ns, raw)
            self._counts[conn.topic] += 1
        return len(times)

    def write_message(self, topic: str, bag_time_ns: int, message: object) -> None:
        """Serialise a rosbags message object with the typestore and write it."""
        msgtype = self._connection(topic).msgtype
        self.write(topic, bag_time_ns, self.typestore.serialize_cdr(
            message, msgtype, little_endian=True,
        ))

    def write_imu(
        self, topic: str, imu: ImuArrays, *, bag_time_ns: npt.ArrayLike | None = None,
    ) -> int:
        """Write IMU arrays as sensor_msgs/msg/Imu (bag times default to their receive times).

        Covariances other than element 0 are not in :class:`ImuArrays` and are written as 0;
        copy the raw input with :meth:`copy_from` when the exact messages matter.
        """
        times = imu.receive_time_ns if bag_time_ns is None else bag_time_ns
        return self.write_many(topic, times, imu_arrays_cdr(imu))

    def copy_from(
        self,
        reader: BagReader,
        *,
        topics: Collection[str] | None = None,
        exclude: Iterable[str] = (),
    ) -> dict[str, int]:
        """Copy messages from another bag unchanged (ROS 1 converted to CDR by rosbags).

        Topic names, message types and offered QoS are kept; ``exclude`` names topics to skip
        (stored names, with or without leading slash). Returns messages copied per topic.

        :raises BagDamagedError: after copying every message read before the damage.
        """
        writer = self._open_writer()
        skip = {absolute_name(t) for t in exclude}
        names = {reader.topic(t).name for t in topics} if topics is not None else None
        source = reader.source
        conns = [
            c for c in source.connections
            if (names is None or c.topic in names) and absolute_name(c.topic) not in skip
        ]
        with redirect_stdout(io.StringIO()):  # rosbags prints a note per migrated type
            connmap, convmap = create_connections_converters(conns, None, source, writer)
        copied: dict[str, int] = {}
        for wconn in connmap.values():
            self._topics.setdefault(absolute_name(wconn.topic), wconn)
            self._counts.setdefault(wconn.topic, 0)
        try:
            for conn, time_ns, data in reader.messages(conns):
                wconn = connmap[(conn.id, conn.owner)]
                writer.write(wconn, time_ns, convmap[conn.msgtype](data))
                copied[wconn.topic] = copied.get(wconn.topic, 0) + 1
        except BagDamagedError as exc:
            raise exc.with_progress(copied) from None
        finally:
            for topic, count in copied.items():
                self._counts[topic] += count
        return copied


def new_topic_name(topic: str, msgtype: str, registered: Mapping[str, object],
                   typestore: Typestore, path: Path) -> str:
    """
    The absolute name of a topic to register in a bag being written.

    :raises BagTopicError: the topic is already registered or the type is unknown.
    """
    name = absolute_name(topic)
    if name in registered:
        msg = f'topic {name!r} is already in bag {path}'
        raise BagTopicError(msg)
    if msgtype not in typestore.fielddefs:
        msg = f'unknown message type {msgtype!r} for topic {name!r}'
        raise BagTopicError(msg)
    return name
