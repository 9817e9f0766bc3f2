"""Tests of npts_ros.vibration.psd against scipy.signal.welch, Parseval and analytic tones."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.signal

from npts_ros.errors import InputError, ParameterError
from npts_ros.vibration.psd import RollingWelch, band_rms, welch_psd


def _rel_err(a: np.ndarray, b: np.ndarray) -> float:
    """Largest absolute difference relative to the largest value of ``b``."""
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _push_randomly(rw: RollingWelch, x: np.ndarray, rng: np.random.Generator) -> None:
    """Push ``x`` (n, C) in random chunks from 1 to 700 samples."""
    i = 0
    while i < x.shape[0]:
        k = int(rng.integers(1, 700))
        rw.push(x[i:i + k])
        i += k


def test_welch_psd_is_scipy_welch_with_paper_defaults() -> None:
    rng = np.random.default_rng(0)
    x = rng.standard_normal((3, 5000))
    f, p = welch_psd(x, 500.0)
    f_ref, p_ref = scipy.signal.welch(x, fs=500.0, window='hann', nperseg=1000,
                                      noverlap=500, detrend='constant')
    np.testing.assert_array_equal(f, f_ref)
    np.testing.assert_allclose(p, p_ref, rtol=1e-12)
    np.testing.assert_allclose(f, np.fft.rfftfreq(1000, 1 / 500.0), rtol=0, atol=0)
    f0, p0 = welch_psd(x.T, 500.0, axis=0)
    np.testing.assert_allclose(p0.T, p_ref, rtol=1e-12)


@pytest.mark.parametrize(
    ('nperseg', 'noverlap', 'window', 'detrend', 'n_channels', 'n_segments'),
    [
        (1000, None, 'hann', 'constant', 4, 8),       # the paper's setting
        (256, 192, 'hamming', 'linear', 2, 5),        # 75 % overlap, linear detrend
        (255, 0, 'boxcar', False, 1, 3),              # odd length, no overlap, no detrend
        (128, 100, ('tukey', 0.25), 'constant', 3, 1),
        (300, 299, 'blackman', False, 2, 4),          # hop of one sample
    ])
def test_rolling_welch_equals_scipy_on_its_data_window(
        nperseg: int, noverlap: int | None, window: object, detrend: object,
        n_channels: int, n_segments: int) -> None:
    rng = np.random.default_rng(nperseg)
    fs = 400.0
    x = rng.standard_normal((6000, n_channels)) + 0.3 * np.arange(6000)[:, None] / 6000
    rw = RollingWelch(fs, n_channels=n_channels, nperseg=nperseg, noverlap=noverlap,
                      n_segments=n_segments, window=window, detrend=detrend)
    hop = nperseg - (nperseg // 2 if noverlap is None else noverlap)
    i = 0
    checked = 0
    while i < x.shape[0]:
        k = int(rng.integers(1, 3 * nperseg))
        rw.push(x[i:i + k])
        i += k
        if rw.segments_ready == 0:
            continue
        start, stop = rw.data_window
        assert stop - start == nperseg + (rw.segments_ready - 1) * hop
        assert stop <= min(i, x.shape[0])
        f, p = rw.psd()
        f_ref, p_ref = scipy.signal.welch(
            x[start:stop].T, fs=fs, window=window, nperseg=nperseg, noverlap=noverlap,
            detrend=detrend)
        np.testing.assert_array_equal(f, f_ref)
        assert p.shape == (n_channels, nperseg // 2 + 1)
        assert _rel_err(p, p_ref) < 1e-10
        checked += 1
    assert checked > 3 and rw.ready


def test_rolling_cross_spectra_equal_scipy_csd_and_coherence_on_the_data_window() -> None:
    rng = np.random.default_rng(5)
    fs, nperseg, noverlap = 400.0, 256, 128
    n = 5000
    x = rng.standard_normal(n)
    b, a = scipy.signal.butter(2, 30.0, fs=fs)
    y = scipy.signal.lfilter(b, a, x) + 0.3 * rng.standard_normal(n)   # partly coherent
    data = np.column_stack([x, y, rng.standard_normal(n)])
    rw = RollingWelch(fs, n_channels=3, nperseg=nperseg, noverlap=noverlap, n_segments=6,
                      cross=((0, 1), (2, 0)))
    _push_randomly(rw, data, rng)
    start, stop = rw.data_window
    f, c = rw.csd()
    for row, (i, j) in enumerate(((0, 1), (2, 0))):
        f_ref, c_ref = scipy.signal.csd(data[start:stop, i], data[start:stop, j], fs=fs,
                                        window='hann', nperseg=nperseg, noverlap=noverlap)
        np.testing.assert_array_equal(f, f_ref)
        assert _rel_err(c[row], c_ref) < 1e-10
    _, p = rw.psd()
    coherence = np.abs(c[0]) ** 2 / (p[0] * p[1])
    _, coh_ref = scipy.signal.coherence(data[start:stop, 0], data[start:stop, 1], fs=fs,
                                        window='hann', nperseg=nperseg, noverlap=noverlap)
    np.testing.assert_allclose(coherence, coh_ref, rtol=1e-9)
    with pytest.raises(ParameterError, match='cross pairs'):
        RollingWelch(fs, n_channels=2, nperseg=64, cross=((0, 2),))


def test_rolling_welch_one_fft_per_hop(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    real_rfft = np.fft.rfft

    def counting_rfft(*args: object, **kwargs: object) -> np.ndarray:
        calls.append(1)
        return real_rfft(*args, **kwargs)

    monkeypatch.setattr(np.fft, 'rfft', counting_rfft)
    rw = RollingWelch(1000.0, n_channels=4, n_segments=8)
    x = np.random.default_rng(1).standard_normal((10000, 4))
    done = sum(rw.push(s) for s in x[:3000]) + rw.push(x[3000:])
    # Segments end at 1000, 1500, ..., 10000: 19 of them; each one FFT (all channels).
    assert done == 19
    assert len(calls) == 19
    assert rw.segments_ready == 8 and rw.window_length == 1000 + 7 * 500


def test_single_samples_and_blocks_agree() -> None:
    x = np.random.default_rng(2).standard_normal((4000, 2))
    a = RollingWelch(250.0, n_channels=2, nperseg=500, n_segments=4)
    b = RollingWelch(250.0, n_channels=2, nperseg=500, n_segments=4)
    for s in x:
        a.push(s)
    b.push(x)
    assert a.data_window == b.data_window == (4000 - 500 - 3 * 250, 4000)
    np.testing.assert_allclose(a.psd()[1], b.psd()[1], rtol=1e-12)


def test_running_sum_recovers_after_a_loud_burst() -> None:
    rng = np.random.default_rng(3)
    x = rng.standard_normal(30000)
    x[:5000] *= 1e6                      # loud start, then quiet data
    rw = RollingWelch(1000.0, nperseg=1000, n_segments=8)
    for k in range(0, x.size, 250):
        rw.push(x[k:k + 250])
        start, stop = rw.data_window
        if start >= 5000 and rw.segments_ready:
            _, p_ref = scipy.signal.welch(x[start:stop], fs=1000.0, nperseg=1000)
            assert _rel_err(rw.psd()[1][0], p_ref) < 1e-10


def test_set_fs_small_drift_keeps_segments_large_change_resets() -> None:
    x = np.random.default_rng(4).standard_normal(5000)
    rw = RollingWelch(500.0, nperseg=1000, n_segments=4)
    rw.push(x)
    assert rw.set_fs(500.2) is False     # 0.04 % drift of the period estimate
    f, p = rw.psd()
    start, stop = rw.data_window
    f_ref, p_ref = scipy.signal.welch(x[start:stop], fs=500.2, nperseg=1000)
    np.testing.assert_allclose(f, f_ref, rtol=1e-14)
    assert _rel_err(p[0], p_ref) < 1e-10
    assert rw.set_fs(250.0) is True
    assert rw.segments_ready == 0 and rw.samples == 0 and rw.data_window == (0, 0)
    with pytest.raises(InputError, match='no complete segment'):
        rw.psd()


def test_reset_forgets_everything() -> None:
    x = np.random.default_rng(5).standard_normal((3000, 2))
    rw = RollingWelch(100.0, n_channels=2, nperseg=200, n_segments=3)
    rw.push(x)
    rw.reset()
    assert rw.segments_ready == 0
    rw.push(x[:1400])
    _, p_ref = scipy.signal.welch(x[:1400][1000:1400].T, fs=100.0, nperseg=200)
    assert rw.data_window == (1000, 1400)
    assert _rel_err(rw.psd()[1], p_ref) < 1e-10


def test_parseval_exact_for_boxcar_periodograms() -> None:
    x = np.random.default_rng(6).standard_normal(8000) + 0.7
    f, p = welch_psd(x, 200.0, nperseg=400, noverlap=0, window='boxcar', detrend=False)
    assert band_rms(f, p, 0.0, 100.0) == pytest.approx(np.sqrt(np.mean(x ** 2)), rel=1e-12)


def test_parseval_band_limited_noise() -> None:
    fs = 1000.0
    rng = np.random.default_rng(7)
    sos = scipy.signal.butter(8, [5.0, 15.0], btype='bandpass', fs=fs, output='sos')
    x = scipy.signal.sosfiltfilt(sos, rng.standard_normal(400_000))[5000:-5000]
    f, p = welch_psd(x, fs)
    rms_time = float(np.sqrt(np.mean(x ** 2)))
    assert band_rms(f, p, 2.0, 30.0) == pytest.approx(rms_time, rel=0.01)
    assert band_rms(f, p, 60.0, 500.0) < 1e-3 * rms_time
    # Several channels at once give one r.m.s. per channel.
    two = band_rms(f, np.vstack([p, 4 * p]), 2.0, 30.0)
    np.testing.assert_allclose(two, np.array([1.0, 2.0]) * two[0], rtol=1e-12)


def test_band_rms_of_a_bin_centred_tone_is_amplitude_over_sqrt2() -> None:
    fs, amp, f0 = 1000.0, 2.5, 9.0       # 9 Hz is bin 9 of a 1000-point segment at 1 kHz
    t = np.arange(20000) / fs
    f, p = welch_psd(amp * np.sin(2 * np.pi * f0 * t + 0.3), fs)
    # A Hann-windowed bin-centred tone occupies bins k-1, k, k+1 only.
    assert band_rms(f, p, f0 - 1.0, f0 + 1.0) == pytest.approx(amp / np.sqrt(2), rel=1e-9)
    assert f[np.argmax(p)] == f0


def test_errors_name_what_was_wrong() -> None:
    with pytest.raises(InputError, match='nperseg=1000'):
        welch_psd(np.zeros(999), 100.0)
    with pytest.raises(ParameterError, match='detrend'):
        welch_psd(np.zeros(2000), 100.0, detrend='quadratic')
    with pytest.raises(ParameterError, match='noverlap'):
        RollingWelch(100.0, nperseg=100, noverlap=100)
    with pytest.raises(ParameterError, match='fs'):
        RollingWelch(0.0)
    rw = RollingWelch(100.0, n_channels=3, nperseg=100)
    with pytest.raises(InputError, match=r'\(n, 3\)'):
        rw.push(np.zeros((5, 2)))
    with pytest.raises(InputError, match='NaN'):
        rw.push([0.0, np.nan, 1.0])
    with pytest.raises(ParameterError, match='f_lo < f_hi'):
        band_rms(np.arange(5.0), np.ones(5), 3.0, 1.0)


def test_core_imports_without_ros() -> None:
    code = ('import sys; import npts_ros.vibration.psd, npts_ros.vibration.wbv, npts_ros.imu; '
            'bad = [m for m in sys.modules if m.split(".")[0] in ("rclpy", "rosbags")]; '
            'sys.exit(str(bad) if bad else 0)')
    subprocess.run([sys.executable, '-c', code], check=True, timeout=60)
