"""
One IMU message as the core uses it: :class:`ImuSample` and many of them as arrays.

:func:`imu_sample_from_msg` reads fields by name only, so rclpy messages and rosbags
dataclasses (ROS 2 and ROS 1 bags) give the same sample. Stamps are integer
nanoseconds, as in ``builtin_interfaces/msg/Time`` and rosbag2, so differences are
exact even at epoch times.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from typing import Any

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


@dataclasses.dataclass(frozen=True, slots=True)
class ImuArrays:
    """
    Many samples as arrays: ``stamp_ns`` (n,) int64, ``specific_force`` and
    ``angular_velocity`` (n, 3) float64, sensor frame, units of :class:`ImuSample`.
    """

    stamp_ns: NDArray[np.int64]
    specific_force: NDArray[np.float64]
    angular_velocity: NDArray[np.float64]

    def __post_init__(self) -> None:
        """Check dtypes and shapes once."""
        stamps = np.asarray(self.stamp_ns)
        if stamps.ndim != 1 or not np.issubdtype(stamps.dtype, np.integer):
            raise InputError(f'stamp_ns must be a 1-D integer array (nanoseconds), got shape '
                             f'{stamps.shape} dtype {stamps.dtype}')
        object.__setattr__(self, 'stamp_ns', stamps.astype(np.int64, copy=False))
        for name in ('specific_force', 'angular_velocity'):
            vectors = as_vectors(name, getattr(self, name))
            if len(vectors) != len(stamps):
                raise InputError(f'{name} has {len(vectors)} rows, expected {len(stamps)} '
                                 f'(one per stamp)')
            object.__setattr__(self, name, vectors)

    def __len__(self) -> int:
        """Number of samples."""
        return len(self.stamp_ns)

    @property
    def stamp_s(self) -> NDArray[np.float64]:
        """Header stamps in seconds (float; use ``stamp_ns`` for exact differences)."""
        return self.stamp_ns / NS_PER_S

    @classmethod
    def from_samples(cls, samples: Iterable[ImuSample]) -> ImuArrays:
        """Stack samples, in the order given, into arrays."""
        samples = list(samples)
        return cls(stamp_ns=np.array([s.stamp_ns for s in samples], dtype=np.int64),
                   specific_force=np.array([s.specific_force for s in samples]).reshape(-1, 3),
                   angular_velocity=np.array([s.angular_velocity for s in samples])
                   .reshape(-1, 3))


def imu_arrays_from_msgs(msgs: Iterable[Any]) -> ImuArrays:
    """Convert Imu messages with :func:`imu_sample_from_msg` and stack them (no filtering)."""
    return ImuArrays.from_samples(imu_sample_from_msg(msg) for msg in msgs)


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
