"""
The estimation pipeline, ROS-free: floor IMU samples in, predictions, spectra and metrics out.

One code path serves the live node (a sample, or a backlog, at a time) and the offline
replay (a whole bag in chunks), so both give the same numbers to float rounding::

    stamps ──> PeriodEstimator ──> period in use ──────────────┐
    specific force, gyro ──> mounting, gravity (FloorInputStream) ──> ModelStepper
        ──> RollingWelch (floor, NPTS, neonate vertical; NPTS pitch)
        ──> WbvMeter (ISO 2631-1 Wk: floor, NPTS, neonate vertical)

Per-sample decisions (counted in :class:`Health`):

* a sample with a non-finite field or a zero/negative stamp is skipped (``bad``);
* a duplicated stamp is skipped (``duplicate``);
* a stamp that goes backwards (a bag loop, a restarted driver) restarts the model, the
  PSD and the stamp history (``backwards``); metrics keep accumulating;
* a gap longer than ``gap_factor`` periods restarts the model and the PSD at the sample
  after the gap (``gap``): the motion in the gap is unknown, so it is not bridged;
* the period in use follows the robust stamp period (:class:`~npts_ros.imu.PeriodEstimator`)
  but changes only when the estimate moves by more than ``period_tolerance`` or, when the
  stamps jitter, by more than four standard errors of the estimate itself
  (``4 jitter / (window period)``: the mean of ``window`` jittered stamp differences errs by
  ``jitter / window``), so stamp jitter never re-discretises the model; a change
  re-discretises the model with no jump in its state, re-designs the gravity tracker, and
  (beyond 1 %) restarts the PSD and starts new ISO meters (metrics are combined over them).

The first ``warmup_samples`` samples of a run are held until the period is known, then
processed together; every accepted sample yields exactly one prediction.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter

import numpy as np
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError, ParameterError
from npts_ros.imu import GRAVITY_CUTOFF_HZ, FloorInputStream, PeriodEstimator, StampReport
from npts_ros.vibration import WbvMeter, WbvMetrics, health_guidance, push_meters
from npts_ros.physics.model import OUTPUT_NAMES, state_space
from npts_ros.physics.params import NptsParameters
from npts_ros.vibration.psd import RollingWelch
from npts_ros.imu.guards import count_clipped
from npts_ros.physics.stepper import ModelStepper

#: Channels of the rolling PSD, with units of the density.
PSD_CHANNELS = ('floor_z_acc', 'npts_z_acc', 'neonate_z_acc', 'npts_pitch_acc')
PSD_UNITS = ('(m/s^2)^2/Hz', '(m/s^2)^2/Hz', '(m/s^2)^2/Hz', '(rad/s^2)^2/Hz')
#: Channels of the ISO 2631-1 metrics (vertical, Wk).
METRIC_CHANNELS = ('floor', 'npts', 'neonate')

_REBUILD_TOLERANCE = 0.01   # relative rate change that restarts PSD and ISO meters
_SAMPLEWISE_ROWS = 8        # calls up to this many rows are handled sample by sample


@dataclasses.dataclass(frozen=True)
class EstimatorConfig:
    """
    Settings of the pipeline (the model parameters are separate: :class:`NptsParameters`).

    :param mounting: (3, 3) vehicle_from_sensor rotation (REP 103 vehicle frame).
    :param gravity_cutoff_hz: cutoff of the gravity tracker, Hz.
    :param hold: input interpolation between samples, ``'foh'`` or ``'zoh'``.
    :param period_window: stamp differences in the drifting period estimate.
    :param gap_factor: a stamp difference above this many periods is a gap.
    :param period_tolerance: relative move of the period estimate that changes the period in
        use (and re-discretises).
    :param warmup_samples: samples held at the start of a run until the period is known.
    :param psd_nperseg: PSD segment length, samples (paper: 1000).
    :param psd_noverlap: PSD overlap, samples (None: 50 %, the paper's).
    :param psd_segments: segments averaged by the rolling PSD.
    :param psd_window: scipy window name.
    :param psd_detrend: ``'constant'``, ``'linear'`` or ``False``.
    :param wbv_tau_s: running r.m.s. integration time (ISO 2631-1 6.3.1), s.
    :param exposure_s: daily exposure duration for the Annex B caution zones, s.
    :param full_scale_m_s2: accelerometer full scale; samples at it count as clipped.
    """

    mounting: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0),
                                                        (0.0, 0.0, 1.0))
    gravity_cutoff_hz: float = GRAVITY_CUTOFF_HZ
    hold: str = 'foh'
    period_window: int = 64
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

    def __post_init__(self) -> None:
        mounting = np.asarray(self.mounting, dtype=float)
        if mounting.shape != (3, 3) or not np.allclose(mounting @ mounting.T, np.eye(3),
                                                       atol=1e-6):
            raise ParameterError(f'mounting must be a (3, 3) rotation matrix, got '
                                 f'{mounting.tolist()}')
        object.__setattr__(self, 'mounting', tuple(map(tuple, mounting.tolist())))
        if self.warmup_samples < 2:
            raise ParameterError(f'warmup_samples must be >= 2, got {self.warmup_samples}')
        if not 0.0 < self.period_tolerance < 0.5:
            raise ParameterError(f'period_tolerance must be in (0, 0.5), got '
                                 f'{self.period_tolerance}')
        if self.hold not in ('foh', 'zoh'):
            raise ParameterError(f"hold must be 'foh' or 'zoh', got {self.hold!r}")
        if self.exposure_s <= 0:
            raise ParameterError(f'exposure_s must be > 0 s, got {self.exposure_s}')


@dataclasses.dataclass(frozen=True)
class Predictions:
    """
    Predictions for the accepted samples of one :meth:`Estimator.process` call.

    ``stamp_ns`` (k,) header stamps the predictions belong to; ``floor`` (k, 3) model inputs
    ``[floor_z_acc m/s^2, floor_pitch_rate rad/s, floor_x_acc m/s^2]``; ``outputs`` (k, 3)
    ``[npts_z_acc m/s^2, npts_pitch_acc rad/s^2, neonate_z_acc m/s^2]``; all REP 103,
    gravity removed. ``events`` are one-line notes of resets and rate changes.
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
    Input health: counts since start and the current stamp statistics.

    ``received`` samples given; ``used`` that produced a prediction; ``bad`` per reason
    (field or stamp problem); ``duplicate``, ``backwards``, ``gap`` stamp events;
    ``missed`` samples apparently dropped before gaps and late stamps; ``rate_changes``
    changes of the period in use; ``clipped`` samples at the accelerometer full scale;
    ``period_s``, ``rate_hz`` the period in use; ``jitter_s`` stamp jitter (std, s);
    ``achieved_rate_hz`` samples per second received over the stamp window.
    """

    received: int
    used: int
    bad: dict[str, int]
    duplicate: int
    backwards: int
    gap: int
    missed: int
    rate_changes: int
    clipped: int
    period_s: float
    rate_hz: float
    jitter_s: float
    achieved_rate_hz: float

    @property
    def skipped(self) -> int:
        """Samples that produced no prediction (bad or duplicate)."""
        return sum(self.bad.values()) + self.duplicate

    def as_dict(self) -> dict[str, object]:
        """Plain-JSON dict; NaN becomes None."""
        out = dataclasses.asdict(self)
        out['skipped'] = self.skipped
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
        self._config = config or EstimatorConfig()
        self._params = params
        # 'modal': a refined period re-discretises in ~50 us (expm: ~100 us, ms with threads)
        self._stepper = ModelStepper(state_space(params), hold=self._config.hold,  # type: ignore
                                     discretisation='modal')
        self._periods = PeriodEstimator(window=self._config.period_window,
                                        gap_factor=self._config.gap_factor)
        self._mounting = np.asarray(self._config.mounting)
        self._floor_stream: FloorInputStream | None = None
        self._psd: RollingWelch | None = None
        self._meters: dict[str, WbvMeter] = {}
        self._finished_metrics: dict[str, list[WbvMetrics]] = {c: [] for c in METRIC_CHANNELS}
        self._period_in_use = math.nan
        self._fs_applied = math.nan      # rate the gravity tracker, PSD and meters are set to
        self._structures_fs = math.nan   # rate the PSD and meters were built for
        self._pending: list[tuple[int, NDArray[np.float64], NDArray[np.float64]]] = []
        self._counts: Counter[str] = Counter()
        self._bad: Counter[str] = Counter()
        self._newest_stamp_ns: int | None = None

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
        """Header stamp of the newest accepted sample, ns."""
        return self._newest_stamp_ns

    def set_parameters(self, params: NptsParameters) -> None:
        """Use new model parameters from the next sample on; the state is kept."""
        self._stepper.set_system(state_space(params))
        self._params = params

    # --- processing ---------------------------------------------------------------------

    def process(self, stamp_ns: ArrayLike, specific_force: ArrayLike,
                angular_velocity: ArrayLike) -> Predictions:
        """
        Process samples in arrival order and return the predictions they complete.

        Any chunking gives the same predictions, counts and metrics (to float rounding): a
        single sample (the live path) is handled sample by sample, a block (replay, a live
        backlog) vectorised between the stamp events, which are few.

        :param stamp_ns: (n,) header stamps, integer ns.
        :param specific_force: (n, 3) accelerometer, sensor frame, m/s^2, gravity included.
        :param angular_velocity: (n, 3) gyro, sensor frame, rad/s.
        """
        stamps = np.atleast_1d(np.asarray(stamp_ns))
        forces = np.asarray(specific_force, dtype=float).reshape(-1, 3)
        rates = np.asarray(angular_velocity, dtype=float).reshape(-1, 3)
        if not (len(stamps) == len(forces) == len(rates)):
            raise InputError(f'stamp_ns, specific_force and angular_velocity have '
                             f'{len(stamps)}, {len(forces)} and {len(rates)} rows')
        if self._config.full_scale_m_s2 is not None:
            self._counts['clipped'] += count_clipped(forces, self._config.full_scale_m_s2,
                                                     rtol=1e-6, axis=1)
        self._counts['received'] += len(stamps)
        batch = _Batch(self, stamps, forces, rates)
        if len(stamps) <= _SAMPLEWISE_ROWS:
            for i in range(len(stamps)):
                problem = _sample_problem(int(stamps[i]), forces[i], rates[i])
                if problem is not None:
                    self._bad[problem] += 1
                    continue
                stamp = int(stamps[i])
                check = self._periods.update(stamp)
                self._admit(batch, i, stamp, check.kind, check.dt_s, check.missed,
                            check.period_s, check.jitter_s)
        else:
            self._process_block(batch)
        result = batch.finish()
        if len(result):
            self._newest_stamp_ns = int(result.stamp_ns[-1])
        return result

    def flush(self) -> Predictions:
        """Process samples still held in warm-up (at the end of a record)."""
        events: list[str] = []
        if not self._warm():
            return _empty_predictions()
        held = self._release_pending(events, self._periods.period_s, self._periods.jitter_s)
        return dataclasses.replace(held, events=tuple(events)) if events else held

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
        c = self._counts
        return Health(
            received=c['received'], used=c['used'], bad=dict(self._bad),
            duplicate=c['duplicate'], backwards=c['backwards'], gap=c['gap'],
            missed=c['missed'], rate_changes=c['rate_changes'], clipped=c['clipped'],
            period_s=self._period_in_use, rate_hz=1.0 / self._period_in_use,
            jitter_s=self._periods.jitter_s, achieved_rate_hz=self._periods.achieved_rate_hz)

    # --- internals ----------------------------------------------------------------------

    def _warm(self) -> bool:
        return math.isfinite(self._periods.period_s)

    def _process_block(self, batch: _Batch) -> None:
        """
        :meth:`process` for a block: stamps checked in one vectorised pass, and runs of
        ordinary samples (no stamp event, warm, period within tolerance) taken at once.
        """
        stamps = batch.stamps.astype(np.int64, copy=False)
        problems = _sample_problems(stamps, batch.forces, batch.rates)
        if problems:
            for reason in problems.values():
                self._bad[reason] += 1
            rows = np.setdiff1d(np.arange(len(stamps)), list(problems), assume_unique=True)
        else:
            rows = np.arange(len(stamps))
        good = stamps[rows]
        last = self._periods.last_stamp_ns
        # A backward step resets the stamp history: update_many stops after each one.
        steps = np.diff(good, prepend=good[:1] if last is None else last)
        ends = [*(np.flatnonzero(steps < 0) + 1).tolist(), len(good)]
        start = 0
        for end in ends:
            if end > start:
                report = self._periods.update_many(good[start:end])
                self._walk(batch, rows[start:end], good[start:end], report)
            start = end

    def _walk(self, batch: _Batch, rows: NDArray[np.intp], stamps: NDArray[np.int64],
              report: StampReport) -> None:
        """Admit a block's samples given their stamp checks; ordinary runs at once."""
        kinds = report.kind
        period = report.period_s
        tolerance = self._tolerance(report.jitter_s, period)
        events = np.flatnonzero(kinds != 'ok').tolist() + [len(rows)]
        k = 0
        for event in events:
            while k < event:
                if self._pending or math.isnan(self._period_in_use):
                    self._admit_row(batch, rows, stamps, report, k)
                    k += 1
                    continue
                leaves = (np.abs(period[k:event] / self._period_in_use - 1.0)
                          > tolerance[k:event])
                stop = k + int(np.argmax(leaves)) if leaves.any() else event
                self._counts['missed'] += int(report.missed[k:stop].sum())
                batch.run.append(rows[k:stop])
                k = stop
                if k < event:           # the period moved: adopt it at this sample
                    self._admit_row(batch, rows, stamps, report, k)
                    k += 1
            if event < len(rows):
                self._admit_row(batch, rows, stamps, report, event)
                k = event + 1

    def _admit_row(self, batch: _Batch, rows: NDArray[np.intp], stamps: NDArray[np.int64],
                   report: StampReport, k: int) -> None:
        self._admit(batch, int(rows[k]), int(stamps[k]), str(report.kind[k]),
                    float(report.dt_s[k]), int(report.missed[k]), float(report.period_s[k]),
                    float(report.jitter_s[k]))

    def _admit(self, batch: _Batch, i: int, stamp: int, kind: str, dt_s: float, missed: int,
               estimate: float, jitter: float) -> None:
        """
        One sample with a good stamp: the per-sample decisions of the module docstring.

        ``estimate`` and ``jitter`` are the stamp period and jitter estimates after this stamp.
        """
        if kind == 'duplicate':
            self._counts['duplicate'] += 1
            return
        self._counts['missed'] += missed
        if kind in ('backwards', 'gap'):
            batch.flush()
            self._counts[kind] += 1
            batch.events.append(_event_text(kind, stamp, dt_s))
            batch.parts.append(self._restart(keep_periods=kind == 'gap', estimate=estimate,
                                             jitter=jitter))
            if kind == 'backwards':
                check = self._periods.update(stamp)     # the first stamp of the new run
                estimate, jitter = check.period_s, check.jitter_s
        if math.isnan(self._period_in_use) or self._pending:
            self._pending.append((stamp, batch.forces[i], batch.rates[i]))
            if math.isfinite(estimate) and len(self._pending) >= self._config.warmup_samples:
                batch.parts.append(self._release_pending(batch.events, estimate, jitter))
            return
        if abs(estimate / self._period_in_use - 1.0) > self._tolerance(jitter, estimate):
            batch.flush()
            _note(batch.events, self._adopt_period(estimate))
        batch.run.append(i)

    def _tolerance(self, jitter_s: ArrayLike, period_s: ArrayLike) -> NDArray[np.float64]:
        """
        Relative period move that counts (per sample): the configured tolerance, or four
        standard errors of the window's period estimate where the stamps jitter more.
        """
        window_error = np.nan_to_num(np.asarray(jitter_s, dtype=float)) / (
            self._config.period_window * np.asarray(period_s, dtype=float))
        return np.maximum(self._config.period_tolerance, 4.0 * window_error)

    def _release_pending(self, events: list[str], estimate: float,
                         jitter: float) -> Predictions:
        """Process the samples held in warm-up, at the period ``estimate`` (s)."""
        if not self._pending:
            return _empty_predictions()
        if (math.isnan(self._period_in_use)
                or abs(estimate / self._period_in_use - 1.0)
                > self._tolerance(jitter, estimate)):
            _note(events, self._adopt_period(estimate))
        stamps = np.array([p[0] for p in self._pending], dtype=np.int64)
        forces = np.array([p[1] for p in self._pending])
        rates = np.array([p[2] for p in self._pending])
        self._pending.clear()
        return self._run(stamps, forces, rates)

    def _restart(self, *, keep_periods: bool, estimate: float, jitter: float) -> Predictions:
        """Start a new run: process what warm-up holds, then forget model and PSD history."""
        held: Predictions = _empty_predictions()
        if self._pending and math.isfinite(estimate):
            held = self._release_pending([], estimate, jitter)
        self._pending.clear()
        self._stepper.reset()
        if self._psd is not None:
            self._psd.reset()
        if not keep_periods:
            self._periods.reset()
            self._period_in_use = math.nan
        return held

    def _adopt_period(self, period_s: float) -> str | None:
        """Use a new period; say so when it is a rate change (beyond 1 %), not a refinement."""
        previous_fs = self._fs_applied
        self._period_in_use = float(period_s)
        fs = 1.0 / self._period_in_use
        self._fs_applied = fs
        if math.isnan(previous_fs):
            self._build_structures(fs)
            return f'sample rate {fs:.3f} Hz'
        assert self._floor_stream is not None and self._psd is not None
        self._floor_stream.set_fs(fs)
        if abs(fs / self._structures_fs - 1.0) <= _REBUILD_TOLERANCE:
            self._psd.set_fs(fs, rtol=_REBUILD_TOLERANCE)   # a refined estimate, in place
            return None
        self._counts['rate_changes'] += 1
        for channel, meter in self._meters.items():
            self._finished_metrics[channel].append(meter.metrics())
        self._build_structures(fs, keep_floor_stream=True)
        return f'sample rate {previous_fs:.3f} Hz -> {fs:.3f} Hz: PSD and ISO meters restarted'

    def _build_structures(self, fs: float, *, keep_floor_stream: bool = False) -> None:
        cfg = self._config
        if not keep_floor_stream:
            self._floor_stream = FloorInputStream(rotation=self._mounting, fs=fs,
                                                  gravity_cutoff_hz=cfg.gravity_cutoff_hz)
        self._psd = RollingWelch(fs, n_channels=len(PSD_CHANNELS), nperseg=cfg.psd_nperseg,
                                 noverlap=cfg.psd_noverlap, n_segments=cfg.psd_segments,
                                 window=cfg.psd_window, detrend=cfg.psd_detrend)
        self._meters = {c: WbvMeter(fs, weighting='k', tau_s=cfg.wbv_tau_s)
                        for c in METRIC_CHANNELS}
        self._structures_fs = fs

    def _run(self, stamps: NDArray[np.int64], forces: NDArray[np.float64],
             rates: NDArray[np.float64]) -> Predictions:
        """Process accepted, contiguous samples at the period in use (vectorised)."""
        assert self._floor_stream is not None and self._psd is not None
        floor = self._floor_stream.update(forces, rates)
        outputs = self._stepper.run(floor, self._period_in_use)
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


def combine_metrics(parts: list[WbvMetrics]) -> WbvMetrics:
    """
    ISO 2631-1 figures of consecutive records from each record's figures.

    Mean squares add weighted by duration (a_w, rms), fourth powers add (VDV, 6.3.2),
    MTVV and peak are maxima; the crest factor follows from peak and a_w.
    """
    parts = [p for p in parts if p.samples]
    if not parts:
        nan = math.nan
        return WbvMetrics('Wk', nan, nan, nan, nan, nan, nan, 0.0, 0)
    if len(parts) == 1:
        return parts[0]
    duration = sum(p.duration_s for p in parts)
    a_w = math.sqrt(sum(p.a_w**2 * p.duration_s for p in parts) / duration)
    peak = max(p.peak for p in parts)
    mtvvs = [p.mtvv for p in parts if math.isfinite(p.mtvv)]
    return WbvMetrics(
        weighting=parts[0].weighting, a_w=a_w, mtvv=max(mtvvs) if mtvvs else math.nan,
        vdv=sum(p.vdv**4 for p in parts) ** 0.25,
        crest_factor=peak / a_w if a_w > 0 else math.nan, peak=peak,
        rms=math.sqrt(sum(p.rms**2 * p.duration_s for p in parts) / duration),
        duration_s=duration, samples=sum(p.samples for p in parts))


def output_index(name: str) -> int:
    """Column of a model output by name (:data:`npts_ros.physics.model.OUTPUT_NAMES`)."""
    return OUTPUT_NAMES.index(name)


def _sample_problem(stamp: int, force: NDArray[np.float64],
                    rate: NDArray[np.float64]) -> str | None:
    """Why one sample cannot be used (as :func:`_sample_problems`), or None."""
    values = force.tolist() + rate.tolist()
    if all(map(math.isfinite, values)) and stamp > 0:
        return None
    return _sample_problems(np.array([stamp]), force[np.newaxis], rate[np.newaxis])[0]


def _sample_problems(stamps: NDArray, forces: NDArray[np.float64],
                     rates: NDArray[np.float64]) -> dict[int, str]:
    """Vectorised :func:`npts_ros.imu.sample_problem`: the reason per bad row, by index."""
    problems: dict[int, str] = {}
    bad_force = ~np.isfinite(forces)
    bad_rate = ~np.isfinite(rates)
    for i in np.flatnonzero(bad_force.any(axis=1) | bad_rate.any(axis=1) | (stamps <= 0)):
        if bad_force[i].any():
            problems[i] = f'linear_acceleration.{"xyz"[int(np.argmax(bad_force[i]))]} not finite'
        elif bad_rate[i].any():
            problems[i] = f'angular_velocity.{"xyz"[int(np.argmax(bad_rate[i]))]} not finite'
        else:
            problems[i] = 'header.stamp zero' if stamps[i] == 0 else 'header.stamp negative'
    return problems


class _Batch:
    """The predictions, events and current run of accepted rows of one process call."""

    def __init__(self, estimator: Estimator, stamps: NDArray, forces: NDArray[np.float64],
                 rates: NDArray[np.float64]) -> None:
        self.estimator = estimator
        self.stamps = stamps
        self.forces = forces
        self.rates = rates
        self.parts: list[Predictions] = []
        self.events: list[str] = []
        self.run: list[int | NDArray[np.intp]] = []   # rows (or arrays of rows) to run

    def flush(self) -> None:
        """Run the accepted rows collected so far (one vectorised run)."""
        if not self.run:
            return
        if len(self.run) == 1 and isinstance(self.run[0], int):
            rows: slice | NDArray[np.intp] = slice(self.run[0], self.run[0] + 1)
        else:
            rows = np.concatenate([np.atleast_1d(r) for r in self.run])
        self.run.clear()
        self.parts.append(self.estimator._run(self.stamps[rows].astype(np.int64, copy=False),
                                              self.forces[rows], self.rates[rows]))

    def finish(self) -> Predictions:
        """Flush and join everything: the result of the call."""
        self.flush()
        parts = [p for p in self.parts if len(p) or p.events]
        result = parts[0] if len(parts) == 1 else Predictions.concatenate(parts)
        if self.events:
            result = dataclasses.replace(result, events=tuple(self.events) + result.events)
        return result


def _note(events: list[str], event: str | None) -> None:
    if event is not None:
        events.append(event)


def _event_text(kind: str, stamp_ns: int, dt_s: float) -> str:
    if kind == 'backwards':
        return (f'stamp went back {-dt_s:.6f} s at {stamp_ns * 1e-9:.6f} s '
                '(bag loop or driver restart): model and PSD restarted')
    return (f'gap of {dt_s:.6f} s before {stamp_ns * 1e-9:.6f} s: model and PSD restarted '
            'after it (not bridged)')


def _empty_predictions() -> Predictions:
    return Predictions(stamp_ns=np.empty(0, dtype=np.int64), floor=np.empty((0, 3)),
                       outputs=np.empty((0, 3)))
