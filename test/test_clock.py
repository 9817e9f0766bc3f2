"""The measured IMUs on their own clocks (npts_ros.estimation.clock): stamps judged against the
floor's, the clock offset estimated from the data, applied, and named when it is not. The
truth is the simulation: the offset set on its stamps and its neonate signal."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from npts_ros.config import Settings
from npts_ros.estimation.clock import (
    REASON_BACKWARD,
    REASON_FAR,
    ClockGate,
    estimate_offset,
    surge_of,
)
from npts_ros.estimation.live import MeasuredImus
from npts_ros.estimation.offline import kalman_replay
from npts_ros.estimator import Estimator, Predictions
from npts_ros.node import diagnostics
from npts_ros.physics.params import PAPER_PARAMETERS as P
from npts_ros.sim.synth import synthesize_recording

FS = 200.0
#: The truth's stretcher interface 20-30 % off the configured paper values.
TRUE = P.replace(K1=P.K1 * 0.75, K2=P.K2 * 1.25, C1=P.C1 * 1.3, C2=P.C2 * 0.78)


def _settings(**values):
    return Settings.from_values({'estimation.mode': 'kalman', 'model.surge_moment': 'paper',
                                 **values})


@pytest.fixture(scope='module')
def record():
    rec = synthesize_recording(duration_s=40.0, fs=FS, seed=3, with_measured=True,
                               params=TRUE, start_time_s=100.0)
    est = Estimator(P, _settings().estimator)
    f = rec.floor
    pred = Predictions.concatenate([est.process(f.header_stamp_ns, f.linear_acceleration,
                                                f.angular_velocity), est.flush()])
    return rec, pred, est.period_s


def _npts(rec, offset_s=0.0, stamps=None):
    n = rec.npts
    new = n.header_stamp_ns + int(round(offset_s * 1e9)) if stamps is None else stamps
    return dataclasses.replace(n, header_stamp_ns=new)


def _rows(arrays, sel):
    return dataclasses.replace(arrays, **{
        f.name: getattr(arrays, f.name)[sel] for f in dataclasses.fields(arrays)
        if isinstance(getattr(arrays, f.name), np.ndarray)})


def _neonate_ratio(rec, out):
    """R.m.s. error of the filtered neonate over the open loop's, against the truth."""
    p = out.predictions
    truth = rec.truth[np.searchsorted(rec.floor.header_stamp_ns, p.stamp_ns), 2]
    late = p.stamp_ns >= p.stamp_ns[0] + int(10e9)
    kalman = np.sqrt(np.mean((p.outputs[late, 2] - truth[late]) ** 2))
    open_loop = np.sqrt(np.mean((out.open_loop_neonate[late] - truth[late]) ** 2))
    return float(kalman / open_loop)


@pytest.mark.parametrize('offset_s', [0.02, -0.02, 2.0, -2.0])
def test_offset_estimated_within_a_millisecond(record, offset_s):
    rec, pred, _ = record
    n = _npts(rec, offset_s)
    stamps, surge = surge_of(n.header_stamp_ns, n.linear_acceleration, n.angular_velocity,
                             rotation=np.eye(3), position_m=(0.0, 0.0, 0.0),
                             gravity_cutoff_hz=0.1)
    est = estimate_offset(pred.stamp_ns, pred.floor[:, 2], stamps, surge)
    assert est is not None
    assert abs(est.offset_s - offset_s) < 1e-3
    assert est.std_s < 0.5e-3 and abs(est.offset_s - offset_s) < 5 * est.std_s + 0.2e-3


@pytest.mark.parametrize('offset_s', [0.02, -0.02])
def test_kalman_with_the_offset_estimated_beats_open_loop(record, offset_s):
    rec, pred, period = record
    auto = kalman_replay(pred, _npts(rec, offset_s), _settings(), period_s=period)
    none = kalman_replay(pred, _npts(rec, offset_s), _settings(**{
        'estimation.npts_offset_s': '0'}), period_s=period)
    assert _neonate_ratio(rec, auto) <= 0.3
    assert _neonate_ratio(rec, none) > 1.0          # uncompensated: worse than open loop
    assert abs(auto.summary['npts_clock']['applied_s'] - offset_s) < 1e-3
    assert auto.summary['npts_clock']['warning'] is None
    assert 'not compensated' in none.summary['npts_clock']['warning']


def test_a_gross_offset_is_compensated_offline_and_named_when_it_is_not(record):
    rec, pred, period = record
    auto = kalman_replay(pred, _npts(rec, 2.0), _settings(), period_s=period)
    assert _neonate_ratio(rec, auto) <= 0.3
    assert 'gross' in auto.summary['npts_clock']['warning']
    fixed = kalman_replay(pred, _npts(rec, 2.0), _settings(**{
        'estimation.npts_offset_s': 0.0}), period_s=period)
    assert '2.000 s ahead' in fixed.summary['npts_clock']['warning']


def _feed(live, rec, pred, period, npts, *, chunk=20):
    """NPTS rows and predictions interleaved as the node takes them; the released samples."""
    parts = []
    j = 0
    for i in range(0, len(pred), chunk):
        upto = min(len(npts), j + chunk)
        if upto > j:
            live.push_measured('npts', _rows(npts, slice(j, upto)), 'header')
            j = upto
        parts.append(live.push_predictions(Predictions(
            pred.stamp_ns[i:i + chunk], pred.floor[i:i + chunk], pred.outputs[i:i + chunk]),
            period).predictions)
    return Predictions.concatenate(parts)


@pytest.mark.parametrize('where', [0, 3000])
def test_one_stamp_far_ahead_is_refused_and_the_correction_goes_on(record, where):
    # one message stamped 1e6 s ahead: as the first message, or in the middle
    rec, pred, period = record
    stamps = rec.npts.header_stamp_ns.copy()
    stamps[where] += int(1e6 * 1e9)
    live = MeasuredImus(_settings())
    _feed(live, rec, pred, period, _npts(rec, stamps=stamps))
    assert live.bad['npts'] == {REASON_FAR: 1}
    counts = live.kalman.counts
    assert counts['corrected'] > 0.97 * len(pred) and live.kalman.correcting


def test_backward_stamps_are_counted_not_dropped_in_silence(record):
    rec, pred, period = record
    stamps = rec.npts.header_stamp_ns.copy()
    stamps[1000:1005] = stamps[990]               # five stamps back in time
    live = MeasuredImus(_settings())
    _feed(live, rec, pred, period, _npts(rec, stamps=stamps))
    assert live.bad['npts'] == {REASON_BACKWARD: 5}
    status = diagnostics.estimation_status('e', measured=live, topics={'npts': '/npts/imu'},
                                           messages={}, since_s={})
    assert '5 /npts/imu samples refused' in status.message and REASON_BACKWARD in status.message


def test_gate_judges_against_the_floor_clock_not_the_stream_itself():
    gate = ClockGate(window_s=10.0)
    floor = int(1000e9)
    stamps = np.array([floor - int(1e9), floor + int(1e15), floor, floor - int(20e9),
                       floor + int(1e9)], dtype=np.int64)
    keep = gate.accept(stamps, floor)
    np.testing.assert_array_equal(keep, [True, False, True, False, True])
    assert gate.refused == {REASON_FAR: 2}


def _status(live, previous):
    return diagnostics.estimation_status('e', measured=live, topics={'npts': '/npts/imu'},
                                         messages={}, since_s={}, previous_bad=previous)


def test_one_refused_sample_warns_once_not_for_the_whole_run(record):
    rec, pred, period = record
    acc = rec.npts.linear_acceleration.copy()
    acc[500, 2] = np.nan
    live = MeasuredImus(_settings())
    half = len(pred) // 2
    npts = dataclasses.replace(rec.npts, linear_acceleration=acc)
    cut = int(np.searchsorted(npts.header_stamp_ns, pred.stamp_ns[half]))
    _feed(live, rec, Predictions(pred.stamp_ns[:half], pred.floor[:half],
                                 pred.outputs[:half]), period, _rows(npts, slice(0, cut)))
    first = _status(live, {})
    assert first.level == diagnostics.WARN and 'refused' in first.message
    previous = {k: dict(c) for k, c in live.bad.items()}
    _feed(live, rec, Predictions(pred.stamp_ns[half:], pred.floor[half:],
                                 pred.outputs[half:]), period, _rows(npts, slice(cut, None)))
    later = _status(live, previous)
    assert later.level == diagnostics.OK, later.message
    assert diagnostics.status_values(later)['npts.bad'] == '1'     # the total is kept


def test_live_offsets_are_estimated_applied_and_named(record):
    rec, pred, period = record
    live = MeasuredImus(_settings())
    _feed(live, rec, pred, period, _npts(rec, 0.02))
    assert abs(live.offsets.applied['npts'] - 0.02) < 1e-3
    assert live.clock_problems() == {}
    assert live.kalman.npts_offset_s == pytest.approx(live.offsets.applied['npts'], abs=1e-9)
    fixed = MeasuredImus(_settings(**{'estimation.npts_offset_s': '0'}))
    _feed(fixed, rec, pred, period, _npts(rec, 0.02))
    assert re.search(r'npts clock (19\.[89]\d|20\.[01]\d) ms ahead .*not compensated',
                     fixed.clock_problems()['npts'])
    status = _status(fixed, {})
    assert status.level == diagnostics.WARN
    assert re.search(r'/npts/imu clock (19\.[89]\d|20\.[01]\d) ms ahead', status.message)


def test_an_npts_clock_two_seconds_behind_is_named_live(record):
    rec, pred, period = record
    live = MeasuredImus(_settings())
    _feed(live, rec, pred, period, _npts(rec, -2.0))
    problem = live.clock_problems()['npts']
    assert '2.000 s behind' in problem and 'open loop' in problem
    assert _status(live, {}).level == diagnostics.WARN


def test_offset_settings_are_checked():
    from npts_ros.errors import ParameterError
    assert _settings(**{'estimation.npts_offset_s': '-0.015'}).values()[
        'estimation.npts_offset_s'] == '-0.015'
    with pytest.raises(ParameterError, match='estimation.npts_offset_s must be auto'):
        _settings(**{'estimation.npts_offset_s': 'soon'})
    with pytest.raises(ParameterError, match='validation.neonate_offset_s must be auto'):
        _settings(**{'validation.neonate_offset_s': 'nan'})


def test_synth_clock_offsets_are_found_by_replay(tmp_path):
    # the project's synth writes the offsets into the bag; replay estimates and applies them
    import json

    from npts_ros import cli
    bag, out = tmp_path / 'bag', tmp_path / 'out'
    assert cli.main(['synth', '-o', str(bag), '--duration', '40', '--rate', '200',
                     '--with-measured', '--seed', '5', '--npts-clock-offset', '0.02',
                     '--neonate-clock-offset', '-0.015', '--no-compress']) == 0
    assert cli.main(['replay', str(bag), '-o', str(out), '--estimation', 'kalman',
                     '--no-plots', '--quiet']) == 0
    metrics = json.loads((out / 'metrics.json').read_text())
    clocks = metrics['validation']['clock_offsets']
    assert abs(clocks['npts']['applied_s'] - 0.02) < 1e-3
    assert abs(clocks['neonate']['applied_s'] + 0.015) < 1e-3
    assert metrics['estimation']['npts_clock']['applied_s'] == clocks['npts']['applied_s']
