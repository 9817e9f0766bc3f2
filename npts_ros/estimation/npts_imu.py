"""
The NPTS IMU's raw rows to the filter's measurements ``[npts_z_acc, npts_pitch_rate]``.

The same input stage as the floor IMU (:mod:`npts_ros.imu`), no copy of it: the sample
clock (:class:`~npts_ros.imu.stamps.SampleClock`) finds the NPTS IMU's own rate, then
:class:`~npts_ros.imu.inputs.FloorInputStream` rotates by its own mounting, corrects its
lever arm from the NPTS centre of mass (all but ``-x_p q2''``, which the filter's
measurement row takes exactly) and removes gravity with the same tracker as the floor's.
Its columns ``[z'', pitch rate, x'']`` give the measurement ``[z'', pitch rate]``
(:meth:`NptsImuStream.push`); :meth:`NptsImuStream.push_inputs` gives all three (the surge
``x''`` is what the clock-offset estimate compares, :mod:`npts_ros.estimation.clock`).

The rate is fixed once, from the first ``warmup_samples`` stamps (held until then), so the
measurements do not depend on how the rows are chunked: the batch twin is the stream fed
everything at once. Non-increasing stamps are dropped (counted in :attr:`dropped`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from npts_ros.imu.gravity import GRAVITY_CUTOFF_HZ
from npts_ros.imu.inputs import FloorInputStream
from npts_ros.imu.stamps import SampleClock

_EMPTY = (np.empty(0, dtype=np.int64), np.empty((0, 3)))


class NptsImuStream:
    """
    Raw NPTS IMU rows (sensor frame, gravity included) to measurements (module docstring).

    :param rotation: (3, 3) vehicle_from_sensor rotation of the NPTS IMU.
    :param position_m: its position relative to the NPTS centre of mass, m (REP 103).
    :param gravity_cutoff_hz: the gravity tracker's cutoff, Hz (as the floor's).
    :param warmup_samples: stamps before the rate is fixed.
    """

    def __init__(self, *, rotation: ArrayLike = np.eye(3),
                 position_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 gravity_cutoff_hz: float = GRAVITY_CUTOFF_HZ,
                 warmup_samples: int = 32) -> None:
        """Nothing seen yet."""
        self._rotation = np.asarray(rotation, dtype=float)
        self._position = tuple(float(v) for v in position_m)
        self._cutoff = gravity_cutoff_hz
        self._clock = SampleClock(warmup_samples=warmup_samples)
        self._stream: FloorInputStream | None = None
        self._held: list[tuple[NDArray[np.int64], NDArray[np.float64],
                               NDArray[np.float64]]] = []
        self._last_stamp: int | None = None
        self.fs = math.nan
        self.received = 0
        self.dropped = 0

    @property
    def newest_stamp_ns(self) -> int | None:
        """The newest stamp received, held ones included (None before any)."""
        return self._last_stamp

    @property
    def holding(self) -> bool:
        """Rows are held until the rate is known."""
        return self._stream is None and bool(self._held)

    def push(self, stamp_ns: ArrayLike, specific_force: ArrayLike,
             angular_velocity: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Rows in arrival order -> ``(stamps (k,) ns, measurements (k, 2))`` ready now."""
        stamps, u = self.push_inputs(stamp_ns, specific_force, angular_velocity)
        return stamps, u[:, :2]

    def push_inputs(self, stamp_ns: ArrayLike, specific_force: ArrayLike, angular_velocity:
                    ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Rows in arrival order -> ``(stamps (k,) ns, [z'', pitch rate, x''] (k, 3))``."""
        stamps = np.atleast_1d(np.asarray(stamp_ns)).astype(np.int64)
        forces = np.asarray(specific_force, dtype=float).reshape(-1, 3)
        rates = np.asarray(angular_velocity, dtype=float).reshape(-1, 3)
        self.received += len(stamps)
        keep = self._increasing(stamps)
        stamps, forces, rates = stamps[keep], forces[keep], rates[keep]
        if not len(stamps):
            return _EMPTY
        if self._stream is None:
            report = self._clock.update_many(stamps)
            self._held.append((stamps, forces, rates))
            warm = np.flatnonzero(np.isfinite(report.period_s))
            if not len(warm):
                return _EMPTY
            self.fs = 1.0 / float(report.period_s[warm[0]])
            self._stream = FloorInputStream(rotation=self._rotation, fs=self.fs,
                                            gravity_cutoff_hz=self._cutoff,
                                            position_m=self._position)   # type: ignore
            stamps = np.concatenate([h[0] for h in self._held])
            forces = np.concatenate([h[1] for h in self._held])
            rates = np.concatenate([h[2] for h in self._held])
            self._held.clear()
        return stamps, self._stream.update(forces, rates)

    def _increasing(self, stamps: NDArray[np.int64]) -> NDArray[np.bool_]:
        """Rows whose stamp is later than every earlier one."""
        previous = np.maximum.accumulate(stamps)
        keep = np.ones(len(stamps), dtype=bool)
        keep[1:] = stamps[1:] > previous[:-1]
        if self._last_stamp is not None and len(stamps):
            keep &= stamps > self._last_stamp
        if len(stamps):
            self._last_stamp = max(int(previous[-1]), self._last_stamp or int(previous[-1]))
        self.dropped += int(np.count_nonzero(~keep))
        return keep
