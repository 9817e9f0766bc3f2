"""
``replay``: run a recorded floor IMU through the estimator offline (report), or publish it live.

Offline (``replay BAG -o OUT``) the bag is streamed in chunks through one
:class:`~npts_ros.estimator.Estimator`, the same pipeline the live node runs, and the output
folder of ARCHITECTURE.md is written: ``predicted.csv``, ``metrics.json``, ``bag/`` (rosbag2,
mcap: the input IMU topics and the predicted ``npts/accel``, ``neonate/accel``) and the PSD
plots of the paper's Figs. 6-8 (predicted vs measured when ``npts/imu``/``neonate/imu``
exist). Live (``replay BAG --live``) the bag's topics are published with their recorded QoS
and ``/clock`` by :mod:`npts_ros.tools.live` (imported only then: offline needs no rclpy).

Decisions the report states in ``metrics.json``:

* sample times: the header stamps, unless they are all zero or mostly not increasing (then
  the bag receive times, with a warning); a header clock far from the bag clock (simulation
  time) is noted, not corrected (``--time-source`` forces either);
* mounting: identity unless ``--mounting ROLL,PITCH,YAW`` (radians, or degrees with a
  ``deg`` suffix, URDF ``rpy`` convention) or ``--mounting auto`` (roll and pitch from the
  mean specific force of each IMU topic's first chunk, yaw 0); a floor IMU whose gravity is
  not on +z after the mounting is warned about;
* spectra: whole-record Welch PSDs (:func:`npts_ros.report.record_psd`) with the paper's
  1000-point segments, or ``samples // 4`` for short records; when the Nyquist frequency is
  below the model's highest natural frequency no spectrum or PSD peak is given, because the
  record cannot contain the band where the NPTS and the neonate respond.

Bad bags end with one line and exit status 2 (:class:`~npts_ros.errors.NptsError`); a
damaged bag first gets the report of what was read before the damage. Ctrl-C stops after
the current chunk, writes the report of what was processed (a readable ``bag/``) and exits
with 130.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
import shutil
import signal
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TextIO

import numpy as np
from numpy.typing import NDArray

from npts_ros.bag.errors import BagDamagedError
from npts_ros.bag.reader import BagReader
from npts_ros.bag.summary import StampCheck
from npts_ros.bag.writer import BagWriter
from npts_ros.errors import BagError, InputError, NptsError, ParameterError
from npts_ros.estimator import Estimator, EstimatorConfig, Predictions
from npts_ros.imu import GRAVITY_CUTOFF_HZ, estimate_mounting, mounting_rotation, remove_gravity
from npts_ros.imu.samples import NS_PER_S, ImuArrays
from npts_ros.msgs.cdr import accel_stamped_cdr
from npts_ros.msgs.topics import (
    ACCEL_STAMPED_TYPE,
    FLOOR_OUT_TOPIC,
    IMU_TYPE,
    NEONATE_IMU_TOPIC,
    NEONATE_OUT_TOPIC,
    NPTS_IMU_TOPIC,
    NPTS_OUT_TOPIC,
    OUTPUT_FRAME_ID,
)
from npts_ros.vibration import EXPOSURE_INDEX_NOTE, wbv_metrics, weighting_filter
from npts_ros.physics.model import modal_analysis
from npts_ros.config import load_parameters
from npts_ros.physics.params import PAPER_PARAMETERS, PARAMETER_INFO, NptsParameters
from npts_ros.vibration.weighting import weighting_coverage
from npts_ros.report import (
    COMPARISON_BAND_HZ,
    CSV_COLUMNS,
    CSV_UNITS,
    PredictedCsvWriter,
    PsdCurve,
    RecordPsd,
    choose_nperseg,
    contiguous_runs,
    log_psd_rmse_db,
    pitch_acc_psd_from_rate,
    plot_psd,
    psd_peak_hz,
    record_psd,
    write_json,
)

#: Plot files and what they show (the paper's Figs. 6, 7, 8).
PLOTS = {
    'npts_vertical': 'psd_npts_vertical.png',
    'npts_pitch': 'psd_npts_pitch.png',
    'neonate_vertical': 'psd_neonate_vertical.png',
}
#: Gravity further than this from the vehicle's +z after the mounting is warned about, deg.
TILT_WARNING_DEG = 10.0
#: Right end of the plots' frequency axis, Hz (or Nyquist, if lower).
PLOT_MAX_HZ = 50.0
#: Larger magnitudes are no measurement (IMU full scales are 2-32 g, 4-35 rad/s), m/s^2.
MAX_SPECIFIC_FORCE_MPS2 = 1000.0
#: ... rad/s.
MAX_ANGULAR_VELOCITY_RAD_S = 1000.0
#: Bags with at least this many IMU messages get a progress bar.
PROGRESS_MIN_MESSAGES = 20_000

_MEASURED = {NPTS_IMU_TOPIC: 'npts', NEONATE_IMU_TOPIC: 'neonate'}
_EVENTS_KEPT = 100
_CHANNEL_PSD = ('floor_z_acc', 'npts_z_acc', 'npts_pitch_acc', 'neonate_z_acc')


# --- command line -----------------------------------------------------------------------

def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the ``replay`` options (offline report and ``--live``)."""
    parser.add_argument('bag', help='rosbag2 folder, .mcap/.db3 file or ROS 1 .bag file')
    parser.add_argument('-o', '--output', metavar='OUT',
                        help='output folder of the offline report (created)')
    parser.add_argument('--imu-topic', metavar='T',
                        help='floor IMU topic (default: floor/imu, else the only Imu topic)')
    parser.add_argument('--params', metavar='FILE',
                        help="ROS 2 params file with model.* (default: the paper's)")
    parser.add_argument('--mounting', default='0,0,0', metavar='auto|ROLL,PITCH,YAW',
                        help='sensor orientation in the vehicle frame, radians (or NNdeg), '
                             'URDF rpy convention; auto = from gravity (default 0,0,0)')
    parser.add_argument('--time-source', choices=('auto', 'header', 'bag'), default='auto',
                        help='sample times: header stamps, bag receive times, or auto '
                             '(header unless all zero / not increasing)')
    parser.add_argument('--no-plots', action='store_true', help='skip the PSD plots')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace the files of an earlier replay in OUT')
    parser.add_argument('--chunk-size', type=int, default=10_000, metavar='N',
                        help='IMU samples read per chunk (default 10000)')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    live = parser.add_argument_group('live publishing (--live)')
    live.add_argument('--live', action='store_true',
                      help='publish the bag on ROS 2 instead of writing a report')
    live.add_argument('--rate', type=float, default=1.0, metavar='X',
                      help='playback speed factor (default 1.0)')
    live.add_argument('--loop', action='store_true', help='play the bag again and again')
    live.add_argument('--topics', nargs='+', metavar='T',
                      help='topics to publish (default: every topic of a known type)')
    live.add_argument('--remap', action='append', default=[], metavar='FROM:=TO',
                      help='publish topic FROM as TO (repeatable), e.g. /imu/data:=floor/imu')
    live.add_argument('--clock-hz', type=float, default=100.0, metavar='HZ',
                      help='/clock publication rate, Hz of wall time (default 100; 0: off)')
    live.add_argument('--wait-for', action='append', default=[], metavar='TOPIC',
                      help='wait until TOPIC (published name) has a subscriber (repeatable)')
    live.add_argument('--wait-timeout', type=float, default=30.0, metavar='S',
                      help='give up waiting for subscribers after S seconds (default 30)')
    live.add_argument('--delay', type=float, default=0.0, metavar='S',
                      help='sleep S seconds after the publishers are created (default 0)')


def run(args: argparse.Namespace) -> int:
    """Run the offline report or, with ``--live``, the live publisher."""
    if args.live:
        from npts_ros.tools import live
        return live.run(args)
    if not args.output:
        raise ParameterError('offline replay needs -o OUT (or --live to publish the bag)')
    params = load_parameters(args.params) if args.params else PAPER_PARAMETERS
    result = replay_offline(
        args.bag, args.output, imu_topic=args.imu_topic, params=params,
        mounting=parse_mounting(args.mounting), time_source=args.time_source,
        plots=not args.no_plots, overwrite=args.overwrite, chunk_size=args.chunk_size,
        progress=None if args.quiet else sys.stderr)
    print(result.summary_text())
    if result.error is not None:
        raise result.error
    if result.interrupted:
        raise KeyboardInterrupt
    return 0


def parse_mounting(text: str) -> str | tuple[float, float, float]:
    """
    ``'auto'`` or ``ROLL,PITCH,YAW`` in radians (a value may end in ``deg`` for degrees).

    :raises ParameterError: not three finite numbers.
    """
    if text.strip().lower() == 'auto':
        return 'auto'
    parts = [p.strip() for p in text.split(',')]
    if len(parts) != 3:
        raise ParameterError(f"--mounting must be 'auto' or ROLL,PITCH,YAW, got {text!r}")
    angles = []
    for part in parts:
        match = re.fullmatch(r'([-+0-9.eE]+)\s*(deg)?', part)
        try:
            value = float(match.group(1)) if match else math.nan
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise ParameterError(f'--mounting value {part!r} is not a number (radians, or '
                                 f"degrees with 'deg'), in {text!r}")
        angles.append(math.radians(value) if match and match.group(2) else value)
    return (angles[0], angles[1], angles[2])


# --- offline replay ---------------------------------------------------------------------

@dataclasses.dataclass
class ReplayResult:
    """
    What an offline replay wrote and found.

    ``metrics`` is the metrics.json document; ``paths`` the files written; ``error`` the
    error to report after writing (a damaged bag), ``interrupted`` True after Ctrl-C.
    """

    out: Path
    metrics: dict[str, object]
    paths: list[Path]
    error: NptsError | None = None
    interrupted: bool = False

    def summary_text(self) -> str:
        """The short end-of-run summary printed on stdout."""
        m = self.metrics
        lines = [f"replay: {m['input']['bag']} -> {self.out}"]  # type: ignore[index]
        time_note = m['time_source']['used']  # type: ignore[index]
        lines.append(
            f"  {m['input']['floor_topic']}: {m['samples']} samples used, "  # type: ignore[index]
            f"{m['skipped_samples']} skipped, {_fmt(m['sample_rate_hz'], '.3f')} Hz, "
            f"{_fmt(m['duration_s'], '.2f')} s (sample times: {time_note})")
        aw = ', '.join(f"{name} {_fmt(m[key]['a_w'], '.3f')}"  # type: ignore[index]
                       for key, name in (('neonate', 'neonate'), ('npts', 'NPTS'),
                                         ('floor', 'floor')))
        lines.append(f'  a_w (ISO 2631-1 Wk, exposure index) m/s^2: {aw}')
        peaks = ', '.join(f"{key} {_fmt(m[key]['psd_peak_hz'], '.2f')}"  # type: ignore[index]
                          for key in ('floor', 'npts', 'npts_pitch', 'neonate'))
        lines.append(f'  PSD peak Hz: {peaks}')
        reason = m['psd'].get('reason')  # type: ignore[attr-defined]
        if reason and not any(reason in w for w in m['warnings']):  # type: ignore[attr-defined]
            lines.append(f'  spectra: {reason}')
        for key, item in m.get('comparison', {}).items():  # type: ignore[attr-defined]
            if isinstance(item, dict):
                lines.append(f"  measured vs predicted {key}: PSD RMSE "
                             f"{_fmt(item.get('psd_rmse_db'), '.2f')} dB "
                             f'({COMPARISON_BAND_HZ[0]}-{COMPARISON_BAND_HZ[1]} Hz)')
        for warning in m['warnings']:  # type: ignore[attr-defined]
            lines.append(f'  warning: {warning}')
        lines.append('wrote:')
        lines.extend(f'  {p}' for p in self.paths)
        return '\n'.join(lines)


def replay_offline(bag: str | Path, out: str | Path, *, imu_topic: str | None = None,
                   params: NptsParameters = PAPER_PARAMETERS,
                   mounting: str | tuple[float, float, float] = (0.0, 0.0, 0.0),
                   time_source: str = 'auto', plots: bool = True, overwrite: bool = False,
                   chunk_size: int = 10_000, progress: TextIO | None = None) -> ReplayResult:
    """
    Replay ``bag`` through one :class:`~npts_ros.estimator.Estimator` and write ``out``.

    :param bag: rosbag2 folder, .mcap/.db3 file, or ROS 1 .bag.
    :param out: output folder (created; see ARCHITECTURE.md for its files).
    :param imu_topic: floor IMU topic (default: chosen by :meth:`BagReader.find_imu_topic`).
    :param params: model parameters.
    :param mounting: ``'auto'`` or (roll, pitch, yaw) radians, vehicle_from_sensor.
    :param time_source: ``'auto'``, ``'header'`` or ``'bag'``.
    :param plots: write the PSD plots.
    :param overwrite: replace an earlier replay's files in ``out``.
    :param chunk_size: samples per chunk read.
    :param progress: stream for the progress bar (None: none).
    :raises BagError: bad bag (before anything is written).
    :returns: the result; a damaged bag is reported in ``result.error`` after writing.
    """
    if time_source not in ('auto', 'header', 'bag'):
        raise ParameterError(f"time_source must be 'auto', 'header' or 'bag', got "
                             f'{time_source!r}')
    out = Path(out)
    with BagReader(bag) as reader:
        floor_topic = reader.find_imu_topic(imu_topic)
        measured = {name: stored for name, stored in reader.measured_imu_topics().items()
                    if stored != floor_topic}
        floor_info = reader.topic(floor_topic)
        source, time_notes = _choose_time_source(time_source, floor_info.stamps, floor_topic,
                                                 reader.path)
        _check_rate(floor_info.stamps, floor_topic, reader.path, params, source)
        _check_output(out, overwrite=overwrite)
        session = _Session(reader=reader, out=out, params=params, mounting=mounting,
                           floor_topic=floor_topic, measured=measured, time_source=source)
        session.warnings.extend(time_notes)
        session.time_info = {'requested': time_source, 'used': source,
                             'stamp_check': _stamp_check_dict(floor_info.stamps)}
        topics = [floor_topic, *measured.values()]
        total = sum(reader.topic(t).message_count for t in topics)
        bar = _Progress(progress, total) if progress and total >= PROGRESS_MIN_MESSAGES else None
        damage: BagDamagedError | None = None
        failure: NptsError | None = None
        with _deferred_interrupt() as interrupt:
            try:
                for chunk in reader.iter_imu(topics, chunk_size=chunk_size):
                    session.add(chunk)
                    if bar:
                        bar.update(len(chunk))
                    if interrupt.requested:
                        session.interrupted = True
                        break
            except BagDamagedError as exc:
                damage = exc
            except NptsError as exc:        # e.g. the rate dropped below what Wk can realise
                failure = exc
            finally:
                if bar:
                    bar.close()
            result = session.finish(plots=plots, damage=damage, failure=failure)
    return result


class _Interrupt:
    """Flag set by the first SIGINT (the loop stops after the chunk in hand)."""

    requested = False


@contextmanager
def _deferred_interrupt() -> Iterator[_Interrupt]:
    """
    Turn the first Ctrl-C into a flag, so the outputs are closed between chunks.

    A second Ctrl-C raises KeyboardInterrupt at once (the bag writer still closes in its
    ``finally``). Only in the main thread, where Python delivers signals.
    """
    flag = _Interrupt()

    def handler(signum: int, frame: object) -> None:
        if flag.requested:
            raise KeyboardInterrupt
        flag.requested = True

    try:
        previous = signal.signal(signal.SIGINT, handler)
    except ValueError:          # not the main thread: leave Python's default in place
        yield flag
        return
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


class _Progress:
    """A plain-text progress bar on stderr: messages read against the bag's count."""

    def __init__(self, stream: TextIO, total: int) -> None:
        self._stream, self._total, self._done = stream, max(total, 1), 0
        self._tty = bool(getattr(stream, 'isatty', lambda: False)())
        self._last_step = -1
        self._start = time.monotonic()

    def update(self, count: int) -> None:
        self._done += count
        fraction = min(self._done / self._total, 1.0)
        step = int(fraction * (100 if self._tty else 10))
        if step == self._last_step:
            return
        self._last_step = step
        width = 30
        bar = '#' * int(fraction * width) + '-' * (width - int(fraction * width))
        text = (f'replay [{bar}] {100 * fraction:5.1f} % ({self._done}/{self._total} '
                f'messages, {time.monotonic() - self._start:.0f} s)')
        self._stream.write(('\r' + text) if self._tty else text + '\n')
        self._stream.flush()

    def close(self) -> None:
        if self._tty:
            self._stream.write('\n')
            self._stream.flush()


def _check_output(out: Path, *, overwrite: bool) -> None:
    """Refuse to mix two replays in one folder unless asked to overwrite."""
    old = [out / 'bag', out / 'predicted.csv', out / 'metrics.json',
           *(out / name for name in PLOTS.values())]
    present = [p for p in old if p.exists()]
    if present and not overwrite:
        names = ', '.join(p.name for p in present)
        raise BagError(f'output folder {out} already holds a replay ({names}): choose another '
                       '-o or pass --overwrite')
    if out.exists() and not out.is_dir():
        raise BagError(f'output {out} exists and is not a folder')
    for path in present:
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()


def _choose_time_source(requested: str, stamps: StampCheck | None, topic: str,
                        bag: Path) -> tuple[str, list[str]]:
    """Header stamps or bag receive times, with the warning the choice deserves."""
    notes: list[str] = []
    if stamps is None:
        return ('header' if requested == 'auto' else requested), notes
    if requested == 'header' and stamps.header_stamps_zero:
        raise BagError(f'header stamps of {topic} in bag {bag} are all zero: use '
                       '--time-source bag (or auto)')
    source = stamps.time_source if requested == 'auto' else requested
    if source == 'bag':
        if stamps.header_stamps_zero:
            notes.append(f'header stamps of {topic} are all zero (the driver did not set them): '
                         'sample times are the bag receive times, which include transport '
                         'jitter')
        elif requested == 'auto':
            notes.append(f'{stamps.header_nonincreasing_steps} of the first '
                         f'{stamps.messages_checked} header stamps of {topic} do not increase: '
                         'sample times are the bag receive times')
    elif math.isfinite(stamps.header_minus_bag_s) and abs(stamps.header_minus_bag_s) > 1.0:
        notes.append(f'header stamps of {topic} run on another clock than the bag receive times '
                     f'(median header - bag = {stamps.header_minus_bag_s:.3f} s, e.g. '
                     'simulation time): sample times are the header stamps')
    return source, notes


def _check_rate(stamps: StampCheck | None, topic: str, bag: Path, params: NptsParameters,
                source: str) -> None:
    """
    Refuse, in one line, a floor IMU too slow for the model or for ISO 2631-1 Wk.

    Below twice the model's highest natural frequency the record cannot contain the band
    where the NPTS and the neonate respond (a 10 Hz IMU, Nyquist 5 Hz, cannot show the 9 Hz
    mode); the estimator's Wk meters need the weighting's corners below 0.9 Nyquist.
    """
    if stamps is None or not math.isfinite(stamps.rate_hz):
        return
    fs = stamps.rate_hz
    modes = modal_analysis(params).natural_frequencies_hz
    times = ('header stamps' if source == 'header' else
             'bag receive times' + ('; the header stamps are all zero'
                                    if stamps.header_stamps_zero else ''))
    problems = []
    if fs / 2.0 <= float(np.max(modes)):
        problems.append(
            f'the Nyquist frequency {fs / 2.0:.2f} Hz lies below the model\'s natural '
            f'frequencies ({np.min(modes):.2f}-{np.max(modes):.2f} Hz), so the record cannot '
            'contain the band where the stretcher and the neonate respond (e.g. the ~9 Hz '
            'mode) and a spectrum would mislead')
    try:
        weighting_filter(fs, weighting='k')
    except ParameterError as exc:
        problems.append(f'ISO 2631-1 Wk cannot be realised ({exc})')
    if problems:
        raise BagError(f'cannot replay {topic} of bag {bag}: its sample rate is {fs:.2f} Hz '
                       f'({times}); ' + '; '.join(problems) + '; nothing written')


def _stamp_check_dict(stamps: StampCheck | None) -> dict[str, object] | None:
    return None if stamps is None else dataclasses.asdict(stamps)


class _BagTimes:
    """Bag receive times of the fed samples, to stamp each prediction's output message."""

    def __init__(self) -> None:
        self._times = np.empty(0, np.int64)
        self._bag = np.empty(0, np.int64)

    def feed(self, times_ns: NDArray[np.int64], bag_ns: NDArray[np.int64]) -> None:
        self._times = np.concatenate([self._times, times_ns])
        self._bag = np.concatenate([self._bag, bag_ns])

    def match(self, stamps_ns: NDArray[np.int64]) -> NDArray[np.int64]:
        """Bag times of predictions (an in-order subsequence of the fed samples)."""
        n = len(stamps_ns)
        if n <= len(self._times) and np.array_equal(self._times[:n], stamps_ns):
            used = n
            bag = self._bag[:n]
        else:
            positions = []
            j = 0
            times = self._times.tolist()
            for stamp in stamps_ns.tolist():
                while times[j] != stamp:
                    j += 1
                positions.append(j)
                j += 1
            bag = self._bag[positions]
            used = j
        self._times, self._bag = self._times[used:], self._bag[used:]
        return bag


@dataclasses.dataclass
class _Measured:
    """A measured IMU topic (npts/imu or neonate/imu), kept whole for its PSD."""

    key: str
    topic: str
    chunks: list[ImuArrays] = dataclasses.field(default_factory=list)


class _Session:
    """One offline replay: estimator, writers and the accumulated record."""

    def __init__(self, *, reader: BagReader, out: Path, params: NptsParameters,
                 mounting: str | tuple[float, float, float], floor_topic: str,
                 measured: dict[str, str], time_source: str) -> None:
        self.reader, self.out, self.params = reader, out, params
        self.mounting_request = mounting
        self.floor_topic, self.time_source = floor_topic, time_source
        self.measured = {stored: _Measured(_MEASURED[name], stored)
                         for name, stored in measured.items()}
        self.warnings: list[str] = [f'bag: {note}' for note in reader.summary.notes]
        self.time_info: dict[str, object] = {}
        self.interrupted = False
        self.estimator: Estimator | None = None
        self.mounting_info: dict[str, object] = {}
        self.rotation: NDArray[np.float64] | None = None
        self.csv: PredictedCsvWriter | None = None
        self.bag: BagWriter | None = None
        self.bag_times = _BagTimes()
        self.parts: list[Predictions] = []
        self.events: list[str] = []
        self.events_total = 0
        self.floor_read = 0
        self.pending_measured: list[ImuArrays] = []
        self._spectra: RecordPsd | None = None
        self.read_counts: dict[str, int] = {}
        self.implausible: dict[str, int] = {}
        self._measured_psd: dict[str, RecordPsd] = {}

    # --- streaming ----------------------------------------------------------------------

    def add(self, chunk: ImuArrays) -> None:
        self.read_counts[chunk.topic] = self.read_counts.get(chunk.topic, 0) + len(chunk)
        if chunk.topic == self.floor_topic:
            self.floor_read += len(chunk)
        chunk = self._plausible(chunk)
        if chunk.topic != self.floor_topic:
            self.measured[chunk.topic].chunks.append(chunk)
            if self.bag is None:
                self.pending_measured.append(chunk)
            else:
                self._write_imu('/' + _key_topic(self.measured[chunk.topic].key), chunk)
            return
        if self.estimator is None:
            self._start(chunk)
        assert self.estimator is not None and self.csv is not None
        times = chunk.time_ns(self.time_source)  # type: ignore[arg-type]
        self.bag_times.feed(times, chunk.receive_time_ns)
        self._write_imu(FLOOR_OUT_TOPIC, chunk)
        self._emit(self.estimator.process(times, chunk.linear_acceleration,
                                          chunk.angular_velocity))

    def _plausible(self, chunk: ImuArrays) -> ImuArrays:
        """Drop samples no IMU can produce (corrupted bytes), counting and noting them."""
        bad = ((np.abs(chunk.linear_acceleration) > MAX_SPECIFIC_FORCE_MPS2).any(axis=1)
               | (np.abs(chunk.angular_velocity) > MAX_ANGULAR_VELOCITY_RAD_S).any(axis=1))
        if not bad.any():
            return chunk
        count = int(np.count_nonzero(bad))
        if chunk.topic not in self.implausible:
            first = chunk.first_index + int(np.argmax(bad))
            self.warnings.append(
                f'message {first} of {chunk.topic} (and others, counted in '
                f'implausible_samples) holds values no IMU measures (|specific force| > '
                f'{MAX_SPECIFIC_FORCE_MPS2:g} m/s^2 or |angular velocity| > '
                f'{MAX_ANGULAR_VELOCITY_RAD_S:g} rad/s): corrupted data, skipped')
        self.implausible[chunk.topic] = self.implausible.get(chunk.topic, 0) + count
        keep = np.flatnonzero(~bad)
        fields = {f.name: getattr(chunk, f.name)[keep] for f in dataclasses.fields(chunk)
                  if isinstance(getattr(chunk, f.name), np.ndarray)}
        return dataclasses.replace(chunk, **fields)

    def _start(self, chunk: ImuArrays) -> None:
        """First floor chunk: mounting, estimator, output files."""
        if self.mounting_request == 'auto':
            estimate = estimate_mounting(chunk.linear_acceleration)
            self.rotation = estimate.rotation
            self.mounting_info = {
                'mode': 'auto', 'roll_rad': estimate.roll_rad, 'pitch_rad': estimate.pitch_rad,
                'yaw_rad': estimate.yaw_rad, 'estimated_from_samples': estimate.samples,
                'gravity_mps2': estimate.gravity_mps2,
                'residual_rms_mps2': estimate.residual_rms_mps2, 'summary': estimate.summary()}
        else:
            roll, pitch, yaw = self.mounting_request  # type: ignore[misc]
            self.rotation = mounting_rotation(roll, pitch, yaw)
            self.mounting_info = {'mode': 'given', 'roll_rad': roll, 'pitch_rad': pitch,
                                  'yaw_rad': yaw}
        tilt = _gravity_tilt_deg(self.rotation, chunk.linear_acceleration)
        self.mounting_info['rotation'] = self.rotation.tolist()
        self.mounting_info['gravity_from_up_deg'] = tilt
        self.mounting_info['applies_to'] = [self.floor_topic, *self.measured]
        if self.mounting_request != 'auto' and tilt > TILT_WARNING_DEG:
            mean = np.round(chunk.linear_acceleration.mean(axis=0), 3).tolist()
            self.warnings.append(
                f'gravity is not on +z of the vehicle frame: the mean specific force of '
                f'{self.floor_topic} (first {len(chunk)} samples, {mean} m/s^2) is {tilt:.1f} '
                'deg from up after the mounting, so the vertical input is wrong; pass '
                '--mounting auto or ROLL,PITCH,YAW')
        config = EstimatorConfig(mounting=tuple(map(tuple, self.rotation.tolist())))
        self.estimator = Estimator(self.params, config)
        self.out.mkdir(parents=True, exist_ok=True)
        self.csv = PredictedCsvWriter(self.out / 'predicted.csv')
        self.bag = BagWriter(self.out / 'bag')
        self.bag.add_topic(FLOOR_OUT_TOPIC, IMU_TYPE)
        for item in self.measured.values():
            self.bag.add_topic('/' + _key_topic(item.key), IMU_TYPE)
        self.bag.add_topic(NPTS_OUT_TOPIC, ACCEL_STAMPED_TYPE)
        self.bag.add_topic(NEONATE_OUT_TOPIC, ACCEL_STAMPED_TYPE)
        for pending in self.pending_measured:
            self._write_imu('/' + _key_topic(self.measured[pending.topic].key), pending)
        self.pending_measured.clear()

    def _write_imu(self, topic: str, chunk: ImuArrays) -> None:
        """Copy IMU samples with their header stamps set to the sample times used."""
        assert self.bag is not None
        times = chunk.time_ns(self.time_source)  # type: ignore[arg-type]
        self.bag.write_imu(topic, dataclasses.replace(chunk, header_stamp_ns=times))

    def _emit(self, predictions: Predictions) -> None:
        assert self.csv is not None and self.bag is not None
        self.events_total += len(predictions.events)
        room = _EVENTS_KEPT - len(self.events)
        self.events.extend(predictions.events[:max(room, 0)])
        if not len(predictions):
            return
        self.parts.append(predictions)
        self.csv.write(predictions.stamp_ns, predictions.floor, predictions.outputs)
        bag_ns = self.bag_times.match(predictions.stamp_ns)
        zeros = np.zeros(len(predictions))
        out = predictions.outputs
        self.bag.write_many(NPTS_OUT_TOPIC, bag_ns, accel_stamped_cdr(
            predictions.stamp_ns, np.column_stack([zeros, zeros, out[:, 0]]),
            np.column_stack([zeros, out[:, 1], zeros]), frame_id=OUTPUT_FRAME_ID))
        self.bag.write_many(NEONATE_OUT_TOPIC, bag_ns, accel_stamped_cdr(
            predictions.stamp_ns, np.column_stack([zeros, zeros, out[:, 2]]),
            np.zeros((len(out), 3)), frame_id=OUTPUT_FRAME_ID))

    # --- the end ------------------------------------------------------------------------

    def finish(self, *, plots: bool, damage: BagDamagedError | None,
               failure: NptsError | None = None) -> ReplayResult:
        """Flush the estimator, close the files, compute spectra, write metrics and plots."""
        try:
            if self.estimator is None:
                if failure is not None:
                    raise failure
                if damage is not None:
                    raise BagError(f'{damage}; no sample of {self.floor_topic} was read before '
                                   'the damage, nothing written')
                raise BagError(f'no sample of {self.floor_topic} could be read from bag '
                               f'{self.reader.path}')
            if failure is None:
                self._emit(self.estimator.flush())
        finally:
            if self.csv is not None:
                self.csv.close()
            if self.bag is not None:
                self.bag.close()
        assert self.estimator is not None
        if self.interrupted:
            self.warnings.append(f'interrupted by the user after {self.floor_read} samples of '
                                 f'{self.floor_topic}: the report covers only those')
        if damage is not None:
            self.warnings.append(f'{damage}: the report covers the {self.floor_read} samples '
                                 'read before the damage')
        if failure is not None:
            self.warnings.append(f'stopped: {failure}')
        missing = self._missing_messages() if damage is None and not self.interrupted else None
        if missing is not None:
            self.warnings.append(f'{missing}: the report covers the messages read')
        metrics = self._metrics(damage)
        paths = [self.out / 'predicted.csv', self.out / 'metrics.json', self.out / 'bag']
        if plots and self._spectra is not None:
            paths.extend(self._plots())
        write_json(self.out / 'metrics.json', metrics)
        error: NptsError | None = None
        if failure is not None:
            error = BagError(f'{failure}; wrote the report of the samples processed before it '
                             f'to {self.out}')
        elif damage is not None:
            error = BagError(f'{damage}; wrote the report of the {self.floor_read} samples read '
                             f'before the damage to {self.out}')
        elif missing is not None:
            error = BagError(f'{missing}; wrote the report of the {self.floor_read} samples '
                             f'read to {self.out}')
        elif not metrics['samples']:
            error = InputError(f'no prediction from the {self.floor_read} samples of '
                               f'{self.floor_topic}: see {self.out / "metrics.json"} (health)')
        return ReplayResult(out=self.out, metrics=metrics, paths=paths, error=error,
                            interrupted=self.interrupted)

    def _missing_messages(self) -> str | None:
        """Say so when fewer messages could be read than the bag's index lists."""
        for topic in [self.floor_topic, *self.measured]:
            listed = self.reader.topic(topic).message_count
            read = self.read_counts.get(topic, 0)
            if read < listed:
                return (f'bag {self.reader.path} is damaged: its index lists {listed} messages '
                        f'on {topic} but only {read} could be read')
        return None

    def _metrics(self, damage: BagDamagedError | None) -> dict[str, object]:
        est = self.estimator
        assert est is not None and self.rotation is not None
        health = est.health()
        summary = self.reader.summary
        pred = Predictions.concatenate(self.parts)
        fs = _stamp_rate_hz(pred.stamp_ns)
        duration = (float(pred.stamp_ns[-1] - pred.stamp_ns[0]) / NS_PER_S
                    if len(pred) > 1 else 0.0)
        modes = modal_analysis(self.params).natural_frequencies_hz
        doc: dict[str, object] = {
            'schema': 'npts_ros.replay.metrics/1',
            'sample_rate_hz': fs,
            'samples': len(pred),
            'skipped_samples': health.skipped + self.implausible.get(self.floor_topic, 0),
            'implausible_samples': self.implausible.get(self.floor_topic, 0),
            'duration_s': duration,
            'parameters': self.params.as_dict(),
        }
        channels = est.metrics()
        for key in ('floor', 'npts', 'neonate'):
            doc[key] = _channel_dict(channels[key])
        pitch = pred.outputs[:, 1] if len(pred) else np.zeros(0)
        doc['npts_pitch'] = {'rms': float(np.sqrt(np.mean(pitch ** 2))) if len(pitch) else None,
                             'peak': float(np.max(np.abs(pitch))) if len(pitch) else None}
        psd_info = self._predicted_psd(pred, fs, float(np.max(modes)))
        doc['psd'] = psd_info
        spectra = self._spectra
        for key, index in (('floor', 0), ('npts', 1), ('npts_pitch', 2), ('neonate', 3)):
            doc[key]['psd_peak_hz'] = (  # type: ignore[index]
                psd_peak_hz(spectra.f_hz, spectra.psd[index]) if spectra else None)
        measured, comparison = self._measured(pred, fs)
        if measured:
            doc['measured'] = measured
            doc['comparison'] = comparison
        doc['exposure_indices'] = {
            'note': EXPOSURE_INDEX_NOTE, 'exposure_s': est.config.exposure_s,
            **{k: v.as_dict() for k, v in est.guidance().items()}}
        doc['health'] = health.as_dict()
        doc['events'] = self.events
        doc['events_total'] = self.events_total
        doc['mounting'] = self.mounting_info
        doc['time_source'] = self.time_info
        coverage = weighting_coverage(fs).as_dict() if math.isfinite(fs) else None
        doc['iso_weighting'] = coverage
        if coverage and coverage['accurate_to_hz'] < 80.0:
            self.warnings.append(
                f"at {fs:.1f} Hz the digital Wk weighting follows ISO 2631-1 Annex A within "
                f"0.5 dB only up to {coverage['accurate_to_hz']:.1f} Hz (Nyquist "
                f"{coverage['nyquist_hz']:.1f} Hz): a_w, MTVV and VDV miss content above that; "
                'prefer IMU rates >= 500 Hz for ISO figures')
        doc['model'] = {'natural_frequencies_hz': modes.tolist(),
                        'gravity_cutoff_hz': est.config.gravity_cutoff_hz,
                        'hold': est.config.hold}
        doc['input'] = {
            'bag': str(self.reader.path), 'storage': summary.storage,
            'ros_distro': summary.ros_distro, 'floor_topic': self.floor_topic,
            'floor_messages': self.reader.topic(self.floor_topic).message_count,
            'floor_samples_read': self.floor_read,
            'measured_topics': {m.key: m.topic for m in self.measured.values()},
            'damage': str(damage) if damage else summary.damage, 'notes': list(summary.notes)}
        assert self.bag is not None
        doc['output'] = {
            'predicted_csv': 'predicted.csv', 'csv_columns': list(CSV_COLUMNS),
            'bag': 'bag', 'bag_topics': self.bag.message_counts,
            'bag_note': ('IMU header stamps are the sample times used; predicted messages '
                         'carry the stamp of their input sample and its bag time'),
            'plots': list(PLOTS.values()) if self._spectra is not None else []}
        doc['complete'] = damage is None and not self.interrupted and not any(
            w.startswith(('stopped: ', f'bag {self.reader.path} is damaged'))
            for w in self.warnings)
        doc['interrupted'] = self.interrupted
        doc['warnings'] = self.warnings
        doc['units'] = _units()
        return doc

    def _predicted_psd(self, pred: Predictions, fs: float,
                       top_mode_hz: float) -> dict[str, object]:
        """Whole-record PSD of the predictions, or why there is none."""
        info: dict[str, object] = {'shown': False, 'channels': list(_CHANNEL_PSD),
                                   'units': ['(m/s^2)^2/Hz', '(m/s^2)^2/Hz', '(rad/s^2)^2/Hz',
                                             '(m/s^2)^2/Hz']}
        if not len(pred) or not math.isfinite(fs):
            info['reason'] = 'no predictions'
            return info
        nyquist = fs / 2.0
        if nyquist <= top_mode_hz:
            info['reason'] = (
                f'sample rate {fs:.2f} Hz: the Nyquist frequency {nyquist:.2f} Hz is below the '
                f"model's natural frequencies (up to {top_mode_hz:.2f} Hz), so the record "
                'cannot contain the band where the NPTS and the neonate respond (e.g. the '
                '~9 Hz mode); no spectrum or PSD peak is given rather than a misleading one')
            self.warnings.append(info['reason'])  # type: ignore[arg-type]
            return info
        runs = contiguous_runs(pred.stamp_ns, fs=fs)
        longest = max(b - a for a, b in runs)
        choice = choose_nperseg(longest)
        if choice.note:
            info['note'] = choice.note
            self.warnings.append(f'PSD: {choice.note}')
        if choice.nperseg is None:
            info['reason'] = choice.note
            return info
        series = np.column_stack([pred.floor[:, 0], pred.outputs[:, 0], pred.outputs[:, 1],
                                  pred.outputs[:, 2]])
        spectra = record_psd(pred.stamp_ns, series, fs=fs, nperseg=choice.nperseg)
        if spectra is None:
            info['reason'] = 'no contiguous run at the sample rate is long enough'
            return info
        self._spectra = spectra
        info.update(spectra.info())
        info['shown'] = True
        return info

    def _measured(self, pred: Predictions,
                  fs: float) -> tuple[dict[str, object], dict[str, object]]:
        """Measured channels (vertical acc., pitch rate) and their comparison."""
        measured: dict[str, object] = {}
        comparison: dict[str, object] = {'band_hz': list(COMPARISON_BAND_HZ)}
        for item in self.measured.values():
            if not item.chunks:
                continue
            arrays = ImuArrays.concatenate(item.chunks)
            times = arrays.time_ns(self.time_source)  # type: ignore[arg-type]
            fs_m = _stamp_rate_hz(times)
            if len(arrays) < 3 or not math.isfinite(fs_m):
                measured[item.key] = {'topic': item.topic, 'samples': len(arrays),
                                      'note': 'too few increasing stamps'}
                continue
            if self.mounting_request == 'auto':
                estimate = estimate_mounting(item.chunks[0].linear_acceleration)
                rotation, mount = estimate.rotation, estimate.summary()
            else:
                rotation, mount = self.rotation, 'as the floor IMU'
            assert rotation is not None
            forces = remove_gravity(arrays.linear_acceleration @ rotation.T, fs=fs_m,
                                    cutoff_hz=GRAVITY_CUTOFF_HZ)
            vertical = forces[:, 2]
            pitch_rate = (arrays.angular_velocity @ rotation.T)[:, 1]
            entry: dict[str, object] = {'topic': item.topic, 'samples': len(arrays),
                                        'sample_rate_hz': fs_m, 'mounting': mount,
                                        'channel': 'vertical acceleration, gravity removed '
                                                   'as for the floor IMU'}
            entry.update(_channel_dict(wbv_metrics(vertical, fs_m, weighting='k')))
            predicted_index = 0 if item.key == 'npts' else 2
            entry['time_rmse'] = _time_rmse(pred.stamp_ns, pred.outputs[:, predicted_index],
                                            times, vertical)
            spectra = self._spectra
            psd_m = None
            if spectra is not None:
                runs = contiguous_runs(times, fs=fs_m)
                same_rate = abs(fs_m / spectra.fs - 1.0) <= 0.01
                nperseg = spectra.nperseg if same_rate else choose_nperseg(
                    max(b - a for a, b in runs)).nperseg
                if nperseg is not None and max(b - a for a, b in runs) >= nperseg:
                    psd_m = record_psd(times, np.column_stack([vertical, pitch_rate]),
                                       fs=fs_m, nperseg=nperseg)
            if psd_m is not None and spectra is not None:
                self._measured_psd[item.key] = psd_m
                entry['psd_peak_hz'] = psd_peak_hz(psd_m.f_hz, psd_m.psd[0])
                entry['psd'] = psd_m.info()
                pred_index = 1 if item.key == 'npts' else 3
                comparison[f'{item.key}_z_acc'] = {
                    'measured_topic': item.topic,
                    'psd_rmse_db': log_psd_rmse_db(spectra.f_hz, spectra.psd[pred_index],
                                                   psd_m.f_hz, psd_m.psd[0]),
                    'time_rmse': entry['time_rmse']}
                if item.key == 'npts':
                    pitch_acc = pitch_acc_psd_from_rate(psd_m.f_hz, psd_m.psd[1])
                    entry['pitch_psd_peak_hz'] = psd_peak_hz(psd_m.f_hz, pitch_acc)
                    comparison['npts_pitch_acc'] = {
                        'measured_topic': item.topic,
                        'measured_from': 'gyro pitch rate PSD x (2 pi f)^2',
                        'psd_rmse_db': log_psd_rmse_db(spectra.f_hz, spectra.psd[2],
                                                       psd_m.f_hz, pitch_acc)}
            else:
                entry['psd_peak_hz'] = None
            measured[item.key] = entry
        return measured, comparison

    def _plots(self) -> list[Path]:
        spectra = self._spectra
        assert spectra is not None
        f_max = min(PLOT_MAX_HZ, spectra.fs / 2.0)
        note = (f'Welch: Hann, nperseg {spectra.nperseg}, 50 % overlap, {spectra.segments} '
                f'segments, fs {spectra.fs:.2f} Hz, resolution {spectra.resolution_hz:.3f} Hz; '
                f'RMSE of 10 log10 PSD over {COMPARISON_BAND_HZ[0]}-{COMPARISON_BAND_HZ[1]} Hz')
        floor = PsdCurve(spectra.f_hz, spectra.psd[0], f'floor input ({self.floor_topic})',
                         {'color': '0.6', 'linewidth': 0.8, 'linestyle': '--'})
        figures = (
            ('npts_vertical', 1, 'npts', 0, False, 'NPTS acceleration PSD in vertical direction',
             'PSD ((m/s$^2$)$^2$/Hz)', [floor]),
            ('npts_pitch', 2, 'npts', 1, True,
             'NPTS angular acceleration PSD in pitch direction', 'PSD ((rad/s$^2$)$^2$/Hz)', []),
            ('neonate_vertical', 3, 'neonate', 0, False,
             'Neonate acceleration PSD in vertical direction', 'PSD ((m/s$^2$)$^2$/Hz)',
             [floor]),
        )
        paths = []
        for name, index, key, m_index, from_rate, title, ylabel, extra in figures:
            curves = [PsdCurve(spectra.f_hz, spectra.psd[index], 'predicted (model)',
                               {'color': 'C0', 'linewidth': 1.3})]
            psd_m = self._measured_psd.get(key)
            if psd_m is not None:
                density = psd_m.psd[m_index]
                if from_rate:
                    density = pitch_acc_psd_from_rate(psd_m.f_hz, density)
                rmse = log_psd_rmse_db(spectra.f_hz, spectra.psd[index], psd_m.f_hz, density)
                curves.append(PsdCurve(
                    psd_m.f_hz, density,
                    f'measured ({self.measured_topic(key)}{", from gyro" if from_rate else ""}'
                    f'), RMSE {rmse:.1f} dB', {'color': 'C3', 'linewidth': 1.0}))
            curves.extend(extra)
            paths.append(plot_psd(self.out / PLOTS[name], curves, title=title, ylabel=ylabel,
                                  f_max_hz=f_max, note=note))
        return paths

    def measured_topic(self, key: str) -> str:
        return next(m.topic for m in self.measured.values() if m.key == key)


def _key_topic(key: str) -> str:
    return f'{key}/imu'


def _stamp_rate_hz(stamp_ns: NDArray[np.int64]) -> float:
    """Sample rate from the median positive stamp difference, Hz (NaN if none)."""
    steps = np.diff(stamp_ns)
    steps = steps[steps > 0]
    return NS_PER_S / float(np.median(steps)) if len(steps) else math.nan


def _gravity_tilt_deg(rotation: NDArray[np.float64], forces: NDArray[np.float64]) -> float:
    """Angle between the mean specific force after the mounting and the vehicle's +z, deg."""
    mean = rotation @ np.mean(forces, axis=0)
    norm = float(np.linalg.norm(mean))
    if norm == 0.0 or not math.isfinite(norm):
        return math.nan
    return math.degrees(math.acos(max(-1.0, min(1.0, mean[2] / norm))))


def _time_rmse(pred_ns: NDArray[np.int64], predicted: NDArray[np.float64],
               meas_ns: NDArray[np.int64], measured: NDArray[np.float64]) -> float | None:
    """R.m.s. of predicted minus measured (interpolated to the prediction times), m/s^2."""
    if not len(pred_ns) or len(meas_ns) < 2:
        return None
    order = np.argsort(meas_ns, kind='stable')
    t0 = int(pred_ns[0])
    tp = (pred_ns - t0) / NS_PER_S
    tm = (meas_ns[order] - t0) / NS_PER_S
    inside = (tp >= tm[0]) & (tp <= tm[-1])
    if not np.any(inside):
        return None
    values = np.interp(tp[inside], tm, measured[order])
    return float(np.sqrt(np.mean((predicted[inside] - values) ** 2)))


def _channel_dict(metrics: object) -> dict[str, object]:
    data = metrics.as_dict()  # type: ignore[attr-defined]
    data.pop('note', None)
    return data


def _units() -> dict[str, object]:
    return {
        'sample_rate_hz': 'Hz', 'samples': 'count', 'skipped_samples': 'count',
        'duration_s': 's', 'a_w': 'm/s^2 (ISO 2631-1 Wk weighted r.m.s.)',
        'mtvv': 'm/s^2', 'vdv': 'm/s^1.75', 'crest_factor': '1', 'peak': 'm/s^2',
        'rms': 'm/s^2 (unweighted; npts_pitch: rad/s^2)', 'psd_peak_hz': 'Hz',
        'psd_rmse_db': 'dB (10 log10 of the PSD)', 'time_rmse': 'm/s^2',
        'psd': '(m/s^2)^2/Hz, pitch (rad/s^2)^2/Hz', 'resolution_hz': 'Hz',
        'exposure_s': 's', 'rms_bounds': 'm/s^2', 'vdv_daily': 'm/s^1.75',
        'vdv_bounds': 'm/s^1.75', 'roll_rad': 'rad', 'pitch_rad': 'rad', 'yaw_rad': 'rad',
        'gravity_from_up_deg': 'deg', 'header_minus_bag_s': 's',
        'parameters': {name: unit for name, (unit, _) in PARAMETER_INFO.items()},
        'csv': dict(zip(CSV_COLUMNS, CSV_UNITS)),
    }


def _fmt(value: object, spec: str) -> str:
    if isinstance(value, (int, float)) and math.isfinite(value):
        return format(value, spec)
    return 'n/a'

