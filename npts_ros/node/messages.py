"""
ROS-side conversions of the estimator node: messages in, messages out, diagnostics.

The node (:mod:`npts_ros.node.estimator_node`) is glue; what it converts lives here, so it can be tested
without a running graph:

* raw ``sensor_msgs/msg/Imu`` messages (CDR bytes, as a raw subscription takes them) ->
  :class:`~npts_ros.imu.samples.ImuArrays` (:func:`imu_arrays_from_raw`), decoded in one
  numpy pass by :func:`~npts_ros.msgs.cdr.decode_imu_cdr` (the offline replay's decoder),
  falling back to rclpy's deserialiser message by message; :func:`sample_stamps` picks the
  sample times;
* :class:`~npts_ros.estimator.Predictions` -> serialised ``geometry_msgs/msg/AccelStamped``
  for ``npts/accel`` and ``neonate/accel`` (:func:`accel_stamped_raw`);
* the rolling PSD -> one self-describing ``std_msgs/msg/Float64MultiArray``
  (:func:`psd_message`, layout below) and back (:func:`psd_from_message`);
* input health and ISO 2631-1 figures -> ``diagnostic_msgs/msg/DiagnosticStatus`` with
  OK/WARN/ERROR from :class:`DiagnosticThresholds` (:func:`input_status`,
  :func:`vibration_status`, :func:`model_status`, :func:`diagnostic_array`).

PSD message layout (``psd`` topic), all float64, row-major::

    data[0:8]            header: stamp_sec, stamp_nanosec (newest sample's header stamp),
                         fs_hz, nperseg, noverlap, segments (averaged now), n_segments (ring),
                         duration_s (data the estimate covers)
    data[8 + r*n + j]    row r, frequency bin j (n = nperseg // 2 + 1 bins)
    rows                 frequency_hz [Hz], floor_z_acc, npts_z_acc, neonate_z_acc
                         [(m/s^2)^2/Hz], npts_pitch_acc [(rad/s^2)^2/Hz]
    layout.data_offset   8 (the header; MultiArrayLayout's "padding elements at front")
    layout.dim[0]        rows: label lists 'name [unit]' separated by ', ', size 5
    layout.dim[1]        bins: label names the header fields, window and detrend, size n

One-sided density (``scipy.signal.welch(scaling='density')``), the Welch average of the last
``segments`` segments (:class:`~npts_ros.vibration.psd.RollingWelch`).
"""

from __future__ import annotations

import array
import dataclasses
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any, Literal

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from numpy.typing import ArrayLike, NDArray
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from npts_ros.errors import InputError, ParameterError
from npts_ros.estimator import (METRIC_CHANNELS, PSD_CHANNELS, PSD_UNITS, Estimator, Health,
                                output_index, Predictions)
from npts_ros.imu.samples import NS_PER_S, ImuArrays, imu_arrays_from_msgs
from npts_ros.msgs.cdr import accel_stamped_cdr, decode_imu_cdr, receive_times
from npts_ros.vibration import EXPOSURE_INDEX_NOTE, HealthGuidance, VDV_CAUTION_ZONE, WbvMetrics

StampSource = Literal['header', 'receive', 'auto']
STAMP_SOURCES: tuple[str, ...] = ('header', 'receive', 'auto')

#: Rows of the PSD message and their units.
PSD_ROWS: tuple[str, ...] = ('frequency_hz',) + PSD_CHANNELS
PSD_ROW_UNITS: tuple[str, ...] = ('Hz',) + PSD_UNITS
#: Header values in ``data[0:data_offset]`` of the PSD message, in order.
PSD_HEADER_FIELDS = ('stamp_sec', 'stamp_nanosec', 'fs_hz', 'nperseg', 'noverlap', 'segments',
                     'n_segments', 'duration_s')

#: DiagnosticStatus levels (diagnostic_msgs/msg/DiagnosticStatus bytes).
OK, WARN, ERROR, STALE = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR,
                          DiagnosticStatus.STALE)

_ZONE_TEXT = {'below': 'below the caution zone', 'caution': 'in the caution zone',
              'above': 'above the caution zone', None: 'zone unknown'}
# Only frequencies from here up count for the PSD peak (below ISO 2631-1's band).
_PSD_PEAK_FROM_HZ = 0.5


# --- IMU messages in ----------------------------------------------------------------------

def imu_arrays_from_raw(raws: Sequence[bytes], receive_time_ns: ArrayLike) -> ImuArrays:
    """
    Decode serialised (CDR) ``sensor_msgs/msg/Imu`` messages into :class:`ImuArrays`.

    Messages that cannot be decoded at all are left out: ``len(raws) - len(result)`` of them.

    :param raws: messages as a raw subscription takes them.
    :param receive_time_ns: (n,) reception time of each on the node's clock, ns.
    """
    receive = receive_times(receive_time_ns, len(raws))
    try:
        return decode_imu_cdr(raws, receive)
    except InputError:
        return _imu_arrays_one_by_one(raws, receive)


def _imu_arrays_one_by_one(raws: Sequence[bytes], receive: NDArray[np.int64]) -> ImuArrays:
    """Fallback for what the numpy decoder refuses: rclpy's deserialiser, one message each."""
    from rclpy.serialization import deserialize_message

    msgs, kept = [], []
    for i, raw in enumerate(raws):
        try:
            msgs.append(deserialize_message(raw, Imu))
        except Exception:  # noqa: BLE001 - any undecodable message is counted, not fatal
            continue
        kept.append(i)
    return imu_arrays_from_msgs(msgs, receive[kept])


def sample_stamps(imu: ImuArrays, source: StampSource) -> tuple[NDArray[np.int64], int]:
    """
    Sample times for the estimator, ns, and how many of them are receive times.

    ``'header'``: header stamps as given (zero stamps stay zero; the estimator counts
    them as bad). ``'receive'``: reception times. ``'auto'``: header stamps, with the
    reception time wherever the header stamp is zero.
    """
    if source == 'header':
        return imu.header_stamp_ns, 0
    if source == 'receive':
        return imu.receive_time_ns, len(imu)
    if source == 'auto':
        zero = imu.header_stamp_ns == 0
        return np.where(zero, imu.receive_time_ns, imu.header_stamp_ns), int(zero.sum())
    raise ParameterError(f'stamp_source must be one of {", ".join(STAMP_SOURCES)}, got '
                         f'{source!r}')


# --- predictions out ----------------------------------------------------------------------

def accel_stamped_raw(predictions: Predictions, *,
                      frame_id: str) -> tuple[list[bytes], list[bytes]]:
    """
    Serialised ``geometry_msgs/msg/AccelStamped`` for ``npts/accel`` and ``neonate/accel``.

    ``npts/accel``: ``accel.linear.z`` NPTS centre-of-mass vertical acceleration (m/s^2),
    ``accel.angular.y`` NPTS pitch acceleration (rad/s^2); ``neonate/accel``:
    ``accel.linear.z`` neonate vertical acceleration (m/s^2). REP 103 vehicle frame, gravity
    removed; the other components are 0 (not estimated). Header stamp: the sample's stamp.
    """
    count = len(predictions)
    outputs = predictions.outputs
    npts_linear = np.zeros((count, 3))
    npts_angular = np.zeros((count, 3))
    neonate_linear = np.zeros((count, 3))
    npts_linear[:, 2] = outputs[:, output_index('npts_z_acc')]
    npts_angular[:, 1] = outputs[:, output_index('npts_pitch_acc')]
    neonate_linear[:, 2] = outputs[:, output_index('neonate_z_acc')]
    stamps = predictions.stamp_ns
    return (accel_stamped_cdr(stamps, npts_linear, npts_angular, frame_id=frame_id),
            accel_stamped_cdr(stamps, neonate_linear, np.zeros((count, 3)), frame_id=frame_id))


# --- PSD ----------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class PsdSnapshot:
    """
    One rolling-PSD estimate with what it needs to be read (see the module docstring).

    ``f_hz`` (n,) frequency bins; ``psd`` channel name -> (n,) one-sided density in
    ``units[channel]``; ``stamp_ns`` header stamp of the newest sample in it; ``fs_hz`` the
    sample rate; ``nperseg``/``noverlap`` the segmenting; ``segments`` segments averaged,
    of ``n_segments``; ``duration_s`` the data it covers; ``window``, ``detrend`` as scipy.
    """

    stamp_ns: int
    f_hz: NDArray[np.float64]
    psd: dict[str, NDArray[np.float64]]
    units: dict[str, str]
    fs_hz: float
    nperseg: int
    noverlap: int
    segments: int
    n_segments: int
    duration_s: float
    window: str
    detrend: str

    def peak_hz(self, channel: str) -> float:
        """Frequency of the PSD maximum of ``channel`` above 0.5 Hz (NaN if none)."""
        band = self.f_hz >= _PSD_PEAK_FROM_HZ
        if not band.any():
            return math.nan
        return float(self.f_hz[band][int(np.argmax(self.psd[channel][band]))])


def psd_snapshot(estimator: Estimator, *, window: str, detrend: str) -> PsdSnapshot | None:
    """The estimator's current rolling PSD, or None before the first segment."""
    result = estimator.psd()
    rolling = estimator.psd_estimator
    if result is None or rolling is None or estimator.newest_stamp_ns is None:
        return None
    f_hz, values = result
    start, stop = rolling.data_window
    return PsdSnapshot(
        stamp_ns=int(estimator.newest_stamp_ns), f_hz=np.asarray(f_hz, dtype=float),
        psd={c: np.asarray(values[i], dtype=float) for i, c in enumerate(PSD_CHANNELS)},
        units=dict(zip(PSD_CHANNELS, PSD_UNITS)), fs_hz=float(rolling.fs),
        nperseg=rolling.nperseg, noverlap=rolling.noverlap, segments=rolling.segments_ready,
        n_segments=rolling.n_segments, duration_s=(stop - start) / rolling.fs,
        window=str(window), detrend=str(detrend))


def psd_message(snapshot: PsdSnapshot) -> Float64MultiArray:
    """The PSD as one ``std_msgs/msg/Float64MultiArray`` (layout: module docstring)."""
    nfreq = len(snapshot.f_hz)
    sec, nanosec = divmod(snapshot.stamp_ns, NS_PER_S)
    header = np.array([sec, nanosec, snapshot.fs_hz, snapshot.nperseg, snapshot.noverlap,
                       snapshot.segments, snapshot.n_segments, snapshot.duration_s], dtype=float)
    table = np.vstack([snapshot.f_hz] + [snapshot.psd[c] for c in PSD_CHANNELS])
    msg = Float64MultiArray()
    msg.layout.data_offset = len(PSD_HEADER_FIELDS)
    msg.layout.dim = [
        MultiArrayDimension(
            label=', '.join(f'{name} [{unit}]' for name, unit in zip(PSD_ROWS, PSD_ROW_UNITS)),
            size=len(PSD_ROWS), stride=len(PSD_ROWS) * nfreq),
        MultiArrayDimension(
            label=(f'frequency bin; data[0:{len(PSD_HEADER_FIELDS)}] = '
                   f'{", ".join(PSD_HEADER_FIELDS)}; window={snapshot.window}; '
                   f'detrend={snapshot.detrend}; scaling=density (one-sided)'),
            size=nfreq, stride=nfreq),
    ]
    data = array.array('d')
    data.frombytes(np.concatenate([header, table.reshape(-1)]).astype('<f8').tobytes())
    msg.data = data
    return msg


def psd_from_message(msg: Any) -> PsdSnapshot:
    """
    Read a PSD message back (rclpy message or rosbags dataclass alike).

    :raises InputError: the message does not have the documented layout.
    """
    dims = list(msg.layout.dim)
    offset = int(msg.layout.data_offset)
    if len(dims) != 2 or offset != len(PSD_HEADER_FIELDS):
        raise InputError(f'PSD message: expected 2 dims and data_offset '
                         f'{len(PSD_HEADER_FIELDS)}, got {len(dims)} and {offset}')
    rows, bins = int(dims[0].size), int(dims[1].size)
    data = np.asarray(msg.data, dtype=float)
    if rows != len(PSD_ROWS) or len(data) != offset + rows * bins:
        raise InputError(f'PSD message: expected {len(PSD_ROWS)} rows and '
                         f'{offset + rows * bins} values, got {rows} and {len(data)}')
    names = [item.split(' [')[0] for item in dims[0].label.split(', ')]
    units = [item.split(' [', 1)[1].rstrip(']') for item in dims[0].label.split(', ')]
    header = dict(zip(PSD_HEADER_FIELDS, data[:offset].tolist()))
    table = data[offset:].reshape(rows, bins)
    settings = dict(re.findall(r'(window|detrend)=([^;]*)', dims[1].label))
    return PsdSnapshot(
        stamp_ns=int(header['stamp_sec']) * NS_PER_S + int(header['stamp_nanosec']),
        f_hz=table[0], psd={n: table[i] for i, n in enumerate(names) if i},
        units={n: u for i, (n, u) in enumerate(zip(names, units)) if i},
        fs_hz=header['fs_hz'], nperseg=int(header['nperseg']),
        noverlap=int(header['noverlap']), segments=int(header['segments']),
        n_segments=int(header['n_segments']), duration_s=header['duration_s'],
        window=settings.get('window', ''), detrend=settings.get('detrend', ''))


def foxglove_psd_paths(topic: str, nfreq: int) -> dict[str, str]:
    """Foxglove message paths (inclusive slices) of each PSD row, for x/y Plot panels."""
    start = len(PSD_HEADER_FIELDS)
    return {row: f'{topic}.data[{start + r * nfreq}:{start + (r + 1) * nfreq - 1}]'
            for r, row in enumerate(PSD_ROWS)}


# --- diagnostics --------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class DiagnosticThresholds:
    """
    Levels of the diagnostics (each over one diagnostics period unless said otherwise).

    Input: ERROR when no sample arrived for ``stale_timeout_s`` (s); missed samples
    (stamp gaps) as a fraction of those expected above ``drop_warn_fraction`` WARN,
    above ``drop_error_fraction`` ERROR; bad samples (non-finite, zero/negative stamp,
    undecodable) as a fraction of those received likewise (``bad_*``); stamp jitter
    above ``jitter_warn_fraction`` of the period WARN. Vibration (whole run so far, per
    channel): ``k * a_w`` (m/s^2) at or above ``a_w_warn`` WARN, above ``a_w_error`` ERROR
    (0 selects ISO 2631-1 Annex B's caution zone for the exposure duration, Eq. B.1); the
    VDV extrapolated to the exposure duration (m/s^1.75) likewise against ``vdv_warn`` and
    ``vdv_error`` (Annex B: 8.5 and 17). For a neonate these are exposure indices.
    """

    stale_timeout_s: float = 1.0
    drop_warn_fraction: float = 0.001
    drop_error_fraction: float = 0.05
    bad_warn_fraction: float = 0.0
    bad_error_fraction: float = 0.05
    jitter_warn_fraction: float = 0.1
    a_w_warn: float = 0.0
    a_w_error: float = 0.0
    vdv_warn: float = VDV_CAUTION_ZONE[0]
    vdv_error: float = VDV_CAUTION_ZONE[1]

    def __post_init__(self) -> None:
        """Check every threshold is finite, non-negative and warn <= error."""
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < 0:
                raise ParameterError(f'diagnostics.{field.name} must be a finite number >= 0, '
                                     f'got {value!r}')
        for warn, error in (('drop_warn_fraction', 'drop_error_fraction'),
                            ('bad_warn_fraction', 'bad_error_fraction'),
                            ('a_w_warn', 'a_w_error'), ('vdv_warn', 'vdv_error')):
            if getattr(self, error) and getattr(self, warn) > getattr(self, error):
                raise ParameterError(f'diagnostics.{warn} ({getattr(self, warn)}) must not '
                                     f'exceed diagnostics.{error} ({getattr(self, error)})')


@dataclasses.dataclass
class IntakeCounters:
    """What the node counts beside :class:`~npts_ros.estimator.Health` (since start)."""

    messages: int = 0
    undecodable: int = 0
    receive_stamped: int = 0
    frame_mismatch: int = 0
    no_orientation: int = 0
    batches: int = 0
    max_batch: int = 0
    processing_errors: int = 0
    processing_s: float = 0.0
    frame_ids: dict[str, int] = dataclasses.field(default_factory=dict)
    events: list[str] = dataclasses.field(default_factory=list)
    event_count: int = 0

    def add(self, batch: ImuArrays, *, messages: int, receive_stamped: int,
            expected_frame_id: str) -> None:
        """Count one taken batch of ``messages`` raw messages, decoded into ``batch``."""
        self.messages += messages
        self.undecodable += messages - len(batch)
        self.receive_stamped += receive_stamped
        self.frame_mismatch += batch.frame_mismatches(expected_frame_id)
        self.no_orientation += int(np.count_nonzero(~batch.has_orientation))
        self.batches += 1
        self.max_batch = max(self.max_batch, messages)
        counts = np.bincount(batch.frame_index, minlength=len(batch.frame_ids))
        for frame, count in zip(batch.frame_ids, counts.tolist()):
            if frame in self.frame_ids or len(self.frame_ids) < 8:
                self.frame_ids[frame] = self.frame_ids.get(frame, 0) + count

    def add_events(self, events: Sequence[str], *, keep: int = 5) -> None:
        """Remember the latest estimator events (resets, rate changes)."""
        self.event_count += len(events)
        self.events = (self.events + list(events))[-keep:]

    def snapshot(self) -> IntakeCounters:
        """A copy, to compare the next diagnostics period with."""
        return dataclasses.replace(self, frame_ids=dict(self.frame_ids), events=list(self.events))


def input_status(name: str, *, topic: str, health: Health, previous: Health | None,
                 counters: IntakeCounters, previous_counters: IntakeCounters | None,
                 since_last_sample_s: float, stamp_source: str, expected_frame_id: str,
                 thresholds: DiagnosticThresholds) -> DiagnosticStatus:
    """
    Input health as a DiagnosticStatus: rates, jitter, counts and this period's problems.

    :param since_last_sample_s: time since a message last arrived (NaN: never), s.
    """
    level, reasons = OK, []

    def raise_to(new: bytes, reason: str) -> None:
        nonlocal level
        level = max(level, new)
        reasons.append(reason)

    def delta(now: int, before: int | None) -> int:
        return now - (before or 0)

    prev_c = previous_counters
    received = delta(health.received, previous.received if previous else None)
    bad_now = sum(health.bad.values()) + counters.undecodable
    bad_before = (sum(previous.bad.values()) if previous else 0) + \
        (prev_c.undecodable if prev_c else 0)
    bad = bad_now - bad_before
    missed = delta(health.missed, previous.missed if previous else None)
    if math.isnan(since_last_sample_s):
        raise_to(WARN, f'waiting for {topic}')
    elif since_last_sample_s > thresholds.stale_timeout_s:
        raise_to(ERROR, f'no sample on {topic} for {since_last_sample_s:.1f} s')
    if counters.processing_errors - (prev_c.processing_errors if prev_c else 0):
        raise_to(ERROR, 'processing error (see the node log)')
    if missed:
        fraction = missed / (missed + max(received, 1))
        if fraction > thresholds.drop_error_fraction:
            raise_to(ERROR, f'{missed} samples missed ({100 * fraction:.1f} %)')
        elif fraction > thresholds.drop_warn_fraction:
            raise_to(WARN, f'{missed} samples missed ({100 * fraction:.2f} %)')
    if bad:
        fraction = bad / max(received + counters.undecodable
                             - (prev_c.undecodable if prev_c else 0), 1)
        if fraction > thresholds.bad_error_fraction:
            raise_to(ERROR, f'{bad} bad samples ({100 * fraction:.1f} %)')
        elif fraction > thresholds.bad_warn_fraction:
            raise_to(WARN, f'{bad} bad samples ({100 * fraction:.2f} %)')
    for kind, text in (('duplicate', 'duplicated stamps'), ('backwards', 'stamp went back'),
                       ('gap', 'stamp gap'), ('rate_changes', 'sample rate changed')):
        count = delta(getattr(health, kind), getattr(previous, kind) if previous else None)
        if count:
            raise_to(WARN, f'{count} x {text}')
    if health.period_s > 0 and health.jitter_s > thresholds.jitter_warn_fraction * \
            health.period_s:
        raise_to(WARN, f'stamp jitter {1e6 * health.jitter_s:.0f} us')
    mismatch = counters.frame_mismatch - (prev_c.frame_mismatch if prev_c else 0)
    if mismatch:
        raise_to(WARN, f'{mismatch} samples with frame_id other than {expected_frame_id!r}')
    receive = counters.receive_stamped - (prev_c.receive_stamped if prev_c else 0)
    if receive and stamp_source == 'auto':
        raise_to(WARN, f'{receive} zero header stamps replaced by receive time')
    if not reasons:
        reasons.append('warming up' if math.isnan(health.rate_hz) else f'{health.rate_hz:.1f} Hz')
    values: dict[str, object] = {
        'topic': topic, 'stamp_source': stamp_source,
        'expected_frame_id': expected_frame_id,
        'frame_ids_seen': ', '.join(f'{f or "(empty)"}: {n}'
                                    for f, n in counters.frame_ids.items()),
        'rate_hz': health.rate_hz, 'achieved_rate_hz': health.achieved_rate_hz,
        'period_s': health.period_s, 'jitter_s': health.jitter_s,
        'seconds_since_last_sample': since_last_sample_s,
        'messages': counters.messages, 'received': health.received, 'used': health.used,
        'skipped': health.skipped + counters.undecodable,
        'bad': sum(health.bad.values()) + counters.undecodable,
        'duplicate': health.duplicate, 'backwards': health.backwards, 'gap': health.gap,
        'missed': health.missed, 'rate_changes': health.rate_changes,
        'clipped': health.clipped, 'undecodable': counters.undecodable,
        'frame_mismatch': counters.frame_mismatch, 'no_orientation': counters.no_orientation,
        'receive_stamped': counters.receive_stamped, 'batches': counters.batches,
        'max_batch': counters.max_batch,
        'processing_us_per_message': (1e6 * counters.processing_s / counters.messages
                                      if counters.messages else math.nan),
        'processing_errors': counters.processing_errors,
        'events': counters.event_count, 'last_events': ' | '.join(counters.events),
    }
    values.update({f'bad: {reason}': count for reason, count in sorted(health.bad.items())})
    return _status(level, name, '; '.join(reasons), expected_frame_id or topic, values)


def vibration_status(name: str, channel: str, *, metrics: WbvMetrics,
                     guidance: HealthGuidance | None, running_rms: float,
                     psd_peak_hz: float, thresholds: DiagnosticThresholds) -> DiagnosticStatus:
    """
    ISO 2631-1 figures of one channel (Wk, clause 6) and the Annex B caution-zone check.

    The level compares ``k * a_w`` and the VDV extrapolated to the exposure duration with
    the thresholds (the caution zone by default); every figure is an exposure index for a
    neonate (:data:`~npts_ros.vibration.EXPOSURE_INDEX_NOTE`).
    """
    values: dict[str, object] = {
        'weighting': metrics.weighting, 'a_w': metrics.a_w, 'running_rms': running_rms,
        'mtvv': metrics.mtvv, 'vdv': metrics.vdv, 'crest_factor': metrics.crest_factor,
        'peak': metrics.peak, 'rms': metrics.rms, 'duration_s': metrics.duration_s,
        'samples': metrics.samples, 'psd_peak_hz': psd_peak_hz,
        'units': 'a_w, running_rms, mtvv, peak, rms m/s^2; vdv, vdv_daily m/s^1.75',
    }
    if guidance is None or metrics.samples == 0:
        values['note'] = EXPOSURE_INDEX_NOTE
        return _status(STALE, name, 'no samples yet', channel, values)
    rms_bounds = (thresholds.a_w_warn or guidance.rms_bounds[0],
                  thresholds.a_w_error or guidance.rms_bounds[1])
    vdv_bounds = (thresholds.vdv_warn, thresholds.vdv_error)
    weighted = guidance.k_factor * metrics.a_w
    level = OK
    for value, (warn, error) in ((weighted, rms_bounds), (guidance.vdv_daily, vdv_bounds)):
        if value > error:
            level = max(level, ERROR)
        elif value >= warn:
            level = max(level, WARN)
    hours = guidance.exposure_s / 3600.0
    message = (f'a_w {metrics.a_w:.3f} m/s^2 ({_ZONE_TEXT[guidance.rms_zone]}), '
               f'VDV({hours:g} h) {guidance.vdv_daily:.2f} m/s^1.75 '
               f'({_ZONE_TEXT[guidance.vdv_zone]})')
    if channel == 'neonate':
        message += ': exposure index, not a health verdict'
    values.update({
        'exposure_s': guidance.exposure_s, 'k_factor': guidance.k_factor,
        'rms_zone': guidance.rms_zone, 'rms_caution_zone': list(guidance.rms_bounds),
        'a_w_thresholds': list(rms_bounds), 'vdv_daily': guidance.vdv_daily,
        'vdv_zone': guidance.vdv_zone, 'vdv_caution_zone': list(guidance.vdv_bounds),
        'vdv_thresholds': list(vdv_bounds),
        'basic_method_adequate': guidance.basic_method_adequate,
        'within_figure_b1_range': guidance.within_figure_range, 'note': EXPOSURE_INDEX_NOTE,
    })
    return _status(level, name, message, channel, values)


def model_status(name: str, *, params: Mapping[str, float], period_s: float,
                 hold: str) -> DiagnosticStatus:
    """The model in use: parameters (paper symbols, SI) and the sample period it steps at."""
    values: dict[str, object] = {f'model.{k}': v for k, v in params.items()}
    values.update({'period_s': period_s, 'hold': hold})
    message = ('waiting for the sample period' if math.isnan(period_s)
               else f'stepping at {1.0 / period_s:.3f} Hz')
    return _status(OK, name, message, 'model', values)


def vibration_statuses(node_name: str, estimator: Estimator, *,
                       psd: PsdSnapshot | None,
                       thresholds: DiagnosticThresholds) -> list[DiagnosticStatus]:
    """:func:`vibration_status` of every metric channel (floor, npts, neonate)."""
    metrics = estimator.metrics()
    guidance = estimator.guidance()
    running = estimator.running_rms()
    peaks = {'floor': 'floor_z_acc', 'npts': 'npts_z_acc', 'neonate': 'neonate_z_acc'}
    return [vibration_status(
        f'{node_name}: {channel} vibration', channel, metrics=metrics[channel],
        guidance=guidance.get(channel),  # type: ignore[arg-type]
        running_rms=running[channel],
        psd_peak_hz=psd.peak_hz(peaks[channel]) if psd is not None else math.nan,
        thresholds=thresholds) for channel in METRIC_CHANNELS]


def diagnostic_array(stamp_ns: int, statuses: Sequence[DiagnosticStatus]) -> DiagnosticArray:
    """A DiagnosticArray stamped with the node clock's time (ns)."""
    msg = DiagnosticArray()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), NS_PER_S)
    msg.status = list(statuses)
    return msg


def status_values(status: Any) -> dict[str, str]:
    """The key/value pairs of a DiagnosticStatus as a dict."""
    return {kv.key: kv.value for kv in status.values}


def _status(level: bytes, name: str, message: str, hardware_id: str,
            values: Mapping[str, object]) -> DiagnosticStatus:
    status = DiagnosticStatus()
    status.level = level
    status.name = name
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=key, value=_text(value)) for key, value in values.items()]
    return status


def _text(value: object) -> str:
    """Diagnostic value text: floats in full precision (repr), lists comma separated."""
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return ', '.join(_text(v) for v in value)
    return str(value)
