"""
The floor motion of one bag, read and prepared once for every variant of the model.

:func:`prepare_floor` reads the floor IMU the way :func:`npts_ros.offline.replay_offline`
does (the same time-source rule and rate check, the same
:class:`~npts_ros.estimator.Estimator`: guards, long-run period, gaps, mounting, lever arm,
gravity removal) and records every call the estimator makes to its model stepper: the
prepared floor input ``u = [z'', theta', x'']`` of each run of contiguous samples, the period
it was stepped at, the restarts between runs and the rate the ISO 2631-1 meters were built
for. A variant then only re-runs those calls with its own
:class:`~npts_ros.physics.stepper.ModelStepper` (:mod:`npts_ros.whatif.evaluation`), which is
exactly what a ``replay --params VARIANT.yaml`` computes, without reading or preparing the
floor motion again.

The input stage does not depend on the model parameters (``model.*``); it depends on the
``input.*`` and ``mounting.*`` settings (:func:`floor_key`): variants that change those are
prepared separately.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from npts_ros.bag.errors import BagDamagedError
from npts_ros.bag.reader import BagReader
from npts_ros.config import Settings
from npts_ros.errors import BagError, InputError
from npts_ros.estimator import Estimator
from npts_ros.imu.stamps import analyse_stamps
from npts_ros.offline.inputs import check_rate, time_source_of
from npts_ros.vibration.wbv import WbvMetrics

#: Setting prefixes the floor input depends on (the input stage, the mounting, the hold).
FLOOR_SETTING_PREFIXES = ('input.', 'mounting.')


def floor_key(settings: Settings) -> tuple[tuple[str, Any], ...]:
    """The settings the prepared floor motion depends on (variants sharing it share one)."""
    return tuple(sorted((k, v) for k, v in settings.values().items()
                        if k.startswith(FLOOR_SETTING_PREFIXES)))


@dataclasses.dataclass(frozen=True)
class ModelRun:
    """
    One call of the estimator's stepper: ``u`` (n, 3) floor input (SI: m/s^2, rad/s,
    m/s^2; equalised samples with ``input.hold compensated``, then ``direct`` holds the
    plain ones), stepped at ``period_s`` (s) with ``periods`` whole periods per step (None:
    one each); ``restart``: the model state was restarted before it (a gap, a stamp going
    back); ``meter_fs_hz``: the rate the ISO meters in use were built for.
    """

    u: NDArray[np.float64]
    period_s: float
    periods: NDArray[np.int64] | None
    direct: NDArray[np.float64] | None
    restart: bool
    meter_fs_hz: float


@dataclasses.dataclass(frozen=True)
class PreparedFloor:
    """
    The floor motion of a bag as the model sees it.

    ``stamp_ns`` (n,) and ``floor`` (n, 3) are the predictions' sample times and floor
    inputs (the rows of ``predicted.csv``); ``runs`` the stepper calls that produce them, in
    order; ``fs_hz`` the record's rate (the replay's ``sample_rate_hz``); ``floor_metrics``
    the floor's ISO 2631-1 Wk figures; ``warnings`` what the input stage noticed;
    ``partial`` why only part of the bag could be read (a damaged bag), None if all was.
    """

    bag: str
    floor_topic: str
    settings: Settings
    stamp_ns: NDArray[np.int64]
    floor: NDArray[np.float64]
    runs: tuple[ModelRun, ...]
    fs_hz: float
    floor_metrics: WbvMetrics
    samples_read: int
    warnings: tuple[str, ...]
    partial: str | None = None

    @property
    def duration_s(self) -> float:
        """Time from the first to the last prediction, s."""
        return float(self.stamp_ns[-1] - self.stamp_ns[0]) / 1e9 if len(self.stamp_ns) > 1 \
            else 0.0

    @property
    def meter_rates_hz(self) -> tuple[float, ...]:
        """Rates the model was stepped at (for each variant's rate check), Hz."""
        return tuple(sorted({1.0 / r.period_s for r in self.runs}))


class _RecordingStepper:
    """The estimator's stepper, recording each run (its input, period, restarts)."""

    def __init__(self, inner: Any, estimator: Estimator) -> None:
        self._inner, self._estimator = inner, estimator
        self.runs: list[ModelRun] = []
        self._restart = False

    def run(self, u: Any, dt_s: float, *, periods: Any = None,
            direct: Any = None) -> NDArray[np.float64]:
        outputs = self._inner.run(u, dt_s, periods=periods, direct=direct)
        self.runs.append(ModelRun(
            u=np.array(u, dtype=float), period_s=float(dt_s),
            periods=None if periods is None else np.array(periods, dtype=np.int64),
            direct=None if direct is None else np.array(direct, dtype=float),
            restart=self._restart,
            meter_fs_hz=float(self._estimator._structures_fs)))  # noqa: SLF001
        self._restart = False
        return outputs

    def reset(self, state: Any = None) -> None:
        self._inner.reset(state)
        self._restart = True

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)


def prepare_floor(bag: str | Path, settings: Settings, *, imu_topic: str | None = None,
                  chunk_size: int = 10_000) -> PreparedFloor:
    """
    Read the floor IMU of ``bag`` once through the replay's input stage (module docstring).

    :param settings: the baseline's settings (``input.*``, ``mounting.*`` are used; the
        model is the baseline's, stepped once here).
    :raises BagError: bad bag, unusable rate (as the replay).
    :raises InputError: no prediction could be made from the floor IMU.
    """
    with BagReader(bag) as reader:
        floor_topic = reader.find_imu_topic(imu_topic)
        info = reader.topic(floor_topic)
        source, notes = time_source_of(settings.stamp_source, info.stamps, floor_topic,
                                       reader.path)
        check_rate(info.stamps, source, floor_topic, reader.path, settings.params)
        warnings = [f'bag: {note}' for note in reader.summary.notes] + notes
        estimator = Estimator(settings.params, settings.estimator)
        recorder = _RecordingStepper(estimator._stepper, estimator)  # noqa: SLF001
        estimator._stepper = recorder  # noqa: SLF001 - the same stepper, recorded
        stamps, floors, events, read = [], [], [], 0
        partial = None
        try:
            for chunk in reader.iter_imu([floor_topic], chunk_size=chunk_size):
                read += len(chunk)
                part = estimator.process(chunk.header_stamp_ns, chunk.linear_acceleration,
                                         chunk.angular_velocity,
                                         receive_ns=chunk.receive_time_ns)
                stamps.append(part.stamp_ns)
                floors.append(part.floor)
                events.extend(part.events)
        except BagDamagedError as damage:     # as replay: the figures of what was read
            if not read:
                raise BagError(f'{damage}; no sample of {floor_topic} was read before the '
                               'damage') from None
            partial = (f'bag {damage.path} is damaged: {damage.reason}: the figures cover the '
                       f'{read} samples read before the damage')
        part = estimator.flush()
        stamps.append(part.stamp_ns)
        floors.append(part.floor)
        events.extend(part.events)
        path = str(reader.path)
    stamp_ns = np.concatenate(stamps).astype(np.int64)
    if not len(stamp_ns):
        raise InputError(f'no prediction from the {read} samples of {floor_topic} of bag '
                         f'{path}: {"; ".join(events[-3:]) or "see replay"}')
    rows = sum(len(r.u) for r in recorder.runs)
    if rows != len(stamp_ns):
        raise InputError(f'bag {path}: the baseline model state was not finite on '
                         f'{floor_topic} ({rows - len(stamp_ns)} samples lost): no variant '
                         'can be compared on it')
    health = estimator.health()
    fs = health.rate_hz if math.isfinite(health.rate_hz) else (
        analyse_stamps(stamp_ns).rate_hz if len(stamp_ns) > 2 else math.nan)
    refused = sum(health.bad.values())
    if refused:
        warnings.append(f'{refused} samples of {floor_topic} refused by the input stage '
                        '(as in replay): never in the model')
    warnings.extend(e for e in events if e.startswith(('gap', 'stamp went back')))
    if partial is not None:
        warnings.append(partial)
    return PreparedFloor(bag=path, floor_topic=floor_topic, settings=settings,
                         stamp_ns=stamp_ns, floor=np.vstack(floors), runs=tuple(recorder.runs),
                         fs_hz=float(fs), floor_metrics=estimator.metrics()['floor'],
                         samples_read=read, warnings=tuple(warnings), partial=partial)

