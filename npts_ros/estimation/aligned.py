"""
The Kalman correction on two streams: floor predictions and NPTS IMU rows, aligned by stamp.

:class:`AlignedKalman` takes the estimator's floor inputs (one row per prediction, with the
period in use) and the NPTS IMU's raw rows (:class:`~npts_ros.estimation.npts_imu.
NptsImuStream`), each in its own arrival order, at its own rate, with drops. Each floor
sample at ``t`` is corrected by the NPTS measurement linearly interpolated at ``t``
between the two NPTS samples around it (none if they are more than ``max_gap_s`` apart, or
if ``t`` is before the first). A floor sample waits for an NPTS sample at or after its
stamp, at most ``max_wait_s`` of *sample time* (the newest floor stamp minus its own;
while the NPTS stream holds its first rows to find its rate, up to ``startup_wait_s``): the
wait depends on the stamps only, so a live run and the batch twin (:func:`kalman_batch`)
give the same numbers when the NPTS data arrive within the wait. A floor sample that waits
out goes through the model uncorrected: the filter without measurements is the open-loop
model, so it falls back to open loop, and says so once (an event) when the NPTS stream
stops and once when it is back.

Counts (:attr:`counts`): ``corrected``, ``uncorrected`` (no NPTS sample around),
``waited_out`` (released by the bounded wait), ``npts_late`` (NPTS samples older than the
floor sample already released: too late to use), ``restarts`` (floor gap or backward step).
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter, deque

import numpy as np
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import ParameterError
from npts_ros.estimation.kalman import (
    KalmanFilter,
    NoiseLevels,
    density_from_variance,
    innovation_covariance,
)
from npts_ros.estimation.npts_imu import NptsImuStream
from npts_ros.imu.gravity import GRAVITY_CUTOFF_HZ
from npts_ros.imu.samples import NS_PER_S
from npts_ros.imu.stamps import DEFAULT_GAP_FACTOR
from npts_ros.physics.model import LinearSystem

#: NPTS rows whose covariances set its noise densities (the NPTS stream's warm-up).
_COVARIANCE_ROWS = 32
_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclasses.dataclass(frozen=True)
class KalmanConfig:
    """
    Settings of the Kalman correction (``estimation.*`` in the params file).

    :param noise: noise densities of the filter.
    :param npts_rotation: vehicle_from_sensor rotation of the NPTS IMU.
    :param npts_position_m: NPTS IMU position relative to the NPTS centre of mass, m.
    :param max_wait_s: longest wait of a floor sample for the NPTS stream, s (sample time).
    :param max_gap_s: NPTS samples further apart than this bracket no floor sample, s.
    :param gap_factor: floor stamps further apart than this many periods restart the filter.
    :param gravity_cutoff_hz: gravity tracker cutoff for the NPTS IMU, Hz (the floor's).
    :param startup_wait_s: longest wait while the NPTS stream finds its rate, s.
    :param npts_noise_from_covariance: (accelerometer, gyro): take that NPTS noise density
        from the messages' covariances when they are set (:meth:`AlignedKalman.push_npts`).
    :param npts_offset_s: the NPTS IMU's stamps run this far ahead of the floor's, s
        (:mod:`npts_ros.estimation.clock`): its samples are aligned at ``stamp - offset``.
    """

    noise: NoiseLevels = NoiseLevels()
    npts_rotation: tuple[tuple[float, float, float], ...] = _IDENTITY
    npts_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    max_wait_s: float = 0.25
    max_gap_s: float = 0.1
    gap_factor: float = DEFAULT_GAP_FACTOR
    gravity_cutoff_hz: float = GRAVITY_CUTOFF_HZ
    startup_wait_s: float = 5.0
    npts_noise_from_covariance: tuple[bool, bool] = (False, False)
    npts_offset_s: float = 0.0

    def __post_init__(self) -> None:
        """Positive waits and gaps."""
        for name in ('max_wait_s', 'max_gap_s', 'gap_factor', 'startup_wait_s'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ParameterError(f'{name} must be finite and > 0, got {value}')
        if not math.isfinite(self.npts_offset_s):
            raise ParameterError(f'npts_offset_s must be finite, got {self.npts_offset_s}')


@dataclasses.dataclass(frozen=True)
class KalmanOutputs:
    """
    Released floor samples: ``stamp_ns`` (k,), ``outputs`` (k, 3) filtered
    ``[npts_z_acc, npts_pitch_acc, neonate_z_acc]``, ``open_loop`` (k, 3) the estimator's,
    ``corrected`` (k,) whether an NPTS measurement was used, ``innovation`` (k, 2) measured
    minus predicted ``[npts_z_acc m/s^2, npts_pitch_rate rad/s]`` (NaN where none),
    ``events`` one-line notes.
    """

    stamp_ns: NDArray[np.int64]
    outputs: NDArray[np.float64]
    open_loop: NDArray[np.float64]
    corrected: NDArray[np.bool_]
    innovation: NDArray[np.float64]
    events: tuple[str, ...] = ()

    def __len__(self) -> int:
        """Number of samples."""
        return len(self.stamp_ns)

    @staticmethod
    def concatenate(parts: list[KalmanOutputs]) -> KalmanOutputs:
        """Join results in order."""
        if not parts:
            return _empty(())
        return KalmanOutputs(np.concatenate([p.stamp_ns for p in parts]),
                             np.vstack([p.outputs for p in parts]),
                             np.vstack([p.open_loop for p in parts]),
                             np.concatenate([p.corrected for p in parts]),
                             np.vstack([p.innovation for p in parts]),
                             tuple(e for p in parts for e in p.events))


class StampAligner:
    """
    Floor samples waiting for a measured stream, released with the measurement at their stamp.

    Each floor sample at ``t`` (with any payload) is released with the measured values
    linearly interpolated at ``t`` between the two measured samples around it (None if they
    are more than ``max_gap_s`` apart, or if ``t`` is before the first). It waits for a
    measured sample at or after ``t`` at most ``max_wait_s`` of sample time (the newest
    floor stamp minus its own; ``startup_wait_s`` while the measured stream is starting).
    The Kalman correction (:class:`AlignedKalman`) and the model validation
    (:mod:`npts_ros.estimation.validation`) align their streams with it.
    """

    def __init__(self, *, max_wait_s: float, max_gap_s: float,
                 startup_wait_s: float) -> None:
        """Nothing seen yet."""
        self._wait_ns = max_wait_s * NS_PER_S
        self._startup_ns = max(max_wait_s, startup_wait_s) * NS_PER_S
        self._max_gap_ns = max_gap_s * NS_PER_S
        self._mt = np.empty(0, dtype=np.int64)        # measurement times, ns
        self._mz = np.empty((0, 0))                   # ... and values
        self._queue: deque[tuple[int, object]] = deque()
        self._newest_floor: int | None = None
        self._released: int | None = None             # stamp of the last released sample

    @property
    def waiting(self) -> int:
        """Floor samples waiting."""
        return len(self._queue)

    def push_measured(self, stamps: NDArray[np.int64], values: NDArray[np.float64]) -> int:
        """Measured samples (increasing stamps); returns how many came too late to use."""
        if not len(stamps):
            return 0
        late = 0
        if self._released is not None:
            late = int(np.count_nonzero(stamps < self._released))
        values = np.asarray(values, dtype=float).reshape(len(stamps), -1)
        self._mt = np.concatenate([self._mt, stamps])
        self._mz = values if not len(self._mz) else np.vstack([self._mz, values])
        return late

    def shift_measured(self, delta_ns: int) -> None:
        """Move the measured samples held by ``delta_ns`` (a new clock offset applied)."""
        self._mt = self._mt + np.int64(delta_ns)

    def push_floor(self, stamps: NDArray[np.int64], payloads: list[object]) -> None:
        """Floor samples in arrival order, one payload each."""
        for k in range(len(stamps)):
            self._queue.append((int(stamps[k]), payloads[k]))
        if len(stamps):
            newest = int(stamps[-1])
            self._newest_floor = newest if self._newest_floor is None \
                else max(self._newest_floor, newest)

    def release(self, *, flushing: bool, starting: bool = False
                ) -> list[tuple[int, object, NDArray[np.float64] | None, bool]]:
        """
        Floor samples ready now: ``(stamp, payload, measurement or None, waited_out)``.

        :param flushing: release everything (the end of a record).
        :param starting: the measured stream is finding its rate (the longer wait).
        """
        wait_ns = self._startup_ns if starting else self._wait_ns
        out: list[tuple[int, object, NDArray[np.float64] | None, bool]] = []
        while self._queue:
            t, payload = self._queue[0]
            covered = bool(len(self._mt)) and self._mt[-1] >= t
            if not covered and not flushing and self._newest_floor is not None \
                    and self._newest_floor - t <= wait_ns:
                break
            self._queue.popleft()
            out.append((t, payload, self._measurement(t), not covered and not flushing))
            self._released = t
        self._prune()
        return out

    def _measurement(self, t: int) -> NDArray[np.float64] | None:
        """The measurement interpolated at ``t``, None without two samples close by."""
        j = int(np.searchsorted(self._mt, t, side='right')) - 1
        if j < 0:
            return None
        if self._mt[j] == t:
            return self._mz[j]
        if j + 1 >= len(self._mt) or (self._mt[j + 1] - self._mt[j]) > self._max_gap_ns:
            return None
        w = (t - self._mt[j]) / (self._mt[j + 1] - self._mt[j])
        return (1.0 - w) * self._mz[j] + w * self._mz[j + 1]

    def _prune(self) -> None:
        """Drop the measured samples no future floor sample can use."""
        if self._released is None or len(self._mt) < 2:
            return
        j = int(np.searchsorted(self._mt, self._released, side='right')) - 1
        if j > 0:
            self._mt, self._mz = self._mt[j:], self._mz[j:]


class AlignedKalman:
    """
    The filter over two stamp-aligned streams (module docstring).

    :param system: the estimator's continuous model.
    :param config: settings.
    :param hold: the estimator's input hold.
    :param mass: the model's mass matrix (the model error's directions).
    """

    def __init__(self, system: LinearSystem, config: KalmanConfig | None = None, *,
                 hold: str = 'foh', mass: ArrayLike | None = None) -> None:
        """Nothing seen yet."""
        cfg = self._config = config or KalmanConfig()
        self._noise = cfg.noise
        self._filter = KalmanFilter(system, cfg.noise, npts_imu_x_m=cfg.npts_position_m[0],
                                    hold=hold, mass=mass)  # type: ignore[arg-type]
        self._npts = NptsImuStream(rotation=cfg.npts_rotation, position_m=cfg.npts_position_m,
                                   gravity_cutoff_hz=cfg.gravity_cutoff_hz)
        self._aligner = StampAligner(max_wait_s=cfg.max_wait_s, max_gap_s=cfg.max_gap_s,
                                     startup_wait_s=cfg.startup_wait_s)
        self._offset_ns = int(round(cfg.npts_offset_s * NS_PER_S))
        self._first_cov: list[NDArray[np.float64]] = []   # covariances of the first rows
        self._released: int | None = None             # stamp of the last released sample
        self._correcting: bool | None = None
        self.counts: Counter[str] = Counter()

    @property
    def npts_rate_hz(self) -> float:
        """The NPTS IMU's rate, Hz (NaN until known)."""
        return self._npts.fs

    @property
    def noise(self) -> NoiseLevels:
        """The noise densities in use (those from the NPTS covariances once its rate is known)."""
        return self._noise

    @property
    def correcting(self) -> bool | None:
        """Whether the last released sample was corrected (None before the first)."""
        return self._correcting

    @property
    def waiting(self) -> int:
        """Floor samples waiting for the NPTS stream."""
        return self._aligner.waiting

    def set_system(self, system: LinearSystem, mass: ArrayLike | None = None) -> None:
        """A new model (parameters): gains re-derived, state kept."""
        self._filter.set_system(system, mass)

    def innovation_covariance(self, period_s: float) -> NDArray[np.float64]:
        """``S = H P H^T + R`` (2, 2) of the steady gain at ``period_s`` (s)."""
        return innovation_covariance(self._filter.gain(period_s))

    @property
    def npts_offset_s(self) -> float:
        """The NPTS clock offset applied, s."""
        return self._offset_ns / NS_PER_S

    def set_npts_offset(self, offset_s: float) -> None:
        """A new NPTS clock offset (s): the samples held and those to come move with it."""
        new = int(round(offset_s * NS_PER_S))
        self._aligner.shift_measured(self._offset_ns - new)
        self._offset_ns = new

    def push_npts(self, stamp_ns: ArrayLike, specific_force: ArrayLike,
                  angular_velocity: ArrayLike, *, accel_covariance: ArrayLike | None = None,
                  gyro_covariance: ArrayLike | None = None) -> None:
        """
        Raw NPTS IMU rows (sensor frame, gravity included), in arrival order.

        ``accel_covariance``/``gyro_covariance`` (k,) are the messages'
        ``linear_acceleration_covariance[0]``/``angular_velocity_covariance[0]``: with
        :attr:`KalmanConfig.npts_noise_from_covariance`, the median positive one of the first
        ``warmup`` rows sets the NPTS noise density when the stream's rate is known (before
        any corrected sample, so arrival order does not matter).
        """
        known = math.isfinite(self._npts.fs)
        stamps = np.atleast_1d(np.asarray(stamp_ns)).astype(np.int64)
        if not known and accel_covariance is not None and gyro_covariance is not None:
            room = _COVARIANCE_ROWS - sum(len(c) for c in self._first_cov)
            if room > 0:
                self._first_cov.append(np.column_stack([
                    np.asarray(accel_covariance, dtype=float).reshape(-1),
                    np.asarray(gyro_covariance, dtype=float).reshape(-1)])[:room])
        stamps, z = self._npts.push(stamps, specific_force, angular_velocity)
        if not known and math.isfinite(self._npts.fs):
            self._noise_from_covariance(self._npts.fs)
        self.counts['npts_late'] += self._aligner.push_measured(stamps - self._offset_ns, z)

    def _noise_from_covariance(self, fs: float) -> None:
        """The NPTS noise densities left to the covariances, at the stream's rate ``fs``."""
        accel_flag, gyro_flag = self._config.npts_noise_from_covariance
        if not (accel_flag or gyro_flag) or not self._first_cov:
            return
        cov = np.vstack(self._first_cov)
        changes: dict[str, float] = {}
        for flag, column, name in ((accel_flag, 0, 'npts_accel'), (gyro_flag, 1, 'npts_gyro')):
            positive = cov[:, column][cov[:, column] > 0.0]
            if flag and len(positive):
                changes[name] = density_from_variance(float(np.median(positive)), fs)
        if changes:
            self._noise = dataclasses.replace(self._noise, **changes)
            self._filter.set_noise(self._noise)

    def push_floor(self, stamp_ns: ArrayLike, floor: ArrayLike, open_loop: ArrayLike,
                   period_s: float) -> KalmanOutputs:
        """
        The estimator's predictions (stamps, inputs (k, 3), outputs (k, 3)) at ``period_s``;
        returns the samples released (aligned, or waited out).
        """
        stamps = np.atleast_1d(np.asarray(stamp_ns)).astype(np.int64)
        u = np.asarray(floor, dtype=float).reshape(-1, 3)
        ol = np.asarray(open_loop, dtype=float).reshape(-1, 3)
        period = float(period_s)
        self._aligner.push_floor(stamps, [(u[k], ol[k], period) for k in range(len(stamps))])
        return self._release(flushing=False)

    def flush(self) -> KalmanOutputs:
        """Release every floor sample still waiting (the end of a record)."""
        return self._release(flushing=True)

    def _release(self, *, flushing: bool) -> KalmanOutputs:
        rows: list[tuple[int, NDArray[np.float64], NDArray[np.float64], bool,
                         NDArray[np.float64]]] = []
        events: list[str] = []
        starting = self._npts.holding and self._npts.newest_stamp_ns is not None
        for t, payload, z, waited in self._aligner.release(flushing=flushing,
                                                           starting=starting):
            u, ol, period = payload  # type: ignore[misc]
            if waited:
                self.counts['waited_out'] += 1
            corrected = z is not None
            self._note(events, corrected, t)
            out, innovation = self._filter.step(u, self._dt(t, period), z)
            self._released = t
            self.counts['corrected' if corrected else 'uncorrected'] += 1
            rows.append((t, out, ol, corrected, innovation))
        if not rows:
            return _empty(tuple(events))
        return KalmanOutputs(np.array([r[0] for r in rows], dtype=np.int64),
                             np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
                             np.array([r[3] for r in rows], dtype=bool),
                             np.array([r[4] for r in rows]), tuple(events))

    def _dt(self, t: int, period: float) -> float:
        """Whole periods since the last released sample; a gap or a step back restarts."""
        if self._released is None:
            return period
        elapsed = (t - self._released) / NS_PER_S
        if elapsed <= 0.0 or elapsed > self._config.gap_factor * period:
            self._filter.reset()
            self.counts['restarts'] += 1
            return period
        return max(1, round(elapsed / period)) * period

    def _note(self, events: list[str], corrected: bool, t: int) -> None:
        """One event when the correction stops (open loop) and one when it resumes."""
        if self._correcting is None and not corrected:
            self._correcting = False
            return
        if corrected != self._correcting:
            if corrected:
                events.append(f'NPTS IMU aligned at {t / NS_PER_S:.6f} s: Kalman correction on')
            else:
                events.append(f'NPTS IMU stream stopped at {t / NS_PER_S:.6f} s: open loop '
                              '(no Kalman correction) until it is back')
            self._correcting = corrected


def kalman_batch(system: LinearSystem, config: KalmanConfig, *, floor_stamp_ns: ArrayLike,
                 floor: ArrayLike, open_loop: ArrayLike, period_s: float,
                 npts_stamp_ns: ArrayLike, npts_specific_force: ArrayLike,
                 npts_angular_velocity: ArrayLike, hold: str = 'foh',
                 mass: ArrayLike | None = None, npts_accel_covariance: ArrayLike | None = None,
                 npts_gyro_covariance: ArrayLike | None = None) -> KalmanOutputs:
    """Batch twin of :class:`AlignedKalman`: a whole record of both streams at once."""
    filt = AlignedKalman(system, config, hold=hold, mass=mass)
    filt.push_npts(npts_stamp_ns, npts_specific_force, npts_angular_velocity,
                   accel_covariance=npts_accel_covariance, gyro_covariance=npts_gyro_covariance)
    first = filt.push_floor(floor_stamp_ns, floor, open_loop, period_s)
    return KalmanOutputs.concatenate([first, filt.flush()])


def _empty(events: tuple[str, ...]) -> KalmanOutputs:
    return KalmanOutputs(np.empty(0, dtype=np.int64), np.empty((0, 3)), np.empty((0, 3)),
                         np.empty(0, dtype=bool), np.empty((0, 2)), events)
