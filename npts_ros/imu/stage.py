"""
The front of the input stage: which sample time to use, and which samples to refuse.

:class:`SampleGate` takes raw IMU rows (header stamp, reception time, specific force, angular
velocity) in arrival order, live or offline alike, and passes on the rows that may drive
the model, each with its sample time:

1. **Sample time** (``time_source``): ``'header'`` (``header.stamp``), ``'receive'`` (the
   reception time: the node clock live, the bag receive time offline) or ``'auto'``. Auto
   holds the first ``decide_samples`` rows, asks :func:`~npts_ros.imu.stamps.choose_time_source`
   which source is usable and better, states the choice in one line, and keeps it for the
   whole record (mixing clocks sample by sample would put steps into the time line). The
   decision looks at exactly those first rows, whatever the blocks they came in (a live
   node's few rows, a replay's chunk of 10000), so that it is the one the bag summary makes
   (:class:`~npts_ros.bag.summary.TopicStamps`) and the output bag is stamped with.
2. **Guards** (:func:`~npts_ros.imu.guards.sample_problems`): non-finite, unstamped,
   all-zero, clipped and implausible samples are refused, each counted under one reason.
3. **Exact duplicates** (a repeated message: same time and same values as the previous
   accepted row) are dropped and counted; the same time with other values is a real
   sample of a driver that stamps a burst at once, and is kept.

Counts: :attr:`received`, :attr:`bad` (per reason), :attr:`duplicate`.
"""

from __future__ import annotations

import dataclasses
from collections import Counter

import numpy as np
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError, ParameterError
from npts_ros.imu.guards import (
    MAX_ANGULAR_VELOCITY_RAD_S,
    MAX_SPECIFIC_FORCE_M_S2,
    sample_problems,
)
from npts_ros.imu.stamps import choose_time_source

#: Rows the auto time source looks at before it decides.
DECIDE_SAMPLES = 64


#: Blocks up to this many rows are gated in Python scalars (numpy's cost per call is
#: larger below it).
_FEW_ROWS = 8


@dataclasses.dataclass(frozen=True)
class GatedSamples:
    """
    Rows that may drive the model: ``stamp_ns`` (k,) sample times in the chosen source,
    ``specific_force`` and ``angular_velocity`` (k, 3), sensor frame, SI; ``periods`` (k,)
    sample periods since the previous row (1, or ``m + 1`` after ``m`` dropped samples; set
    by the sample clock, None before it).
    """

    stamp_ns: NDArray[np.int64]
    specific_force: NDArray[np.float64]
    angular_velocity: NDArray[np.float64]
    periods: NDArray[np.int64] | None = None

    def __len__(self) -> int:
        """Number of rows."""
        return len(self.stamp_ns)

    def take(self, start: int, stop: int) -> GatedSamples:
        """Rows ``start:stop``."""
        return GatedSamples(self.stamp_ns[start:stop], self.specific_force[start:stop],
                            self.angular_velocity[start:stop],
                            None if self.periods is None else self.periods[start:stop])

    @staticmethod
    def concatenate(parts: list[GatedSamples]) -> GatedSamples:
        """Join consecutive rows (``periods`` 1 where a part has none)."""
        periods = [p.periods if p.periods is not None else np.ones(len(p), np.int64)
                   for p in parts]
        return GatedSamples(np.concatenate([p.stamp_ns for p in parts]),
                            np.concatenate([p.specific_force for p in parts]),
                            np.concatenate([p.angular_velocity for p in parts]),
                            np.concatenate(periods))


class SampleGate:
    """
    Choose the sample time and refuse what must not reach the model (module docstring).

    :param time_source: ``'header'``, ``'receive'`` or ``'auto'``.
    :param full_scale_m_s2: accelerometer full scale (None: unknown).
    :param max_specific_force_m_s2: plausibility limit per component, m/s^2.
    :param max_angular_velocity_rad_s: plausibility limit per component, rad/s.
    :param decide_samples: rows ``'auto'`` holds before deciding.
    """

    def __init__(self, *, time_source: str = 'auto', full_scale_m_s2: float | None = None,
                 max_specific_force_m_s2: float = MAX_SPECIFIC_FORCE_M_S2,
                 max_angular_velocity_rad_s: float = MAX_ANGULAR_VELOCITY_RAD_S,
                 decide_samples: int = DECIDE_SAMPLES) -> None:
        """Nothing decided yet."""
        if time_source not in ('header', 'receive', 'auto'):
            raise ParameterError(f"time_source must be 'header', 'receive' or 'auto', got "
                                 f'{time_source!r}')
        self._requested = time_source
        self._chosen: str | None = None if time_source == 'auto' else time_source
        self._reason = '' if time_source == 'auto' else f'{time_source} (as configured)'
        self._limits = dict(full_scale_m_s2=full_scale_m_s2,
                            max_specific_force_m_s2=max_specific_force_m_s2,
                            max_angular_velocity_rad_s=max_angular_velocity_rad_s)
        self._force_limit = max_specific_force_m_s2 if full_scale_m_s2 is None else min(
            max_specific_force_m_s2, full_scale_m_s2 * (1.0 - 1e-6))   # as sample_problems
        self._decide_samples = int(decide_samples)
        self._held: list[tuple[NDArray[np.int64], NDArray[np.int64] | None,
                               NDArray[np.float64], NDArray[np.float64]]] = []
        self._previous_stamp: int | None = None        # the last accepted row
        self._previous_values: NDArray[np.float64] | None = None
        self.received = 0
        self.duplicate = 0
        self.bad: Counter[str] = Counter()
        self._events: list[str] = []

    @property
    def time_source(self) -> str | None:
        """The source in use, ``'header'`` or ``'receive'`` (None while auto decides)."""
        return self._chosen

    @property
    def time_source_reason(self) -> str:
        """One line: the source and why ('' while auto decides)."""
        return self._reason

    def take_events(self) -> list[str]:
        """One-line notes since the last call (the time-source decision)."""
        events, self._events = self._events, []
        return events

    def reset(self) -> None:
        """Forget the previous row (a stamp restart); the time-source choice stays."""
        self._previous_stamp = self._previous_values = None

    def push(self, stamp_ns: ArrayLike, specific_force: ArrayLike,
             angular_velocity: ArrayLike,
             receive_ns: ArrayLike | None = None) -> GatedSamples:
        """
        Take rows in arrival order; return those that may drive the model (none while auto
        decides).

        :param stamp_ns: (n,) header stamps, integer ns (0 where the driver did not stamp).
        :param specific_force: (n, 3) m/s^2, sensor frame, gravity included.
        :param angular_velocity: (n, 3) rad/s, sensor frame.
        :param receive_ns: (n,) reception times, integer ns (None: not known).
        """
        stamps = np.atleast_1d(np.asarray(stamp_ns)).astype(np.int64, copy=False)
        forces = np.asarray(specific_force, dtype=float).reshape(-1, 3)
        rates = np.asarray(angular_velocity, dtype=float).reshape(-1, 3)
        receive = None if receive_ns is None else np.atleast_1d(
            np.asarray(receive_ns)).astype(np.int64, copy=False)
        if not len(stamps) == len(forces) == len(rates) or (
                receive is not None and len(receive) != len(stamps)):
            raise InputError(f'stamp_ns, specific_force, angular_velocity (and receive_ns) '
                             f'have {len(stamps)}, {len(forces)}, {len(rates)} rows'
                             + ('' if receive is None else f' and {len(receive)}'))
        self.received += len(stamps)
        if self._chosen is None:
            self._held.append((stamps, receive, forces, rates))
            if sum(len(h[0]) for h in self._held) < self._decide_samples:
                return _empty()
            return self._decide()
        return self._gate(stamps, receive, forces, rates)

    def flush(self) -> GatedSamples:
        """Decide with the rows held (the end of a record) and pass them on."""
        return self._decide() if self._chosen is None and self._held else _empty()

    def _decide(self) -> GatedSamples:
        stamps = np.concatenate([h[0] for h in self._held])
        forces = np.concatenate([h[2] for h in self._held])
        rates = np.concatenate([h[3] for h in self._held])
        receives = [h[1] for h in self._held]
        receive = None if any(r is None for r in receives) else np.concatenate(receives)
        self._held.clear()
        if receive is None:
            self._chosen, self._reason = 'header', 'header stamps (no reception times given)'
        else:       # the first rows only, however they came: chunking never changes it
            first = self._decide_samples
            self._chosen, self._reason = choose_time_source(stamps[:first], receive[:first])
        self._events.append(f'sample times: {self._reason}')
        return self._gate(stamps, receive, forces, rates)

    def _gate(self, stamps: NDArray[np.int64], receive: NDArray[np.int64] | None,
              forces: NDArray[np.float64], rates: NDArray[np.float64]) -> GatedSamples:
        if self._chosen == 'receive':
            if receive is None:
                raise InputError('input.stamp_source is receive but no reception times '
                                 'were given')
            stamps = receive
        if len(stamps) <= _FEW_ROWS:
            return self._gate_few(stamps, forces, rates)
        problems = sample_problems(stamps, forces, rates, **self._limits)
        keep = np.ones(len(stamps), dtype=bool)
        for row, reason in problems.items():
            self.bad[reason] += 1
            keep[row] = False
        rows = np.flatnonzero(keep)
        if len(rows):
            rows = self._drop_duplicates(rows, stamps, forces, rates)
        return GatedSamples(stamps[rows], forces[rows], rates[rows])

    def _gate_few(self, stamps: NDArray[np.int64], forces: NDArray[np.float64],
                  rates: NDArray[np.float64]) -> GatedSamples:
        """:meth:`_gate` of a few rows (the live node's blocks) in Python scalars.

        The same decisions, row after row: a row :func:`sample_problems` could refuse (not
        finite, beyond a limit, stamp <= 0, all-zero force) goes through it; the repeat test
        compares the row with the previous accepted one, as :meth:`_drop_duplicates` does.
        """
        limit, rate_limit = self._force_limit, self._limits['max_angular_velocity_rad_s']
        kept: list[int] = []
        previous_stamp, previous = self._previous_stamp, (
            None if self._previous_values is None else self._previous_values.tolist())
        for row, (stamp, force, rate) in enumerate(zip(stamps.tolist(), forces.tolist(),
                                                       rates.tolist())):
            if not (stamp > 0 and (force[0] or force[1] or force[2])
                    and abs(force[0]) < limit and abs(force[1]) < limit
                    and abs(force[2]) < limit and abs(rate[0]) < rate_limit
                    and abs(rate[1]) < rate_limit and abs(rate[2]) < rate_limit):
                problems = sample_problems(stamps[row:row + 1], forces[row:row + 1],
                                           rates[row:row + 1], **self._limits)
                if problems:
                    self.bad[problems[0]] += 1
                    continue
            values = force + rate
            if stamp == previous_stamp and values == previous:
                self.duplicate += 1
            else:
                kept.append(row)
            previous_stamp, previous = stamp, values
        if previous is not None:
            self._previous_stamp, self._previous_values = previous_stamp, np.array(previous)
        if len(kept) == len(stamps):
            return GatedSamples(stamps, forces, rates)
        return GatedSamples(stamps[kept], forces[kept], rates[kept])

    def _drop_duplicates(self, rows: NDArray[np.intp], stamps: NDArray[np.int64],
                         forces: NDArray[np.float64],
                         rates: NDArray[np.float64]) -> NDArray[np.intp]:
        """Rows without the exact repeats of the accepted row before each."""
        kept = stamps[rows]
        values = np.column_stack([forces[rows], rates[rows]])
        same_stamp = np.empty(len(rows), dtype=bool)
        same_stamp[1:] = kept[1:] == kept[:-1]
        same_values = np.empty(len(rows), dtype=bool)
        same_values[1:] = np.all(values[1:] == values[:-1], axis=1)
        if self._previous_stamp is None or self._previous_values is None:
            same_stamp[0] = same_values[0] = False
        else:
            same_stamp[0] = int(kept[0]) == self._previous_stamp
            same_values[0] = bool(np.all(values[0] == self._previous_values))
        repeat = same_stamp & same_values
        self._previous_stamp, self._previous_values = int(kept[-1]), values[-1].copy()
        if repeat.any():
            self.duplicate += int(repeat.sum())
            return rows[~repeat]
        return rows


def _empty() -> GatedSamples:
    return GatedSamples(np.empty(0, dtype=np.int64), np.empty((0, 3)), np.empty((0, 3)))
