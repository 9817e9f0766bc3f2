"""
The measured IMUs of the live node, ROS-free: guards, the Kalman correction, the validation.

The node hands :class:`MeasuredImus` the decoded rows of the NPTS IMU
(``estimation.npts_topic``) and of the neonate / manikin IMU (``validation.neonate_topic``),
and every block of the estimator's predictions. It does what ``replay`` does with the same
data, in the same order of ideas:

* each measured row is checked by the input stage's guards
  (:func:`~npts_ros.imu.guards.sample_problems`, the limits of ``input.*``) at the floor's
  sample time source, and refused rows are counted by reason (``replay`` refuses the same
  rows, :meth:`npts_ros.offline.session._Session._plausible`);
* in ``estimation.mode: kalman`` the NPTS rows and the predictions feed one
  :class:`~npts_ros.estimation.aligned.AlignedKalman`, whose released samples (aligned, or
  waited out: open loop) are what the node publishes;
* in either mode both IMUs and the open-loop predictions feed one
  :class:`~npts_ros.estimation.validation.ModelValidation`.

Each measured IMU has a clock of its own (:mod:`npts_ros.estimation.clock`): its stamps are
judged against the floor's newest sample time (:class:`~npts_ros.estimation.clock.ClockGate`:
far from it, or not after the previous accepted one, a row is refused and counted), and its
clock offset is estimated from the surge channels every 10 s of sample time
(:class:`~npts_ros.estimation.clock.LiveOffsets`); with ``estimation.npts_offset_s`` /
``validation.neonate_offset_s`` ``auto`` a significant estimate is applied to the Kalman
correction and the validation, a number is applied as it is.

Until the floor's time source is decided (``input.stamp_source: auto``) and the first floor
prediction is out, measured rows are held (at most :data:`MAX_HELD_ROWS`, the oldest dropped
and counted beyond).
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter

import numpy as np
from numpy.typing import NDArray

from npts_ros.config import Settings
from npts_ros.config.schema import parse_offset
from npts_ros.estimation.aligned import AlignedKalman
from npts_ros.estimation.clock import GROSS_OFFSET_S, ClockGate, LiveOffsets, OffsetEstimate
from npts_ros.estimation.settings import kalman_config
from npts_ros.estimation.validation import ModelValidation, validation_config
from npts_ros.estimator import Predictions
from npts_ros.imu.guards import sample_problems
from npts_ros.imu.samples import ImuArrays
from npts_ros.physics.model import mass_matrix, state_space
from npts_ros.physics.params import NptsParameters

#: Time constant of the live NIS average, s of corrected samples.
NIS_WINDOW_S = 10.0
#: Measured rows held while the floor's time source is being decided.
MAX_HELD_ROWS = 20_000


@dataclasses.dataclass(frozen=True)
class KalmanRelease:
    """Released samples: filtered ``predictions`` and the open-loop ``open_loop`` (k, 3)."""

    predictions: Predictions
    open_loop: NDArray[np.float64]


class MeasuredImus:
    """
    The NPTS and neonate IMUs for the node (module docstring).

    :param settings: the node's settings (``estimation.*``, ``validation.*``, ``input.*``).
    """

    def __init__(self, settings: Settings) -> None:
        """No measured row yet."""
        v = settings.values()
        self.mode = str(v['estimation.mode'])
        self._settings = settings
        e = settings.estimator
        offsets = offset_settings(settings)
        self._kalman = (AlignedKalman(state_space(settings.params, imu_x_m=e.imu_position_m[0]),
                                      dataclasses.replace(kalman_config(settings),
                                                          npts_offset_s=offsets['npts'] or 0.0),
                                      hold=e.hold, mass=mass_matrix(settings.params))
                        if self.mode == 'kalman' else None)
        config = validation_config(settings)
        self.validation = ModelValidation(dataclasses.replace(
            config, offsets_s={s: o or 0.0 for s, o in offsets.items()}), history=False)
        self.offsets = LiveOffsets(offsets)
        self._gates = {source: ClockGate() for source in offsets}
        self._floor_newest: int | None = None
        self.received: Counter[str] = Counter()
        self.bad: dict[str, Counter[str]] = {'npts': Counter(), 'neonate': Counter()}
        self.newest_ns: dict[str, int] = {}
        self.events: list[str] = []
        self._held: list[tuple[str, ImuArrays]] = []
        self._unjudged: list[tuple[str, NDArray[np.int64], NDArray[np.float64],
                                   NDArray[np.float64], NDArray[np.float64],
                                   NDArray[np.float64]]] = []
        self._innovation_sq = np.zeros(2)
        self._nis_mean = math.nan
        self._innovations = 0

    def clock_problems(self) -> dict[str, str]:
        """
        Per measured IMU a clock offset the settings leave wrong, in words: an estimate beyond
        ``validation.offset_warn_s`` from the offset applied, or a gross one (the filter
        cannot wait that long for an NPTS IMU running behind).
        """
        warn_s = self.validation.config.offset_warn_s
        problems: dict[str, str] = {}
        for source, estimate in self.offsets.estimates.items():
            applied = self.offsets.applied[source]
            setting = ('estimation.npts_offset_s' if source == 'npts'
                       else 'validation.neonate_offset_s')
            if abs(estimate.offset_s - applied) > max(warn_s, 3.0 * estimate.std_s):
                problems[source] = (f'{estimate.text(source)}, not compensated ({setting} '
                                    f'{applied:g} s applied; auto estimates it)')
            elif (source == 'npts' and self._kalman is not None
                  and -applied > float(self._settings.values()['estimation.max_wait_s'])):
                problems[source] = (f'{estimate.text(source)}: its samples come later than '
                                    'estimation.max_wait_s, the Kalman correction cannot use '
                                    'them live (open loop)')
            elif abs(estimate.offset_s) > GROSS_OFFSET_S:
                problems[source] = f'{estimate.text(source)} (a gross offset, compensated)'
        return problems

    def offset_of(self, source: str) -> OffsetEstimate | None:
        """The latest clock-offset estimate of ``source`` (None before one)."""
        return self.offsets.estimates.get(source)

    @property
    def kalman(self) -> AlignedKalman | None:
        """The filter (kalman mode), None in open loop."""
        return self._kalman

    @property
    def innovation_rms(self) -> tuple[float, float]:
        """R.m.s. innovation of the corrected samples so far: (m/s^2, rad/s); NaN before."""
        if not self._innovations:
            return (math.nan, math.nan)
        rms = np.sqrt(self._innovation_sq / self._innovations)
        return (float(rms[0]), float(rms[1]))

    @property
    def nis_recent(self) -> float:
        """The normalised innovation squared ``nu^T S^-1 nu`` averaged over about the last
        :data:`NIS_WINDOW_S` of corrected samples (2 when the filter's noise levels match the
        data; :func:`~npts_ros.estimation.kalman.innovation_statistics`); NaN before."""
        return self._nis_mean

    def _nis(self, innovation: NDArray[np.float64], period_s: float) -> None:
        assert self._kalman is not None
        s_inv = np.linalg.inv(self._kalman.innovation_covariance(period_s))
        nis = np.einsum('ki,ij,kj->k', innovation, s_inv, innovation)
        weight = min(1.0, period_s / NIS_WINDOW_S)
        for value in nis.tolist():
            self._nis_mean = value if math.isnan(self._nis_mean) else \
                self._nis_mean + weight * (value - self._nis_mean)

    def set_parameters(self, params: NptsParameters) -> None:
        """New model parameters: the filter's gains re-derived, its state kept."""
        self._settings = dataclasses.replace(self._settings, params=params)
        if self._kalman is not None:
            self._kalman.set_system(
                state_space(params, imu_x_m=self._settings.estimator.imu_position_m[0]),
                mass_matrix(params))

    def push_measured(self, source: str, rows: ImuArrays, time_source: str | None) -> None:
        """
        Decoded rows of the ``'npts'`` or ``'neonate'`` IMU; ``time_source`` the floor's
        (``'header'``/``'receive'``, None while it is being decided: rows are held).
        """
        self.received[source] += len(rows)
        if time_source is None:
            self._held.append((source, rows))
            while sum(len(r) for _, r in self._held) > MAX_HELD_ROWS:
                dropped_source, dropped = self._held.pop(0)
                self.bad[dropped_source]['held too long (time source undecided)'] += \
                    len(dropped)
            return
        held, self._held = self._held, []
        for held_source, held_rows in held:
            self._take(held_source, held_rows, time_source)
        self._take(source, rows, time_source)

    def decided(self, time_source: str | None) -> None:
        """The floor's time source (after each estimator block): release held rows once known."""
        if time_source is None or not self._held:
            return
        held, self._held = self._held, []
        for source, rows in held:
            self._take(source, rows, time_source)

    def _take(self, source: str, rows: ImuArrays, time_source: str) -> None:
        if not len(rows):
            return
        e = self._settings.estimator
        times = rows.time_ns(time_source)  # type: ignore[arg-type]
        problems = sample_problems(times, rows.linear_acceleration, rows.angular_velocity,
                                   full_scale_m_s2=e.full_scale_m_s2,
                                   max_specific_force_m_s2=e.max_specific_force_m_s2,
                                   max_angular_velocity_rad_s=e.max_angular_velocity_rad_s)
        keep = np.ones(len(rows), dtype=bool)
        for index, reason in problems.items():
            keep[index] = False
            self.bad[source][reason] += 1
        if not np.any(keep):
            return
        row = (source, times[keep], rows.linear_acceleration[keep],
               rows.angular_velocity[keep], rows.linear_acceleration_covariance0[keep],
               rows.angular_velocity_covariance0[keep])
        if self._floor_newest is None:         # judged against the floor's clock once known
            self._unjudged.append(row)
            while sum(len(r[1]) for r in self._unjudged) > MAX_HELD_ROWS:
                dropped = self._unjudged.pop(0)
                self.bad[dropped[0]]['held too long (no floor sample yet)'] += len(dropped[1])
            return
        self._judge(*row)

    def _judge(self, source: str, times: NDArray[np.int64], acc: NDArray[np.float64],
               gyro: NDArray[np.float64], acc_cov: NDArray[np.float64],
               gyro_cov: NDArray[np.float64]) -> None:
        """Rows that passed the guards: judged by the clock gate, then to their users."""
        gate = self._gates[source]
        before = dict(gate.refused)
        assert self._floor_newest is not None
        keep = gate.accept(times, self._floor_newest, self.offsets.applied[source])
        for reason, count in gate.refused.items():
            if count > before.get(reason, 0):
                self.bad[source][reason] += count - before.get(reason, 0)
        if not np.any(keep):
            return
        times, acc, gyro = times[keep], acc[keep], gyro[keep]
        self.newest_ns[source] = max(int(times.max()), self.newest_ns.get(source, int(times[0])))
        surge = self.validation.push_measured(source, times, acc, gyro)
        if surge is not None:               # the validation's input stage: the same rows
            self.offsets.push_measured(source, *surge)
        if source == 'npts' and self._kalman is not None:
            self._kalman.push_npts(times, acc, gyro, accel_covariance=acc_cov[keep],
                                   gyro_covariance=gyro_cov[keep])

    def push_predictions(self, predictions: Predictions, period_s: float) -> KalmanRelease | None:
        """
        A block of the estimator's predictions at ``period_s``: into the validation, and in
        kalman mode into the filter; returns what the filter released (None in open loop).
        An empty block releases what measured rows pushed since now cover.
        """
        if len(predictions):
            newest = int(predictions.stamp_ns.max())
            self._floor_newest = newest if self._floor_newest is None \
                else max(self._floor_newest, newest)
            self.offsets.push_floor(predictions.stamp_ns, predictions.floor[:, 2])
            unjudged, self._unjudged = self._unjudged, []
            for row in unjudged:
                self._judge(*row)
        for source, offset in self.offsets.update().items():
            self.events = (self.events + [self.offsets.estimates[source].text(source)
                                          + ': applied'])[-5:]
            self.validation.set_offset(source, offset)
            if source == 'npts' and self._kalman is not None:
                self._kalman.set_npts_offset(offset)
        self.validation.push_predictions(predictions.stamp_ns, predictions.outputs, period_s)
        if self._kalman is None:
            return None
        out = self._kalman.push_floor(predictions.stamp_ns, predictions.floor,
                                      predictions.outputs, period_s)
        self.events = (self.events + list(out.events))[-5:]
        innovation = out.innovation[out.corrected]
        if len(innovation):
            self._innovation_sq += np.sum(innovation ** 2, axis=0)
            self._innovations += len(innovation)
            self._nis(innovation, period_s)
        return KalmanRelease(Predictions(stamp_ns=out.stamp_ns, floor=np.zeros((len(out), 3)),
                                         outputs=out.outputs, events=out.events),
                             out.open_loop)


def offset_settings(settings: Settings) -> dict[str, float | None]:
    """Per measured IMU (``npts``, ``neonate``) its clock-offset setting (None: auto), s."""
    v = settings.values()
    return {'npts': parse_offset(v['estimation.npts_offset_s'], 'estimation.npts_offset_s'),
            'neonate': parse_offset(v['validation.neonate_offset_s'],
                                    'validation.neonate_offset_s')}
