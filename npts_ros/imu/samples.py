"""
IMU messages as the core uses them: one as :class:`ImuSample`, many as :class:`ImuArrays`.

:func:`imu_sample_from_msg` and :func:`imu_arrays_from_msgs` read fields by name only, so
rclpy messages and rosbags dataclasses (ROS 2 and ROS 1 bags) give the same values. Stamps
are integer nanoseconds (:data:`NS_PER_S` to a second), as in ``builtin_interfaces/msg/Time``
and rosbag2, so differences are exact even at epoch times.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError

#: Nanoseconds per second: stamps are integer ns (builtin_interfaces/msg/Time, rosbag2).
NS_PER_S = 1_000_000_000
_AXES = ('x', 'y', 'z')


# --- messages -> samples -------------------------------------------------------------------

@dataclasses.dataclass(frozen=True, slots=True)
class ImuSample:
    """
    One IMU message as the core uses it (sensor frame, SI units, REP 145).

    ``stamp_ns`` is the header stamp in integer nanoseconds; ``specific_force`` (3,) is
    ``linear_acceleration`` in m/s^2 with gravity included (at rest a level sensor reads
    ``+9.81`` on its up axis); ``angular_velocity`` (3,) is in rad/s. ``has_orientation`` is
    False when ``orientation_covariance[0] == -1`` (REP 145: no orientation estimate); the
    model never uses orientation, so this is information, not a fault.
    """

    stamp_ns: int
    specific_force: NDArray[np.float64]
    angular_velocity: NDArray[np.float64]
    frame_id: str
    has_orientation: bool = True

    @property
    def stamp_s(self) -> float:
        """Header stamp in seconds (float; use ``stamp_ns`` for exact differences)."""
        return self.stamp_ns / NS_PER_S


def imu_sample_from_msg(msg: Any) -> ImuSample:
    """
    Convert a ``sensor_msgs/msg/Imu`` message into an :class:`ImuSample`.

    Duck-typed: any object with the Imu field names works (rclpy messages, rosbags dataclasses
    of ROS 2 and ROS 1 bags), so live and replayed data take one path. Values are copied, not
    checked: see :func:`npts_ros.imu.guards.sample_problems`.

    :raises InputError: ``msg`` lacks an Imu field.
    """
    try:
        stamp = msg.header.stamp
        acc = msg.linear_acceleration
        gyro = msg.angular_velocity
        return ImuSample(
            stamp_ns=int(stamp.sec) * NS_PER_S + int(stamp.nanosec),
            specific_force=_frozen_vector((acc.x, acc.y, acc.z)),
            angular_velocity=_frozen_vector((gyro.x, gyro.y, gyro.z)),
            frame_id=str(msg.header.frame_id),
            has_orientation=bool(msg.orientation_covariance[0] != -1.0),
        )
    except AttributeError as err:
        raise InputError(f'message of type {type(msg).__name__} is not a sensor_msgs/msg/Imu: '
                         f'{err}') from err


TimeSource = Literal['header', 'receive', 'bag']


@dataclasses.dataclass(frozen=True, eq=False)
class ImuArrays:
    """
    ``sensor_msgs/msg/Imu`` messages of one topic as arrays; field names as in the message.

    The one array form of IMU data: the bag reader yields it, the live node decodes its raw
    messages into it, the IMU simulator produces it. Every array has one row per message.

    :param topic: topic name ('' when unknown); as stored in the bag when read from one.
    :param header_stamp_ns: ``header.stamp``, int64 ns, (n,).
    :param receive_time_ns: when the message was received, int64 ns, (n,): the bag receive
        time offline, the node clock's reception time live.
    :param linear_acceleration: specific force, gravity included (REP 145), m/s^2, (n, 3).
    :param angular_velocity: rad/s, (n, 3).
    :param orientation: quaternion x, y, z, w, (n, 4).
    :param orientation_covariance0: ``orientation_covariance[0]``, -1 = no orientation, (n,).
    :param angular_velocity_covariance0: ``angular_velocity_covariance[0]``, (n,).
    :param linear_acceleration_covariance0: ``linear_acceleration_covariance[0]``, (n,).
    :param frame_ids: the distinct ``header.frame_id`` values, in order of appearance.
    :param frame_index: index into ``frame_ids`` per message, (n,).
    :param first_index: position of the first message in the topic's message stream.
    :raises InputError: an array of the wrong dtype or shape (checked once, at creation).
    """

    topic: str
    header_stamp_ns: NDArray[np.int64]
    receive_time_ns: NDArray[np.int64]
    linear_acceleration: NDArray[np.float64]
    angular_velocity: NDArray[np.float64]
    orientation: NDArray[np.float64]
    orientation_covariance0: NDArray[np.float64]
    angular_velocity_covariance0: NDArray[np.float64]
    linear_acceleration_covariance0: NDArray[np.float64]
    frame_ids: tuple[str, ...]
    frame_index: NDArray[np.intp]
    first_index: int = 0

    def __post_init__(self) -> None:
        """Check dtypes and shapes once (arrays of the exact form pass in a few checks)."""
        if self._well_formed():
            object.__setattr__(self, 'frame_ids', tuple(self.frame_ids))
            return
        count = None
        for name in ('header_stamp_ns', 'receive_time_ns'):
            stamps = np.asarray(getattr(self, name))
            if stamps.ndim != 1 or not np.issubdtype(stamps.dtype, np.integer):
                msg = (f'{name} must be a 1-D integer array (nanoseconds), got shape '
                       f'{stamps.shape} dtype {stamps.dtype}')
                raise InputError(msg)
            count = len(stamps) if count is None else count
            object.__setattr__(self, name, _rows_of(name, stamps.astype(np.int64, copy=False),
                                                    count))
        for name in ('linear_acceleration', 'angular_velocity'):
            object.__setattr__(self, name, _rows_of(name, as_vectors(name, getattr(self, name)),
                                                    count))
        orientation = np.asarray(self.orientation, dtype=np.float64)
        if orientation.ndim != 2 or orientation.shape[1] != 4:
            msg = f'orientation must have shape (n, 4), got {orientation.shape}'
            raise InputError(msg)
        object.__setattr__(self, 'orientation', _rows_of('orientation', orientation, count))
        for name in ('orientation_covariance0', 'angular_velocity_covariance0',
                     'linear_acceleration_covariance0'):
            values = np.asarray(getattr(self, name), dtype=np.float64)
            if values.ndim != 1:
                msg = f'{name} must be a 1-D array, got shape {values.shape}'
                raise InputError(msg)
            object.__setattr__(self, name, _rows_of(name, values, count))
        index = np.asarray(self.frame_index)
        if index.ndim != 1 or not np.issubdtype(index.dtype, np.integer) or (
                len(index) and not 0 <= int(index.min()) <= int(index.max()) < len(
                    self.frame_ids)):
            msg = (f'frame_index must be a 1-D integer array of indices into the '
                   f'{len(self.frame_ids)} frame_ids')
            raise InputError(msg)
        object.__setattr__(self, 'frame_index', _rows_of('frame_index', index, count))
        object.__setattr__(self, 'frame_ids', tuple(self.frame_ids))

    def _well_formed(self) -> bool:
        """Every array already int64/float64 of its shape, one row per stamp (decoders' case).

        Anything else goes through the full conversion and its error messages.
        """
        stamps = self.header_stamp_ns
        if type(stamps) is not np.ndarray or stamps.dtype != np.int64 or stamps.ndim != 1:
            return False
        count = len(stamps)
        index = self.frame_index
        shapes = ((self.receive_time_ns, np.int64, (count,)),
                  (self.linear_acceleration, np.float64, (count, 3)),
                  (self.angular_velocity, np.float64, (count, 3)),
                  (self.orientation, np.float64, (count, 4)),
                  (self.orientation_covariance0, np.float64, (count,)),
                  (self.angular_velocity_covariance0, np.float64, (count,)),
                  (self.linear_acceleration_covariance0, np.float64, (count,)),
                  (index, np.intp, (count,)))
        for array, dtype, shape in shapes:
            if type(array) is not np.ndarray or array.dtype != dtype or array.shape != shape:
                return False
        return not count or 0 <= int(index.min()) <= int(index.max()) < len(self.frame_ids)

    def __len__(self) -> int:
        """Return the number of messages."""
        return len(self.header_stamp_ns)

    @property
    def header_stamp_s(self) -> NDArray[np.float64]:
        """``header.stamp`` in s (float64: 0.24 us resolution at today's epoch times)."""
        return self.header_stamp_ns / NS_PER_S

    @property
    def receive_time_s(self) -> NDArray[np.float64]:
        """Receive time in s."""
        return self.receive_time_ns / NS_PER_S

    @property
    def has_orientation(self) -> NDArray[np.bool_]:
        """False where ``orientation_covariance[0] == -1`` (REP 145: no orientation)."""
        return self.orientation_covariance0 != -1.0

    def time_ns(self, source: TimeSource) -> NDArray[np.int64]:
        """
        Sample times, int64 ns: the header stamps (``'header'``) or the receive times
        (``'receive'``; ``'bag'`` names them in a bag, where they are the bag receive times).
        """
        if source == 'header':
            return self.header_stamp_ns
        if source in ('receive', 'bag'):
            return self.receive_time_ns
        msg = f"time source must be 'header', 'receive' or 'bag', got {source!r}"
        raise InputError(msg)

    def frame_id(self, index: int) -> str:
        """``header.frame_id`` of message ``index``."""
        return self.frame_ids[int(self.frame_index[index])]

    def frame_mismatches(self, expected: str) -> int:
        """Messages whose ``header.frame_id`` differs from ``expected`` ('' checks nothing)."""
        if not expected or not len(self):
            return 0
        wrong = np.array([frame != expected for frame in self.frame_ids], dtype=bool)
        return int(np.count_nonzero(wrong[self.frame_index])) if wrong.any() else 0

    @classmethod
    def create(
        cls,
        header_stamp_ns: ArrayLike,
        linear_acceleration: ArrayLike,
        angular_velocity: ArrayLike,
        *,
        receive_time_ns: ArrayLike | None = None,
        topic: str = '',
        frame_id: str = '',
        orientation: ArrayLike | None = None,
        orientation_covariance0: ArrayLike = 0.0,
        angular_velocity_covariance0: ArrayLike = 0.0,
        linear_acceleration_covariance0: ArrayLike = 0.0,
    ) -> ImuArrays:
        """
        Arrays of one frame from the measured values; scalars are broadcast to every message.

        :param receive_time_ns: default: the header stamps (nothing received them: simulated).
        :param orientation: quaternions (n, 4) or (4,); None = no orientation (zeros and
            ``orientation_covariance0`` -1, as sensor_msgs/Imu prescribes).
        """
        stamps = np.asarray(header_stamp_ns)
        count = len(stamps.reshape(-1))
        if orientation is None:
            orientation, orientation_covariance0 = np.zeros(4), -1.0

        def column(values: ArrayLike) -> NDArray[np.float64]:
            return np.broadcast_to(np.asarray(values, dtype=np.float64), (count,)).copy()

        return cls(
            topic=topic, header_stamp_ns=stamps,
            receive_time_ns=stamps if receive_time_ns is None else np.asarray(receive_time_ns),
            linear_acceleration=np.asarray(linear_acceleration, dtype=np.float64),
            angular_velocity=np.asarray(angular_velocity, dtype=np.float64),
            orientation=np.broadcast_to(np.asarray(orientation, dtype=np.float64),
                                        (count, 4)).copy(),
            orientation_covariance0=column(orientation_covariance0),
            angular_velocity_covariance0=column(angular_velocity_covariance0),
            linear_acceleration_covariance0=column(linear_acceleration_covariance0),
            frame_ids=(frame_id,), frame_index=np.zeros(count, np.intp))

    @classmethod
    def empty(cls, topic: str = '', *, first_index: int = 0) -> ImuArrays:
        """Zero messages."""
        stamps, values = np.zeros(0, np.int64), np.zeros(0)
        return cls(
            topic=topic, header_stamp_ns=stamps, receive_time_ns=stamps,
            linear_acceleration=np.zeros((0, 3)), angular_velocity=np.zeros((0, 3)),
            orientation=np.zeros((0, 4)), orientation_covariance0=values,
            angular_velocity_covariance0=values, linear_acceleration_covariance0=values,
            frame_ids=(), frame_index=np.zeros(0, np.intp), first_index=first_index)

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

        def cat(name: str) -> NDArray[np.generic]:
            return np.concatenate([getattr(p, name) for p in parts])

        return cls(
            topic=parts[0].topic if topic is None else topic,
            header_stamp_ns=cat('header_stamp_ns'),
            receive_time_ns=cat('receive_time_ns'),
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


def imu_arrays_from_msgs(
    msgs: Iterable[Any],
    receive_time_ns: ArrayLike | None = None,
    *,
    topic: str = '',
    first_index: int = 0,
) -> ImuArrays:
    """
    Stack ``sensor_msgs/msg/Imu`` messages into :class:`ImuArrays` (no filtering).

    Duck-typed like :func:`imu_sample_from_msg`: rclpy messages and rosbags dataclasses (ROS 2
    and ROS 1 bags) give the same arrays.

    :param receive_time_ns: (n,) receive time per message, ns (default: the header stamps).
    :raises InputError: a message lacks an Imu field.
    """
    stamps: list[int] = []
    rows: list[tuple[float, ...]] = []
    frame_ids: dict[str, int] = {}
    frame_index: list[int] = []
    for message in msgs:
        try:
            stamp, o = message.header.stamp, message.orientation
            w, a = message.angular_velocity, message.linear_acceleration
            row = (o.x, o.y, o.z, o.w, message.orientation_covariance[0],
                   w.x, w.y, w.z, message.angular_velocity_covariance[0],
                   a.x, a.y, a.z, message.linear_acceleration_covariance[0])
            frame_id = str(message.header.frame_id)
            stamps.append(int(stamp.sec) * NS_PER_S + int(stamp.nanosec))
        except AttributeError as err:
            msg = f'message of type {type(message).__name__} is not a sensor_msgs/msg/Imu: {err}'
            raise InputError(msg) from err
        rows.append(row)
        frame_index.append(frame_ids.setdefault(frame_id, len(frame_ids)))
    header = np.array(stamps, dtype=np.int64)
    receive = header if receive_time_ns is None else np.asarray(receive_time_ns).reshape(-1)
    if len(receive) != len(header):
        msg = (f'receive_time_ns has {len(receive)} values, expected one per message '
               f'({len(header)})')
        raise InputError(msg)
    values = np.array(rows, dtype=np.float64).reshape(len(header), 13)
    return ImuArrays(
        topic=topic, header_stamp_ns=header, receive_time_ns=receive,
        linear_acceleration=values[:, 9:12].copy(), angular_velocity=values[:, 5:8].copy(),
        orientation=values[:, 0:4].copy(), orientation_covariance0=values[:, 4].copy(),
        angular_velocity_covariance0=values[:, 8].copy(),
        linear_acceleration_covariance0=values[:, 12].copy(),
        frame_ids=tuple(frame_ids), frame_index=np.array(frame_index, dtype=np.intp),
        first_index=first_index)


def _rows_of(name: str, values: NDArray[Any], count: int | None) -> NDArray[Any]:
    """``values`` if it has ``count`` rows, else InputError."""
    if count is not None and len(values) != count:
        msg = f'{name} has {len(values)} rows, expected {count} (one per stamp)'
        raise InputError(msg)
    return values


def _frozen_vector(values: tuple[float, float, float]) -> NDArray[np.float64]:
    vector = np.array(values, dtype=float)
    vector.flags.writeable = False
    return vector


def as_vectors(name: str, values: ArrayLike) -> NDArray[np.float64]:
    """``values`` as an (n, 3) float array; a single (3,) vector becomes (1, 3)."""
    array = np.asarray(values, dtype=float)
    if array.ndim not in (1, 2) or array.shape[-1] != 3:
        raise InputError(f'{name} must have shape (3,) or (n, 3), got {array.shape}')
    return array.reshape(-1, 3)
