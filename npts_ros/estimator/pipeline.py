"""
The estimation pipeline (:class:`Estimator`): the decisions of :mod:`npts_ros.estimator`.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError, NptsError
from npts_ros.estimator.options import EstimatorConfig
from npts_ros.estimator.rates import rate_problem
from npts_ros.estimator.results import (
    METRIC_CHANNELS,
    PSD_CHANNELS,
    Health,
    Predictions,
    empty_predictions,
)
from npts_ros.imu.inputs import FloorInputStream
from npts_ros.imu.mounting import estimate_mounting, gravity_tilt_deg
from npts_ros.imu.samples import NS_PER_S
from npts_ros.imu.stage import GatedSamples, SampleGate
from npts_ros.imu.stamps import SampleClock, StampReport
from npts_ros.physics.equaliser import HoldEqualiser
from npts_ros.physics.model import state_space
from npts_ros.physics.params import NptsParameters
from npts_ros.physics.stepper import ModelStepper
from npts_ros.vibration.guidance import exposure_for, health_guidance
from npts_ros.vibration.psd import RollingWelch
from npts_ros.vibration.wbv import WbvMeter, WbvMetrics, combine_metrics

_REBUILD_TOLERANCE = 0.01   # relative rate change that restarts PSD and ISO meters
#: Predictions that wait for the PSD and the ISO meters (see Estimator._queue_meters).
_METER_BATCH = 64


class ProcessingError(NptsError, RuntimeError):
    """One block could not be processed; the estimator restarted and takes the next."""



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
        hold = 'foh' if cfg.hold == 'compensated' else cfg.hold
        self._stepper = ModelStepper(self._system(params), hold=hold,  # type: ignore[arg-type]
                                     discretisation='modal')
        # input.hold compensated: the FOH stepper's state driven by equalised samples, the
        # outputs 3 samples late with their own stamps (physics/equaliser.py)
        self._equaliser = HoldEqualiser() if cfg.hold == 'compensated' else None
        self._rotation: NDArray[np.float64] | None = (
            np.asarray(cfg.mounting) if cfg.mounting_mode == 'fixed' else None)
        self._mounting_note = ('as configured' if cfg.mounting_mode == 'fixed'
                               else f'auto: from the first {cfg.mounting_auto_s:g} s of data')
        self._tilt_deg = math.nan
        self._floor_stream: FloorInputStream | None = None
        self._psd: RollingWelch | None = None
        self._meters: dict[str, WbvMeter] = {}
        self._finished_metrics: dict[str, list[WbvMetrics]] = {c: [] for c in METRIC_CHANNELS}
        # predictions not yet in the PSD and the meters: (k, 4) [floor z, npts z, neonate z,
        # npts pitch] blocks; fed once _METER_BATCH rows wait, and before any read or change
        self._meter_rows: list[NDArray[np.float64]] = []
        self._meter_count = 0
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
    def time_source(self) -> str | None:
        """The sample-time source in use, ``'header'`` or ``'receive'`` (None while deciding)."""
        return self._gate.time_source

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
        batch = _Batch(self._run)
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
        batch = _Batch(self._run)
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
        self._drain(batch)
        return self._finish(batch)

    # --- results ------------------------------------------------------------------------

    def psd(self) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """Rolling PSD ``(f_hz, psd (4, nfreq))`` of :data:`PSD_CHANNELS`, or None yet."""
        self._feed_meters()
        if self._psd is None or self._psd.segments_ready == 0:
            return None
        return self._psd.psd()

    @property
    def psd_estimator(self) -> RollingWelch | None:
        """The rolling PSD (for its settings and data window), None before data."""
        self._feed_meters()
        return self._psd

    def metrics(self) -> dict[str, WbvMetrics]:
        """ISO 2631-1 Wk figures of :data:`METRIC_CHANNELS` over all accepted samples."""
        self._feed_meters()
        out = {}
        for channel in METRIC_CHANNELS:
            parts = list(self._finished_metrics[channel])
            if channel in self._meters:
                parts.append(self._meters[channel].metrics())
            out[channel] = combine_metrics(parts)
        return out

    def running_rms(self) -> dict[str, float]:
        """Latest 1 s running r.m.s. (m/s^2) per metric channel; NaN until known."""
        self._feed_meters()
        return {c: (self._meters[c].running_rms if c in self._meters else math.nan)
                for c in METRIC_CHANNELS}

    def guidance(self) -> dict[str, object]:
        """
        Annex B caution zones per channel for ``config.exposure_s`` (exposure indices); for
        0, the transport as recorded so far (each channel's own duration,
        :func:`~npts_ros.vibration.guidance.exposure_for`).
        """
        return {c: health_guidance(m, exposure_for(self._config.exposure_s, m.duration_s))
                for c, m in self.metrics().items() if m.samples and m.duration_s > 0.0}

    def health(self) -> Health:
        """Input health so far."""
        stamps = self._clock.summary()
        bad = dict(self._gate.bad)
        bad.update(self._lost)
        tilt = self._tilt_deg
        if self._floor_stream is not None and self._floor_stream.gravity_remover.gravity \
                is not None:                 # where gravity is now (the tracker's estimate)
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
        return state_space(params, imu_x_m=self._config.imu_position_m[0],
                           surge_moment=self._config.surge_moment)  # type: ignore[arg-type]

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
                    self._pending.append(gated.take(k, end))
                    return
                j = k + int(np.argmax(ready))
                self._pending.append(gated.take(k, j + 1))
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
                    self._pending.append(gated.take(k, k + 1))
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
        self._drain(batch)
        self._stepper.reset()
        self._feed_meters()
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
        held = GatedSamples.concatenate(self._pending)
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
        # fmax skips NaN (an unknown error: the configured tolerance), as nan_to_num's 0 did
        return np.fmax(self._config.period_tolerance, 4.0 * np.asarray(rel_stderr, dtype=float))

    def _adopt_period(self, period_s: float) -> str | None:
        """Use a new period; say so when it is a rate change (beyond 1 %), not a refinement."""
        previous_fs = self._fs_applied
        self._feed_meters()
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
            if self._equaliser is not None and self._equaliser.held:
                return self._predictions(*self._step_equalised(self._equaliser.drain()))
            return empty_predictions()
        assert self._floor_stream is not None and self._psd is not None
        floor = self._floor_stream.update(rows.specific_force, rows.angular_velocity,
                                          periods=rows.periods)
        if self._equaliser is None:
            outputs = self._stepper.run(floor, self._period_in_use, periods=rows.periods)
            return self._predictions(rows.stamp_ns, floor, outputs)
        periods = (np.ones(len(rows), np.int64) if rows.periods is None
                   else np.asarray(rows.periods))
        return self._predictions(*self._step_equalised(self._equaliser.push(
            floor, rows.stamp_ns, periods, np.full(len(rows), self._period_in_use))))

    def _drain(self, batch: _Batch) -> None:
        """A run ends: the samples the hold equaliser still holds go through the model."""
        if self._equaliser is None or not self._equaliser.held:
            return
        batch.flush()
        batch.parts.append(self._predictions(*self._step_equalised(self._equaliser.drain())))

    def _step_equalised(self, parts: tuple[NDArray, ...]) -> tuple[NDArray, NDArray, NDArray]:
        """The equaliser's ``(ue, u, stamps, periods, period_s)`` through the stepper, each
        stretch at the period its samples came at: ``(stamps, u, outputs)``."""
        equalised, floor, stamps, periods, period_s = parts
        if not len(stamps):
            return stamps, np.empty((0, 3)), np.empty((0, 3))
        cuts = (np.flatnonzero(np.diff(period_s)) + 1).tolist()
        outputs = [self._stepper.run(equalised[a:b], float(period_s[a]), periods=periods[a:b],
                                     direct=floor[a:b])
                   for a, b in zip([0, *cuts], [*cuts, len(stamps)])]
        return stamps, floor, outputs[0] if len(outputs) == 1 else np.vstack(outputs)

    def _predictions(self, stamps: NDArray[np.int64], floor: NDArray[np.float64],
                     outputs: NDArray[np.float64]) -> Predictions:
        """Model outputs of samples into the PSD, the meters and the counts."""
        assert self._floor_stream is not None and self._psd is not None
        if not np.isfinite(outputs).all():
            good = int(np.argmin(np.isfinite(outputs).all(axis=1)))
            self._lost['model state not finite'] += len(stamps) - good
            self._counts['state_restarts'] += 1
            floor, outputs, stamps = floor[:good], outputs[:good], stamps[:good]
            self._stepper.reset()
            self._feed_meters()                 # the rows before this block, then restart
            self._psd.reset()
            self._floor_stream.new_run()
            if self._equaliser is not None:
                self._lost['model state not finite'] += self._equaliser.held
                self._equaliser.reset()
        if not len(stamps):
            return empty_predictions()
        self._queue_meters(floor, outputs)
        self._counts['used'] += len(stamps)
        return Predictions(stamp_ns=np.asarray(stamps, dtype=np.int64), floor=floor,
                           outputs=outputs)

    def _queue_meters(self, floor: NDArray[np.float64], outputs: NDArray[np.float64]) -> None:
        """Predictions for the PSD and the ISO meters, fed once :data:`_METER_BATCH` wait.

        Their per-call cost is many times their per-row cost, and they give the same figures
        for any split of the rows, so the live path's blocks of a few rows wait; every read
        and every change of them (:meth:`_feed_meters`) feeds what waits first.
        """
        self._meter_rows.append(np.column_stack([floor[:, 0], outputs[:, 0], outputs[:, 2],
                                                 outputs[:, 1]]))
        self._meter_count += len(floor)
        if self._meter_count >= _METER_BATCH:
            self._feed_meters()

    def _feed_meters(self) -> None:
        """Feed the waiting predictions to the rolling PSD and the meters (in order)."""
        if not self._meter_rows:
            return
        rows = self._meter_rows[0] if len(self._meter_rows) == 1 else np.concatenate(
            self._meter_rows)
        self._meter_rows, self._meter_count = [], 0
        assert self._psd is not None
        self._psd.push(rows)
        meters = self._meters
        WbvMeter.push_many([meters['floor'], meters['npts'], meters['neonate']], rows[:, :3])

    def _recover(self) -> None:
        """After a failed block: forget the run (held samples, model, PSD), keep the counts."""
        self._counts['processing_errors'] += 1
        try:
            self._feed_meters()          # the predictions already given out stay in the figures
        except Exception:  # noqa: BLE001 - the failure may lie there: those rows are lost
            self._meter_rows, self._meter_count = [], 0
        held = sum(len(p) for p in self._pending)
        if held:
            self._lost['run too short for a period'] += held
        self._pending.clear()
        self._clock.reset()
        self._stepper.reset()
        if self._equaliser is not None:
            self._lost['held by the hold equaliser when a block failed'] += \
                self._equaliser.held
            self._equaliser.reset()
        self._period_in_use = math.nan
        if self._psd is None or self._floor_stream is None:
            self._fs_applied = math.nan
        else:
            self._psd.reset()
            self._floor_stream.new_run()



class _Batch:
    """The predictions, events and current run of accepted rows of one process call."""

    def __init__(self, run: Callable[[GatedSamples], Predictions]) -> None:
        self._run = run
        self.parts: list[Predictions] = []
        self.events: list[str] = []
        self.run: list[tuple[GatedSamples, int, int]] = []   # row ranges to run at once

    def flush(self) -> None:
        """Run the accepted rows collected so far (one vectorised run)."""
        if not self.run:
            return
        parts = [g.take(a, b) for g, a, b in self.run]
        self.run.clear()
        self.parts.append(self._run(parts[0] if len(parts) == 1
                                    else GatedSamples.concatenate(parts)))

    def finish(self) -> Predictions:
        """Flush and join everything: the result of the call."""
        self.flush()
        parts = [p for p in self.parts if len(p)]
        result = parts[0] if len(parts) == 1 else Predictions.concatenate(parts)
        if self.events:
            result = dataclasses.replace(result, events=tuple(self.events) + result.events)
        return result


def _note(events: list[str], event: str | None) -> None:
    if event is not None:
        events.append(event)
