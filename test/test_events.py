"""Tests of npts_ros.vibration.events on synthetic shocks and bursts of known time and size."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from npts_ros.errors import ParameterError
from npts_ros.vibration import running_rms, weighted
from npts_ros.vibration.events import (
    ChannelEvents,
    EventDetector,
    EventSettings,
    find_events,
)

FS = 400.0
SIGMA = 0.05          # background noise, m/s^2
# (start s, duration s, peak m/s^2) of half-sine shocks
SHOCKS = ((20.0, 0.10, 2.0), (40.0, 0.30, -1.5), (52.0, 0.05, 4.0))


def _record(seed: int = 1, burst: bool = False) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(int(60 * FS)) / FS
    a = np.random.default_rng(seed).normal(0.0, SIGMA, t.size)
    for t0, d, p in SHOCKS:
        inside = (t >= t0) & (t < t0 + d)
        a[inside] += p * np.sin(np.pi * (t[inside] - t0) / d)
    if burst:
        inside = (t >= 30.0) & (t < 33.0)
        a[inside] += np.sin(2 * np.pi * 5.0 * t[inside])
    return t, a


def test_shocks_found_at_their_time_peak_and_duration() -> None:
    t, a = _record()
    shocks = [e for e in find_events(t, a, FS, channel='floor') if e.kind == 'shock']
    assert len(shocks) == len(SHOCKS)
    k = EventSettings().peak_factor
    for event, (t0, d, p) in zip(shocks, SHOCKS, strict=True):
        threshold = k * SIGMA                 # the background r.m.s. is the noise's sigma
        assert event.threshold == pytest.approx(threshold, rel=0.05)
        # a half-sine is over T from t0 + d asin(T/P)/pi for d (1 - 2 asin(T/P)/pi)
        lag = d * math.asin(event.threshold / abs(p)) / math.pi
        # noise moves a crossing by up to ~4 sigma / slope, sampling by a period
        tol = 1.0 / FS + 4.0 * SIGMA / (abs(p) * math.pi / d)
        assert event.time_s == pytest.approx(t0 + lag, abs=tol)
        assert event.duration_s == pytest.approx(d - 2.0 * lag, abs=2.0 * tol)
        assert event.peak == pytest.approx(abs(p), abs=4 * SIGMA)
        assert event.peak_time_s == pytest.approx(t0 + d / 2.0, abs=0.2 * d + 2.0 / FS)
        assert event.channel == 'floor'


def test_no_events_in_stationary_noise() -> None:
    t = np.arange(int(60 * FS)) / FS
    a = np.random.default_rng(3).normal(0.0, SIGMA, t.size)
    assert find_events(t, a, FS) == []


def test_transient_is_where_the_running_rms_exceeds_1_5_a_w() -> None:
    t, a = _record(burst=True)
    events = [e for e in find_events(t, a, FS) if e.kind == 'transient']
    # truth from the ISO module: 1 s running r.m.s. of Wk a_w vs 1.5 a_w so far
    aw = weighted(a, FS)
    rr = running_rms(aw, FS)                      # at samples M-1 .. n-1
    m = int(FS)
    n = np.arange(m - 1, a.size)
    so_far = np.sqrt(np.cumsum(aw ** 2)[m - 1:] / (n + 1))
    over = n[(rr > 1.5 * so_far) & (n + 1 >= 10 * FS)]
    burst = [e for e in events if 29.0 < e.time_s < 34.0]
    assert len(burst) == 1
    first = over[(over >= 30 * FS) & (over < 35 * FS)]
    assert burst[0].time_s == pytest.approx(t[first[0]], abs=1e-9)
    assert burst[0].duration_s == pytest.approx((first[-1] - first[0] + 1) / FS, abs=1e-9)
    assert burst[0].peak == pytest.approx(rr[first - (m - 1)].max(), rel=1e-9)
    # a 5 Hz sine of amplitude 1 under Wk (gain ~1.04 at 5 Hz): running r.m.s. ~ 0.74
    assert 0.6 < burst[0].peak < 0.85


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_streaming_gives_the_batch_events_for_any_chunking(seed: int) -> None:
    t, a = _record(burst=True)
    batch = find_events(t, a, FS, channel='x')
    rng = np.random.default_rng(seed)
    detector = EventDetector(FS, 'x')
    streamed, i = [], 0
    while i < a.size:
        k = int(rng.choice([1, 7, 64, 1000, 5000]))
        streamed += detector.push(t[i:i + k], a[i:i + k])
        i += k
    streamed += detector.close()
    assert len(batch) >= 4
    assert [(e.kind, e.time_s, e.duration_s) for e in sorted(streamed, key=lambda e: e.time_s)
            ] == [(e.kind, e.time_s, e.duration_s) for e in batch]
    for s, b in zip(sorted(streamed, key=lambda e: e.time_s), batch, strict=True):
        assert s.peak == pytest.approx(b.peak, rel=1e-9)
        assert s.threshold == pytest.approx(b.threshold, rel=1e-9)


def test_channel_events_keeps_the_latest_and_counts_all() -> None:
    t, a = _record()
    log = ChannelEvents(FS, ['floor', 'neonate'], keep=4)
    for i in range(0, a.size, 1000):
        log.push(t[i:i + 1000], {'floor': a[i:i + 1000], 'neonate': 0.5 * a[i:i + 1000]})
    log.close()
    per_channel = len(find_events(t, a, FS))
    assert log.total == 2 * per_channel
    assert len(log.events) == 4
    assert log.events[-1].time_s >= 52.0


@pytest.mark.parametrize('name', ['peak_factor', 'background_s', 'tau_s'])
def test_bad_settings_are_refused(name: str) -> None:
    with pytest.raises(ParameterError, match=name):
        EventSettings(**{name: 0.0})
    with pytest.raises(ParameterError, match=name):
        EventSettings(**{name: math.nan})


def test_replay_lists_the_events_of_its_own_predictions(tmp_path) -> None:
    """metrics.json's events are the batch detector's on predicted.csv's columns."""
    from pathlib import Path

    from npts_ros.offline import replay_offline
    from npts_ros.report import read_predicted_csv

    bag = Path(__file__).resolve().parents[1] / 'bags' / 'arterial_b70'
    result = replay_offline(bag, tmp_path / 'out', plots=False)
    document = json.loads((tmp_path / 'out' / 'metrics.json').read_text())
    listed = document['discrete_events']['events']
    csv_ = read_predicted_csv(tmp_path / 'out' / 'predicted.csv')
    fs = result.metrics.sample_rate_hz
    expected = sorted((e for name, column in (('floor', 'floor_z_acc'), ('npts', 'npts_z_acc'),
                                              ('neonate', 'neonate_z_acc'))
                       for e in find_events(csv_['time_from_start_s'], csv_[column], fs,
                                            channel=name)), key=lambda e: e.time_s)
    assert len(expected) >= 1
    assert document['discrete_events']['total'] == len(expected) == len(listed)
    for row, event in zip(listed, expected, strict=True):
        assert (row['kind'], row['channel']) == (event.kind, event.channel)
        assert row['time_s'] == pytest.approx(event.time_s, abs=1e-6)
        assert row['duration_s'] == pytest.approx(event.duration_s, abs=1e-6)
        assert row['peak'] == pytest.approx(event.peak, rel=1e-6)


def _rows(p, a: int, b: int):
    from npts_ros.estimator import Predictions
    return Predictions(stamp_ns=p.stamp_ns[a:b], floor=p.floor[a:b], outputs=p.outputs[a:b])


def _predictions(t: np.ndarray, a: np.ndarray, t0_ns: int = 1_700_000_000 * 10 ** 9):
    from npts_ros.estimator import Predictions
    stamps = t0_ns + np.round(t * 1e9).astype(np.int64)
    floor = np.column_stack([a, np.zeros_like(a), np.zeros_like(a)])
    outputs = np.column_stack([0.5 * a, np.zeros_like(a), 2.0 * a])
    return Predictions(stamp_ns=stamps, floor=floor, outputs=outputs)


def test_prediction_events_batched_as_the_node_does_give_the_events_of_one_push() -> None:
    """batch_s: 1-row pushes wait and are detected together; the events are those of one push
    of the whole record, including across a rate change (the detectors restart there)."""
    from npts_ros.estimator.events import PredictionEvents
    t, a = _record(burst=True)
    record = _predictions(t, a)
    half = len(t) // 2
    first, second = _rows(record, 0, half), _rows(record, half, len(t))
    whole = PredictionEvents()
    whole.push(first, 1.0 / FS)
    whole.push(second, 1.0 / (FS * 1.05))       # > 1 % rate change: detectors restart
    whole.close()
    batched = PredictionEvents(batch_s=0.25)
    for part, fs in ((first, FS), (second, FS * 1.05)):
        for i in range(len(part)):
            batched.push(_rows(part, i, i + 1), 1.0 / fs)
    assert batched.origin_ns == whole.origin_ns
    batched.close()
    assert whole.total >= 8 and batched.total == whole.total
    assert [(e.channel, e.kind, e.time_s, e.duration_s) for e in batched.events] == [
        (e.channel, e.kind, e.time_s, e.duration_s) for e in whole.events]
    for got, want in zip(batched.events, whole.events, strict=True):
        assert got.peak == pytest.approx(want.peak, rel=1e-9)


def test_prediction_events_pending_rows_are_detected_before_reading() -> None:
    from npts_ros.estimator.events import PredictionEvents
    t, a = _record()
    record = _predictions(t, a)
    events = PredictionEvents(batch_s=1e9)            # nothing would be detected by size
    for i in range(0, len(t), 50):
        events.push(_rows(record, i, i + 50), 1.0 / FS)
    direct = PredictionEvents()
    direct.push(record, 1.0 / FS)
    assert events.total == direct.total >= 3            # reading total detects the pending
