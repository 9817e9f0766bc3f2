"""
The input stage against ordinary driver data: every stamp pathology, checked end to end.

For each pathology a floor motion is simulated at the TRUE sample rate and the model's
response computed independently (``scipy.signal.lsim`` on the continuous state space, its
own linear interpolation of the input, state carried across a rate change). The estimator
gets only what an IMU driver would give: specific force with gravity, gyro, and stamps with
the pathology. Its predictions must match the truth within 0.2 dB (neonate and NPTS PSD,
1-30 Hz) and 5 % (r.m.s. time-series error), fed in blocks (offline) and sample by sample
(live).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from npts_ros.estimator import Estimator, EstimatorConfig, Predictions
from npts_ros.physics.model import state_space
from npts_ros.physics.params import PAPER_PARAMETERS

G = 9.80665
EPOCH_NS = 1_700_000_000 * 1_000_000_000
DURATION_S = 40.0
SETTLE_S = 12.0            # gravity tracker (4.5 s time constant) and model transients
RESTART_SETTLE_S = 1.5     # after a model restart (gap): the unknown state decays


def _floor_motion(t_s: np.ndarray, seed: int) -> np.ndarray:
    """Band-limited random floor heave acc., pitch rate, surge acc. at times ``t_s``."""
    rng = np.random.default_rng(seed)
    out = np.zeros((len(t_s), 3))
    for column, (amplitude, f_lo, f_hi) in enumerate(((1.0, 0.7, 30.0), (0.02, 0.7, 15.0),
                                                      (0.3, 0.7, 10.0))):
        freqs = rng.uniform(f_lo, f_hi, 60)
        phases = rng.uniform(0, 2 * np.pi, 60)
        weights = rng.uniform(0.5, 1.0, 60)
        out[:, column] = amplitude * (weights * np.sin(
            2 * np.pi * freqs * t_s[:, None] + phases)).sum(axis=1) / math.sqrt(30)
    return out


def _segments(*rates_and_durations):
    """True sample times (s) of consecutive segments at the given rates."""
    times, start = [], 0.0
    for fs, duration in rates_and_durations:
        n = int(round(duration * fs))
        times.append(start + np.arange(n) / fs)
        start += n / fs
    return np.concatenate(times)


def _truth(t_s: np.ndarray, floor: np.ndarray, restarts: list[int]) -> np.ndarray:
    """scipy.signal.lsim of the continuous model; restarted (zero state) at ``restarts``."""
    system = state_space(PAPER_PARAMETERS)
    lti = scipy.signal.StateSpace(system.A, system.B, system.C, system.D)
    out = np.empty((len(t_s), 3))
    edges = [0, *restarts, len(t_s)]
    for a, b in zip(edges[:-1], edges[1:]):
        # lsim needs an even grid; split further where the spacing changes (rate change)
        steps = np.diff(t_s[a:b])
        cuts = [a, *(a + 2 + np.flatnonzero(np.abs(np.diff(steps)) > 1e-6 * steps[1:])), b]
        state = None
        for c, d in zip(cuts[:-1], cuts[1:]):
            if d - c < 2:
                continue
            start = c if state is None else c - 1          # overlap one sample: continuity
            _, y, x = scipy.signal.lsim(lti, floor[start:d], t_s[start:d] - t_s[start],
                                        X0=state)
            out[start:d] = y
            state = x[-1]
    return out


def _imu(floor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Specific force (gravity on +z, REP 145) and gyro of a level floor IMU."""
    force = np.column_stack([floor[:, 2], np.zeros(len(floor)), G + floor[:, 0]])
    gyro = np.column_stack([np.zeros(len(floor)), floor[:, 1], np.zeros(len(floor))])
    return force, gyro


def _feed(stamps, force, gyro, *, chunk):
    estimator = Estimator(PAPER_PARAMETERS, EstimatorConfig(time_source='header'))
    parts = [estimator.process(stamps[i:i + chunk], force[i:i + chunk], gyro[i:i + chunk])
             for i in range(0, len(stamps), chunk)]
    parts.append(estimator.flush())
    return estimator, Predictions.concatenate(parts)


def _quantised(t_s, quantum_s):
    return EPOCH_NS + (np.floor(t_s / quantum_s) * round(quantum_s * 1e9)).astype(np.int64)


def _exact(t_s):
    return EPOCH_NS + np.round(t_s * 1e9).astype(np.int64)


def _pathologies():
    rng = np.random.default_rng(7)
    cases = {}
    t = _segments((400.0, DURATION_S))
    cases['400 Hz, 1 ms clock'] = (t, _quantised(t, 1e-3), None, [])
    t = _segments((1000.0, DURATION_S))
    jitter = np.round(rng.normal(0, 20e-6, len(t)) / 1e-4) * 1e-4
    cases['1 kHz, 100 us ticks + 20 us jitter'] = (
        t, _quantised(t + jitter + 1e-3, 1e-4), None, [])
    t = _segments((200.0, DURATION_S))
    cases['200 Hz, 10 ms clock'] = (t, _quantised(t, 1e-2), None, [])
    t = _segments((250.0, DURATION_S))
    cases['250 Hz, 1 ms clock'] = (t, _quantised(t, 1e-3), None, [])
    t = _segments((500.0, DURATION_S))
    burst = EPOCH_NS + (np.floor(np.arange(len(t)) / 8) * 8 * 2_000_000).astype(np.int64) \
        + 7 * 2_000_000       # a driver stamping each batch of 8 when the batch is read
    cases['500 Hz, bursts of 8'] = (t, burst, None, [])
    for fs in (400.0, 500.0, 1000.0):
        t = _segments((fs, DURATION_S))
        seconds = 1.7e9 + np.arange(len(t)) / fs            # a driver doing Time(seconds=t)
        cases[f'{fs:g} Hz, float-rounded stamps'] = (
            t, np.array([int(round(s * 1e9)) for s in seconds], dtype=np.int64), None, [])
    t = _segments((500.0, DURATION_S))
    keep = rng.uniform(size=len(t)) > 0.005                  # 0.5 % of samples dropped
    keep[10000:11000] = False                                # and a 2 s gap
    restart = int(np.flatnonzero(keep)[np.searchsorted(np.flatnonzero(keep), 11000)])
    cases['500 Hz, drops and a 2 s gap'] = (t, _exact(t), keep, [restart])
    t = _segments((1000.0, DURATION_S / 2), (500.0, DURATION_S / 2))
    cases['rate change 1 kHz -> 500 Hz'] = (t, _exact(t + 1e-4 * rng.normal(0, 0.1, len(t))),
                                            None, [])
    t = _segments((200.0, DURATION_S / 2), (1000.0, DURATION_S / 2))
    cases['rate change 200 Hz -> 1 kHz, 1 ms clock'] = (t, _quantised(t, 1e-3), None, [])
    return cases


CASES = _pathologies()


def _rows_of(stamps_in, stamps_out):
    """Input row of each prediction (predictions are an ordered subsequence; bursts repeat)."""
    rows, i = np.empty(len(stamps_out), dtype=np.int64), 0
    inputs = stamps_in.tolist()
    for k, stamp in enumerate(stamps_out.tolist()):
        while inputs[i] != stamp:
            i += 1
        rows[k] = i
        i += 1
    return rows


def _compare(t_s, truth, stamps_in, result, restarts_t):
    """Errors of the predictions against the truth at the samples both have."""
    rows = _rows_of(stamps_in, result.stamp_ns)
    t, predicted, expected = t_s[rows], result.outputs, truth[rows]
    mask = t >= SETTLE_S
    for restart in restarts_t:
        mask &= ~((t >= restart) & (t < restart + RESTART_SETTLE_S))
    errors = {}
    for column, name in ((0, 'npts_z_acc'), (2, 'neonate_z_acc')):
        p, e = predicted[mask, column], expected[mask, column]
        errors[f'{name} rms error'] = float(np.sqrt(np.mean((p - e) ** 2) / np.mean(e ** 2)))
        # PSD over the longest contiguous stretch of one true rate, at that rate
        dt = np.diff(t[mask])
        starts = np.flatnonzero((np.diff(rows[mask]) != 1)
                                | (np.abs(dt - np.median(dt)) > 0.5 * np.median(dt)))
        pieces = np.split(np.arange(mask.sum()), starts + 1)
        piece = max(pieces, key=len)
        fs = 1.0 / np.median(np.diff(t[mask][piece]))
        f, psd_p = scipy.signal.welch(p[piece], fs, nperseg=1000)
        _, psd_e = scipy.signal.welch(e[piece], fs, nperseg=1000)
        band = (f >= 1.0) & (f <= 30.0)
        errors[f'{name} PSD dB'] = float(np.max(np.abs(10 * np.log10(psd_p[band]
                                                                    / psd_e[band]))))
    return errors


@pytest.mark.parametrize('name', list(CASES))
def test_predictions_match_an_independent_simulation_at_the_true_rate(name):
    t_s, stamps, keep, restarts = CASES[name]
    floor = _floor_motion(t_s, seed=len(name))
    truth = _truth(t_s, floor, restarts)
    force, gyro = _imu(floor)
    if keep is not None:
        t_s, stamps, force, gyro, truth = (x[keep] for x in (t_s, stamps, force, gyro, truth))
    estimator, result = _feed(stamps, force, gyro, chunk=4096)
    assert len(result) >= 0.99 * len(stamps), estimator.health()
    restarts_t = [float(t_s[np.searchsorted(np.flatnonzero(keep), r)])
                  if keep is not None else float(t_s[r]) for r in restarts]
    # a rate change is found a few samples late: its transient settles like a restart's
    restarts_t += [DURATION_S / 2] if name.startswith('rate change') else []
    errors = _compare(t_s, truth, stamps, result, restarts_t)
    assert errors['neonate_z_acc PSD dB'] < 0.2, errors
    assert errors['npts_z_acc PSD dB'] < 0.2, errors
    assert errors['neonate_z_acc rms error'] < 0.05, errors
    assert errors['npts_z_acc rms error'] < 0.05, errors
    health = estimator.health()
    assert health.gap == len(restarts), health
    assert health.backwards == 0 and health.state_restarts == 0


@pytest.mark.parametrize('name', ['400 Hz, 1 ms clock', '500 Hz, bursts of 8',
                                  '500 Hz, drops and a 2 s gap', 'rate change 1 kHz -> 500 Hz'])
def test_live_sample_by_sample_equals_offline_blocks(name):
    t_s, stamps, keep, _ = CASES[name]
    t_s, stamps = t_s[:8000], stamps[:8000]
    force, gyro = _imu(_floor_motion(t_s, seed=1))
    if keep is not None:
        keep = keep[:8000]
        stamps, force, gyro = stamps[keep], force[keep], gyro[keep]
    live_estimator, live = _feed(stamps, force, gyro, chunk=1)
    offline_estimator, offline = _feed(stamps, force, gyro, chunk=4096)
    np.testing.assert_array_equal(live.stamp_ns, offline.stamp_ns)
    np.testing.assert_allclose(live.outputs, offline.outputs, rtol=0, atol=1e-9)
    assert live_estimator.health() == offline_estimator.health()


def test_rates_the_model_cannot_use_are_refused_once_by_name():
    t_s = _segments((20.0, 30.0))
    force, gyro = _imu(_floor_motion(t_s, seed=3))
    estimator, result = _feed(_exact(t_s), force, gyro, chunk=16)
    health = estimator.health()
    assert len(result) == 0 and health.refusal is not None
    assert 'sample rate 20.00 Hz is too low' in health.refusal
    assert health.bad['sample rate unusable'] > 0
    assert sum('too low' in e for e in result.events) == 1


@pytest.mark.parametrize('block', [1, 3, 8])
@pytest.mark.parametrize('full_scale', [None, 50.0])
def test_few_row_gate_decides_as_the_block_gate(full_scale, block):
    # SampleGate's path for a few rows (Python scalars) against its block path (numpy), every
    # reason, repeats inside a block and across two
    from npts_ros.imu.stage import SampleGate

    n = 40
    rng = np.random.default_rng(5)
    stamps = 1_000_000_000 + np.arange(n, dtype=np.int64) * 1_000_000
    force = np.column_stack([rng.normal(size=n), rng.normal(size=n), 9.8 + rng.normal(size=n)])
    gyro = 0.1 * rng.normal(size=(n, 3))
    force[3, 1], gyro[5, 2], stamps[7], stamps[9] = np.nan, -np.inf, 0, -5
    force[11], force[13, 0], force[15, 2], gyro[17, 1] = 0.0, 49.99999, -250.0, 45.0
    force[19, 0] = -0.0
    stamps[21], force[21], gyro[21] = stamps[20], force[20], gyro[20]      # a repeat
    stamps[23] = stamps[22]                                                 # a burst
    block_gate, rows = SampleGate(time_source='header', full_scale_m_s2=full_scale), \
        SampleGate(time_source='header', full_scale_m_s2=full_scale)
    stamps[30], force[30], gyro[30] = stamps[29], force[29], gyro[29]      # across blocks of 3
    whole = block_gate.push(stamps, force, gyro)
    one = [rows.push(stamps[i:i + block], force[i:i + block], gyro[i:i + block])
           for i in range(0, n, block)]
    np.testing.assert_array_equal(np.concatenate([g.stamp_ns for g in one]), whole.stamp_ns)
    np.testing.assert_array_equal(np.concatenate([g.specific_force for g in one]),
                                  whole.specific_force)
    assert rows.bad == block_gate.bad and rows.duplicate == block_gate.duplicate == 2
    assert sum(rows.bad.values()) == (8 if full_scale else 7)


@pytest.mark.parametrize('block', [1, 7, 64, 10_000])
def test_auto_time_source_is_decided_on_the_first_rows_whatever_the_blocks(block):
    # issue 25 item 1: USB packets of 10 samples stamped on receipt. On their first 64 rows
    # the header stamps show no steady rate (receive times); on a whole 10000-row chunk they
    # would pass. The decision must be the first 64 rows' (as the bag summary's), for any
    # block size, else the output bag and the CSV use two different clocks.
    from npts_ros.imu.stage import DECIDE_SAMPLES, SampleGate
    from npts_ros.imu.stamps import choose_time_source

    n, fs = 10_000, 1000.0
    rng = np.random.default_rng(1)
    packet = np.arange(n) // 10
    header = EPOCH_NS + np.round(((packet * 10 + 9) / fs + 3e-4 + rng.uniform(
        0.0, 5e-4, packet[-1] + 1)[packet]) * 1e9).astype(np.int64)
    receive = np.maximum.accumulate(header + rng.integers(20_000, 200_000, n))
    force = np.column_stack([np.zeros(n), np.zeros(n), np.full(n, G)]) \
        + 0.01 * rng.normal(size=(n, 3))
    gyro = 0.001 * rng.normal(size=(n, 3))
    first = choose_time_source(header[:DECIDE_SAMPLES], receive[:DECIDE_SAMPLES])[0]
    assert first == 'receive' and choose_time_source(header, receive)[0] == 'header'
    gate = SampleGate(time_source='auto')
    passed = [gate.push(header[i:i + block], force[i:i + block], gyro[i:i + block],
                        receive[i:i + block]) for i in range(0, n, block)]
    assert gate.time_source == first
    np.testing.assert_array_equal(np.concatenate([g.stamp_ns for g in passed]), receive)
