"""Tests of the replay's streaming whole-record state (flat memory for any bag length).

Truth: the batch computations over the whole record in hand: :func:`record_psd` over
:func:`contiguous_runs` with :func:`choose_nperseg` (scipy's Welch inside),
``sqrt(mean(x^2))``, ``running_rms(weighted(x))``, :func:`scipy.signal.spectrogram`, numpy
minima and maxima of index buckets; and for a replay, those of the Estimator's predictions
on the whole bag at once (:func:`replay_bags.estimator_on`). The streaming twins get the
same data in several chunkings. Tolerances: 1e-12 relative for sums of the same terms in
another order (PSD, r.m.s.), 1e-9 for the running r.m.s. (the batch's cumulative sum runs
over the whole record, so its own rounding grows with it).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.signal
from replay_bags import FS, T0_NS, estimator_on, road, write_road_bag

from npts_ros.estimator import Predictions
from npts_ros.offline import replay_offline
from npts_ros.offline.predicted import CHANNELS, PredictedRecord
from npts_ros.report.spectra import (
    StreamingRecordPsd,
    choose_nperseg,
    contiguous_runs,
    psd_peak_hz,
    record_psd,
)
from npts_ros.report.timeseries import Envelope, RunningRms, Spectrogram, TimeRecord
from npts_ros.vibration import running_rms, weighted


def _stamps_with_gaps(seed: int = 1) -> np.ndarray:
    """400 Hz for 50 s, a 1 s gap, 37.5 s, a short 1.5 s run, then 60 s at 500 Hz."""
    rng = np.random.default_rng(seed)
    a = np.arange(20_000) / 400.0
    b = a[-1] + 1.0 + np.arange(15_000) / 400.0
    c = b[-1] + 1.0 + np.arange(600) / 400.0
    d = c[-1] + 0.5 + np.arange(30_000) / 500.0
    t = np.concatenate([a, b, c, d])
    return (T0_NS + np.round((t + rng.normal(0.0, 20e-6, len(t))) * 1e9)).astype(np.int64)


def _push_in_chunks(target, size, *columns):
    n = len(columns[0])
    for start in range(0, n, size):
        target.push(*(c[start:start + size] for c in columns))


@pytest.mark.parametrize('chunk', [1, 333, 10_000, 10 ** 6])
@pytest.mark.parametrize('fs', [400.0, 500.0])
def test_streaming_record_psd_is_record_psd_over_the_contiguous_runs(chunk, fs):
    stamps = _stamps_with_gaps()
    x = np.random.default_rng(2).normal(size=(len(stamps), 4))
    truth = record_psd(stamps, x, fs=fs, nperseg=1000, runs=contiguous_runs(stamps))
    ours = StreamingRecordPsd(4)
    _push_in_chunks(ours, chunk, stamps, x)
    assert ours.choice() == choose_nperseg(max(b - a for a, b, _ in contiguous_runs(stamps)))
    got = ours.result(fs)
    assert got is not None and truth is not None
    assert got.settings() == truth.settings()
    np.testing.assert_array_equal(got.f_hz, truth.f_hz)
    np.testing.assert_allclose(got.psd, truth.psd, rtol=1e-12, atol=0.0)


def test_a_short_record_gets_the_fallback_segment_on_the_kept_samples():
    stamps = _stamps_with_gaps()[:3000]
    x = np.random.default_rng(3).normal(size=(3000, 4))
    ours = StreamingRecordPsd(4)
    _push_in_chunks(ours, 128, stamps, x)
    choice = ours.choice()
    assert choice == choose_nperseg(3000) and choice.nperseg == 750
    truth = record_psd(stamps, x, fs=400.0, nperseg=750)
    got = ours.result(400.0)
    assert got is not None and got.settings() == truth.settings()
    np.testing.assert_array_equal(got.psd, truth.psd)


def test_a_long_record_of_only_short_runs_past_the_cap_says_why_it_has_no_psd():
    # 3 runs of 3000 samples (each < 4 x 1000), 1 s apart; at most 5000 samples kept
    t = np.concatenate([k * 10.0 + np.arange(3000) / 400.0 for k in range(3)])
    stamps = (T0_NS + np.round(t * 1e9)).astype(np.int64)
    ours = StreamingRecordPsd(1, keep_samples=5000)
    _push_in_chunks(ours, 1000, stamps, np.ones(len(t)))
    choice = ours.choice()
    assert choice.nperseg is None and 'more than the 5000 samples kept' in choice.note
    assert ours.result(400.0) is None
    # a run that reaches 4 x nperseg later makes the paper's segment possible again
    t2 = 40.0 + np.arange(4000) / 400.0
    ours.push((T0_NS + np.round(t2 * 1e9)).astype(np.int64),
              np.random.default_rng(0).normal(size=4000))
    assert ours.choice().nperseg == 1000 and ours.result(400.0) is not None


def test_predicted_record_is_the_batch_of_the_whole_record():
    stamps = _stamps_with_gaps()
    rng = np.random.default_rng(4)
    floor, outputs = rng.normal(size=(len(stamps), 3)), rng.normal(size=(len(stamps), 3))
    record = PredictedRecord()
    for start in range(0, len(stamps), 777):
        part = slice(start, start + 777)
        record.push(Predictions(stamps[part], floor[part], outputs[part]))
    pitch = outputs[:, 1]
    assert record.samples == len(stamps)
    assert record.duration_s == (stamps[-1] - stamps[0]) / 1e9
    assert record.pitch_rms == pytest.approx(np.sqrt(np.mean(pitch ** 2)), rel=1e-12)
    assert record.pitch_peak == np.max(np.abs(pitch))
    series = np.column_stack([floor[:, 0], outputs[:, 0], outputs[:, 1], outputs[:, 2]])
    truth = record_psd(stamps, series, fs=400.0, nperseg=1000)
    got = record.spectra(400.0, 10.0)
    assert got.info.shown and got.info.channels == CHANNELS
    assert got.info.settings == truth.settings()
    np.testing.assert_allclose(got.spectra.psd, truth.psd, rtol=1e-12, atol=0.0)


# --- the time figures' decimated state ------------------------------------------------------

def test_an_envelope_keeps_every_sample_of_a_short_record():
    rng = np.random.default_rng(5)
    t, y = np.arange(3000) / 400.0, rng.normal(size=(3000, 2))
    env = Envelope(2, max_buckets=2000)
    _push_in_chunks(env, 333, t, y)
    assert not env.decimated
    for channel in range(2):
        times, values = env.points(channel)
        np.testing.assert_array_equal(times, t)
        np.testing.assert_array_equal(values, y[:, channel])


@pytest.mark.parametrize('chunk', [1, 999, 200_000])
def test_a_decimated_envelope_is_the_min_and_max_of_each_bucket(chunk):
    rng = np.random.default_rng(6)
    n = 123_457
    t, y = np.arange(n) / 400.0, rng.normal(size=n)
    env = Envelope(1, max_buckets=1000)
    _push_in_chunks(env, chunk, t, y)
    w = env.width
    whole = n // w
    assert env.decimated and w & (w - 1) == 0 and 1000 <= -(-n // w) <= 2000
    times, values = env.points(0)
    assert len(values) == 2 * -(-n // w)
    buckets = y[:whole * w].reshape(whole, w)
    pairs = values[:2 * whole].reshape(whole, 2)
    np.testing.assert_array_equal(pairs.min(axis=1), buckets.min(axis=1))
    np.testing.assert_array_equal(pairs.max(axis=1), buckets.max(axis=1))
    assert np.all(np.diff(times) >= 0)                 # each pair in time order
    np.testing.assert_array_equal(values[2 * whole:], [y[whole * w:].min(), y[whole * w:].max()]
                                  if y[whole * w:].argmin() < y[whole * w:].argmax()
                                  else [y[whole * w:].max(), y[whole * w:].min()])
    assert values.max() == y.max() and values.min() == y.min()


@pytest.mark.parametrize('chunk', [1, 777, 10 ** 6])
def test_the_running_rms_is_the_batch_running_rms_of_the_weighted_record(chunk):
    rng = np.random.default_rng(7)
    n = 20_000
    t, x = np.arange(n) / FS, rng.normal(size=(n, 3))
    ours = RunningRms(FS, 3, tau_s=1.0, max_buckets=10 ** 5)
    _push_in_chunks(ours, chunk, t, x)
    m = int(FS)
    for channel in range(3):
        truth = running_rms(weighted(x[:, channel], FS), FS, tau_s=1.0)
        times, values = ours.envelope.points(channel)
        np.testing.assert_array_equal(times, t[m - 1:])
        np.testing.assert_allclose(values, truth, rtol=1e-9, atol=0.0)
        assert ours.maximum[channel] == pytest.approx(truth.max(), rel=1e-9)


def test_the_spectrogram_is_scipys_then_the_mean_of_neighbouring_columns():
    rng = np.random.default_rng(8)
    x = rng.normal(size=60_000)
    f, t, sxx = scipy.signal.spectrogram(x, fs=FS, window='hann', nperseg=800, noverlap=400,
                                         detrend='constant')
    band = f <= 50.0
    whole = Spectrogram(FS, max_columns=1000)
    _push_in_chunks(whole, 1234, x)
    f_ours, t_ours, s_ours, nperseg = whole.result()
    assert nperseg == 800 and not whole.decimated
    np.testing.assert_array_equal(f_ours, f[band])
    np.testing.assert_allclose(t_ours, t, rtol=1e-12)
    np.testing.assert_allclose(s_ours, sxx[band], rtol=1e-12, atol=0.0)
    small = Spectrogram(FS, max_columns=20)        # 149 columns: averaged 4 at a time
    _push_in_chunks(small, 5000, x)
    f_s, t_s, s_s, _ = small.result()
    assert small.width == 4
    k = sxx.shape[1] // 4
    np.testing.assert_allclose(s_s[:, :k], sxx[band][:, :4 * k].reshape(-1, k, 4).mean(axis=2),
                               rtol=1e-12)
    np.testing.assert_allclose(s_s[:, k:], sxx[band][:, 4 * k:].mean(axis=1, keepdims=True),
                               rtol=1e-12)
    np.testing.assert_allclose(t_s[:k], t[:4 * k].reshape(k, 4).mean(axis=1), rtol=1e-12)


def test_a_record_shorter_than_a_segment_gets_scipys_spectrogram_of_it():
    x = np.random.default_rng(9).normal(size=500)         # < 2 s at 400 Hz
    ours = Spectrogram(FS)
    _push_in_chunks(ours, 64, x)
    f, t, sxx = scipy.signal.spectrogram(x, fs=FS, window='hann', nperseg=500, noverlap=250,
                                         detrend='constant')
    f_ours, t_ours, s_ours, nperseg = ours.result()
    assert nperseg == 500
    np.testing.assert_array_equal(s_ours, sxx[f <= 50.0])


def test_the_time_record_state_is_bounded_by_its_buckets_not_the_record():
    record = TimeRecord(FS, max_buckets=500, max_columns=50)
    rng = np.random.default_rng(10)
    for k in range(40):
        stamps = T0_NS + (k * 10_000 + np.arange(10_000, dtype=np.int64)) * 2_500_000
        record.push(stamps, rng.normal(size=(10_000, 3)), rng.normal(size=(10_000, 3)))
    assert record.samples == 400_000
    for times, values in [*record.histories().values(), *record.running_rms().values()]:
        assert len(times) == len(values) <= 2 * 2 * 500 + 2
    _, t, sxx, _ = record.spectrogram.result()
    assert sxx.shape[1] == len(t) <= 2 * 50 + 1


# --- a replay ---------------------------------------------------------------------------------

def test_a_replays_metrics_are_the_batch_figures_of_its_predictions(tmp_path):
    data = road(int(30 * FS), seed=11)
    stamps = data['stamps'].copy()
    stamps[int(14 * FS):] += 2 * 10 ** 9                 # a 2 s gap: two contiguous runs
    bag = write_road_bag(tmp_path / 'bag', data, measured=False, header_stamps=stamps)
    result = replay_offline(bag, tmp_path / 'out', chunk_size=777, plots=False)
    assert result.error is None
    doc = json.loads((tmp_path / 'out' / 'metrics.json').read_text())
    t, floor, outputs = estimator_on(bag)
    assert doc['samples'] == len(t)
    assert doc['duration_s'] == (t[-1] - t[0]) / 1e9
    pitch = outputs[:, 1]
    assert doc['npts_pitch']['rms'] == pytest.approx(np.sqrt(np.mean(pitch ** 2)), rel=1e-12)
    assert doc['npts_pitch']['peak'] == pytest.approx(np.max(np.abs(pitch)), rel=1e-12)
    runs = contiguous_runs(t)
    assert len(runs) == 2
    choice = choose_nperseg(max(b - a for a, b, _ in runs))
    series = np.column_stack([floor[:, 0], outputs[:, 0], outputs[:, 1], outputs[:, 2]])
    truth = record_psd(t, series, fs=doc['sample_rate_hz'], nperseg=choice.nperseg, runs=runs)
    for key, value in truth.settings().__dict__.items():
        assert doc['psd'][key] == value, key
    for name, row in (('floor', 0), ('npts', 1), ('neonate', 3)):
        assert doc[name]['psd_peak_hz'] == psd_peak_hz(truth.f_hz, truth.psd[row])
    assert doc['npts_pitch']['psd_peak_hz'] == psd_peak_hz(truth.f_hz, truth.psd[2])


def _replay_peak_bytes(tmp_path, seconds: float) -> int:
    """Peak of the Python heap (tracemalloc: numpy's buffers included) of a whole replay."""
    import tracemalloc
    bag = write_road_bag(tmp_path / f'bag{seconds:g}', road(int(seconds * FS), seed=12),
                         measured=False)
    tracemalloc.start()
    try:
        result = replay_offline(bag, tmp_path / f'out{seconds:g}', plots=False,
                                helper_processes=False)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert result.error is None
    return peak


@pytest.mark.slow
def test_a_replays_memory_does_not_grow_with_the_record(tmp_path):
    # keeping the predictions costs 56 B a sample, the batch figures at the end about as
    # much again (the code before: 111 B a sample here, 12 MB for the 108 000 more samples);
    # what does not depend on the length still moves by a few MB between runs (the output
    # bag's writer thread queues up to 4 chunks of 1 MB)
    short, long_ = _replay_peak_bytes(tmp_path, 30.0), _replay_peak_bytes(tmp_path, 300.0)
    assert long_ - short < 5e6, (short, long_)
