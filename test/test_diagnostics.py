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


# --- the Kalman correction and the model validation -------------------------------------------

def _kalman_feed():
    """A kalman-mode MeasuredImus and a record to feed it: (live, npts rows, predictions)."""
    import dataclasses

    from npts_ros.config import Settings
    from npts_ros.estimation.live import MeasuredImus
    from npts_ros.estimator import Estimator, Predictions
    from npts_ros.physics.params import PAPER_PARAMETERS as P
    from npts_ros.sim.synth import synthesize_recording
    rec = synthesize_recording(duration_s=12.0, fs=200.0, seed=1, with_measured=True,
                               start_time_s=10.0)
    settings = Settings.from_values({'estimation.mode': 'kalman'})
    est = Estimator(P, settings.estimator)
    f = rec.floor
    pred = Predictions.concatenate([est.process(f.header_stamp_ns, f.linear_acceleration,
                                                f.angular_velocity), est.flush()])

    def rows(sel):
        return dataclasses.replace(rec.npts, **{
            fl.name: getattr(rec.npts, fl.name)[sel] for fl in dataclasses.fields(rec.npts)
            if isinstance(getattr(rec.npts, fl.name), np.ndarray)})
    return MeasuredImus(settings), rows, pred, est.period_s


def _estimation(live):
    return diagnostics.estimation_status('estimator: estimation', measured=live,
                                         topics={'npts': '/npts/imu'}, messages={},
                                         since_s={})


def test_estimation_warns_while_the_npts_imu_is_silent_and_clears_when_it_is_back():
    from npts_ros.estimator import Predictions
    live, rows, pred, period = _kalman_feed()
    assert _estimation(live).level == diagnostics.OK
    assert 'waiting for floor samples' in _estimation(live).message

    def upto(t_s):
        i = int(np.searchsorted(pred.stamp_ns, 10e9 + t_s * 1e9))
        return Predictions(pred.stamp_ns[:i], pred.floor[:i], pred.outputs[:i])

    def part(a_s, b_s):
        i, j = (int(np.searchsorted(pred.stamp_ns, 10e9 + t * 1e9)) for t in (a_s, b_s))
        return Predictions(pred.stamp_ns[i:j], pred.floor[i:j], pred.outputs[i:j])

    live.push_predictions(upto(6.0), period)            # nothing from the NPTS IMU yet
    status = _estimation(live)
    assert status.level == diagnostics.WARN and 'no /npts/imu data yet' in status.message
    live, rows, pred, period = _kalman_feed()
    stamps = rows(slice(None)).header_stamp_ns
    live.push_measured('npts', rows(stamps < 10e9 + 4e9), 'header')
    live.push_predictions(upto(4.0), period)
    status = _estimation(live)
    assert status.level == diagnostics.OK and status.message.startswith('Kalman correction on')
    live.push_predictions(part(4.0, 8.0), period)        # the NPTS IMU stops at 4 s
    status = _estimation(live)
    assert status.level == diagnostics.WARN
    assert '/npts/imu stream stopped: open loop' in status.message
    values = diagnostics.status_values(status)
    assert int(values['waited_out']) > 0 and int(values['uncorrected']) > 0
    live.push_measured('npts', rows((stamps >= 10e9 + 8e9)), 'header')   # back at 8 s
    live.push_predictions(part(8.0, 12.0), period)
    assert _estimation(live).level == diagnostics.OK


def test_refused_npts_samples_are_a_warning_naming_the_reason():
    live, rows, pred, period = _kalman_feed()
    bad = rows(slice(0, 50))
    acc = bad.linear_acceleration.copy()
    acc[3, 1] = np.nan
    import dataclasses
    live.push_measured('npts', dataclasses.replace(bad, linear_acceleration=acc), 'header')
    status = _estimation(live)
    assert status.level == diagnostics.WARN
    assert '1 /npts/imu samples refused (1 ' in status.message
    assert diagnostics.status_values(status)['npts.bad'] == '1'


def test_validation_status_carries_the_warning_and_the_band_figures():
    from npts_ros.estimation.validation import BandFigure, ValidationConfig, ValidationSnapshot
    cfg = ValidationConfig(warn_after_s=60.0)
    fits = ValidationSnapshot((BandFigure('npts_vertical', (6.0, 10.0), 0.4, 0.99, True,
                                          False, 0.0),), None, 5, 3, {'npts': 1000})
    status = diagnostics.validation_status('v', snapshot=fits, config=cfg,
                                           topics={'npts': '/npts/imu'})
    assert status.level == diagnostics.OK and status.message.startswith('model fits')
    values = diagnostics.status_values(status)
    assert float(values['npts_vertical 6-10 Hz error_db']) == 0.4
    off = BandFigure('npts_vertical', (6.0, 10.0), 6.1, 0.99, True, True, 60.0)
    from npts_ros.estimation.validation import warning_text
    bad = ValidationSnapshot((off,), warning_text([off], 60.0), 5, 3, {'npts': 1000})
    status = diagnostics.validation_status('v', snapshot=bad, config=cfg,
                                           topics={'npts': '/npts/imu'})
    assert status.level == diagnostics.WARN
    assert status.message == ('model does not fit this vehicle: NPTS vertical 6.1 dB above '
                              'prediction 6-10 Hz for 60 s')
    none = ValidationSnapshot((), None, None, 0, {})
    assert 'waiting for /npts/imu' in diagnostics.validation_status(
        'v', snapshot=none, config=cfg, topics={'npts': '/npts/imu'}).message
