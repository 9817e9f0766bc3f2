"""Tests of npts_ros.quality on synthetic stamps and signals with known properties."""

from __future__ import annotations

import math

import numpy as np
import pytest

from npts_ros.errors import InputError, ParameterError
from npts_ros.imu.guards import count_clipped
from npts_ros.imu.stamps import sample_rate_stats
from npts_ros.vibration.weighting import weighting_coverage

# ISO 2631-1:1997 Table 3, Wk factors at 0.5 .. 80 Hz (bands x = -3 .. 19), typed in.
TABLE3_WK_05_80 = [0.418, 0.459, 0.477, 0.482, 0.484, 0.494, 0.531, 0.631, 0.804, 0.967,
                   1.039, 1.054, 1.036, 0.988, 0.902, 0.768, 0.636, 0.513, 0.405, 0.314,
                   0.246, 0.186, 0.132]


def test_gaussian_stamp_jitter_is_recovered() -> None:
    rng = np.random.default_rng(10)
    period, sigma, n = 2e-3, 5e-5, 40000
    t = 100.0 + np.arange(n) * period + rng.normal(0.0, sigma, n)
    s = sample_rate_stats(t)
    # Independent stamp errors sigma: differences have standard deviation sqrt(2) sigma.
    assert s.jitter_s == pytest.approx(math.sqrt(2) * sigma, rel=0.02)
    assert s.fs_hz == pytest.approx(500.0, rel=1e-3)
    assert s.mean_fs_hz == pytest.approx(500.0, rel=1e-5)
    assert s.gaps == 0 and s.missing_samples == 0 and s.non_increasing == 0
    assert s.samples == n and s.as_dict()['samples'] == n


def test_uniform_jitter_bounds_and_gaps() -> None:
    rng = np.random.default_rng(11)
    period, half_width, n = 1e-2, 1e-3, 5000
    t = np.arange(n) * period + rng.uniform(-half_width, half_width, n)
    drop = np.r_[1000:1003, 3000:3010]   # two gaps: 3 and 10 samples lost
    t = np.delete(t, drop)
    s = sample_rate_stats(t)
    assert s.gaps == 2 and s.missing_samples == 13
    # Differences of two U(-h, h) errors: |dt - T| <= 2 h, std 2 h / sqrt(6).
    assert s.jitter_max_s <= 2 * half_width and s.jitter_max_s > 1.8 * half_width
    assert s.jitter_s == pytest.approx(2 * half_width / math.sqrt(6), rel=0.03)
    assert s.mean_fs_hz == pytest.approx((t.size - 1) / (t[-1] - t[0]), rel=1e-12)
    assert s.mean_fs_hz < s.fs_hz


def test_non_increasing_stamps_are_counted() -> None:
    t = np.arange(100) * 0.01
    t[50] = t[49]                        # a repeated stamp
    t[70], t[71] = t[71], t[70]          # two swapped
    s = sample_rate_stats(t)
    assert s.non_increasing == 2
    with pytest.raises(InputError, match='>= 3 stamps'):
        sample_rate_stats([0.0, 1.0])
    with pytest.raises(InputError, match='median'):
        sample_rate_stats(np.zeros(10))
    with pytest.raises(ParameterError, match='gap_factor'):
        sample_rate_stats(t, gap_factor=1.0)


def test_clipping_count_at_full_scale() -> None:
    full_scale = 16 * 9.80665             # a 16 g accelerometer, m/s^2
    x = np.random.default_rng(12).uniform(-100.0, 100.0, (1000, 3))
    x[[5, 17, 400], 0] = full_scale
    x[[9, 600], 2] = -full_scale
    x[3, 1] = full_scale * (1 - 1e-4)     # within the default 0.1 % margin
    x[4, 1] = full_scale * 0.99           # not clipped
    assert count_clipped(x, full_scale) == 6
    assert count_clipped(x, full_scale, rtol=0.0) == 5
    x[5, 2] = full_scale                  # a second clipped axis in the same sample
    assert count_clipped(x, full_scale) == 7
    assert count_clipped(x, full_scale, axis=1) == 6     # samples, not values
    with pytest.raises(ParameterError, match='full_scale'):
        count_clipped(x, 0.0)


def test_weighting_coverage_reports_realised_band() -> None:
    low = weighting_coverage(100.0)
    assert low.omitted == ('f2',) and low.f2_hz is None and low.nyquist_hz == 50.0
    assert 10.0 < low.accurate_to_hz < 25.0
    high = weighting_coverage(1000.0)
    assert high.omitted == () and high.f2_hz == 100.0
    assert high.accurate_to_hz > 80.0
    assert weighting_coverage(2000.0).accurate_to_hz > high.accurate_to_hz
    assert high.as_dict()['omitted'] == []


@pytest.mark.parametrize('fs', [100.0, 200.0, 250.0, 500.0, 1000.0])
def test_below_accurate_to_the_filter_meets_the_table(fs: float) -> None:
    from npts_ros.vibration import weighting_filter
    cov = weighting_coverage(fs)
    f = 10.0 ** (np.arange(-3, 20) / 10.0)
    w = np.asarray(TABLE3_WK_05_80)
    keep = f <= cov.accurate_to_hz
    assert keep.sum() >= 10
    dev = 20 * np.log10(np.abs(weighting_filter(fs).response(f[keep])) / w[keep])
    # Coverage tolerance 0.5 dB plus the printed factors' own 0.25 dB (Wk, 0.5-80 Hz).
    assert np.max(np.abs(dev)) < 0.75
