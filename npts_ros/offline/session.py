"""
The offline replay: a recorded floor IMU through one Estimator into the report folder.

:func:`replay_offline` streams the bag in chunks through one
:class:`~npts_ros.estimator.Estimator` (the same pipeline the live node runs), writes
``predicted.csv`` and the output bag as it goes, and at the end the whole-record spectra,
the measured-vs-predicted comparison (:mod:`npts_ros.offline.measured`), ``metrics.json``
(:class:`~npts_ros.report.metrics.ReplayMetrics`) and the plots
(:mod:`npts_ros.offline.figures`). Its settings are the node's
(:class:`~npts_ros.config.Settings`, from the same params file); what it accepts from the bag
is the input stage's rule, as live; the folder's names and safety
:mod:`npts_ros.offline.outputs`.

Memory: the predictions are not kept. What the report needs of the whole record streams
into :class:`~npts_ros.offline.predicted.PredictedRecord` (counts, pitch figures, the record
PSD) and :class:`~npts_ros.report.timeseries.TimeRecord` (the time figures' decimated state),
both bounded for any record length. Only a bag with measured IMUs (the comparison and the
model validation) or ``estimation.mode kalman`` (filtered at the end) keeps the predictions,
and the measured IMUs' samples, for the whole record.

A damaged bag gets the report of what was read before the damage, then the error; a stop
request (:mod:`npts_ros.offline.stop`) ends the run after the chunk in hand with the report
of what was processed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import multiprocessing
import signal
from pathlib import Path
from typing import TextIO

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from npts_ros.atomic import disk_error, is_disk_error
from npts_ros.bag.errors import BagDamagedError
from npts_ros.bag.reader import BagReader
from npts_ros.bag.summary import synthetic_statement
from npts_ros.config import NODE_NAME, Settings
from npts_ros.config.provenance import parameters_source
from npts_ros.errors import BagError, InputError, NptsError, OutputError, ParameterError
from npts_ros.estimator import Estimator, Health, Predictions
from npts_ros.estimator.events import EVENT_CHANNELS, PredictionEvents
from npts_ros.imu.guards import sample_problems
from npts_ros.imu.samples import ImuArrays
from npts_ros.offline.figures import PLOTS, plot_replay_psds
from npts_ros.offline.inputs import Mounting, check_rate, time_source_of, with_overrides
from npts_ros.offline.measured import (
    MeasuredTopic,
    analyse_measured,
    measured_roles,
    validate_measured,
)
from npts_ros.offline.outbag import OutputBag, measured_out_topic
from npts_ros.offline.output_worker import OutputWorker, fork_available
from npts_ros.offline.outputs import BAG, METRICS_JSON, PREDICTED_CSV, check_output
from npts_ros.offline.predicted import PredictedRecord
from npts_ros.offline.progress import PROGRESS_MIN_MESSAGES, Progress
from npts_ros.offline.report import (
    TIME_FIGURES,
    replay_time_figures,
    write_replay_report,
)
from npts_ros.offline.stop import deferred_stop
from npts_ros.physics.model import modal_analysis
from npts_ros.physics.params import NptsParameters
from npts_ros.report.csv import CSV_COLUMNS, PredictedCsvWriter
from npts_ros.report.metrics import (
    ChannelMetrics,
    DiscreteEvents,
    ExposureIndices,
    InputInfo,
    ModelInfo,
    MountingInfo,
    OutputInfo,
    PitchMetrics,
    ReplayMetrics,
    TimeSourceInfo,
    write_json,
)
from npts_ros.report.spectra import RecordPsd, psd_peak_hz
from npts_ros.report.timeseries import TimeRecord
from npts_ros.vibration import EXPOSURE_INDEX_NOTE
from npts_ros.vibration.guidance import HealthGuidance, exposure_for, health_guidance
from npts_ros.vibration.wbv import WbvMetrics
from npts_ros.vibration.weighting import (ISO_PREFERRED_RATE_HZ, RATE_TOLERANCE,
                                          below_preferred_rate, weighting_coverage)

_EVENTS_KEPT = 100
_DISCRETE_NOTE = ('shocks: |a| over peak_factor x the background r.m.s.; transients: the 1 s '
                  'running r.m.s. (Wk) over mtvv_ratio x a_w so far; the latest kept; times '
                  'from the first prediction (predicted.csv time_from_start_s)')
_BAG_NOTE = ('IMU header stamps are the sample times used; predicted messages carry the stamp '
             'of their input sample and its bag time')


@dataclasses.dataclass(frozen=True)
class ReplayResult:
    """
    What an offline replay wrote and found.

    ``metrics`` is the metrics.json document; ``paths`` the files written; ``error`` the
    error to report after writing (a damaged bag); ``stop_signal`` the signal that stopped
    the run early (:mod:`npts_ros.offline.stop`), None if none did.
    """

    out: Path
    metrics: ReplayMetrics
    paths: tuple[Path, ...]
    error: NptsError | None = None
    stop_signal: signal.Signals | None = None

    @property
    def interrupted(self) -> bool:
        """A stop signal ended the run before the end of the bag."""
        return self.stop_signal is not None


#: Replays of at least this many floor IMU messages use the second core: a child process
#: writes predicted.csv and draws the report's figures (:mod:`npts_ros.offline.output_worker`);
#: below it, the fork is not worth it.
PARALLEL_MIN_ROWS = 50_000


def replay_offline(bag: str | Path, out: str | Path, *, imu_topic: str | None = None,
                   settings: Settings | None = None, params: NptsParameters | None = None,
                   mounting: Mounting | None = None, time_source: str | None = None,
                   plots: bool = True, overwrite: bool = False, chunk_size: int = 10_000,
                   progress: TextIO | None = None,
                   helper_processes: bool = True) -> ReplayResult:
    """
    Replay ``bag`` through one :class:`~npts_ros.estimator.Estimator` and write ``out``.

    :param bag: rosbag2 folder, .mcap/.db3 file, or ROS 1 .bag.
    :param out: output folder (created; :mod:`npts_ros.offline.outputs`).
    :param imu_topic: floor IMU topic (default: chosen by :meth:`BagReader.find_imu_topic`).
    :param settings: every setting (the node's params file: :func:`npts_ros.config.load_settings`);
        default: the node's defaults. ``params``, ``mounting`` and ``time_source`` override it.
    :param params: model parameters.
    :param mounting: ``'auto'`` or (roll, pitch, yaw) radians, vehicle_from_sensor.
    :param time_source: ``'auto'``, ``'header'`` or ``'receive'`` (``'bag'``: the same).
    :param plots: write the PSD plots.
    :param overwrite: replace an earlier replay's files in ``out``.
    :param chunk_size: samples per chunk read.
    :param progress: stream for the progress bar (None: none).
    :param helper_processes: on a long record (:data:`PARALLEL_MIN_ROWS`), let child
        processes write predicted.csv and draw the figures (the second core); the outputs
        are the same either way. Off where the cores are already taken (``batch``), and
        always in a daemonic process, which may not start children.
    :raises BagError: bad bag (before anything is written).
    :returns: the result; a damaged bag is reported in ``result.error`` after writing.
    """
    if chunk_size < 1:
        msg = f'chunk_size (--chunk-size) must be at least 1 sample, got {chunk_size}'
        raise ParameterError(msg)
    settings = with_overrides(settings or Settings.from_values(), params=params,
                               mounting=mounting, time_source=time_source)
    out = Path(out)
    with deferred_stop() as stop, BagReader(bag) as reader:
        roles = measured_roles(settings)
        floor_topic = reader.find_imu_topic(imu_topic, measured=tuple(roles))
        measured = {roles[name]: stored
                    for name, stored in reader.measured_imu_topics(tuple(roles)).items()
                    if stored != floor_topic}
        floor_info = reader.topic(floor_topic)
        source, time_notes = time_source_of(settings.stamp_source, floor_info.stamps,
                                          floor_topic, reader.path)
        check_rate(floor_info.stamps, source, floor_topic, reader.path, settings.params)
        stop.check()                    # stopped while the bag was opened: nothing written
        check_output(out, overwrite=overwrite)
        session = _Session(reader=reader, out=out, settings=settings,
                           floor_topic=floor_topic, measured=measured, time_source=source,
                           plots=plots, helper_processes=helper_processes)
        session.warnings.extend(time_notes)
        session.time_info = TimeSourceInfo(requested=settings.stamp_source, used=source,
                                           stamp_check=floor_info.stamps)
        topics = [floor_topic, *measured.values()]
        total = sum(reader.topic(t).message_count for t in topics)
        bar = Progress(progress, total) if progress and total >= PROGRESS_MIN_MESSAGES else None
        damage: BagDamagedError | None = None
        failure: NptsError | None = None
        try:
            for chunk in reader.iter_imu(topics, chunk_size=chunk_size):
                session.add(chunk)
                if bar:
                    bar.update(len(chunk))
                if stop.signal is not None:
                    session.stop_signal = stop.signal
                    break
        except BagDamagedError as exc:
            damage = exc
        except NptsError as exc:        # e.g. a block the estimator could not process
            failure = exc
        except OSError as exc:          # a full or read-only disk: nothing half-written kept
            if not is_disk_error(exc):
                raise
            raise session.abandon(exc) from None
        finally:
            if bar:
                bar.close()
        try:
            return session.finish(plots=plots, damage=damage, failure=failure)
        except OSError as exc:
            if not is_disk_error(exc):
                raise
            raise session.abandon(exc) from None


class _Session:
    """One offline replay: estimator, writers and the accumulated record."""

    def __init__(self, *, reader: BagReader, out: Path, settings: Settings,
                 floor_topic: str, measured: dict[str, str], time_source: str,  # key -> stored
                 plots: bool = True, helper_processes: bool = True) -> None:
        self.reader, self.out, self.settings = reader, out, settings
        self.params = settings.params
        self.floor_topic, self.time_source = floor_topic, time_source
        self.measured = {stored: MeasuredTopic(key, stored) for key, stored in measured.items()}
        self.warnings: list[str] = [f'bag: {note}' for note in reader.summary.notes]
        self.time_info: TimeSourceInfo | None = None
        self.stop_signal: signal.Signals | None = None
        self.estimator: Estimator | None = None
        self.csv: PredictedCsvWriter | OutputWorker | None = None
        self.plots = plots
        self.helper_processes = (helper_processes and fork_available()
                                 and not multiprocessing.current_process().daemon)
        self.floor_messages = reader.topic(floor_topic).message_count
        self.bag: OutputBag | None = None
        # the predictions themselves: only for the measured comparison and the Kalman filter
        self.parts: list[Predictions] = []
        self.record = PredictedRecord()
        self.time_record: TimeRecord | None = None
        self._time_record_started = False
        self.events: list[str] = []
        self.events_total = 0
        self.discrete = PredictionEvents(keep=_EVENTS_KEPT)
        self.floor_read = 0
        self.pending_measured: list[ImuArrays] = []
        self.read_counts: dict[str, int] = {}
        self.implausible: dict[str, int] = {}
        self._spectra: RecordPsd | None = None
        self._measured_psd: dict[str, RecordPsd] = {}
        # estimation.mode kalman: predictions are filtered at the end, CSV and bag then
        self.kalman = settings.values()['estimation.mode'] == 'kalman'
        self._keep_parts = self.kalman or bool(self.measured)
        self.estimation: dict[str, object] | None = None
        self.validation: dict[str, object] | None = None

    # --- streaming ----------------------------------------------------------------------

    def add(self, chunk: ImuArrays) -> None:
        """Take one chunk of the floor IMU (predict, write) or of a measured IMU (keep)."""
        self.read_counts[chunk.topic] = self.read_counts.get(chunk.topic, 0) + len(chunk)
        if chunk.topic != self.floor_topic:
            chunk = self._plausible(chunk)
            item = self.measured[chunk.topic]
            item.chunks.append(chunk)
            if self.bag is None:
                self.pending_measured.append(chunk)
            else:
                self.bag.write_imu(measured_out_topic(item.key), chunk)
            return
        self.floor_read += len(chunk)
        if self.estimator is None:
            self._start()
        assert self.estimator is not None and self.bag is not None
        self.bag.write_floor(chunk)
        # the raw rows, as the node gets them: the input stage refuses what it must
        self._emit(self.estimator.process(chunk.header_stamp_ns, chunk.linear_acceleration,
                                          chunk.angular_velocity,
                                          receive_ns=chunk.receive_time_ns))

    def _plausible(self, chunk: ImuArrays) -> ImuArrays:
        """A measured IMU without the samples the input stage's guards refuse (counted)."""
        e = self.settings.estimator
        problems = sample_problems(chunk.time_ns(self.time_source), chunk.linear_acceleration,
                                   chunk.angular_velocity, full_scale_m_s2=e.full_scale_m_s2,
                                   max_specific_force_m_s2=e.max_specific_force_m_s2,
                                   max_angular_velocity_rad_s=e.max_angular_velocity_rad_s)
        if not problems:
            return chunk
        if chunk.topic not in self.implausible:
            first = min(problems)
            self.warnings.append(f'message {chunk.first_index + first} of {chunk.topic} (and '
                                 f'others, counted in implausible_samples): '
                                 f'{problems[first]}: skipped')
        self.implausible[chunk.topic] = self.implausible.get(chunk.topic, 0) + len(problems)
        keep = np.setdiff1d(np.arange(len(chunk)), list(problems))
        fields = {f.name: getattr(chunk, f.name)[keep] for f in dataclasses.fields(chunk)
                  if isinstance(getattr(chunk, f.name), np.ndarray)}
        return dataclasses.replace(chunk, **fields)

    def _start(self) -> None:
        """First floor chunk: estimator, output files."""
        self.estimator = Estimator(self.params, self.settings.estimator)
        self.out.mkdir(parents=True, exist_ok=True)
        if self.kalman:
            self.csv = None
        elif self.helper_processes and self.floor_messages >= PARALLEL_MIN_ROWS:
            # before the output bag's writer thread starts: the child forks thread-free
            self.csv = OutputWorker(self.out / PREDICTED_CSV, figures=self.plots)
        else:
            self.csv = PredictedCsvWriter(self.out / PREDICTED_CSV)
        self.bag = OutputBag(self.out / BAG, [m.key for m in self.measured.values()],
                             time_source=self.time_source)
        for pending in self.pending_measured:
            self.bag.write_imu(measured_out_topic(self.measured[pending.topic].key), pending)
        self.pending_measured.clear()

    def _mounting_info(self) -> MountingInfo:
        """How the floor IMU was mounted, as the estimator found or was told."""
        assert self.estimator is not None
        e, health = self.settings.estimator, self.estimator.health()
        rotation = self.estimator.rotation
        if rotation is None:
            rotation = np.asarray(e.mounting)
        roll, pitch, yaw = Rotation.from_matrix(rotation).as_euler('xyz')
        applies_to = (self.floor_topic, *self.measured)
        return MountingInfo(
            mode='auto' if e.mounting_mode == 'auto' else 'given', roll_rad=float(roll),
            pitch_rad=float(pitch), yaw_rad=float(yaw), summary=health.mounting,
            rotation=_rows(rotation), gravity_from_up_deg=health.tilt_deg,
            position_m=e.imu_position_m, applies_to=applies_to)

    def _emit(self, predictions: Predictions) -> None:
        assert self.bag is not None
        self.events_total += len(predictions.events)
        room = _EVENTS_KEPT - len(self.events)
        self.events.extend(predictions.events[:max(room, 0)])
        if not len(predictions):
            return
        if self._keep_parts:
            self.parts.append(predictions)
        self.discrete.push(predictions, self.estimator.period_s if self.estimator else math.nan)
        if self.kalman:
            return
        self._keep_record(predictions)
        assert self.csv is not None
        self.csv.write(predictions.stamp_ns, predictions.floor, predictions.outputs)
        self.bag.write_predictions(predictions)

    def _keep_record(self, predictions: Predictions) -> None:
        """The whole record's streaming state; the time figures' in the output worker if any.

        The time figures' state starts at the estimator's rate of the first predictions.
        """
        self.record.push(predictions)
        if not self.plots:
            return
        if not self._time_record_started:
            self._time_record_started = True
            period = self.estimator.period_s if self.estimator else math.nan
            fs = 1.0 / period if math.isfinite(period) and period > 0 else math.nan
            tau = float(self.settings.values().get('metrics.tau_s', 1.0))
            if not math.isfinite(fs):
                return
            if isinstance(self.csv, OutputWorker):
                self.csv.keep_record(fs, tau)     # the child keeps it, from these rows on
            else:
                self.time_record = TimeRecord(fs, tau_s=tau)
        if self.time_record is not None:
            self.time_record.push(predictions.stamp_ns, predictions.floor, predictions.outputs)

    def _filter(self) -> None:
        """estimation.mode kalman: filter the record's predictions, write CSV and bag."""
        from npts_ros.estimation.offline import OPEN_LOOP_COLUMN, kalman_replay
        assert self.estimator is not None and self.bag is not None
        topic = str(self.settings.values()['estimation.npts_topic'])
        chunks = [c for stored, m in self.measured.items() if stored.lstrip('/') ==
                  topic.lstrip('/') for c in m.chunks]
        npts = ImuArrays.concatenate(chunks) if chunks else None
        result = kalman_replay(Predictions.concatenate(self.parts), npts, self.settings,
                               period_s=self.estimator.period_s, time_source=self.time_source)
        self.parts = [result.predictions] if len(result.predictions) else []
        self.estimation = result.summary
        self.csv = PredictedCsvWriter(self.out / PREDICTED_CSV,
                                      extra_columns=(OPEN_LOOP_COLUMN,))
        if len(result.predictions):
            p = result.predictions
            self._keep_record(p)
            self.csv.write(p.stamp_ns, p.floor, p.outputs, result.open_loop_neonate)
            self.bag.write_predictions(p)

    # --- the end ------------------------------------------------------------------------

    def finish(self, *, plots: bool, damage: BagDamagedError | None,
               failure: NptsError | None = None) -> ReplayResult:
        """
        Flush the estimator, close the files, then write metrics.json and the plots.

        A partial run's CSV ends with its reason and its bag says so in its metadata, before
        they are closed; metrics.json is written before the plots, so a second stop signal
        during the plots still leaves it.
        """
        try:
            return self._finish_outputs(plots=plots, damage=damage, failure=failure)
        finally:
            if isinstance(self.csv, OutputWorker):
                self.csv.stop()

    def _finish_outputs(self, *, plots: bool, damage: BagDamagedError | None,
                        failure: NptsError | None) -> ReplayResult:
        missing: str | None = None
        incomplete: str | None = None
        try:
            if self.estimator is None:
                if failure is not None:
                    raise failure
                if damage is not None:
                    msg = (f'{damage}; no sample of {self.floor_topic} was read before the '
                           'damage, nothing written')
                    raise BagError(msg)
                msg = f'no sample of {self.floor_topic} could be read from bag {self.reader.path}'
                raise BagError(msg)
            if failure is None:
                self._emit(self.estimator.flush())
            self.discrete.close()
            # the open-loop predictions, before a Kalman filter replaces them
            self.validation = validate_measured(
                list(self.measured.values()), Predictions.concatenate(self.parts),
                self.settings, period_s=self.estimator.period_s, time_source=self.time_source)
            if self.validation:
                self.warnings.extend(f'{w["text"]} (at {w["time_s"]:.1f} s)'
                                     for w in self.validation['warnings'])  # type: ignore
                for source, clock in self.validation['clock_offsets'].items():  # type: ignore
                    if clock['warning']:
                        topic = self.validation['topics'][source]  # type: ignore[index]
                        self.warnings.append(f'{topic}: {clock["warning"]}')
            if self.kalman:
                self._filter()
            if damage is None and self.stop_signal is None:
                missing = self._missing_messages()
            incomplete = self._incomplete(damage, failure, missing)
            if self.csv is not None and incomplete is not None:
                self.csv.mark_partial(incomplete)
            if self.bag is not None:
                self.bag.mark(incomplete)
        finally:
            if self.csv is not None:
                self.csv.close()
            if self.bag is not None:
                self.bag.close()
        metrics = self._metrics(damage, complete=incomplete is None)
        write_json(self.out / METRICS_JSON, metrics)
        paths = [self.out / PREDICTED_CSV, self.out / METRICS_JSON, self.out / BAG]
        if plots:
            paths.extend(self._figures(metrics))
        return ReplayResult(out=self.out, metrics=metrics, paths=tuple(paths),
                            error=self._error(metrics, damage, failure, missing),
                            stop_signal=self.stop_signal)

    def abandon(self, err: OSError) -> OutputError:
        """After a failed write (a full or read-only disk): discard the files being written,
        take back a ``metrics.json`` that would vouch for missing files, and return the one
        line naming the path and what was kept (:func:`npts_ros.atomic.disk_error`)."""
        for close in (getattr(self.csv, 'discard', None), getattr(self.csv, 'stop', None),
                      None if self.bag is None else self.bag.writer.abort):
            if close is not None:
                with contextlib.suppress(Exception):
                    close()
        metrics = self.out / METRICS_JSON
        with contextlib.suppress(OSError):
            metrics.unlink(missing_ok=True)     # before the figures: it must not claim them
            (self.out / BAG).rmdir()            # only if the aborted bag left it empty
        kept = sorted(p.name for p in self.out.iterdir()
                      if not p.name.startswith('.')) if self.out.is_dir() else []
        unfinished = BAG in kept and not (self.out / BAG / 'metadata.yaml').exists()
        described = ', '.join(f'{n} (unfinished: no metadata.yaml)' if n == BAG and unfinished
                              else n for n in kept)
        return disk_error(err, path=err.filename or f'in {self.out}', kept=(
            f'kept in {self.out}: {described}' if kept else f'nothing kept in {self.out}')
            + '; no metrics.json: no report claims completeness')

    def _figures(self, metrics: ReplayMetrics) -> list[Path]:
        """The PSD plots and report.html; with the output worker, drawn on the other core.

        The output worker draws the time figures of the rows it wrote (it has their
        decimated state: nothing is sent) and, in a fork of itself, the PSD plots, in about
        the same time (~0.6 s each for a 278 s, 1 kHz record); the PSD plots it could not
        draw are drawn here (its time figures' state is its own: without it, none).
        """
        worker = self.csv if isinstance(self.csv, OutputWorker) else None
        job = None if self._spectra is None else (
            plot_replay_psds, (self.out, self._spectra, self._measured_psd),
            {'floor_topic': self.floor_topic,
             'measured_topics': {m.key: m.topic for m in self.measured.values()}})
        if worker is not None:
            worker.draw_figures(metrics, TIME_FIGURES, job)
        done = worker.figures() if worker is not None else None
        figures, psd_plots = done if done is not None else (None, None)
        if psd_plots is None:
            psd_plots = [] if job is None else job[0](*job[1], **job[2])
        if figures is None:
            figures = replay_time_figures(metrics, self.time_record)
        return [*psd_plots, write_replay_report(self.out, metrics, figures, psd_plots)]

    def _incomplete(self, damage: BagDamagedError | None, failure: NptsError | None,
                    missing: str | None) -> str | None:
        """Note in the warnings why the report covers only part of the bag; the first reason."""
        reasons = []
        if self.stop_signal is not None:
            reasons.append(f'interrupted by {self.stop_signal.name} after {self.floor_read} '
                           f'samples of {self.floor_topic}: the report covers only those')
        if damage is not None:
            reasons.append(f'{damage}: the report covers the {self.floor_read} samples read '
                           'before the damage')
        if failure is not None:
            reasons.append(f'stopped: {failure}')
        if missing is not None:
            reasons.append(f'{missing}: the report covers the messages read')
        self.warnings.extend(reasons)
        return reasons[0] if reasons else None

    def _error(self, metrics: ReplayMetrics, damage: BagDamagedError | None,
               failure: NptsError | None, missing: str | None) -> NptsError | None:
        """The one-line error to report after the outputs were written, if any."""
        if failure is not None:       # not the bag's fault: the failure's own kind
            return type(failure)(f'{failure}; wrote the report of the samples processed '
                                 f'before it to {self.out}')
        if damage is not None:       # its reason, not its text: that repeats the counts
            return BagError(f'bag {damage.path} is damaged: {damage.reason}; wrote the report '
                            f'of the {self.floor_read} samples read before the damage to '
                            f'{self.out}')
        if missing is not None:
            return BagError(f'{missing}; wrote the report of the {self.floor_read} samples '
                            f'read to {self.out}')
        if not metrics.samples:
            return InputError(f'no prediction from the {self.floor_read} samples of '
                              f'{self.floor_topic}: see {self.out / METRICS_JSON} (health)')
        return None

    def _missing_messages(self) -> str | None:
        """Say so when fewer messages could be read than the bag's index lists."""
        for topic in [self.floor_topic, *self.measured]:
            listed = self.reader.topic(topic).message_count
            read = self.read_counts.get(topic, 0)
            if read < listed:
                return (f'bag {self.reader.path} is damaged: its index lists {listed} messages '
                        f'on {topic} but only {read} could be read')
        return None

    def _metrics(self, damage: BagDamagedError | None, *, complete: bool) -> ReplayMetrics:
        est = self.estimator
        assert est is not None and self.bag is not None
        assert self.time_info is not None
        health = est.health()
        mounting = self._mounting_info()
        summary = self.reader.summary
        record = self.record
        fs = health.rate_hz if math.isfinite(health.rate_hz) else record.stamp_rate_hz
        duration = record.duration_s
        modes = modal_analysis(self.params).natural_frequencies_hz
        channels = est.metrics()
        predicted = record.spectra(fs, float(np.max(modes)))
        self.warnings.extend(predicted.warnings)
        spectra = self._spectra = predicted.spectra

        def peak(row: int) -> float | None:
            return psd_peak_hz(spectra.f_hz, spectra.psd[row]) if spectra else None

        analysis = analyse_measured(
            list(self.measured.values()), Predictions.concatenate(self.parts), spectra,
            time_source=self.time_source,
            rotation=(None if self.settings.estimator.mounting_mode == 'auto'
                      else est.rotation))
        self._measured_psd = analysis.psds
        guidance = {k: g for k, g in est.guidance().items() if isinstance(g, HealthGuidance)}
        coverage = weighting_coverage(fs) if math.isfinite(fs) else None
        if coverage and below_preferred_rate(fs):
            self.warnings.append(
                f'at {fs:.1f} Hz the digital Wk weighting follows ISO 2631-1 Annex A within '
                f'0.5 dB only up to {coverage.accurate_to_hz:.1f} Hz (Nyquist '
                f'{coverage.nyquist_hz:.1f} Hz): a_w, MTVV and VDV miss content above that; '
                f'prefer IMU rates >= {ISO_PREFERRED_RATE_HZ:g} Hz for ISO figures (a rate within '
                f'{RATE_TOLERANCE:.0%} below counts as {ISO_PREFERRED_RATE_HZ:g} Hz)')
        return ReplayMetrics(
            sample_rate_hz=fs, samples=record.samples,
            skipped_samples=health.skipped,
            implausible_samples=sum(n for reason, n in health.bad.items()
                                    if 'implausible' in reason),
            duration_s=duration, parameters=self.params,
            floor=ChannelMetrics(channels['floor'], peak(0)),
            npts=ChannelMetrics(channels['npts'], peak(1)),
            neonate=ChannelMetrics(channels['neonate'], peak(3)),
            npts_pitch=PitchMetrics(
                rms=record.pitch_rms, peak=record.pitch_peak,
                psd_peak_hz=peak(2)),
            psd=predicted.info,
            measured=analysis.measured or None,
            comparison=analysis.comparison if analysis.measured else None,
            estimation=self.estimation,
            validation=self.validation,
            exposure_indices=self._exposure_indices(channels, guidance, duration),
            health=health, events=tuple(self.events), events_total=self.events_total,
            discrete_events=DiscreteEvents(
                note=_DISCRETE_NOTE, channels=EVENT_CHANNELS, settings=self.discrete.settings,
                total=self.discrete.total, kept_max=_EVENTS_KEPT,
                events=tuple(self.discrete.events)),
            mounting=mounting, time_source=self.time_info, iso_weighting=coverage,
            input_stage=health.stamps, settings=self.settings.values(),
            model=ModelInfo(tuple(modes.tolist()), est.config.gravity_cutoff_hz,
                            est.config.hold,
                            parameters_source=parameters_source(self.params, self._params_file),
                            parameters_file=self._params_file,
                            surge_moment=est.config.surge_moment),
            input=InputInfo(
                bag=str(self.reader.path), storage=summary.storage,
                ros_distro=summary.ros_distro, floor_topic=self.floor_topic,
                floor_messages=self.reader.topic(self.floor_topic).message_count,
                floor_samples_read=self.floor_read,
                measured_topics={m.key: m.topic for m in self.measured.values()},
                damage=str(damage) if damage else summary.damage, notes=tuple(summary.notes),
                synthetic=synthetic_statement(summary.custom_data)),
            output=OutputInfo(
                predicted_csv=PREDICTED_CSV, csv_columns=CSV_COLUMNS, bag=BAG,
                bag_topics=self.bag.message_counts, bag_note=_BAG_NOTE,
                plots=tuple(PLOTS.values()) if spectra is not None else ()),
            complete=complete, interrupted=self.stop_signal is not None,
            interrupted_by=self.stop_signal.name if self.stop_signal is not None else None,
            warnings=tuple(self.warnings) + self._input_warnings(health))

    @property
    def _params_file(self) -> str | None:
        """The params file the settings came from (None: the defaults, no file)."""
        source = self.settings.source
        return source if source != NODE_NAME and Path(source).is_file() else None

    def _exposure_indices(self, channels: dict[str, WbvMetrics],
                          guidance: dict[str, HealthGuidance],
                          duration_s: float) -> ExposureIndices:
        """
        The zones for the stated exposure (``metrics.exposure_s`` > 0) or, without one, for
        the transport as recorded; with a stated one that differs, the as-recorded zones too.
        """
        stated = self.settings.estimator.exposure_s
        neonate = channels.get('neonate')
        if neonate is not None and neonate.duration_s > 0.0:
            duration_s = neonate.duration_s             # the span the figures cover
        exposure = exposure_for(stated, duration_s)
        extrapolated = any(g.extrapolated for g in guidance.values()) if guidance else (
            stated > 0.0)
        as_recorded = None
        if stated > 0.0 and extrapolated:
            as_recorded = {c: health_guidance(m, m.duration_s) for c, m in channels.items()
                           if c in guidance and m.duration_s > 0.0}
        return ExposureIndices(EXPOSURE_INDEX_NOTE, exposure, guidance,
                               basis='stated' if stated > 0.0 else 'as_recorded',
                               record_s=duration_s, extrapolated=extrapolated,
                               as_recorded=as_recorded)

    def _input_warnings(self, health: Health) -> tuple[str, ...]:
        """What the input stage refused or noticed on the floor IMU, one line each."""
        lines = [e for e in self.events if 'from the vehicle up axis' in e or 'too low' in e]
        if health.bad:
            reasons = ', '.join(f'{n} {reason}' for reason, n in sorted(health.bad.items()))
            lines.append(f'{sum(health.bad.values())} samples of {self.floor_topic} refused by '
                         f'the input stage ({reasons}): skipped, never in the model')
        return tuple(lines)


def _rows(rotation: NDArray[np.float64]) -> tuple[tuple[float, float, float], ...]:
    """A (3, 3) rotation as a tuple of row tuples (JSON- and config-ready)."""
    return tuple((float(x), float(y), float(z)) for x, y, z in rotation.tolist())
