"""
The estimation pipeline, ROS-free: raw floor IMU rows in, predictions, spectra and metrics out.

One code path serves the live node (a message, or a backlog, at a time) and the offline
tools (a whole bag in chunks), so both give the same numbers to float rounding::

    header stamps, reception times, specific force, gyro
      ──> SampleGate: sample time (header | receive | auto), guards, exact duplicates
      ──> SampleClock: long-run period, drops, gaps, rate changes, stamp restarts
      ──> mounting (given or auto), lever arm, gravity removal (FloorInputStream)
      ──> ModelStepper (exact FOH discretisation at the period in use)
      ──> RollingWelch (floor, NPTS, neonate vertical; NPTS pitch)
      ──> WbvMeter (ISO 2631-1 Wk: floor, NPTS, neonate vertical)

Decisions per sample (all counted in :class:`Health`):

* refused samples (non-finite, unstamped, all-zero, clipped, implausible) and exact repeats
  never reach the model, the PSD or the meters (:mod:`npts_ros.imu.stage`);
* the model is stepped at the *long-run* period of the stamps (the slope of stamps against
  sample count, :class:`~npts_ros.imu.stamps.SampleClock`), not at each stamp difference:
  coarse clock quanta, jitter and bursts never re-discretise it; the period in use moves
  only when the estimate moves by more than ``period_tolerance`` and four of its standard
  errors, and a move re-discretises with no jump in the state (beyond 1 % it is a rate
  change: PSD and ISO meters restart, metrics are combined over the parts);
* a gap (a sample far later than the stamp line predicts) restarts the model and the PSD at
  the sample after it: the motion in the gap is unknown, so it is not bridged;
* a stamp that goes back (a bag loop, a restarted driver) restarts model, PSD and clock;
* a rate change found in the stamps keeps the model state and holds the samples until the
  new period is known;
* until the period is known (and, with ``mounting_mode='auto'``, until
  ``mounting_auto_s`` of data give the mounting) samples are held, then processed together;
* a model state that is no longer finite is restarted and reported; an unexpected error in
  one block leaves the estimator ready for the next (:class:`ProcessingError`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections import Counter

import numpy as np
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError, NptsError, ParameterError
from npts_ros.imu.gravity import GRAVITY_CUTOFF_HZ
from npts_ros.imu.guards import MAX_ANGULAR_VELOCITY_RAD_S, MAX_SPECIFIC_FORCE_M_S2
from npts_ros.imu.inputs import FloorInputStream
from npts_ros.imu.mounting import estimate_mounting, gravity_tilt_deg
from npts_ros.imu.samples import NS_PER_S
from npts_ros.imu.stage import GatedSamples, SampleGate
from npts_ros.imu.stamps import SampleClock, StampReport, StampSummary
from npts_ros.physics.model import modal_analysis, state_space
from npts_ros.physics.params import NptsParameters
from npts_ros.physics.stepper import ModelStepper
from npts_ros.vibration.guidance import health_guidance
from npts_ros.vibration.psd import RollingWelch
from npts_ros.vibration.wbv import WbvMeter, WbvMetrics, combine_metrics, push_meters
from npts_ros.vibration.weighting import weighting_filter

#: Channels of the rolling PSD, with units of the density.
PSD_CHANNELS = ('floor_z_acc', 'npts_z_acc', 'neonate_z_acc', 'npts_pitch_acc')
PSD_UNITS = ('(m/s^2)^2/Hz', '(m/s^2)^2/Hz', '(m/s^2)^2/Hz', '(rad/s^2)^2/Hz')
#: Channels of the ISO 2631-1 metrics (vertical, Wk).
METRIC_CHANNELS = ('floor', 'npts', 'neonate')

_REBUILD_TOLERANCE = 0.01   # relative rate change that restarts PSD and ISO meters
_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


class ProcessingError(NptsError, RuntimeError):
    """One block could not be processed; the estimator restarted and takes the next."""


@dataclasses.dataclass(frozen=True)
class EstimatorConfig:
    """
    Settings of the pipeline (the model parameters are separate: :class:`NptsParameters`).

    :param mounting: (3, 3) vehicle_from_sensor rotation (REP 103 vehicle frame).
    :param mounting_mode: ``'fixed'`` (``mounting``) or ``'auto'`` (roll and pitch from the
        gravity direction over the first ``mounting_auto_s``; the yaw of ``mounting`` kept).
    :param mounting_auto_s: data averaged for the auto mounting, s.
    :param imu_position_m: floor IMU position relative to the model's reference point (the
        floor under the NPTS centre of mass), REP 103 (x forward, y left, z up), m.
    :param tilt_warn_deg: gravity further than this from the vehicle's up axis after the
        mounting rotation is reported (upside down or tilted), deg.
    :param time_source: ``'header'``, ``'receive'`` or ``'auto'`` (:mod:`npts_ros.imu.stage`).
    :param gravity_cutoff_hz: cutoff of the gravity tracker, Hz.
    :param hold: input interpolation between samples, ``'foh'`` or ``'zoh'``.
    :param gap_factor: a sample later than the stamp line predicts by this many periods
        (beyond the stamp pattern's own spread) is a gap.
    :param period_tolerance: relative move of the period estimate that changes the period in
        use (and re-discretises).
    :param warmup_samples: samples of a run before its period is trusted.
    :param psd_nperseg: PSD segment length, samples (paper: 1000).
    :param psd_noverlap: PSD overlap, samples (None: 50 %, the paper's).
    :param psd_segments: segments averaged by the rolling PSD.
    :param psd_window: scipy window name.
    :param psd_detrend: ``'constant'``, ``'linear'`` or ``False``.
    :param wbv_tau_s: running r.m.s. integration time (ISO 2631-1 6.3.1), s.
    :param exposure_s: daily exposure duration for the Annex B caution zones, s.
    :param full_scale_m_s2: accelerometer full scale; samples at it are refused (clipped).
    :param max_specific_force_m_s2: plausibility limit per component, m/s^2.
    :param max_angular_velocity_rad_s: plausibility limit per component, rad/s.
    """

    mounting: tuple[tuple[float, float, float], ...] = _IDENTITY
    mounting_mode: str = 'fixed'
    mounting_auto_s: float = 2.0
    imu_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tilt_warn_deg: float = 10.0
    time_source: str = 'auto'
    gravity_cutoff_hz: float = GRAVITY_CUTOFF_HZ
    hold: str = 'foh'
    gap_factor: float = 5.0
    period_tolerance: float = 5e-4
    warmup_samples: int = 32
    psd_nperseg: int = 1000
    psd_noverlap: int | None = None
    psd_segments: int = 8
    psd_window: str = 'hann'
    psd_detrend: str | bool = 'constant'
    wbv_tau_s: float = 1.0
    exposure_s: float = 8 * 3600.0
    full_scale_m_s2: float | None = None
    max_specific_force_m_s2: float = MAX_SPECIFIC_FORCE_M_S2
    max_angular_velocity_rad_s: float = MAX_ANGULAR_VELOCITY_RAD_S

    def __post_init__(self) -> None:
        """Check the settings that the pipeline's parts do not check themselves."""
        mounting = np.asarray(self.mounting, dtype=float)
        if mounting.shape != (3, 3) or not np.allclose(mounting @ mounting.T, np.eye(3),
                                                       atol=1e-6):
            raise ParameterError(f'mounting must be a (3, 3) rotation matrix, got '
                                 f'{mounting.tolist()}')
        object.__setattr__(self, 'mounting', tuple(map(tuple, mounting.tolist())))
        object.__setattr__(self, 'imu_position_m',
                           tuple(float(v) for v in self.imu_position_m))
        if self.mounting_mode not in ('fixed', 'auto'):
            raise ParameterError(f"mounting_mode must be 'fixed' or 'auto', got "
                                 f'{self.mounting_mode!r}')
        if self.time_source not in ('header', 'receive', 'auto'):
            raise ParameterError(f"time_source must be 'header', 'receive' or 'auto', got "
                                 f'{self.time_source!r}')
        if self.warmup_samples < 2:
            raise ParameterError(f'warmup_samples must be >= 2, got {self.warmup_samples}')
        if not 0.0 < self.period_tolerance < 0.5:
            raise ParameterError(f'period_tolerance must be in (0, 0.5), got '
                                 f'{self.period_tolerance}')
        if self.hold not in ('foh', 'zoh'):
            raise ParameterError(f"hold must be 'foh' or 'zoh', got {self.hold!r}")
        for name in ('exposure_s', 'mounting_auto_s', 'tilt_warn_deg',
                     'max_specific_force_m_s2', 'max_angular_velocity_rad_s'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ParameterError(f'{name} must be finite and > 0, got {value}')


@dataclasses.dataclass(frozen=True)
class Predictions:
    """
    Predictions for the accepted samples of one :meth:`Estimator.process` call.

    ``stamp_ns`` (k,) sample times the predictions belong to; ``floor`` (k, 3) model inputs
    ``[floor_z_acc m/s^2, floor_pitch_rate rad/s, floor_x_acc m/s^2]``; ``outputs`` (k, 3)
    ``[npts_z_acc m/s^2, npts_pitch_acc rad/s^2, neonate_z_acc m/s^2]``; all REP 103,
    gravity removed. ``events`` are one-line notes (time source, mounting, restarts, rate
    changes).
    """

    stamp_ns: NDArray[np.int64]
    floor: NDArray[np.float64]
    outputs: NDArray[np.float64]
    events: tuple[str, ...] = ()

    def __len__(self) -> int:
        """Number of predictions."""
        return len(self.stamp_ns)

    @staticmethod
    def concatenate(parts: list[Predictions]) -> Predictions:
        """Join several results in order."""
        if not parts:
            return _empty_predictions()
        return Predictions(
            stamp_ns=np.concatenate([p.stamp_ns for p in parts]),
            floor=np.vstack([p.floor for p in parts]),
            outputs=np.vstack([p.outputs for p in parts]),
            events=tuple(e for p in parts for e in p.events))


@dataclasses.dataclass(frozen=True)
class Health:
    """
    Input health since the start; every refused or lost sample is counted once, by name.

    ``received`` rows given; ``used`` rows that produced a prediction; ``bad`` refused rows
    per reason (:data:`npts_ros.imu.guards.REASONS`, plus ``'model state not finite'`` and
    ``'run too short for a period'``); ``duplicate`` exact repeats dropped; ``backwards``,
    ``gap``, ``rate_changes`` stamp events; ``missed`` samples the stamps show were dropped
    before they reached us; ``period_s``/``rate_hz`` the period in use; ``jitter_s`` r.m.s.
    of the stamps about their long-run line; ``stamps`` the sample clock's summary;
    ``time_source`` the sample time in use and why; ``mounting`` how the mounting was set;
    ``tilt_deg`` angle of gravity from the vehicle's up axis after the mounting (NaN before
    data); ``state_restarts`` model restarts for a non-finite state; ``processing_errors``
    blocks that failed and were skipped; ``refusal`` why the current sample rate cannot be
    used (None when it can).
    """

    received: int
    used: int
    bad: dict[str, int]
    duplicate: int
    backwards: int
    gap: int
    missed: int
    rate_changes: int
    period_s: float
    rate_hz: float
    jitter_s: float
    stamps: StampSummary
    time_source: str
    mounting: str
    tilt_deg: float
    state_restarts: int
    processing_errors: int
    refusal: str | None = None

    @property
    def clipped(self) -> int:
        """Samples refused at the accelerometer's full scale."""
        return self.bad.get('clipped', 0)

    @property
    def skipped(self) -> int:
        """Rows that produced no prediction and are not held (bad or duplicate)."""
        return sum(self.bad.values()) + self.duplicate

    def as_dict(self) -> dict[str, object]:
        """Plain-JSON dict; NaN becomes None."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out['stamps'] = self.stamps.as_dict()
        out['bad'] = dict(self.bad)
        out['skipped'] = self.skipped
        out['clipped'] = self.clipped
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in out.items()}


class Estimator:
    """
    The NPTS estimation pipeline (module docstring), fed sample by sample or in blocks.

    :param params: model parameters.
    :param config: pipeline settings.
    """

    def __init__(self, params: NptsParameters, config: EstimatorConfig | None = None) -> None:
        """Build the pipeline; nothing runs until samples arrive."""
        cfg = self._config = config or EstimatorConfig()
        self._params = params
        self._gate = SampleGate(time_source=cfg.time_source, full_scale_m_s2=cfg.full_scale_m_s2,
                                max_specific_force_m_s2=cfg.max_specific_force_m_s2,
                                max_angular_velocity_rad_s=cfg.max_angular_velocity_rad_s)
        self._clock = SampleClock(gap_factor=cfg.gap_factor, warmup_samples=cfg.warmup_samples)
        # 'modal': a refined period re-discretises in ~50 us (expm: ~100 us, ms with threads)
        self._stepper = ModelStepper(self._system(params), hold=cfg.hold,  # type: ignore[arg-type]
                                     discretisation='modal')
        self._rotation: NDArray[np.float64] | None = (
            np.asarray(cfg.mounting) if cfg.mounting_mode == 'fixed' else None)
        self._mounting_note = ('as configured' if cfg.mounting_mode == 'fixed'
                               else f'auto: from the first {cfg.mounting_auto_s:g} s of data')
        self._tilt_deg = math.nan
        self._floor_stream: FloorInputStream | None = None
        self._psd: RollingWelch | None = None
        self._meters: dict[str, WbvMeter] = {}
        self._finished_metrics: dict[str, list[WbvMetrics]] = {c: [] for c in METRIC_CHANNELS}
        self._period_in_use = math.nan
        self._fs_applied = math.nan      # rate the gravity tracker, PSD and meters are set to
        self._structures_fs = math.nan   # rate the PSD and meters were built for
        self._pending: list[GatedSamples] = []
        self._counts: Counter[str] = Counter()
        self._lost: Counter[str] = Counter()
        self._newest_stamp_ns: int | None = None
        self._unusable: str | None = None    # why the current sample rate is refused

    # --- configuration ------------------------------------------------------------------

    @property
    def params(self) -> NptsParameters:
        """Model parameters in use."""
        return self._params

    @property
    def config(self) -> EstimatorConfig:
        """Pipeline settings."""
        return self._config

    @property
    def period_s(self) -> float:
        """Sample period in use, s (NaN before the first run's warm-up completes)."""
        return self._period_in_use

    @property
    def newest_stamp_ns(self) -> int | None:
        """Sample time of the newest prediction, ns."""
        return self._newest_stamp_ns

    @property
    def rotation(self) -> NDArray[np.float64] | None:
        """vehicle_from_sensor rotation in use (None while the auto mounting waits)."""
        return None if self._rotation is None else self._rotation.copy()

    def set_parameters(self, params: NptsParameters) -> None:
        """Use new model parameters from the next sample on; the state is kept."""
        self._stepper.set_system(self._system(params))
        self._params = params

    def remount(self) -> None:
        """Find the mounting again from the next ``mounting_auto_s`` of data (auto mode)."""
        if self._config.mounting_mode == 'auto':
            self._rotation = None

    # --- processing ---------------------------------------------------------------------

    def process(self, stamp_ns: ArrayLike, specific_force: ArrayLike,
                angular_velocity: ArrayLike, *,
                receive_ns: ArrayLike | None = None) -> Predictions:
        """
        Process rows in arrival order and return the predictions they complete.

        Any chunking gives the same predictions, counts and metrics (to float rounding).

        :param stamp_ns: (n,) header stamps, integer ns.
        :param specific_force: (n, 3) accelerometer, sensor frame, m/s^2, gravity included.
        :param angular_velocity: (n, 3) gyro, sensor frame, rad/s.
        :param receive_ns: (n,) reception times, integer ns (None: unknown; the time source
            is then the header stamps).
        :raises InputError: the arrays do not match in length (nothing is changed).
        :raises ProcessingError: the block failed; it is counted, the model restarted, and
            the next block is processed normally.
        """
        batch = _Batch(self)
        try:
            gated = self._gate.push(stamp_ns, specific_force, angular_velocity, receive_ns)
            batch.events.extend(self._gate.take_events())
            if len(gated):
                self._admit(batch, gated)
            return self._finish(batch)
        except InputError:
            raise
        except Exception as err:  # noqa: BLE001 - any failure must leave us ready
            self._recover()
            msg = f'could not process a block of samples ({type(err).__name__}: {err}); ' \
                'model and PSD restarted'
            raise ProcessingError(msg) from err

    def flush(self) -> Predictions:
        """Process samples still held (at the end of a record)."""
        batch = _Batch(self)
        gated = self._gate.flush()
        batch.events.extend(self._gate.take_events())
        if len(gated):
            self._admit(batch, gated)
        if self._pending:
            if self._rotation is None:
                self._find_mounting(batch.events)
            period = self._period_in_use
            if math.isnan(period):
                period = self._clock.summary().period_s
            self._release(batch, period)
        return self._finish(batch)

    # --- results ------------------------------------------------------------------------

    def psd(self) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """Rolling PSD ``(f_hz, psd (4, nfreq))`` of :data:`PSD_CHANNELS`, or None yet."""
        if self._psd is None or self._psd.segments_ready == 0:
            return None
        return self._psd.psd()

    @property
    def psd_estimator(self) -> RollingWelch | None:
        """The rolling PSD (for its settings and data window), None before data."""
        return self._psd

    def metrics(self) -> dict[str, WbvMetrics]:
        """ISO 2631-1 Wk figures of :data:`METRIC_CHANNELS` over all accepted samples."""
        out = {}
        for channel in METRIC_CHANNELS:
            parts = list(self._finished_metrics[channel])
            if channel in self._meters:
                parts.append(self._meters[channel].metrics())
            out[channel] = combine_metrics(parts)
        return out

    def running_rms(self) -> dict[str, float]:
        """Latest 1 s running r.m.s. (m/s^2) per metric channel; NaN until known."""
        return {c: (self._meters[c].running_rms if c in self._meters else math.nan)
                for c in METRIC_CHANNELS}

    def guidance(self) -> dict[str, object]:
        """Annex B caution zones per channel for ``config.exposure_s`` (exposure indices)."""
        return {c: health_guidance(m, self._config.exposure_s)
                for c, m in self.metrics().items() if m.samples}

    def health(self) -> Health:
        """Input health so far."""
        stamps = self._clock.summary()
        bad = dict(self._gate.bad)
        bad.update(self._lost)
        tilt = self._tilt_deg
        if self._floor_stream is not None and self._floor_stream.gravity_remover.gravity \
                is not None:
            tilt = gravity_tilt_deg(self._floor_stream.gravity_remover.gravity)
        return Health(
            received=self._gate.received, used=self._counts['used'], bad=bad,
            duplicate=self._gate.duplicate, backwards=stamps.backwards, gap=stamps.gaps,
            missed=stamps.missed, rate_changes=stamps.rate_changes,
            period_s=self._period_in_use, rate_hz=1.0 / self._period_in_use,
            jitter_s=stamps.jitter_s, stamps=stamps,
            time_source=self._gate.time_source_reason or 'deciding',
            mounting=self._mounting_note, tilt_deg=tilt,
            state_restarts=self._counts['state_restarts'],
            processing_errors=self._counts['processing_errors'], refusal=self._unusable)

    # --- internals ----------------------------------------------------------------------

    def _system(self, params: NptsParameters):  # noqa: ANN202 - LinearSystem
        return state_space(params, imu_x_m=self._config.imu_position_m[0])

    def _finish(self, batch: _Batch) -> Predictions:
        result = batch.finish()
        if len(result):
            self._newest_stamp_ns = int(result.stamp_ns[-1])
        return result

    def _holding(self) -> bool:
        return bool(self._pending) or math.isnan(self._period_in_use) or self._rotation is None

    def _admit(self, batch: _Batch, gated: GatedSamples) -> None:
        """Run the clock over the block; walk its ordinary stretches and its events."""
        report = self._clock.update_many(gated.stamp_ns)
        gated = dataclasses.replace(gated, periods=1 + report.missed)
        events = np.flatnonzero(report.kind != 'ok').tolist()
        start = 0
        for event in events + [len(gated)]:
            if event > start:
                self._admit_rows(batch, gated, report, start, event)
            if event < len(gated):
                self._stamp_event(batch, gated, report, event)
                self._admit_rows(batch, gated, report, event, event + 1)
            start = event + 1

    def _admit_rows(self, batch: _Batch, gated: GatedSamples, report: StampReport,
                    k: int, end: int) -> None:
        """Rows ``k:end`` with ordinary stamps: held, released, or run at the period."""
        period = report.period_s
        while k < end:
            if self._holding():
                ready = np.isfinite(period[k:end])
                if self._rotation is None:
                    first = self._pending[0].stamp_ns[0] if self._pending else \
                        gated.stamp_ns[k]
                    ready &= (gated.stamp_ns[k:end] - first
                              >= self._config.mounting_auto_s * NS_PER_S)
                if not ready.any():
                    self._pending.append(_rows(gated, k, end))
                    return
                j = k + int(np.argmax(ready))
                self._pending.append(_rows(gated, k, j + 1))
                if self._rotation is None:
                    self._find_mounting(batch.events)
                self._release(batch, float(period[j]))
                k = j + 1
                continue
            tolerance = self._tolerance(report.rel_stderr[k:end])
            with np.errstate(invalid='ignore'):
                leaves = ~(np.abs(period[k:end] / self._period_in_use - 1.0) <= tolerance)
            stop = k + int(np.argmax(leaves)) if leaves.any() else end
            batch.run.append((gated, k, stop))
            k = stop
            if k < end:
                batch.flush()
                if math.isfinite(period[k]):
                    _note(batch.events, self._adopt_period(float(period[k])))
                    batch.run.append((gated, k, k + 1))
                else:                       # the clock lost its period: hold until it is back
                    self._pending.append(_rows(gated, k, k + 1))
                k += 1

    def _stamp_event(self, batch: _Batch, gated: GatedSamples, report: StampReport,
                     i: int) -> None:
        """A gap, a backward step or a rate change at row ``i`` (before row ``i`` is taken)."""
        kind = str(report.kind[i])
        stamp, dt = int(gated.stamp_ns[i]), float(report.dt_s[i])
        batch.flush()
        if kind == 'rate_change':
            batch.events.append(f'sample rate change in the stamps at {stamp / NS_PER_S:.6f} s:'
                                ' holding samples until the new period is known (model state '
                                'kept)')
            return
        self._release_or_drop(batch)
        self._stepper.reset()
        if self._psd is not None:
            self._psd.reset()
        if self._floor_stream is not None:
            self._floor_stream.new_run()
        if kind == 'gap':
            batch.events.append(f'gap of {dt:.6f} s before {stamp / NS_PER_S:.6f} s: model and'
                                ' PSD restarted after it (not bridged)')
        else:
            batch.events.append(f'stamp went back {-dt:.6f} s at {stamp / NS_PER_S:.6f} s '
                                '(bag loop or driver restart): model and PSD restarted')
            self._gate.reset()
            self._period_in_use = math.nan

    def _release_or_drop(self, batch: _Batch) -> None:
        """Held samples of a run that ends: run them if a period is known, else count them."""
        if not self._pending:
            return
        period = self._period_in_use
        if math.isnan(period) or self._rotation is None:
            held = sum(len(p) for p in self._pending)
            self._lost['run too short for a period'] += held
            batch.events.append(f'{held} samples before a stamp restart were too few for a '
                                'period (or the mounting): not processed')
            self._pending.clear()
            return
        self._release(batch, period)

    def _release(self, batch: _Batch, period_s: float) -> None:
        """Process the held samples at ``period_s`` (adopting it if it moved)."""
        if not self._pending or not math.isfinite(period_s):
            held = sum(len(p) for p in self._pending)
            if held:
                self._lost['run too short for a period'] += held
            self._pending.clear()
            return
        batch.flush()
        held = _concatenate(self._pending)
        self._pending.clear()
        if math.isnan(self._period_in_use) or abs(period_s / self._period_in_use - 1.0) \
                > self._tolerance(self._clock.rel_stderr):
            _note(batch.events, self._adopt_period(period_s))
        if math.isnan(self._tilt_deg):
            self._check_tilt(batch.events, held.specific_force)
        batch.parts.append(self._run(held))

    def _find_mounting(self, events: list[str]) -> None:
        """Roll and pitch from the held samples' gravity direction (auto mounting)."""
        forces = np.concatenate([p.specific_force for p in self._pending]) \
            if self._pending else np.empty((0, 3))
        yaw = float(np.arctan2(self._config.mounting[1][0], self._config.mounting[0][0]))
        try:
            found = estimate_mounting(forces, yaw_rad=yaw)
        except InputError as err:
            self._rotation = np.asarray(self._config.mounting)
            self._mounting_note = f'auto failed ({err}): as configured'
            events.append(f'mounting auto: {err}; using the configured mounting')
            return
        self._rotation = found.rotation
        self._mounting_note = f'auto: {found.summary()}'
        if self._floor_stream is not None:
            self._floor_stream.set_rotation(found.rotation)
        events.append(f'mounting auto: {found.summary()}')

    def _check_tilt(self, events: list[str], forces: NDArray[np.float64]) -> None:
        """Gravity direction after the mounting rotation: upside down or tilted?"""
        assert self._rotation is not None
        mean = forces.mean(axis=0) @ self._rotation.T
        self._tilt_deg = gravity_tilt_deg(mean)
        if self._tilt_deg > self._config.tilt_warn_deg:
            events.append(
                f'gravity is {self._tilt_deg:.1f} deg from the vehicle up axis after the '
                f'mounting rotation (more than {self._config.tilt_warn_deg:g} deg: '
                + ('upside down?' if self._tilt_deg > 90 else 'tilted?')
                + ' check mounting.roll_rad/pitch_rad or use mounting.mode auto)')

    def _tolerance(self, rel_stderr: ArrayLike) -> NDArray[np.float64]:
        """
        Relative period move that counts (per sample): the configured tolerance, or four
        standard errors of the long-run estimate where that is larger.
        """
        error = np.nan_to_num(np.asarray(rel_stderr, dtype=float))
        return np.maximum(self._config.period_tolerance, 4.0 * error)

    def _adopt_period(self, period_s: float) -> str | None:
        """Use a new period; say so when it is a rate change (beyond 1 %), not a refinement."""
        previous_fs = self._fs_applied
        self._period_in_use = float(period_s)
        fs = 1.0 / self._period_in_use
        problem = rate_problem(fs, self._params)
        if problem is not None:
            new = problem != self._unusable
            self._unusable = problem
            return f'{problem}: samples are counted, not processed' if new else None
        self._unusable = None
        if math.isnan(previous_fs) or self._psd is None or self._floor_stream is None:
            self._build_structures(fs)
            self._fs_applied = fs
            return f'sample rate {fs:.3f} Hz'
        self._fs_applied = fs
        self._floor_stream.set_fs(fs)
        if abs(fs / self._structures_fs - 1.0) <= _REBUILD_TOLERANCE:
            self._psd.set_fs(fs, rtol=_REBUILD_TOLERANCE)   # a refined estimate, in place
            return None
        for channel, meter in self._meters.items():
            self._finished_metrics[channel].append(meter.metrics())
        self._build_structures(fs, keep_floor_stream=True)
        return f'sample rate {previous_fs:.3f} Hz -> {fs:.3f} Hz: PSD and ISO meters restarted'

    def _build_structures(self, fs: float, *, keep_floor_stream: bool = False) -> None:
        cfg = self._config
        assert self._rotation is not None
        if not keep_floor_stream or self._floor_stream is None:
            self._floor_stream = FloorInputStream(rotation=self._rotation, fs=fs,
                                                  gravity_cutoff_hz=cfg.gravity_cutoff_hz,
                                                  position_m=cfg.imu_position_m)
        self._psd = RollingWelch(fs, n_channels=len(PSD_CHANNELS), nperseg=cfg.psd_nperseg,
                                 noverlap=cfg.psd_noverlap, n_segments=cfg.psd_segments,
                                 window=cfg.psd_window, detrend=cfg.psd_detrend)
        self._meters = {c: WbvMeter(fs, weighting='k', tau_s=cfg.wbv_tau_s)
                        for c in METRIC_CHANNELS}
        self._structures_fs = fs

    def _run(self, rows: GatedSamples) -> Predictions:
        """Process accepted, contiguous samples at the period in use (vectorised)."""
        if self._unusable is not None:
            self._lost['sample rate unusable'] += len(rows)
            return _empty_predictions()
        assert self._floor_stream is not None and self._psd is not None
        floor = self._floor_stream.update(rows.specific_force, rows.angular_velocity)
        outputs = self._stepper.run(floor, self._period_in_use, periods=rows.periods)
        stamps = rows.stamp_ns
        if not np.isfinite(outputs).all():
            good = int(np.argmin(np.isfinite(outputs).all(axis=1)))
            self._lost['model state not finite'] += len(stamps) - good
            self._counts['state_restarts'] += 1
            floor, outputs, stamps = floor[:good], outputs[:good], stamps[:good]
            self._stepper.reset()
            self._psd.reset()
            self._floor_stream.new_run()
        if not len(stamps):
            return _empty_predictions()
        meters = self._meters
        if len(stamps) == 1:                    # the live path: no block machinery
            floor_z, npts_z, npts_pitch, neonate_z = (floor[0, 0], *outputs[0].tolist())
            self._psd.push(np.array([floor_z, npts_z, neonate_z, npts_pitch]))
            meters['floor'].push(float(floor_z))
            meters['npts'].push(npts_z)
            meters['neonate'].push(neonate_z)
        else:
            self._psd.push(np.column_stack([floor[:, 0], outputs[:, 0], outputs[:, 2],
                                            outputs[:, 1]]))
            push_meters([meters['floor'], meters['npts'], meters['neonate']],
                        np.column_stack([floor[:, 0], outputs[:, 0], outputs[:, 2]]))
        self._counts['used'] += len(stamps)
        return Predictions(stamp_ns=np.asarray(stamps, dtype=np.int64), floor=floor,
                           outputs=outputs)

    def _recover(self) -> None:
        """After a failed block: forget the run (held samples, model, PSD), keep the counts."""
        self._counts['processing_errors'] += 1
        held = sum(len(p) for p in self._pending)
        if held:
            self._lost['run too short for a period'] += held
        self._pending.clear()
        self._clock.reset()
        self._stepper.reset()
        self._period_in_use = math.nan
        if self._psd is None or self._floor_stream is None:
            self._fs_applied = math.nan
        else:
            self._psd.reset()
            self._floor_stream.new_run()


def rate_problem(fs_hz: float, params: NptsParameters) -> str | None:
    """
    Why a sample rate cannot drive the model and the ISO meters, or None if it can.

    Below twice the model's highest natural frequency the record cannot contain the band
    where the NPTS and the neonate respond (a 20 Hz IMU, Nyquist 10 Hz, misses the 12.4 Hz
    mode); ISO 2631-1 Wk needs its corners below 0.9 Nyquist.
    """
    modes = _natural_frequencies_hz(params)
    problems = []
    if fs_hz / 2.0 <= float(np.max(modes)):
        problems.append(
            f'its Nyquist frequency {fs_hz / 2.0:.2f} Hz lies below the model\'s natural '
            f'frequencies ({np.min(modes):.2f}-{np.max(modes):.2f} Hz), so it cannot contain '
            'the band where the stretcher and the neonate respond')
    try:
        weighting_filter(fs_hz, weighting='k')
    except ParameterError as err:
        problems.append(f'ISO 2631-1 Wk cannot be realised ({err})')
    if not problems:
        return None
    return f'sample rate {fs_hz:.2f} Hz is too low: ' + '; '.join(problems)


@functools.lru_cache(maxsize=16)
def _natural_frequencies_hz(params: NptsParameters) -> NDArray[np.float64]:
    return modal_analysis(params).natural_frequencies_hz


def output_index(name: str) -> int:
    """Column of a model output by name (:data:`npts_ros.physics.model.OUTPUT_NAMES`)."""
    from npts_ros.physics.model import OUTPUT_NAMES
    return OUTPUT_NAMES.index(name)


class _Batch:
    """The predictions, events and current run of accepted rows of one process call."""

    def __init__(self, estimator: Estimator) -> None:
        self.estimator = estimator
        self.parts: list[Predictions] = []
        self.events: list[str] = []
        self.run: list[tuple[GatedSamples, int, int]] = []   # row ranges to run at once

    def flush(self) -> None:
        """Run the accepted rows collected so far (one vectorised run)."""
        if not self.run:
            return
        parts = [_rows(g, a, b) for g, a, b in self.run]
        self.run.clear()
        self.parts.append(self.estimator._run(parts[0] if len(parts) == 1
                                              else _concatenate(parts)))

    def finish(self) -> Predictions:
        """Flush and join everything: the result of the call."""
        self.flush()
        parts = [p for p in self.parts if len(p)]
        result = parts[0] if len(parts) == 1 else Predictions.concatenate(parts)
        if self.events:
            result = dataclasses.replace(result, events=tuple(self.events) + result.events)
        return result


def _rows(gated: GatedSamples, start: int, stop: int) -> GatedSamples:
    return GatedSamples(gated.stamp_ns[start:stop], gated.specific_force[start:stop],
                        gated.angular_velocity[start:stop],
                        None if gated.periods is None else gated.periods[start:stop])


def _concatenate(parts: list[GatedSamples]) -> GatedSamples:
    periods = [p.periods if p.periods is not None else np.ones(len(p), np.int64)
               for p in parts]
    return GatedSamples(np.concatenate([p.stamp_ns for p in parts]),
                        np.concatenate([p.specific_force for p in parts]),
                        np.concatenate([p.angular_velocity for p in parts]),
                        np.concatenate(periods))


def _note(events: list[str], event: str | None) -> None:
    if event is not None:
        events.append(event)


def _empty_predictions() -> Predictions:
    return Predictions(stamp_ns=np.empty(0, dtype=np.int64), floor=np.empty((0, 3)),
                       outputs=np.empty((0, 3)))
