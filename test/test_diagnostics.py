"""
The node's /diagnostics wording and levels, from hand-made health records (no graph).

Each case is a situation a user meets; the test asserts the level and that the message
names what happened (a rate change as a rate change, a loss before intake as overload...).
"""

import math

import numpy as np
import pytest

pytest.importorskip('rclpy')

from rclpy.serialization import serialize_message  # noqa: E402

from npts_ros.config import DiagnosticThresholds  # noqa: E402
from npts_ros.errors import ParameterError  # noqa: E402
from npts_ros.estimator import Health  # noqa: E402
from npts_ros.imu.stamps import StampSummary  # noqa: E402
from npts_ros.node import diagnostics, messages  # noqa: E402
from npts_ros.vibration import WbvMetrics, health_guidance  # noqa: E402
from test_messages import _imu  # noqa: E402  (the Imu message builder of the conversions)

NS = 1_000_000_000


def _stamps(**changes):
    values = dict(samples=1000, rate_hz=1000.0, period_s=1e-3, jitter_s=1e-6, quantum_s=None,
                  bursts=0, burst_fraction=0.0, missed=0, gaps=0, gap_time_s=0.0,
                  rate_changes=0, backwards=0)
    values.update(changes)
    return StampSummary(**values)


def _health(stamps=None, **changes):
    values = dict(received=1000, used=1000, bad={}, duplicate=0, backwards=0, gap=0, missed=0,
                  rate_changes=0, period_s=1e-3, rate_hz=1000.0, jitter_s=1e-6,
                  stamps=stamps or _stamps(), time_source='header stamps', mounting='fixed',
                  tilt_deg=0.5, state_restarts=0, processing_errors=0)
    values.update(changes)
    return Health(**values)


def _input(health, previous=None, *, since=0.01, counters=None, previous_counters=None,
           **options):
    thresholds = {k: v for k, v in options.items() if k in DiagnosticThresholds.__annotations__}
    extra = {k: v for k, v in options.items() if k not in thresholds}
    return diagnostics.input_status(
        'estimator: input', topic='/floor/imu', health=health, previous=previous,
        counters=counters or diagnostics.IntakeCounters(), previous_counters=previous_counters,
        since_last_sample_s=since, expected_frame_id='imu_link',
        thresholds=DiagnosticThresholds(**thresholds), **extra)


def test_input_levels_follow_the_thresholds():
    assert _input(_health()).level == diagnostics.OK
    waiting = _input(_health(), since=math.nan, hint='Imu topics present: /imu/data')
    assert waiting.level == diagnostics.WARN and '/imu/data' in waiting.message
    stale = _input(_health(), since=3.0)
    assert stale.level == diagnostics.ERROR and 'no sample' in stale.message
    previous = _health()
    dropped = _input(_health(received=2000, used=2000, missed=100), previous)
    assert dropped.level == diagnostics.ERROR and '100 samples missing' in dropped.message
    few = _input(_health(received=2000, used=2000, missed=2), previous)
    assert few.level == diagnostics.WARN
    assert _input(_health(received=2000, used=2000, missed=2), previous,
                  drop_warn_fraction=0.01).level == diagnostics.OK
    bad = _input(_health(received=2000, used=1999, bad={'header.stamp zero': 1}), previous)
    assert bad.level == diagnostics.WARN and '1 header.stamp zero' in bad.message
    assert diagnostics.status_values(bad)['bad: header.stamp zero'] == '1'
    back = _input(_health(received=2000, used=2000, backwards=1), previous)
    assert back.level == diagnostics.WARN and 'stamp went back' in back.message
    jitter = _input(_health(jitter_s=2e-4))
    assert jitter.level == diagnostics.WARN and 'jitter' in jitter.message
    counters = diagnostics.IntakeCounters(frame_mismatch=3)
    frames = _input(_health(), counters=counters)
    assert frames.level == diagnostics.WARN and 'frame_id' in frames.message
    assert _input(_health(rate_hz=math.nan, period_s=math.nan)).message == 'warming up'


def test_a_rate_change_is_named_as_such_not_as_missed_samples():
    previous = _health()
    changed = _input(_health(received=1100, used=1100, rate_changes=1, rate_hz=100.0,
                             period_s=0.01), previous)
    assert changed.level == diagnostics.WARN
    assert 'sample rate changed' in changed.message and 'missing' not in changed.message


def test_coarse_clock_quantum_is_not_jitter():
    quantised = _health(rate_hz=400.0, period_s=2.5e-3, jitter_s=1e-3 / math.sqrt(12),
                        stamps=_stamps(quantum_s=1e-3))
    assert _input(quantised).level == diagnostics.OK


def test_refusal_tilt_restarts_and_overload_are_reported():
    refused = _input(_health(refusal='sample rate 20.00 Hz is too low: ...'))
    assert refused.level == diagnostics.ERROR and '20.00 Hz is too low' in refused.message
    upside_down = _input(_health(tilt_deg=179.0))
    assert upside_down.level == diagnostics.WARN and 'upside down' in upside_down.message
    previous = _health()
    restarted = _input(_health(received=2000, used=1990, state_restarts=1), previous)
    assert restarted.level == diagnostics.ERROR and 'not finite' in restarted.message
    before = diagnostics.IntakeCounters()
    after = diagnostics.IntakeCounters(lost_before_intake=500, full_batches=3)
    overload = _input(_health(received=2000, used=2000), previous, counters=after,
                      previous_counters=before)
    assert overload.level == diagnostics.ERROR and 'overloaded' in overload.message
    sim = _input(_health(), clock_note='use_sim_time is true but no /clock has arrived')
    assert sim.level == diagnostics.WARN and '/clock' in sim.message


def test_lost_messages_counted_from_publication_sequence_numbers():
    counters = diagnostics.IntakeCounters()
    counters.add_sequence([1, 2, 3])
    counters.add_sequence([4, 8, 9])          # 5, 6, 7 lost
    assert counters.lost_before_intake == 3
    counters.add_sequence([3, 10])            # interleaved publishers: no longer meaningful
    counters.add_sequence([20])
    assert counters.lost_before_intake == 3


def _metrics(a_w, duration_s=3600.0):
    vdv = a_w * duration_s ** 0.25
    return WbvMetrics('Wk', a_w, 1.2 * a_w, vdv, 3.0, 3.0 * a_w, 1.1 * a_w, duration_s,
                      int(duration_s * 100))


def _vibration(a_w, channel='neonate', **thresholds):
    metrics = _metrics(a_w)
    return diagnostics.vibration_status(
        f'estimator: {channel} vibration', channel, metrics=metrics,
        guidance=health_guidance(metrics, 8 * 3600.0), running_rms=a_w, psd_peak_hz=8.0,
        thresholds=DiagnosticThresholds(**thresholds))


def test_vibration_levels_use_the_annex_b_caution_zone_by_default():
    below, inside, above = _vibration(0.1), _vibration(0.6), _vibration(1.5)
    assert below.level == diagnostics.OK and inside.level == diagnostics.WARN
    assert above.level == diagnostics.ERROR
    values = diagnostics.status_values(inside)
    assert values['rms_zone'] == 'caution' and float(values['a_w']) == 0.6
    lower, upper = (float(v) for v in values['rms_caution_zone'].split(', '))
    assert 0.4 < lower < 0.46 and 0.85 < upper < 0.91      # ISO 2631-1 Fig. B.1 at 8 h
    assert 'exposure index' in inside.message and 'exposure indices' in values['note']
    assert _vibration(0.1, a_w_warn=0.05).level == diagnostics.WARN
    assert _vibration(1.5, a_w_error=2.0, vdv_error=100.0).level == diagnostics.WARN
    floor = _vibration(0.1, channel='floor')
    assert 'exposure index' not in floor.message
    empty = diagnostics.vibration_status(
        'estimator: floor vibration', 'floor',
        metrics=WbvMetrics('Wk', *(math.nan,) * 6, 0.0, 0), guidance=None,
        running_rms=math.nan, psd_peak_hz=math.nan, thresholds=DiagnosticThresholds())
    assert empty.level == diagnostics.STALE


def test_thresholds_are_validated():
    with pytest.raises(ParameterError, match='a_w_warn'):
        DiagnosticThresholds(a_w_warn=2.0, a_w_error=1.0)
    with pytest.raises(ParameterError, match='stale_timeout_s'):
        DiagnosticThresholds(stale_timeout_s=-1.0)
    with pytest.raises(ParameterError, match='drop_warn_fraction'):
        DiagnosticThresholds(drop_warn_fraction=math.nan)


def test_intake_counters_count_frames_orientation_and_blocks():
    frames = ['imu_link', 'imu_link', 'imu', 'a_much_longer_frame_name', 'imu_link', '']
    covariance = [0.0, -1.0, 0.0, -1.0, 0.0, 0.01]
    msgs = [_imu(1_700_000_000 * NS + i * 1_000_000, (0.0, 0.0, 9.81), (0.0, 0.0, 0.0), f, c)
            for i, (f, c) in enumerate(zip(frames, covariance))]
    batch = messages.imu_arrays_from_raw([serialize_message(m) for m in msgs],
                                         np.zeros(6, dtype=np.int64))
    counters = diagnostics.IntakeCounters()
    counters.add(batch, messages=6, expected_frame_id='imu_link', max_batch=6)
    counters.add(batch, messages=6, expected_frame_id='imu_link')
    assert counters.messages == 12 and counters.batches == 2 and counters.max_batch == 6
    assert counters.full_batches == 1
    assert counters.frame_mismatch == 6 and counters.no_orientation == 4
    assert counters.frame_ids == {'imu_link': 6, 'imu': 2, 'a_much_longer_frame_name': 2,
                                  '': 2}
    counters.add_events(['a', 'b', 'c', 'd', 'e', 'f'])
    assert counters.event_count == 6 and counters.events == ['b', 'c', 'd', 'e', 'f']
