"""A numpy CDR codec for the fixed-layout messages: whole arrays in, whole arrays out.

Plain little-endian CDR as ROS 2 (and rosbags' serialiser) writes it: a 4-byte encapsulation
header (``00 01 00 00``), then the fields, each aligned to its size counted from the end of
that header. The messages used here are a ``std_msgs/Header`` (int32 ``stamp.sec``, uint32
``stamp.nanosec``, the ``frame_id`` string: uint32 length with terminator, the bytes, a 0)
followed by float64 fields only, so the float block starts at a fixed offset for a given
frame_id length and numpy reads or writes all messages of that length at once.

- :func:`decode_imu_cdr`: sensor_msgs/msg/Imu -> :class:`~npts_ros.imu.samples.ImuArrays`
  (37 float64 after the header: orientation, its covariance, angular velocity, covariance,
  linear acceleration, covariance); little- and big-endian; anything else (XCDR2, malformed
  data) raises :class:`~npts_ros.errors.InputError`, so the caller can fall back to a
  message-by-message deserialiser;
- :func:`imu_cdr`, :func:`imu_arrays_cdr`, :func:`accel_stamped_cdr`, :func:`clock_cdr`:
  arrays -> the bytes rosbags' and rclpy's serialisers produce, one message per sample.

Imports numpy only: the node uses it without rosbags or mcap.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from npts_ros.errors import InputError
from npts_ros.imu.samples import NS_PER_S, ImuArrays

__all__ = [
    'accel_stamped_cdr',
    'accel_stamped_one',
    'accel_stamped_records',
    'clock_cdr',
    'decode_imu_cdr',
    'decode_imu_rows',
    'imu_arrays_cdr',
    'imu_arrays_records',
    'imu_cdr',
    'imu_records',
    'receive_times',
    'split_records',
]

# Imu CDR layout: 37 float64 after the frame_id; the first 29 run up to
# linear_acceleration_covariance[0]. Offsets are counted from the start of the float block.
_IMU_FLOAT_BYTES = 37 * 8
_IMU_USED_FLOATS = 29
# Columns taken, in the order of the value table: orientation x y z w (0-3),
# orientation_covariance[0] (4), angular_velocity (13-15), its covariance[0] (16),
# linear_acceleration (25-27), its covariance[0] (28).
_USED_COLUMNS = np.array([0, 1, 2, 3, 4, 13, 14, 15, 16, 25, 26, 27, 28])
# Shortest plain-CDR Imu: encapsulation 4, stamp 8, string length 4, terminator 1, padding 3.
_IMU_MIN_BYTES = 4 + 16 + _IMU_FLOAT_BYTES

Int64Array = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]
IndexArray = npt.NDArray[np.intp]


# --- decoding --------------------------------------------------------------------------------


def _imu_arrays(
    topic: str,
    stamp_ns: Int64Array,
    receive_time_ns: Int64Array,
    values: FloatArray,
    frame_ids: Sequence[str],
    frame_index: IndexArray,
    first_index: int,
) -> ImuArrays:
    """Build ImuArrays from the 13 used values per sample (orientation, gyro, accel, cov0s)."""
    return ImuArrays(
        topic=topic,
        header_stamp_ns=stamp_ns,
        receive_time_ns=receive_time_ns,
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


def receive_times(receive_time_ns: npt.ArrayLike, count: int) -> Int64Array:
    """``receive_time_ns`` as int64 (n,), checked to hold one time per message.

    :raises InputError: not one time per message.
    """
    times = np.asarray(receive_time_ns, dtype=np.int64).reshape(-1)
    if len(times) != count:
        msg = f'receive_time_ns has {len(times)} values, expected one per message ({count})'
        raise InputError(msg)
    return times


def _decode_rows(
    buffer: bytes | npt.NDArray[np.uint8], count: int, size: int,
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
    stamp_ns = records['sec'].astype(np.int64) * NS_PER_S + records['nanosec']
    values = records['floats'][:, _USED_COLUMNS].astype(np.float64)
    names = rows[:, 16:int(ends[0])]
    if np.all(lengths == lengths[0]) and np.all(names == names[0]):
        return stamp_ns, values, names[0].tobytes()
    return stamp_ns, values, [
        rows[i, 16:end].tobytes() for i, end in enumerate(ends.tolist())
    ]


def decode_imu_cdr(
    raws: Sequence[bytes | memoryview],
    receive_time_ns: npt.ArrayLike,
    *,
    topic: str = '',
    first_index: int = 0,
) -> ImuArrays:
    """Bulk-decode plain-CDR sensor_msgs/msg/Imu messages with numpy (the fast path).

    Messages are grouped by length (the frame_id length sets the padding before the float
    block); each group is joined into one buffer and read as a 2-D byte array. Little- and
    big-endian CDR are both read.

    :param raws: serialised messages, each starting with the 4-byte CDR encapsulation header.
    :param receive_time_ns: receive time per message (bag or node clock), ns.
    :param topic: topic name to record in the result.
    :param first_index: position of the first message in the topic's stream.
    :raises InputError: a message is not a plain-CDR Imu (fall back to a deserialiser that
        reads one message at a time and can name the bad one).
    """
    count = len(raws)
    times = receive_times(receive_time_ns, count)
    if not count:
        return ImuArrays.empty(topic, first_index=first_index)
    if count <= SMALL_BATCH:
        return _decode_few(raws, times, topic, first_index)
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
        _index_frames(frame_index, where, names, frame_ids)
    return _imu_arrays(topic, stamp_ns, times, values, _frame_names(frame_ids), frame_index,
                       first_index)


#: Batches up to this many messages are decoded with :mod:`struct` (numpy's fixed cost per
#: call is larger than struct's per message below it): the live node's case.
SMALL_BATCH = 16
_IMU_HEAD = {b'\x01': struct.Struct('<iII'), b'\x00': struct.Struct('>iII')}
_IMU_USED = {b'\x01': struct.Struct(f'<{_IMU_USED_FLOATS}d'),
             b'\x00': struct.Struct(f'>{_IMU_USED_FLOATS}d')}


def _decode_few(
    raws: Sequence[bytes | memoryview], times: Int64Array, topic: str, first_index: int,
) -> ImuArrays:
    """:func:`decode_imu_cdr` of a few messages, one :mod:`struct` call each; same checks.

    :raises InputError: what :func:`_decode_rows` refuses (the caller falls back the same way).
    """
    stamps, rows, frame_index = [], [], []
    frame_ids: dict[bytes, int] = {}
    orders: dict[int, bytes] = {}
    for raw in raws:
        raw = bytes(raw)
        size = len(raw)
        order = raw[1:2]
        if size < _IMU_MIN_BYTES or raw[0] or order not in _IMU_HEAD:
            msg = 'not a plain-CDR Imu message'
            raise InputError(msg)
        if orders.setdefault(size, order) != order:     # as one size group would refuse
            msg = 'CDR encapsulation is not plain CDR of one byte order'
            raise InputError(msg)
        sec, nanosec, length = _IMU_HEAD[order].unpack_from(raw, 4)
        floats_at = 4 + (size - 4 - _IMU_FLOAT_BYTES) // 8 * 8
        if (size - floats_at - _IMU_FLOAT_BYTES > 3 or length < 1
                or 4 + (12 + length + 7) // 8 * 8 != floats_at or raw[min(15 + length, size - 1)]):
            msg = 'frame_id length or terminator does not fit the Imu layout'
            raise InputError(msg)
        stamps.append(sec * NS_PER_S + nanosec)
        rows.append(_IMU_USED[order].unpack_from(raw, floats_at))
        frame_index.append(frame_ids.setdefault(raw[16:15 + length], len(frame_ids)))
    values = np.array(rows)[:, _USED_COLUMNS]
    return _imu_arrays(topic, np.array(stamps, np.int64), times, values,
                       _frame_names(frame_ids), np.array(frame_index, np.intp), first_index)


def decode_imu_rows(
    rows: npt.NDArray[np.uint8],
    receive_time_ns: npt.ArrayLike,
    *,
    topic: str = '',
    first_index: int = 0,
) -> ImuArrays:
    """:func:`decode_imu_cdr` of messages of one size given as the rows of a (n, size) array.

    The bulk MCAP reader's form (:mod:`npts_ros.bag.mcap_blocks`): no bytes object per message.

    :raises InputError: as :func:`decode_imu_cdr`.
    """
    count = len(rows)
    times = receive_times(receive_time_ns, count)
    if not count:
        return ImuArrays.empty(topic, first_index=first_index)
    block = np.ascontiguousarray(rows, dtype=np.uint8)
    stamp_ns, values, names = _decode_rows(block, count, block.shape[1])
    frame_index = np.empty(count, np.intp)
    frame_ids: dict[bytes, int] = {}
    _index_frames(frame_index, slice(None), names, frame_ids)
    return _imu_arrays(topic, stamp_ns, times, values, _frame_names(frame_ids), frame_index,
                       first_index)


def _index_frames(frame_index: IndexArray, where: slice | IndexArray,
                  names: list[bytes] | bytes, frame_ids: dict[bytes, int]) -> None:
    """Number the frame ids of the rows ``where`` (one bytes: all the same) in ``frame_ids``."""
    if isinstance(names, bytes):
        frame_index[where] = frame_ids.setdefault(names, len(frame_ids))
    else:
        frame_index[where] = [frame_ids.setdefault(n, len(frame_ids)) for n in names]


def _frame_names(frame_ids: dict[bytes, int]) -> list[str]:
    """The frame ids in their numbering order, as text.

    :raises InputError: a frame id is not UTF-8.
    """
    try:
        return [name.decode() for name in frame_ids]
    except UnicodeDecodeError as exc:
        msg = f'frame_id is not UTF-8: {exc}'
        raise InputError(msg) from exc


# --- encoding --------------------------------------------------------------------------------


def _stamps(stamp_ns: npt.ArrayLike) -> tuple[Int64Array, Int64Array]:
    """builtin_interfaces/Time fields (sec, nanosec in [0, 1e9)) from int64 ns."""
    ns = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
    return np.floor_divide(ns, NS_PER_S), np.remainder(ns, NS_PER_S)


def _rows(values: npt.ArrayLike, count: int, width: int, name: str) -> FloatArray:
    """Broadcast ``values`` to float64 (count, width), with a clear error if it cannot be."""
    array = np.asarray(values, dtype=np.float64)
    try:
        return np.broadcast_to(array.reshape(-1, width) if array.ndim else array, (count, width))
    except ValueError:
        msg = f'{name} has shape {array.shape}, expected ({count}, {width}) or ({width},)'
        raise InputError(msg) from None


def _stamped_floats_records(
    stamp_ns: npt.ArrayLike, frame_id: str, floats: FloatArray,
) -> npt.NDArray[np.uint8]:
    """Little-endian CDR of messages made of a std_msgs/Header then float64 fields, (n, size).

    Layout: encapsulation ``00 01 00 00``; int32 sec; uint32 nanosec; uint32 string length
    (with terminator); the frame_id bytes and a 0; zero padding to a multiple of 8 from the
    end of the encapsulation header; the float64 values.
    """
    sec, nanosec = _stamps(stamp_ns)
    count, width = floats.shape
    if len(sec) != count:
        msg = f'{len(sec)} stamps for {count} messages'
        raise InputError(msg)
    name = frame_id.encode()
    floats_at = 4 + (12 + len(name) + 1 + 7) // 8 * 8
    size = floats_at + 8 * width
    layout = np.dtype({
        'names': ['encapsulation', 'sec', 'nanosec', 'len', 'frame_id', 'floats'],
        'formats': ['u1', '<i4', '<u4', '<u4', f'S{len(name) + 1}', ('<f8', width)],
        'offsets': [1, 4, 8, 12, 16, floats_at],
        'itemsize': size,
    })
    records = np.zeros(count, layout)
    records['encapsulation'] = 1
    records['sec'] = sec
    records['nanosec'] = nanosec
    records['len'] = len(name) + 1
    records['frame_id'] = name
    records['floats'] = floats
    return records.view(np.uint8).reshape(count, size)


def split_records(records: npt.NDArray[np.uint8]) -> list[bytes]:
    """One ``bytes`` per row of an (n, size) array of serialised messages."""
    data = records.tobytes()
    size = records.shape[1]
    return [data[i:i + size] for i in range(0, len(data), size)]


def imu_records(
    header_stamp_ns: npt.ArrayLike,
    linear_acceleration: npt.ArrayLike,
    angular_velocity: npt.ArrayLike,
    *,
    frame_id: str = '',
    orientation: npt.ArrayLike | None = None,
    orientation_covariance: npt.ArrayLike | None = None,
    angular_velocity_covariance: npt.ArrayLike = (0.0,) * 9,
    linear_acceleration_covariance: npt.ArrayLike = (0.0,) * 9,
) -> npt.NDArray[np.uint8]:
    """Serialise sensor_msgs/msg/Imu messages (CDR) from arrays, one row per sample.

    :param header_stamp_ns: ``header.stamp`` per sample, ns, shape (n,).
    :param linear_acceleration: specific force, gravity included (REP 145), m/s^2, (n, 3).
    :param angular_velocity: rad/s, (n, 3).
    :param frame_id: ``header.frame_id`` of every sample.
    :param orientation: quaternion x, y, z, w, (n, 4) or (4,); None = no orientation
        (zeros, with ``orientation_covariance[0] = -1`` as sensor_msgs/Imu prescribes).
    :param orientation_covariance: row-major 3x3, (n, 9) or (9,).
    :param angular_velocity_covariance: row-major 3x3, (n, 9) or (9,); zeros = unknown.
    :param linear_acceleration_covariance: row-major 3x3, (n, 9) or (9,); zeros = unknown.
    """
    accel = np.asarray(linear_acceleration, dtype=np.float64)
    count = len(accel.reshape(-1, 3))
    if orientation is None:
        orientation = (0.0, 0.0, 0.0, 0.0)
        if orientation_covariance is None:
            orientation_covariance = (-1.0,) + (0.0,) * 8
    floats = np.hstack([
        _rows(orientation, count, 4, 'orientation'),
        _rows(
            (0.0,) * 9 if orientation_covariance is None else orientation_covariance,
            count, 9, 'orientation_covariance',
        ),
        _rows(angular_velocity, count, 3, 'angular_velocity'),
        _rows(angular_velocity_covariance, count, 9, 'angular_velocity_covariance'),
        _rows(accel, count, 3, 'linear_acceleration'),
        _rows(linear_acceleration_covariance, count, 9, 'linear_acceleration_covariance'),
    ])
    return _stamped_floats_records(header_stamp_ns, frame_id, floats)


def imu_cdr(
    header_stamp_ns: npt.ArrayLike,
    linear_acceleration: npt.ArrayLike,
    angular_velocity: npt.ArrayLike,
    *,
    frame_id: str = '',
    orientation: npt.ArrayLike | None = None,
    orientation_covariance: npt.ArrayLike | None = None,
    angular_velocity_covariance: npt.ArrayLike = (0.0,) * 9,
    linear_acceleration_covariance: npt.ArrayLike = (0.0,) * 9,
) -> list[bytes]:
    """:func:`imu_records` as one ``bytes`` per message (same arguments)."""
    return split_records(imu_records(
        header_stamp_ns, linear_acceleration, angular_velocity, frame_id=frame_id,
        orientation=orientation, orientation_covariance=orientation_covariance,
        angular_velocity_covariance=angular_velocity_covariance,
        linear_acceleration_covariance=linear_acceleration_covariance))


def _imu_group_records(imu: ImuArrays, where: npt.NDArray[np.intp],
                       frame_id: str) -> npt.NDArray[np.uint8]:
    """The messages of rows ``where`` of ``imu`` (all with ``frame_id``), (len(where), size)."""
    covariance = np.zeros((len(where), 3, 9))
    covariance[:, 0, 0] = imu.orientation_covariance0[where]
    covariance[:, 1, 0] = imu.angular_velocity_covariance0[where]
    covariance[:, 2, 0] = imu.linear_acceleration_covariance0[where]
    return imu_records(
        imu.header_stamp_ns[where], imu.linear_acceleration[where],
        imu.angular_velocity[where], frame_id=frame_id,
        orientation=imu.orientation[where], orientation_covariance=covariance[:, 0],
        angular_velocity_covariance=covariance[:, 1],
        linear_acceleration_covariance=covariance[:, 2],
    )


def imu_arrays_records(imu: ImuArrays) -> npt.NDArray[np.uint8] | None:
    """:func:`imu_arrays_cdr` as one (n, size) array when every row has one frame_id, else None.

    (Messages of different frame_ids differ in length.)
    """
    used = np.unique(imu.frame_index)
    if len(used) > 1:
        return None
    frame_id = imu.frame_ids[int(used[0])] if len(used) else ''
    return _imu_group_records(imu, np.arange(len(imu)), frame_id)


def imu_arrays_cdr(imu: ImuArrays) -> list[bytes]:
    """Serialise :class:`ImuArrays` as sensor_msgs/msg/Imu messages (CDR), in order.

    Covariances other than element 0 are not in :class:`ImuArrays` and are written as 0.
    """
    data: list[bytes] = [b''] * len(imu)
    for index, frame_id in enumerate(imu.frame_ids):
        where = np.flatnonzero(imu.frame_index == index)
        raws = split_records(_imu_group_records(imu, where, frame_id))
        for i, raw in zip(where.tolist(), raws, strict=True):
            data[i] = raw
    return data


def accel_stamped_records(
    header_stamp_ns: npt.ArrayLike,
    linear: npt.ArrayLike,
    angular: npt.ArrayLike,
    *,
    frame_id: str = '',
) -> npt.NDArray[np.uint8]:
    """Serialise geometry_msgs/msg/AccelStamped messages (CDR), one row per sample.

    :param header_stamp_ns: ``header.stamp`` per sample, ns, shape (n,).
    :param linear: ``accel.linear``, m/s^2, (n, 3).
    :param angular: ``accel.angular``, rad/s^2, (n, 3).
    :param frame_id: ``header.frame_id`` of every sample.
    """
    count = len(np.asarray(header_stamp_ns).reshape(-1))
    floats = np.hstack([
        _rows(linear, count, 3, 'linear'), _rows(angular, count, 3, 'angular'),
    ])
    return _stamped_floats_records(header_stamp_ns, frame_id, floats)


def accel_stamped_cdr(header_stamp_ns: npt.ArrayLike, linear: npt.ArrayLike,
                      angular: npt.ArrayLike, *, frame_id: str = '') -> list[bytes]:
    """:func:`accel_stamped_records` as one ``bytes`` per message (same arguments)."""
    return split_records(accel_stamped_records(header_stamp_ns, linear, angular,
                                               frame_id=frame_id))


def accel_stamped_one(stamp_ns: int, linear: Sequence[float], angular: Sequence[float], *,
                      frame_id: str = '') -> bytes:
    """One message as :func:`accel_stamped_cdr` serialises it, with ``struct`` (no numpy).

    For the live node's blocks of one or two predictions, where numpy's per-call cost is most
    of the work.
    """
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    name = frame_id.encode()
    floats_at = 4 + (12 + len(name) + 1 + 7) // 8 * 8
    head = b'\x00\x01\x00\x00' + struct.pack('<iII', sec, nanosec, len(name) + 1) + name
    return head.ljust(floats_at, b'\x00') + struct.pack('<6d', *linear, *angular)


def clock_cdr(time_ns: npt.ArrayLike) -> list[bytes]:
    """Serialise rosgraph_msgs/msg/Clock messages (CDR) for the given times, ns."""
    sec, nanosec = _stamps(time_ns)
    layout = np.dtype({
        'names': ['encapsulation', 'sec', 'nanosec'],
        'formats': ['u1', '<i4', '<u4'],
        'offsets': [1, 4, 8],
        'itemsize': 12,
    })
    records = np.zeros(len(sec), layout)
    records['encapsulation'] = 1
    records['sec'] = sec
    records['nanosec'] = nanosec
    data = records.tobytes()
    return [data[i:i + 12] for i in range(0, len(data), 12)]
