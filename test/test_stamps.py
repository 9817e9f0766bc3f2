"""
Tests of the stamp clock against generated driver pathologies with a known true rate.

Every stream is made from true sample times ``t0 + k / fs`` and then stamped the way a driver
would (quantised clock, jitter, batches, float seconds, drops, gaps, steps, rate changes);
the assertions compare with that truth, never with the code's own output.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from npts_ros.errors import InputError, ParameterError

from npts_ros.imu import stamps

T0 = 1_700_000_000 * 10**9      # an epoch stamp (ns)
MS, US = 1_000_000, 1_000


def true_times(fs, n, *, t0=T0, jitter_ns=0.0, seed=0):
    """Sample times (ns) at ``fs`` with Gaussian jitter, from ``t0``."""
    rng = np.random.default_rng(seed)
    exact = np.arange(n) * (1e9 / fs)
    return t0 + np.rint(exact + rng.normal(0.0, jitter_ns, n) if jitter_ns else exact).astype(
        np.int64)


def clocked(fs, n, quantum_ns, *, jitter_ns=0.0, phase_ns=123_457, seed=0):
    """Times stamped by a clock with ``quantum_ns`` ticks (truncated, as a counter does)."""
    times = true_times(fs, n, t0=T0 + phase_ns, jitter_ns=jitter_ns, seed=seed)
    return times // quantum_ns * quantum_ns


def batched(n, size, spacing_ns, fs=1000.0):
    """Samples stamped in batches of ``size`` when the batch completes, ``spacing_ns`` apart."""
    k = np.arange(n)
    period = 1e9 / fs
    return T0 + np.rint((k // size * size + size - 1) * period).astype(np.int64) + (
        k % size) * spacing_ns


def float_seconds(fs, n):
    """Stamps computed in float seconds at epoch, then converted to integer ns."""
    return np.round((1.7e9 + np.arange(n) / fs) * 1e9).astype(np.int64)


def drop(stamps_ns, fraction, seed=1):
    """Randomly drop samples, keeping the first and last: (kept stamps, number dropped)."""
    keep = np.random.default_rng(seed).random(len(stamps_ns)) >= fraction
    keep[0] = keep[-1] = True
    return stamps_ns[keep], int(np.count_nonzero(~keep))


def rate_error(period_s, fs):
    return abs(period_s * fs - 1.0)


# name: (stamps, true rate) -- clean patterns, no events
PATTERNS = {
    '400Hz_1ms_clock': (clocked(400, 20_000, MS), 400.0),
    '1kHz_100us_ticks': (clocked(1000, 20_000, 100 * US, jitter_ns=20 * US), 1000.0),
    '200Hz_10ms_clock': (clocked(200, 20_000, 10 * MS), 200.0),
    '250Hz_1ms_clock': (clocked(250, 20_000, MS, jitter_ns=300 * US), 250.0),
    '1kHz_jitter_20us': (true_times(1000, 20_000, jitter_ns=20 * US), 1000.0),
    '100Hz_jitter_1ms': (true_times(100, 20_000, jitter_ns=MS), 100.0),
    'bursts_8_equal': (batched(20_000, 8, 0), 1000.0),
    'bursts_10_5us': (batched(20_000, 10, 5 * US), 1000.0),
    'float_400Hz': (float_seconds(400, 20_000), 400.0),
    'float_500Hz': (float_seconds(500, 20_000), 500.0),
    'float_1kHz': (float_seconds(1000, 20_000), 1000.0),
}


def rate_change(f1, f2, n=3000, jitter_ns=20 * US, quantum_ns=1, second_jitter_ns=None):
    first = true_times(f1, n, jitter_ns=jitter_ns, seed=3)
    second = true_times(f2, n, t0=int(first[-1] + 1e9 / f2),
                        jitter_ns=jitter_ns if second_jitter_ns is None else second_jitter_ns,
                        seed=4)
    return np.concatenate([first, second]) // quantum_ns * quantum_ns


def gap(seconds, n=5000, jitter_ns=0.0):
    first = true_times(1000, n, jitter_ns=jitter_ns, seed=5)
    second = true_times(1000, n, t0=int(first[-1] + MS + seconds * 1e9), jitter_ns=jitter_ns,
                        seed=6)
    return np.concatenate([first, second])


def late_queue():
    """1 kHz with a 5 ms stall: five samples held, then released 3 us apart."""
    x = true_times(1000, 10_000, jitter_ns=5 * US, seed=7)
    x[5000:5005] = x[5005] - 15 * US + np.arange(5) * 3 * US
    return x


EVENTS = {
    'drops_1k': drop(true_times(1000, 20_000, jitter_ns=20 * US), 0.01)[0],
    'drops_bursts_8': drop(batched(20_000, 8, 0), 0.01)[0],
    'drops_200Hz_10ms': drop(clocked(200, 20_000, 10 * MS), 0.01)[0],
    'gap_2s': gap(2.0),
    'step_10s': gap(10.0, jitter_ns=20 * US),
    'backwards': np.concatenate([true_times(1000, 4000, seed=8),
                                 true_times(1000, 4000, t0=T0 - 3 * 10**9, seed=9)]),
    '1k_to_500': rate_change(1000, 500),
    '1k_to_100': rate_change(1000, 100),
    '400_to_1k': rate_change(400, 1000),
    '100_to_1k': rate_change(100, 1000),
    'late_queue': late_queue(),
    'stale_first': np.concatenate([[T0 - 3 * 10**9], true_times(1000, 3000, seed=10)]),
    'long_quantised': clocked(400, 150_000, MS, jitter_ns=50 * US),
    'receive_noise': np.sort(true_times(100, 5000, jitter_ns=10 * MS, seed=14)),
    '1k_to_250_jitter': rate_change(1000, 250, second_jitter_ns=200 * US),
}


def run(stamps_ns, **options):
    clock = stamps.SampleClock(**options)
    return clock.update_many(stamps_ns), clock.summary()


def non_ok(report):
    return np.flatnonzero(report.kind != 'ok')


# --- the long-run rate on patterns --------------------------------------------------------

@pytest.mark.parametrize('name', PATTERNS)
def test_rate_of_stamp_patterns(name):
    """Within 0.05 % from a few hundred samples on, never an event, for every pattern."""
    x, fs = PATTERNS[name]
    report, summary = run(x)
    assert len(report) == len(x)
    assert list(non_ok(report)) == [] and summary.missed == 0
    assert summary.gaps == summary.rate_changes == summary.backwards == 0
    after = report.period_s[500:]
    assert np.all(np.isfinite(after))
    assert np.max(np.abs(after * fs - 1.0)) < 5e-4
    assert rate_error(summary.period_s, fs) < 1e-5
    assert summary.rate_hz == pytest.approx(fs, rel=1e-5)


@pytest.mark.parametrize('fs', [400, 500, 1000])
def test_float_rounded_stamps_within_ppm(fs):
    """Stamps rounded through float seconds at epoch: the rate to 10 ppm once warm."""
    report, summary = run(float_seconds(fs, 5000))
    warm = np.isfinite(report.period_s)
    assert np.argmax(warm) <= 40 and warm[40:].all()
    assert np.max(np.abs(report.period_s[200:] * fs - 1.0)) < 1e-5
    assert summary.quantum_s is None


def test_a_1ms_clock_at_400hz_is_400hz():
    """The case the old estimator got wrong: stamp differences of 2 and 3 ms."""
    x = clocked(400, 2000, MS)
    assert set(np.diff(x).tolist()) == {2 * MS, 3 * MS}
    summary = run(x)[1]
    assert summary.rate_hz == pytest.approx(400.0, rel=1e-5)
    assert summary.quantum_s == pytest.approx(1e-3)
    assert summary.jitter_s == pytest.approx(1e-3 / math.sqrt(12.0), rel=0.2)


def test_epoch_and_small_stamps_give_the_same_numbers():
    """Arithmetic is relative to the run: shifting every stamp changes nothing."""
    x = clocked(400, 5000, MS, jitter_ns=30 * US)
    a, b = run(x)[0], run(x - T0 + 10**9)[0]
    np.testing.assert_array_equal(a.period_s, b.period_s)
    np.testing.assert_array_equal(a.rel_stderr, b.rel_stderr)


# --- warm-up --------------------------------------------------------------------------------

def test_warm_up_gives_the_period_after_warmup_samples():
    report, _ = run(true_times(1000, 200, jitter_ns=20 * US), warmup_samples=50)
    warm = np.isfinite(report.period_s)
    assert not warm[:49].any() and warm[49:].all()
    assert np.all(report.rel_stderr[49:] <= 0.005)
    assert np.isnan(report.rel_stderr[:49]).all()


def test_a_very_noisy_stream_still_gets_a_period():
    """Jitter of three periods: warm by the cap (16 x warmup_samples), rate still right."""
    x = np.sort(true_times(100, 3000, jitter_ns=30 * MS, seed=2))
    report, summary = run(x)
    assert np.isfinite(report.period_s[16 * 32:]).all()
    assert summary.rate_hz == pytest.approx(100.0, rel=0.01)


# --- drops ----------------------------------------------------------------------------------

@pytest.mark.parametrize('name,x,fs', [
    ('clean_1k', true_times(1000, 30_000), 1000.0),
    ('jitter_1k_20us', true_times(1000, 30_000, jitter_ns=20 * US), 1000.0),
    ('400Hz_1ms_clock', clocked(400, 30_000, MS), 400.0),
    ('100Hz_jitter_1ms', true_times(100, 30_000, jitter_ns=MS), 100.0),
])
def test_random_drops_are_counted_on_fine_stamps(name, x, fs):
    kept, dropped = drop(x, 0.01)
    report, summary = run(kept)
    assert rate_error(summary.period_s, fs) < 5e-4
    assert abs(summary.missed - dropped) <= 0.03 * dropped
    assert summary.gaps == summary.rate_changes == 0 and list(non_ok(report)) == []


@pytest.mark.parametrize('name,x,fs', [
    ('bursts_8_equal', batched(30_000, 8, 0), 1000.0),
    ('bursts_10_5us', batched(30_000, 10, 5 * US), 1000.0),
    ('200Hz_10ms_clock', clocked(200, 30_000, 10 * MS), 200.0),
])
@pytest.mark.parametrize('seed', [1, 5, 7])
def test_random_drops_hidden_by_the_pattern_do_not_bias_the_rate(name, x, fs, seed):
    """Single drops inside a batch or a coarse tick cannot be seen; the rate must not move."""
    kept, dropped = drop(x, 0.01, seed=seed)
    report, summary = run(kept)
    assert rate_error(summary.period_s, fs) < 5e-4
    assert summary.missed <= 1.1 * dropped
    assert summary.gaps == summary.rate_changes == 0 and list(non_ok(report)) == []


@pytest.mark.parametrize('x', [
    np.sort(true_times(100, 5000, jitter_ns=10 * MS, seed=14)),          # jitter of a period
    np.maximum.accumulate(true_times(100, 5000) + np.rint(                # latency, in order
        np.random.default_rng(15).exponential(5 * MS, 5000)).astype(np.int64)),
])
def test_receive_time_noise_is_not_taken_for_drops(x):
    """Latency jitter of half a period to a period: no drops invented, no events."""
    report, summary = run(x)
    assert summary.rate_hz == pytest.approx(100.0, rel=1e-3)
    assert summary.missed <= 10
    assert summary.gaps == summary.rate_changes == 0 and list(non_ok(report)) == []


def test_a_stall_and_its_queue_are_not_drops():
    """A sample 5 ms late, then the held ones at once: late samples, no drops, no events."""
    report, summary = run(EVENTS['late_queue'])
    assert summary.missed == 0 and list(non_ok(report)) == []
    assert summary.rate_hz == pytest.approx(1000.0, rel=1e-5)


# --- gaps, steps, backward stamps -----------------------------------------------------------

def test_a_2s_gap_at_1khz():
    report, summary = run(EVENTS['gap_2s'])
    assert list(non_ok(report)) == [5000] and report.kind[5000] == 'gap'
    assert (summary.gaps, summary.rate_changes, summary.missed) == (1, 0, 0)
    assert summary.gap_time_s == pytest.approx(2.0, abs=2e-3)
    assert summary.rate_hz == pytest.approx(1000.0, rel=1e-6)
    assert np.isnan(report.period_s[5000]) and np.isfinite(report.period_s[5040:]).all()


def test_a_clock_step_forward_is_a_gap():
    report, summary = run(EVENTS['step_10s'])
    assert list(non_ok(report)) == [5000] and report.kind[5000] == 'gap'
    assert (summary.gaps, summary.rate_changes) == (1, 0)
    assert summary.gap_time_s == pytest.approx(10.0, abs=1e-3)
    assert summary.rate_hz == pytest.approx(1000.0, rel=1e-5)


def test_a_backward_step_restarts_the_run():
    report, summary = run(EVENTS['backwards'])
    assert list(non_ok(report)) == [4000] and report.kind[4000] == 'backwards'
    assert report.dt_s[4000] < 0.0
    assert (summary.backwards, summary.gaps, summary.rate_changes) == (1, 0, 0)
    assert np.isnan(report.period_s[4000:4030]).all()
    assert rate_error(report.period_s[-1], 1000.0) < 1e-9


def test_a_stale_first_stamp_is_dropped_as_a_gap():
    """A stale first message (3 s old) must not bias the first run."""
    report, summary = run(EVENTS['stale_first'])
    assert summary.gaps == 1
    assert rate_error(summary.period_s, 1000.0) < 1e-6
    warm = np.isfinite(report.period_s)
    assert np.max(np.abs(report.period_s[warm] * 1000.0 - 1.0)) < 1e-3


def test_gap_with_a_small_rate_change_is_a_gap_with_a_large_one_a_rate_change():
    first = true_times(1000, 3000, seed=11)
    for f2, gaps, changes in [(1003.0, 1, 0), (1100.0, 0, 1)]:
        second = true_times(f2, 3000, t0=int(first[-1] + 3e9), seed=12)
        summary = run(np.concatenate([first, second]))[1]
        assert (summary.gaps, summary.rate_changes) == (gaps, changes)
        assert summary.rate_hz == pytest.approx(f2, rel=1e-4)


# --- rate changes ---------------------------------------------------------------------------

@pytest.mark.parametrize('quantum_ns', [1, MS])
@pytest.mark.parametrize('f1,f2', [(1000, 500), (1000, 100), (400, 1000), (100, 1000)])
def test_rate_changes_are_one_event_near_the_change(f1, f2, quantum_ns):
    report, summary = run(rate_change(f1, f2, quantum_ns=quantum_ns))
    events = non_ok(report)
    assert len(events) == 1 and 3000 <= events[0] <= 3020
    assert (summary.rate_changes, summary.gaps, summary.missed) == (1, 0, 0)
    assert np.isnan(report.period_s[events[0]])
    assert rate_error(report.period_s[events[0] + 100], f2) < 5e-4
    assert summary.rate_hz == pytest.approx(f2, rel=1e-5)


def test_a_slower_rate_seen_first_as_drops_then_as_a_gap_counts_no_drops():
    """1 kHz -> 250 Hz with 200 us jitter: drops, then a gap; confirmed as a rate change."""
    report, summary = run(rate_change(1000, 250, second_jitter_ns=200 * US))
    assert len(non_ok(report)) == 1 and 3000 <= non_ok(report)[0] <= 3010
    assert (summary.rate_changes, summary.gaps, summary.missed) == (1, 0, 0)
    assert summary.rate_hz == pytest.approx(250.0, rel=1e-4)


def test_1khz_to_100hz_is_exactly_one_rate_change_and_no_missed():
    report, summary = run(rate_change(1000, 100, jitter_ns=0.0))
    assert list(non_ok(report)) == [3000]
    assert report.missed.sum() == 0
    assert (summary.rate_changes, summary.gaps, summary.missed, summary.backwards) == (
        1, 0, 0, 0)


# --- quantum, time source -------------------------------------------------------------------

@pytest.mark.parametrize('x,quantum', [
    (clocked(400, 5000, MS), MS),
    (clocked(1000, 5000, 100 * US, jitter_ns=20 * US), 100 * US),
    (clocked(200, 5000, 10 * MS), 10 * MS),
    (clocked(250, 5000, MS, jitter_ns=300 * US), MS),
])
def test_quantum_of_a_coarse_clock(x, quantum):
    assert stamps.stamp_quantum_ns(x) == quantum
    assert stamps.analyse_stamps(x).quantum_s == pytest.approx(quantum * 1e-9)


@pytest.mark.parametrize('x', [
    true_times(1000, 5000, jitter_ns=20 * US),           # ns stamps
    drop(true_times(1000, 5000), 0.01)[0],               # a clean clock with drops: T, 2T
    true_times(1000, 5000),                              # one difference only
])
def test_no_quantum_for_fine_or_clean_stamps(x):
    assert stamps.stamp_quantum_ns(x) is None
    assert stamps.analyse_stamps(x).quantum_s is None


def test_quantum_ignores_a_few_odd_differences():
    x = clocked(400, 5000, MS)
    x[2500:] += 1234                                     # one odd step, then on the grid again
    assert stamps.stamp_quantum_ns(x) == MS


def test_time_source_header_when_good():
    header = clocked(400, 4000, MS)
    rng = np.random.default_rng(13)
    receive = true_times(400, 4000) + np.rint(rng.exponential(300 * US, 4000)).astype(np.int64)
    source, reason = stamps.choose_time_source(header, receive)
    assert source == 'header'
    assert reason.startswith('header stamps: 400.00 Hz, jitter 0.2') and '1 ms clock quantum' in (
        reason)


def test_time_source_receive_when_header_zero():
    receive = true_times(400, 1000, jitter_ns=50 * US)
    source, reason = stamps.choose_time_source(np.zeros(1000, dtype=np.int64), receive)
    assert (source, reason) == ('receive', 'receive times: header stamps all zero')


def test_time_source_receive_when_header_coarse():
    """A 10 ms clock at 400 Hz (jitter 2.9 ms, > 20 % of a period) vs 50 us receive jitter."""
    header = clocked(400, 4000, 10 * MS)
    receive = true_times(400, 4000, jitter_ns=50 * US)
    source, reason = stamps.choose_time_source(header, receive)
    assert source == 'receive'
    assert '10 ms clock quantum' in reason and 'receive jitter' in reason


def test_time_source_input_errors():
    with pytest.raises(InputError):
        stamps.choose_time_source(np.arange(5), np.arange(6))
    with pytest.raises(InputError):
        stamps.choose_time_source(np.arange(5.0), np.arange(5.0))


# --- invariances ----------------------------------------------------------------------------

ALL_STREAMS = {**{k: v[0] for k, v in PATTERNS.items()}, **EVENTS}


def assert_same_report(a, b):
    np.testing.assert_array_equal(a.kind, b.kind)
    np.testing.assert_array_equal(a.missed, b.missed)
    for field in ('period_s', 'rel_stderr', 'dt_s'):
        x, y = getattr(a, field), getattr(b, field)
        np.testing.assert_array_equal(np.isnan(x), np.isnan(y))
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=0.0, equal_nan=True)


def concatenated(reports):
    return stamps.StampReport(**{field: np.concatenate([getattr(r, field) for r in reports])
                                 for field in ('kind', 'period_s', 'rel_stderr', 'dt_s',
                                               'missed')})


@pytest.mark.parametrize('name', ALL_STREAMS)
def test_any_chunking_gives_the_same_report(name):
    x = ALL_STREAMS[name]
    whole, summary = run(x)
    rng = np.random.default_rng(len(name))
    for largest in (3, 100, 5000):
        clock = stamps.SampleClock()
        cuts = np.cumsum(rng.integers(1, largest + 1, size=len(x)))
        pieces = np.split(x, cuts[cuts < len(x)])
        assert_same_report(whole, concatenated([clock.update_many(p) for p in pieces]))
        assert clock.summary() == summary


@pytest.mark.parametrize('name', ALL_STREAMS)
def test_update_one_by_one_equals_update_many(name):
    x = ALL_STREAMS[name][:40_000]
    whole, summary = run(x)
    clock = stamps.SampleClock()
    checks = [clock.update(int(v)) for v in x]
    single = stamps.StampReport(
        kind=np.array([c.kind for c in checks]), period_s=np.array([c.period_s for c in checks]),
        rel_stderr=np.array([c.rel_stderr for c in checks]),
        dt_s=np.array([c.dt_s for c in checks]),
        missed=np.array([c.missed for c in checks], dtype=np.int64))
    assert_same_report(whole, single)
    assert clock.summary() == summary
    assert clock.last_stamp_ns == int(x[-1])
    assert clock.warm == bool(np.isfinite(whole.period_s[-1]))
    assert clock.period_s == whole.period_s[-1] or math.isnan(clock.period_s)


@pytest.mark.parametrize('name', ['gap_2s', '1k_to_500', 'drops_bursts_8'])
def test_analyse_stamps_is_the_clock_summary(name):
    x = ALL_STREAMS[name]
    assert stamps.analyse_stamps(x) == run(x)[1]
    assert stamps.analyse_stamps(x, gap_factor=8.0) == run(x, gap_factor=8.0)[1]


# --- API details ----------------------------------------------------------------------------

def test_summary_is_json_friendly():
    summary = stamps.SampleClock().summary()
    data = summary.as_dict()
    assert data['rate_hz'] is None and data['samples'] == 0
    json.dumps(data)
    full = run(EVENTS['gap_2s'])[1].as_dict()
    assert set(full) == {f.name for f in stamps.dataclasses.fields(stamps.StampSummary)}
    assert json.loads(json.dumps(full))['gaps'] == 1


def test_first_sample_and_reset():
    clock = stamps.SampleClock()
    first = clock.update(T0)
    assert (first.kind, first.missed) == ('ok', 0) and math.isnan(first.dt_s)
    report = clock.update_many(true_times(1000, 100, t0=T0 + MS))
    assert report.dt_s[0] == pytest.approx(1e-3) and clock.warm
    clock.reset()
    assert clock.last_stamp_ns is None and not clock.warm and math.isnan(clock.period_s)
    after = clock.update(T0 + 10**9)
    assert math.isnan(after.dt_s) and math.isnan(after.period_s)
    assert clock.summary().samples == 102


def test_burst_statistics():
    summary = run(batched(8000, 8, 0))[1]
    assert summary.bursts == pytest.approx(1000, abs=20)
    assert summary.burst_fraction == pytest.approx(7 / 8, abs=0.01)
    assert run(true_times(1000, 2000))[1].bursts == 0


def test_stamp_kinds_and_lengths():
    assert stamps.STAMP_KINDS == ('ok', 'gap', 'backwards', 'rate_change')
    report = run(EVENTS['backwards'])[0]
    assert len(report) == 8000 and set(report.kind) <= set(stamps.STAMP_KINDS)
    assert report.missed.dtype == np.int64 and report.period_s.dtype == np.float64
    assert len(stamps.SampleClock().update_many(np.array([], dtype=np.int64))) == 0


@pytest.mark.parametrize('options', [
    {'gap_factor': 1.0}, {'gap_factor': 0.5}, {'gap_factor': math.nan},
    {'gap_factor': math.inf}, {'gap_factor': '5'},
    {'warmup_samples': 2}, {'warmup_samples': 3.5}, {'warmup_samples': True},
    {'warmup_samples': 10**7},
])
def test_bad_options_raise_parameter_error(options):
    with pytest.raises(ParameterError) as err:
        stamps.SampleClock(**options)
    assert '\n' not in str(err.value) and isinstance(err.value, ValueError)


def test_bad_stamps_raise_input_error():
    clock = stamps.SampleClock()
    with pytest.raises(InputError):
        clock.update(1.5e18)
    with pytest.raises(InputError):
        clock.update_many(np.zeros((2, 2), dtype=np.int64))
    with pytest.raises(InputError):
        clock.update_many([1.0, 2.0])
    with pytest.raises(InputError):
        stamps.stamp_quantum_ns(np.ones(3))
