"""
The node's /diagnostics: input health, ISO 2631-1 figures per channel, the model in use.

Every status says what happened in words a user can act on, and carries the figures as
key/value pairs (SI units, floats in full precision). Levels come from
:class:`~npts_ros.config.DiagnosticThresholds`. Input problems are named once each: a rate
change is a rate change (not missed samples); a refused sample is counted under one reason;
messages lost before the node took them (the subscription queue overflowed: the node is
behind, or the transport dropped them) are named with their count.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np

from npts_ros.config import DiagnosticThresholds
from npts_ros.estimator import METRIC_CHANNELS, Estimator, Health
from npts_ros.imu.samples import NS_PER_S
from npts_ros.imu.samples import ImuArrays
from npts_ros.node.messages import PsdSnapshot
from npts_ros.physics.model import DEFAULT_SURGE_MOMENT
from npts_ros.vibration import EXPOSURE_INDEX_NOTE, HealthGuidance, WbvMetrics
from npts_ros.vibration.display import duration_text, figure_text
from npts_ros.vibration.events import EventSettings, VibrationEvent

#: DiagnosticStatus levels (diagnostic_msgs/msg/DiagnosticStatus bytes).
OK, WARN, ERROR, STALE = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR,
                          DiagnosticStatus.STALE)

_ZONE_TEXT = {'below': 'below the caution zone', 'caution': 'in the caution zone',
              'above': 'above the caution zone', None: 'zone unknown'}


@dataclasses.dataclass
class IntakeCounters:
    """What the node counts beside :class:`~npts_ros.estimator.Health` (since start)."""

    messages: int = 0
    undecodable: int = 0
    frame_mismatch: int = 0
    no_orientation: int = 0
    batches: int = 0
    max_batch: int = 0
    full_batches: int = 0
    lost_before_intake: int = 0
    processing_errors: int = 0
    processing_s: float = 0.0
    frame_ids: dict[str, int] = dataclasses.field(default_factory=dict)
    events: list[str] = dataclasses.field(default_factory=list)
    event_count: int = 0
    _last_sequence: int | None = None
    _sequence_usable: bool = True

    def add(self, batch: ImuArrays, *, messages: int, expected_frame_id: str,
            max_batch: int = 0) -> None:
        """Count one taken batch of ``messages`` raw messages, decoded into ``batch``."""
        self.messages += messages
        self.undecodable += messages - len(batch)
        self.frame_mismatch += batch.frame_mismatches(expected_frame_id)
        self.no_orientation += int(np.count_nonzero(~batch.has_orientation))
        self.batches += 1
        self.max_batch = max(self.max_batch, messages)
        self.full_batches += int(max_batch > 0 and messages >= max_batch)
        counts = np.bincount(batch.frame_index, minlength=len(batch.frame_ids))
        for frame, count in zip(batch.frame_ids, counts.tolist()):
            if frame in self.frame_ids or len(self.frame_ids) < 8:
                self.frame_ids[frame] = self.frame_ids.get(frame, 0) + count

    def add_sequence(self, numbers: Sequence[int]) -> None:
        """
        Count messages lost before intake from the publication sequence numbers (one
        publisher numbers its messages 1, 2, 3 ...; a jump of k means k - 1 were lost). With
        several publishers the numbers interleave and say nothing: counting stops.
        """
        if not self._sequence_usable or not numbers:
            return
        # plain Python: a block is a few numbers, and numpy's cost per call is the larger
        seq = [int(n) for n in numbers]
        if self._last_sequence is not None:
            seq.insert(0, self._last_sequence)
        steps = [b - a for a, b in zip(seq, seq[1:])]
        if any(step <= 0 for step in steps) or not any(seq):
            self._sequence_usable = False       # several publishers, or no numbers at all
            return
        self.lost_before_intake += sum(steps) - len(steps)
        self._last_sequence = seq[-1]

    def add_events(self, events: Sequence[str], *, keep: int = 5) -> None:
        """Remember the latest estimator events (resets, rate changes)."""
        self.event_count += len(events)
        self.events = (self.events + list(events))[-keep:]

    def snapshot(self) -> IntakeCounters:
        """A copy, to compare the next diagnostics period with."""
        return dataclasses.replace(self, frame_ids=dict(self.frame_ids), events=list(self.events))


def input_status(name: str, *, topic: str, health: Health, previous: Health | None,
                 counters: IntakeCounters, previous_counters: IntakeCounters | None,
                 since_last_sample_s: float, expected_frame_id: str,
                 thresholds: DiagnosticThresholds, tilt_warn_deg: float = 10.0,
                 hint: str = '', clock_note: str = '') -> DiagnosticStatus:
    """
    Input health as a DiagnosticStatus: rates, stamps, counts and this period's problems.

    :param since_last_sample_s: time since a message last arrived (NaN: never), s.
    :param tilt_warn_deg: gravity this far from up after the mounting is a WARN, deg.
    :param hint: appended to 'waiting for ...' (e.g. the Imu topics that do exist).
    :param clock_note: a problem with the node's clock (sim time without /clock), WARN.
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
    if clock_note:
        raise_to(WARN, clock_note)
    if health.refusal:
        raise_to(ERROR, health.refusal)
    if math.isnan(since_last_sample_s):
        raise_to(WARN, f'waiting for {topic}' + (f' ({hint})' if hint else ''))
    elif since_last_sample_s > thresholds.stale_timeout_s:
        raise_to(ERROR, f'no sample on {topic} for {since_last_sample_s:.1f} s')
    errors = counters.processing_errors - (prev_c.processing_errors if prev_c else 0)
    if errors:
        raise_to(ERROR, f'{errors} blocks failed and were skipped (see the node log)')
    restarts = delta(health.state_restarts, previous.state_restarts if previous else None)
    if restarts:
        raise_to(ERROR, f'model state not finite: restarted {restarts} x')
    lost = counters.lost_before_intake - (prev_c.lost_before_intake if prev_c else 0)
    if lost:
        full = counters.full_batches - (prev_c.full_batches if prev_c else 0)
        why = ('the subscription queue overflowed: the node is overloaded (raise the '
               'subscription depth or input.max_batch)' if full else
               'transport or subscription queue')
        fraction = lost / (lost + max(received, 1))
        raise_to(ERROR if fraction > thresholds.drop_error_fraction else WARN,
                 f'{lost} messages lost before intake ({why})')
    if missed:
        fraction = missed / (missed + max(received, 1))
        if fraction > thresholds.drop_error_fraction:
            raise_to(ERROR, f'{missed} samples missing in the stamps ({100 * fraction:.1f} %)')
        elif fraction > thresholds.drop_warn_fraction:
            raise_to(WARN, f'{missed} samples missing in the stamps ({100 * fraction:.2f} %)')
    if bad:
        fraction = bad / max(received + counters.undecodable
                             - (prev_c.undecodable if prev_c else 0), 1)
        now = dict(health.bad)
        before = dict(previous.bad) if previous else {}
        if counters.undecodable:
            now['undecodable'] = counters.undecodable
            before['undecodable'] = prev_c.undecodable if prev_c else 0
        why = ', '.join(f'{n - before.get(r, 0)} {r}' for r, n in sorted(now.items())
                        if n - before.get(r, 0))
        text = f'{bad} samples refused ({why})'
        if fraction > thresholds.bad_error_fraction:
            raise_to(ERROR, text)
        elif fraction > thresholds.bad_warn_fraction:
            raise_to(WARN, text)
    for kind, text in (('duplicate', 'repeated messages dropped'),
                       ('backwards', 'stamp went back (restart)'),
                       ('gap', 'stamp gap (restart)'), ('rate_changes', 'sample rate changed')):
        count = delta(getattr(health, kind), getattr(previous, kind) if previous else None)
        if count:
            raise_to(WARN, f'{count} x {text}')
    stamps = health.stamps
    explained = (stamps.quantum_s or 0.0) / math.sqrt(12.0)
    unexplained = math.sqrt(max(health.jitter_s ** 2 - explained ** 2, 0.0)) \
        if math.isfinite(health.jitter_s) else math.nan
    if health.period_s > 0 and stamps.burst_fraction < 0.5 and \
            unexplained > thresholds.jitter_warn_fraction * health.period_s:
        raise_to(WARN, f'stamp jitter {1e6 * health.jitter_s:.0f} us')
    if math.isfinite(health.tilt_deg) and health.tilt_deg > tilt_warn_deg:
        raise_to(WARN, f'gravity {health.tilt_deg:.1f} deg from the vehicle up axis after '
                 'the mounting rotation (' + ('upside down?' if health.tilt_deg > 90
                                             else 'tilted?') + ')')
    mismatch = counters.frame_mismatch - (prev_c.frame_mismatch if prev_c else 0)
    if mismatch:
        raise_to(WARN, f'{mismatch} samples with frame_id other than {expected_frame_id!r}')
    if not reasons:
        reasons.append('warming up' if math.isnan(health.rate_hz) else f'{health.rate_hz:.1f} Hz')
    values: dict[str, object] = {
        'topic': topic, 'time_source': health.time_source,
        'expected_frame_id': expected_frame_id,
        'frame_ids_seen': ', '.join(f'{f or "(empty)"}: {n}'
                                    for f, n in counters.frame_ids.items()),
        'rate_hz': health.rate_hz, 'period_s': health.period_s, 'jitter_s': health.jitter_s,
        'stamp_quantum_s': stamps.quantum_s, 'bursts': stamps.bursts,
        'burst_fraction': stamps.burst_fraction, 'gap_time_s': stamps.gap_time_s,
        'mounting': health.mounting, 'gravity_tilt_deg': health.tilt_deg,
        'seconds_since_last_sample': since_last_sample_s,
        'messages': counters.messages, 'received': health.received, 'used': health.used,
        'skipped': health.skipped + counters.undecodable,
        'bad': sum(health.bad.values()) + counters.undecodable,
        'duplicate': health.duplicate, 'backwards': health.backwards, 'gap': health.gap,
        'missed': health.missed, 'rate_changes': health.rate_changes,
        'clipped': health.clipped, 'undecodable': counters.undecodable,
        'lost_before_intake': counters.lost_before_intake,
        'state_restarts': health.state_restarts,
        'frame_mismatch': counters.frame_mismatch, 'no_orientation': counters.no_orientation,
        'batches': counters.batches, 'max_batch': counters.max_batch,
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
    if guidance.extrapolated:
        vdv = (f'VDV({duration_text(guidance.exposure_s)}, extrapolated from '
               f'{duration_text(guidance.record_s)}) {figure_text(guidance.vdv_daily)} '
               'm/s^1.75')
    else:
        vdv = (f'VDV {figure_text(guidance.vdv_daily)} m/s^1.75 as recorded '
               f'({duration_text(guidance.record_s)})')
    message = (f'a_w {figure_text(metrics.a_w)} m/s^2 ({_ZONE_TEXT[guidance.rms_zone]} for '
               f'{duration_text(guidance.exposure_s)}), {vdv} ({_ZONE_TEXT[guidance.vdv_zone]})')
    if channel == 'neonate':
        message += ': exposure index, not a health verdict'
    values.update({
        'exposure_s': guidance.exposure_s, 'exposure_basis': (
            'stated' if guidance.extrapolated else 'as_recorded'),
        'vdv_extrapolated_from_s': guidance.record_s if guidance.extrapolated else None,
        'k_factor': guidance.k_factor,
        'rms_zone': guidance.rms_zone, 'rms_caution_zone': list(guidance.rms_bounds),
        'a_w_thresholds': list(rms_bounds), 'vdv_daily': guidance.vdv_daily,
        'vdv_zone': guidance.vdv_zone, 'vdv_caution_zone': list(guidance.vdv_bounds),
        'vdv_thresholds': list(vdv_bounds),
        'basic_method_adequate': guidance.basic_method_adequate,
        'within_figure_b1_range': guidance.within_figure_range, 'note': EXPOSURE_INDEX_NOTE,
    })
    return _status(level, name, message, channel, values)


def model_status(name: str, *, params: Mapping[str, float], period_s: float,
                 hold: str, surge_moment: str = DEFAULT_SURGE_MOMENT,
                 instance: str = '') -> DiagnosticStatus:
    """The model in use: parameters (paper symbols, SI), its surge moment, the hold and the
    sample period it steps at; ``instance`` names the process (``host pid N``) so that a
    watcher tells two nodes of one name apart (:mod:`npts_ros.tools.watchstate`)."""
    values: dict[str, object] = {f'model.{k}': v for k, v in params.items()}
    values.update({'model.surge_moment': surge_moment, 'period_s': period_s, 'hold': hold})
    if instance:
        values['instance'] = instance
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


def events_status(name: str, *, events: Sequence[VibrationEvent], total: int,
                  origin_ns: int | None, settings: EventSettings,
                  latest: int = 5) -> DiagnosticStatus:
    """
    The latest shocks and transients (:mod:`npts_ros.vibration.events`), newest first.

    Level OK (events are facts, not faults). Values: ``total``, ``time_origin_ns`` (the first
    prediction's stamp: event times count from it, s), the settings, and ``event 1`` ...
    one line each (:meth:`~npts_ros.vibration.events.VibrationEvent.summary`).
    """
    shown = list(events)[-latest:][::-1]
    values: dict[str, object] = {'total': total, 'time_origin_ns': origin_ns}
    values.update({f'events.{k}': v for k, v in dataclasses.asdict(settings).items()})
    values.update({f'event {i}': e.summary() for i, e in enumerate(shown, 1)})
    message = (f'{total} events; latest: {shown[0].summary()}' if shown
               else 'no shock or transient yet')
    return _status(OK, name, message, 'events', values)


def estimation_status(name: str, *, measured: Any, topics: Mapping[str, str],
                      messages: Mapping[str, int], since_s: Mapping[str, float],
                      previous_bad: Mapping[str, Mapping[str, int]] | None = None
                      ) -> DiagnosticStatus:
    """
    The Kalman correction (``estimation.mode``) and the measured IMUs it and the validation use.

    ``measured`` is the node's :class:`~npts_ros.estimation.live.MeasuredImus`. In kalman
    mode: WARN while the filter runs open loop because the NPTS stream has stopped (or has
    not started); the counts of :attr:`~npts_ros.estimation.aligned.AlignedKalman.counts`
    (``corrected``, ``uncorrected``, ``waited_out``, ``npts_late``, ``restarts``). In either
    mode: messages and refused samples of each measured IMU (samples refused since the
    previous status are a WARN; the totals since start are values), and each one's clock
    offset against the floor IMU's (:mod:`npts_ros.estimation.clock`: estimated, applied; a
    WARN naming it when the settings leave it wrong, or it is gross,
    :meth:`~npts_ros.estimation.live.MeasuredImus.clock_problems`).

    :param topics: measured IMU topic per source (``npts``, ``neonate``).
    :param messages: messages taken per source. :param since_s: seconds since the last
        message per source.
    :param previous_bad: the refused counts per source and reason at the previous status
        (None: judge the totals).
    """
    level, reasons = OK, []
    values: dict[str, object] = {'mode': measured.mode}
    kalman = measured.kalman
    if kalman is None:
        reasons.append('open loop (estimation.mode open_loop)')
    else:
        counts = kalman.counts
        npts = topics.get('npts', 'the NPTS IMU')
        if kalman.correcting:
            reasons.append(f'Kalman correction on ({counts["corrected"]} samples corrected)')
        elif counts['corrected']:
            level = WARN
            reasons.append(f'{npts} stream stopped: open loop (no Kalman correction) until it '
                           'is back')
        elif counts['uncorrected'] or kalman.waiting:
            level = WARN
            reasons.append(f'no {npts} data yet: open loop (no Kalman correction)')
        else:
            reasons.append(f'waiting for floor samples and {npts}')
        for key in ('corrected', 'uncorrected', 'waited_out', 'npts_late', 'restarts'):
            values[key] = counts[key]
        values.update({'waiting': kalman.waiting, 'npts_rate_hz': kalman.npts_rate_hz})
        rms = measured.innovation_rms
        values.update({'innovation_rms_npts_z_acc': rms[0],
                       'innovation_rms_npts_pitch_rate': rms[1],
                       'nis_recent': measured.nis_recent, 'nis_expected': 2})
        values.update({f'noise.{k}': v for k, v in dataclasses.asdict(kalman.noise).items()})
        values['last_events'] = ' | '.join(measured.events)
    problems = measured.clock_problems()
    for source, topic in topics.items():
        bad = measured.bad[source]
        estimate = measured.offset_of(source)
        values[f'{source}.clock_offset_applied_s'] = measured.offsets.applied.get(source, 0.0)
        values[f'{source}.clock_offset_setting'] = ('auto' if measured.offsets.auto(source)
                                                    else 'fixed')
        if estimate is not None:
            values[f'{source}.clock_offset_s'] = estimate.offset_s
            values[f'{source}.clock_offset_std_s'] = estimate.std_s
        if source in problems:
            level = max(level, WARN)
            reasons.insert(0, problems[source].replace(source, topic, 1))
        values[f'{source}.topic'] = topic
        values[f'{source}.messages'] = messages.get(source, 0)
        values[f'{source}.received'] = measured.received[source]
        values[f'{source}.bad'] = sum(bad.values())
        values[f'{source}.seconds_since_last_message'] = since_s.get(source, math.nan)
        values.update({f'{source}.bad: {r}': n for r, n in sorted(bad.items())})
        before = (previous_bad or {}).get(source, {})
        recent = {r: n - before.get(r, 0) for r, n in bad.items() if n > before.get(r, 0)}
        if recent:
            level = max(level, WARN)
            reasons.append(f'{sum(recent.values())} {topic} samples refused' +
                           (' since the last status' if previous_bad is not None else '') +
                           ' (' + ', '.join(f'{n} {r}' for r, n in sorted(recent.items())) + ')')
    values['units'] = ('innovation_rms_npts_z_acc m/s^2, innovation_rms_npts_pitch_rate '
                       'rad/s, noise densities per sqrt(Hz), clock offsets s (the IMU\'s '
                       'stamps ahead of the floor IMU\'s)')
    return _status(level, name, '; '.join(reasons), 'estimation', values)


def validation_status(name: str, *, snapshot: Any, config: Any,
                      topics: Mapping[str, str],
                      clock_problems: Mapping[str, str] | None = None) -> DiagnosticStatus:
    """
    The model validation (:mod:`npts_ros.estimation.validation`): per channel and band the
    measured-over-predicted PSD error (dB), the coherence and how long it has mismatched;
    WARN "model does not fit this vehicle: ..." once a mismatch has lasted
    ``validation.warn_after_s``; WARN naming a measured IMU's clock offset left
    uncompensated beyond ``validation.offset_warn_s`` (``clock_problems``, per source; band
    power and coherence cannot see a delay).
    """
    values: dict[str, object] = {
        'bands_hz': ', '.join(f'{lo:g}-{hi:g}' for lo, hi in config.bands_hz),
        'db_threshold': config.db_threshold, 'coherence_min': config.coherence_min,
        'warn_after_s': config.warn_after_s, 'evaluations': snapshot.evaluations,
        'time_ns': snapshot.time_ns,
    }
    values.update({f'{source}.aligned_samples': n for source, n in snapshot.sources.items()})
    for figure in snapshot.figures:
        values[f'{figure.key} error_db'] = figure.error_db
        values[f'{figure.key} coherence'] = figure.coherence
        values[f'{figure.key} mismatch_s'] = figure.mismatch_s
    values['units'] = 'error_db dB (measured / predicted band power), coherence 1, mismatch_s s'
    values['offset_warn_s'] = config.offset_warn_s
    clock = [text.replace(source, topics.get(source, source), 1)
             for source, text in (clock_problems or {}).items()]
    if snapshot.warning is not None or clock:
        return _status(WARN, name, '; '.join(
            ([snapshot.warning] if snapshot.warning else []) + clock), 'model', values)
    if not topics:
        message = 'no NPTS or neonate IMU topic configured: nothing to check'
    elif not snapshot.sources:
        message = 'waiting for ' + ' or '.join(topics.values()) + ' to check the model'
    elif not snapshot.figures:
        message = 'collecting aligned samples for the first spectra'
    else:
        mismatched = [f for f in snapshot.figures if f.mismatch]
        judged = [f for f in snapshot.figures if f.judged]
        if mismatched:
            worst = max(mismatched, key=lambda f: f.mismatch_s)
            message = (f'{worst.key}: {worst.error_db:+.1f} dB for {worst.mismatch_s:.0f} s '
                       f'(a WARN after {config.warn_after_s:g} s)')
        elif judged:
            message = (f'model fits: within {config.db_threshold:g} dB in {len(judged)} of '
                       f'{len(snapshot.figures)} bands (the others: coherence below '
                       f'{config.coherence_min:g})')
        else:
            message = (f'not judged: coherence below {config.coherence_min:g} in every band '
                       '(sensor noise or input the model does not have)')
    return _status(OK, name, message, 'model', values)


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
