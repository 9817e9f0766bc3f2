"""Tests of npts_ros.vibration against ISO 2631-1:1997's tables and analytic tone results."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from npts_ros.errors import ParameterError
from npts_ros.vibration import (
    EXPOSURE_INDEX_NOTE,
    WbvMeter,
    WbvMetrics,
    analog_weighting,
    health_guidance,
    rms_caution_zone,
    running_rms,
    wbv_metrics,
    weighted,
    weighting_filter,
    zone,
)
from npts_ros.vibration.display import bounds_text, duration_text, figure_text
from npts_ros.vibration.guidance import exposure_for
from npts_ros.vibration.weighting import (ISO_PREFERRED_RATE_HZ, RATE_TOLERANCE,
                                          below_preferred_rate, weighting_coverage)

# Weighting factors x 1000 at the one-third-octave bands, as printed in ISO 2631-1:1997.
# Typed in by hand; NOT computed by any code. Band number x: exact centre 10^(x/10) Hz.
# Table 3 (principal weightings), Wk and Wd, bands x = -10 .. 26 (0.1 Hz .. 400 Hz).
# Note: Wd at 10 Hz is printed 212, where Annex A's formula gives 202 (0.43 dB).
TABLE3_WK = [31.2, 48.6, 79.0, 121, 182, 263, 352, 418, 459, 477, 482, 484, 494, 531, 631,
             804, 967, 1039, 1054, 1036, 988, 902, 768, 636, 513, 405, 314, 246, 186, 132,
             88.7, 54.0, 28.5, 15.2, 7.9, 3.98, 1.95]
TABLE3_WD = [62.4, 97.3, 158, 243, 365, 530, 713, 853, 944, 992, 1011, 1008, 968, 890, 776,
             642, 512, 409, 323, 253, 212, 161, 125, 100, 80.0, 63.2, 49.4, 38.8, 29.5,
             21.1, 14.1, 8.63, 4.55, 2.43, 1.26, 0.64, 0.31]
# Table 3, Wf (motion sickness), bands x = -17 .. 6 (0.02 Hz .. 4 Hz).
TABLE3_WF = [24.2, 37.7, 59.7, 97.1, 157, 267, 461, 695, 895, 1006, 992, 854, 619, 384, 224,
             116, 53.0, 23.5, 9.98, 3.77, 1.55, 0.64, 0.25, 0.097]
# Table 4 (additional weightings), We (rotational), bands x = -10 .. 19 (0.1 Hz .. 80 Hz).
TABLE4_WE = [62.5, 97.5, 159, 245, 368, 536, 723, 862, 939, 941, 880, 772, 632, 512, 409,
             323, 253, 202, 160, 125, 100, 80.1, 62.5, 50.0, 39.9, 31.6, 24.7, 19.4, 14.8,
             10.5]

TABLES = {'k': (-10, TABLE3_WK), 'd': (-10, TABLE3_WD), 'e': (-10, TABLE4_WE),
          'f': (-17, TABLE3_WF)}


def _table(weighting: str) -> tuple[np.ndarray, np.ndarray]:
    """Exact band centre frequencies (Hz) and weighting factors (not x 1000)."""
    first, values = TABLES[weighting]
    x = np.arange(first, first + len(values))
    return 10.0 ** (x / 10.0), np.asarray(values) / 1000.0


def _db(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return 20.0 * np.log10(np.abs(a) / np.abs(b))


@pytest.mark.parametrize('weighting', ['k', 'd', 'e', 'f'])
def test_analog_weighting_matches_tabulated_factors(weighting: str) -> None:
    f, w = _table(weighting)
    dev = _db(analog_weighting(f, weighting=weighting), w)
    # Printed factors are rounded (and a few deviate, e.g. Wd 10 Hz): 0.5 dB.
    assert np.max(np.abs(dev)) < 0.5


@pytest.mark.parametrize('weighting', ['k', 'd', 'e', 'f'])
@pytest.mark.parametrize('fs', [1000.0, 500.0, 2000.0])
def test_digital_weighting_matches_tables_in_the_80hz_band(weighting: str, fs: float) -> None:
    f, w = _table(weighting)
    keep = f <= 81.0                     # ISO 2631-1 frequency range: to 80 Hz
    dev = _db(weighting_filter(fs, weighting=weighting).response(f[keep]), w[keep])
    assert np.max(np.abs(dev)) < 0.5


@pytest.mark.parametrize('weighting', ['k', 'd', 'e', 'f'])
def test_digital_weighting_at_200hz_matches_tables_to_25hz(weighting: str) -> None:
    f, w = _table(weighting)
    filt = weighting_filter(200.0, weighting=weighting)
    keep = f <= 25.5
    # 0.5 dB of printing/rounding plus up to 0.1 dB of bilinear error below fs/8.
    assert np.max(np.abs(_db(filt.response(f[keep]), w[keep]))) < 0.6


@pytest.mark.parametrize('weighting', ['k', 'd', 'e'])
@pytest.mark.parametrize('fs', [100.0, 200.0, 250.0, 500.0, 1000.0, 2000.0])
def test_digital_follows_analog_below_fs_over_8(weighting: str, fs: float) -> None:
    filt = weighting_filter(fs, weighting=weighting)
    f = np.geomspace(0.01, min(fs / 20.0, 80.0), 300)
    assert np.max(np.abs(_db(filt.response(f), analog_weighting(f, weighting=weighting)))) < 0.1
    f = np.geomspace(0.01, min(fs / 8.0, 80.0), 300)
    assert np.max(np.abs(_db(filt.response(f), analog_weighting(f, weighting=weighting)))) < 0.5


def test_band_limit_f2_is_omitted_near_nyquist_and_reported() -> None:
    for fs in (100.0, 200.0):
        filt = weighting_filter(fs, weighting='k')
        assert filt.omitted == ('f2',) and filt.f2_hz is None
        assert np.all(np.isfinite(filt.sos))
    for fs in (250.0, 1000.0):
        filt = weighting_filter(fs, weighting='k')
        assert filt.omitted == () and filt.f2_hz == 100.0
    # Wk's a-v transition at 12.5 Hz cannot be realised at 20 Hz.
    with pytest.raises(ParameterError, match='f3'):
        weighting_filter(20.0, weighting='k')
    with pytest.raises(ParameterError, match='weighting'):
        weighting_filter(1000.0, weighting='x')
    assert weighting_filter(1000.0, weighting='Wd').weighting == 'Wd'


@pytest.mark.parametrize(('weighting', 'f0', 'table_factor'), [
    ('k', 8.0, 1.036),      # Table 3, Wk, 8 Hz
    ('k', 5.0, 1.039),      # Table 3, Wk, 5 Hz (exact band centre 5.012 Hz)
    ('d', 2.0, 0.890),      # Table 3, Wd, 2 Hz (1.995 Hz)
    ('e', 1.0, 0.880),      # Table 4, We, 1 Hz
])
def test_pure_tone_gives_analytic_metrics(weighting: str, f0: float, table_factor: float
                                          ) -> None:
    fs, amp, settle, dur = 1000.0, 1.3, 20.0, 60.0
    t = np.arange(int((settle + dur) * fs)) / fs
    x = amp * np.sin(2 * np.pi * f0 * t)
    m = wbv_metrics(x, fs, weighting=weighting, skip_s=settle)
    assert m.samples == int(dur * fs) and m.duration_s == pytest.approx(dur)
    # Against the printed factor (rounded to 3 figures, centre 10^(x/10) vs nominal).
    assert m.a_w == pytest.approx(table_factor * amp / math.sqrt(2), rel=0.01)
    # Against the filter's own response: the time-domain metrics are exact.
    w = abs(weighting_filter(fs, weighting=weighting).response(f0))
    assert m.a_w == pytest.approx(w * amp / math.sqrt(2), rel=1e-5)
    assert m.vdv == pytest.approx(w * amp * (3 * dur / 8) ** 0.25, rel=1e-5)
    assert m.mtvv == pytest.approx(m.a_w, rel=1e-5)
    assert m.crest_factor == pytest.approx(math.sqrt(2), rel=1e-3)
    assert m.rms == pytest.approx(amp / math.sqrt(2), rel=1e-6)


def test_running_rms_is_the_linear_1s_average() -> None:
    fs = 50.0
    a = np.random.default_rng(8).standard_normal(400)
    ref = np.sqrt(np.convolve(a ** 2, np.ones(50) / 50, mode='valid'))
    np.testing.assert_allclose(running_rms(a, fs), ref, rtol=1e-12)
    assert running_rms(a[:49], fs).size == 0


def test_mtvv_catches_a_shock() -> None:
    fs = 500.0
    x = np.zeros(int(30 * fs))
    x[int(20 * fs)] = 200.0              # a 0.4 m/s single-sample velocity step
    m = wbv_metrics(x, fs, skip_s=5.0)
    aw = weighted(x, fs)[int(5 * fs):]
    assert m.mtvv == pytest.approx(float(np.max(running_rms(aw, fs))), rel=1e-12)
    assert m.mtvv > 3 * m.a_w and m.crest_factor > 9


@pytest.mark.parametrize('chunking', ['single', 'random', 'one', 'mixed'])
def test_streaming_meter_equals_batch(chunking: str) -> None:
    fs = 250.0
    rng = np.random.default_rng(9)
    x = scipy.signal.sosfilt(scipy.signal.butter(2, 20.0, fs=fs, output='sos'),
                             rng.standard_normal(int(12 * fs))) * 3.0
    x[1000] += 40.0
    meter = WbvMeter(fs, weighting='k', skip_s=1.3)
    pushed = []
    if chunking == 'single':
        for s in x:
            pushed.append(meter.push(s))
    elif chunking == 'one':
        pushed.append(meter.push(x))
    elif chunking == 'mixed':            # single samples queued between blocks
        i = 0
        while i < x.size:
            k = int(rng.integers(1, 300))
            if k % 2:
                pushed.extend(meter.push(v) for v in x[i:i + k])
            else:
                pushed.append(meter.push(x[i:i + k]))
            i += k
    else:
        i = 0
        while i < x.size:
            k = int(rng.integers(1, 400))
            pushed.append(meter.push(x[i:i + k]))
            i += k
    batch = wbv_metrics(x, fs, weighting='k', skip_s=1.3)
    stream = meter.metrics()
    np.testing.assert_allclose(np.concatenate(pushed), weighted(x, fs), rtol=1e-12, atol=1e-15)
    assert stream.samples == batch.samples == x.size - round(1.3 * fs)
    for name in ('a_w', 'mtvv', 'vdv', 'crest_factor', 'peak', 'rms', 'duration_s'):
        assert getattr(stream, name) == pytest.approx(getattr(batch, name), rel=1e-10), name
    aw = weighted(x, fs)[round(1.3 * fs):]
    assert meter.running_rms == pytest.approx(float(running_rms(aw, fs)[-1]), rel=1e-10)
    meter.reset()
    assert meter.samples == 0 and math.isnan(meter.metrics().a_w)


def test_meters_pushed_together_equal_meters_pushed_apart() -> None:
    fs = 500.0
    x = np.random.default_rng(4).standard_normal((6000, 3)) * [1.0, 0.3, 2.0]
    together = [WbvMeter(fs, skip_s=0.5) for _ in range(3)]
    apart = [WbvMeter(fs, skip_s=0.5) for _ in range(3)]
    out, start = [], 0
    for size in (1, 5, 300, 8, 9, 2000, 3677):      # single samples queue between blocks
        out.append(WbvMeter.push_many(together, x[start:start + size]))
        start += size
    for j, meter in enumerate(apart):
        np.testing.assert_allclose(np.vstack(out)[:, j], meter.push(x[:, j]), rtol=1e-12,
                                   atol=1e-15)
        for name in ('a_w', 'mtvv', 'vdv', 'peak', 'rms', 'samples'):
            assert getattr(together[j].metrics(), name) == pytest.approx(
                getattr(meter.metrics(), name), rel=1e-12), name
    with pytest.raises(ParameterError, match='same filter'):
        WbvMeter.push_many([WbvMeter(fs), WbvMeter(2 * fs)], x[:100, :2])


def test_metrics_dict_and_empty_record() -> None:
    meter = WbvMeter(100.0)
    d = meter.metrics().as_dict()
    assert d['a_w'] is None and d['samples'] == 0 and d['note'] == EXPOSURE_INDEX_NOTE
    meter.push(np.ones(50))              # half a second: no whole 1 s window
    d = meter.metrics().as_dict()
    assert d['mtvv'] is None and d['a_w'] > 0 and d['duration_s'] == 0.5
    assert set(d) >= {'a_w', 'mtvv', 'vdv', 'crest_factor', 'rms', 'duration_s'}
    assert 'not a health verdict' in EXPOSURE_INDEX_NOTE


def test_rms_caution_zone_matches_figure_b1() -> None:
    # Figure B.1 / Eq. (B.1): 0.43 to 0.87 m/s^2 for 8 h; 3 to 6 m/s^2 at 10 min.
    lo, hi = rms_caution_zone(8 * 3600.0)
    assert (round(lo, 2), round(hi, 2)) == (0.43, 0.87)
    assert rms_caution_zone(600.0) == pytest.approx((3.0, 6.0))
    lo4, hi4 = rms_caution_zone(4 * 3600.0)
    assert lo4 * math.sqrt(4.0) == pytest.approx(lo * math.sqrt(8.0))   # Eq. (B.1)
    assert zone(0.2, (lo, hi)) == 'below' and zone(0.5, (lo, hi)) == 'caution'
    assert zone(1.0, (lo, hi)) == 'above' and zone(float('nan'), (lo, hi)) is None
    with pytest.raises(ParameterError, match='exposure_s'):
        rms_caution_zone(0.0)


def test_health_guidance_extrapolates_vdv_to_the_daily_exposure() -> None:
    fs, amp, f0 = 1000.0, 0.9, 8.0
    t = np.arange(int(80 * fs)) / fs
    m = wbv_metrics(amp * np.sin(2 * np.pi * f0 * t), fs, skip_s=20.0)
    w = abs(weighting_filter(fs).response(f0))
    g = health_guidance(m, 8 * 3600.0)
    # A steady tone for 8 h: VDV = W A (3 T / 8)^(1/4) with T = 8 h.
    assert g.vdv_daily == pytest.approx(w * amp * (3 * 8 * 3600 / 8) ** 0.25, rel=1e-5)
    assert g.vdv_zone == 'caution'          # 0.66 m/s^2 r.m.s. tone -> VDV 9.3
    assert g.rms_zone == 'caution' and g.basic_method_adequate
    assert g.within_figure_range and g.k_factor == 1.0
    assert health_guidance(m, 600.0).rms_zone == 'below'
    assert health_guidance(m, 600.0).vdv_zone == 'below'
    # Wd with k = 1.4 (clause 7.2): 1.4 * 1.0 m/s^2 lies in the 1 h zone 1.22..2.45 m/s^2.
    horizontal = WbvMetrics('Wd', 1.0, 1.2, 9.0, 3.0, 3.0, 1.2, 3600.0, 3_600_000)
    gd = health_guidance(horizontal, 3600.0)
    assert gd.k_factor == 1.4 and gd.rms_zone == 'caution'
    assert health_guidance(horizontal, 3600.0, k_factor=1.0).rms_zone == 'below'
    with pytest.raises(ParameterError, match='Wk or Wd'):
        health_guidance(WbvMetrics('We', 1, 1, 1, 1, 1, 1, 1, 1), 3600.0)
    assert g.as_dict()['rms_bounds'] == list(g.rms_bounds)


def test_exposure_as_recorded_is_not_extrapolated_and_a_stated_one_is() -> None:
    """No stated exposure: the record's own duration, VDV the measured one; a stated daily
    total: VDV (T / t)^(1/4) (Annex B), flagged as extrapolated from the record's t."""
    fs, amp, f0 = 1000.0, 0.9, 8.0
    t = np.arange(int(80 * fs)) / fs
    m = wbv_metrics(amp * np.sin(2 * np.pi * f0 * t), fs, skip_s=20.0)
    recorded = health_guidance(m, exposure_for(0.0, m.duration_s))
    assert recorded.exposure_s == m.duration_s and not recorded.extrapolated
    assert recorded.vdv_daily == m.vdv and recorded.record_s == m.duration_s
    # Eq. (B.1) at the record's 60 s: 3 sqrt(10) to 6 sqrt(10) m/s^2, outside Figure B.1
    assert recorded.rms_bounds == pytest.approx((3 * math.sqrt(10), 6 * math.sqrt(10)),
                                                rel=1e-3)
    assert not recorded.within_figure_range
    stated = health_guidance(m, exposure_for(3600.0, m.duration_s))
    assert stated.extrapolated and stated.exposure_s == 3600.0
    assert stated.vdv_daily == pytest.approx(m.vdv * (3600.0 / m.duration_s) ** 0.25)


def test_rate_check_tolerates_the_estimate_of_a_500_hz_imu() -> None:
    """A 500 Hz IMU estimated at 499.9 Hz is a 500 Hz IMU: its Wk coverage differs from the
    nominal rate's by under 0.1 Hz (scipy's bilinear filters), and no warning fires."""
    assert not below_preferred_rate(500.0) and not below_preferred_rate(499.9)
    assert not below_preferred_rate(1000.0) and not below_preferred_rate(495.1)
    assert below_preferred_rate(400.0) and below_preferred_rate(490.0)
    assert abs(weighting_coverage(499.9).accurate_to_hz
               - weighting_coverage(500.0).accurate_to_hz) < 0.5
    assert RATE_TOLERANCE == 0.01 and ISO_PREFERRED_RATE_HZ == 500.0


def test_one_rounding_rule_for_figures_and_durations() -> None:
    assert figure_text(1.224744871391589) == '1.225'
    assert figure_text(38.03530257631153, 'm/s^1.75') == '38.04 m/s^1.75'
    assert figure_text(float('nan')) == '-' and figure_text(None) == '-'
    assert bounds_text([1.224744871391589, 2.449489742783178], 'm/s^2') == '1.225-2.449 m/s^2'
    assert duration_text(60.0008) == '60 s' and duration_text(20.0) == '20 s'
    assert duration_text(600.0) == '10 min' and duration_text(3600.0) == '1 h'
    assert duration_text(28800.0) == '8 h'


# ISO 2631-1:1997 Table 3, Wk factors at 0.5 .. 80 Hz (bands x = -3 .. 19), typed in.
TABLE3_WK_05_80 = [0.418, 0.459, 0.477, 0.482, 0.484, 0.494, 0.531, 0.631, 0.804, 0.967,
                   1.039, 1.054, 1.036, 0.988, 0.902, 0.768, 0.636, 0.513, 0.405, 0.314,
                   0.246, 0.186, 0.132]


def test_weighting_coverage_reports_realised_band():
    low = weighting_coverage(100.0)
    assert low.omitted == ('f2',) and low.f2_hz is None and low.nyquist_hz == 50.0
    assert 10.0 < low.accurate_to_hz < 25.0
    high = weighting_coverage(1000.0)
    assert high.omitted == () and high.f2_hz == 100.0
    assert high.accurate_to_hz > 80.0
    assert weighting_coverage(2000.0).accurate_to_hz > high.accurate_to_hz
    assert high.as_dict()['omitted'] == []


@pytest.mark.parametrize('fs', [100.0, 200.0, 250.0, 500.0, 1000.0])
def test_below_accurate_to_the_filter_meets_the_table(fs: float):
    from npts_ros.vibration import weighting_filter
    cov = weighting_coverage(fs)
    f = 10.0 ** (np.arange(-3, 20) / 10.0)
    w = np.asarray(TABLE3_WK_05_80)
    keep = f <= cov.accurate_to_hz
    assert keep.sum() >= 10
    dev = 20 * np.log10(np.abs(weighting_filter(fs).response(f[keep])) / w[keep])
    # Coverage tolerance 0.5 dB plus the printed factors' own 0.25 dB (Wk, 0.5-80 Hz).
    assert np.max(np.abs(dev)) < 0.75
