"""Tests of npts_ros.report against independent truth: scipy.signal.welch, analytic tones, csv."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest
import scipy.signal

from npts_ros.errors import InputError
from npts_ros.report import (
    CSV_COLUMNS,
    PredictedCsvWriter,
    PsdCurve,
    choose_nperseg,
    contiguous_runs,
    json_ready,
    log_psd_rmse_db,
    partial_reason,
    pitch_acc_psd_from_rate,
    plot_psd,
    psd_peak_hz,
    read_predicted_csv,
    record_psd,
    write_json,
)
from npts_ros.report.metrics import OMIT_IF_NONE, flat

T0_NS = 1_700_000_000_123_456_789


def test_csv_header_column_order_and_exact_times(tmp_path):
    rng = np.random.default_rng(1)
    stamps = T0_NS + np.cumsum(rng.integers(2_400_000, 2_600_000, 50))
    floor = rng.normal(size=(50, 3))          # estimator order: z acc, pitch rate, x acc
    outputs = rng.normal(size=(50, 3)) * 1e-3
    path = tmp_path / 'predicted.csv'
    with PredictedCsvWriter(path) as writer:
        writer.write(stamps[:20], floor[:20], outputs[:20])
        writer.write(stamps[20:], floor[20:], outputs[20:])
    with path.open() as stream:
        rows = list(csv.reader(stream))
    assert tuple(rows[0]) == ('time_s', 'floor_z_acc', 'floor_x_acc', 'floor_pitch_rate',
                              'npts_z_acc', 'npts_pitch_acc', 'neonate_z_acc',
                              'time_from_start_s')
    assert len(rows) == 51
    for row, stamp, f, o in zip(rows[1:], stamps, floor, outputs):
        sec, frac = row[0].split('.')
        assert int(sec) * 1_000_000_000 + int(frac) == stamp      # exact, 9 decimals
        sec, frac = row[7].split('.')                              # from the first row's
        assert int(sec) * 1_000_000_000 + int(frac) == stamp - stamps[0]
        values = np.array(row[1:7], dtype=float)
        expected = [f[0], f[2], f[1], o[0], o[1], o[2]]
        np.testing.assert_allclose(values, expected, rtol=1e-9, atol=0)
    back = read_predicted_csv(path)
    assert tuple(back) == CSV_COLUMNS
    np.testing.assert_allclose(back['floor_pitch_rate'], floor[:, 1], rtol=1e-9)


def test_a_partial_csv_ends_with_its_reason_and_reads_back(tmp_path):
    path = tmp_path / 'predicted.csv'
    with PredictedCsvWriter(path) as writer:
        writer.write(T0_NS + np.arange(3), np.ones((3, 3)), np.zeros((3, 3)))
        writer.mark_partial('interrupted by SIGTERM\nafter 3 samples')
    last = path.read_text().splitlines()[-1]
    assert last == '# incomplete: interrupted by SIGTERM after 3 samples'
    assert partial_reason(path) == 'interrupted by SIGTERM after 3 samples'
    assert len(read_predicted_csv(path)['time_s']) == 3
    with PredictedCsvWriter(tmp_path / 'whole.csv') as writer:
        writer.write(T0_NS + np.arange(3), np.ones((3, 3)), np.zeros((3, 3)))
    assert partial_reason(tmp_path / 'whole.csv') is None


def test_csv_rejects_foreign_header(tmp_path):
    path = tmp_path / 'other.csv'
    path.write_text('t,a\n1,2\n')
    with pytest.raises(InputError, match='header'):
        read_predicted_csv(path)


def test_choose_nperseg_paper_value_and_documented_fallback():
    assert choose_nperseg(4000).nperseg == 1000 and choose_nperseg(4000).note is None
    short = choose_nperseg(2000)
    assert short.nperseg == 500 and '2000' in short.note
    assert choose_nperseg(100).nperseg is None


def test_record_psd_of_one_run_is_scipy_welch():
    fs = 400.0
    rng = np.random.default_rng(2)
    x = rng.normal(size=(5000, 2))
    stamps = T0_NS + np.arange(5000) * 2_500_000
    result = record_psd(stamps, x, fs=fs, nperseg=1000)
    f, p = scipy.signal.welch(x.T, fs=fs, window='hann', nperseg=1000, noverlap=500)
    np.testing.assert_allclose(result.f_hz, f)
    np.testing.assert_allclose(result.psd, p, rtol=1e-12)
    assert result.segments == 9 and result.runs_used == 1


def test_record_psd_averages_runs_and_never_bridges_a_gap():
    fs = 200.0
    rng = np.random.default_rng(3)
    a, b, short = rng.normal(size=3000), 3.0 * rng.normal(size=1500), rng.normal(size=100)
    period = 5_000_000
    stamps = np.concatenate([
        T0_NS + np.arange(3000) * period,
        T0_NS + 10**10 + np.arange(1500) * period,                # gap of ~ 5 s
        T0_NS + 2 * 10**10 + np.arange(100) * period])            # too short for a segment
    result = record_psd(stamps, np.concatenate([a, b, short]), fs=fs, nperseg=500)
    _, pa = scipy.signal.welch(a, fs=fs, nperseg=500)
    _, pb = scipy.signal.welch(b, fs=fs, nperseg=500)
    na, nb = 1 + (3000 - 500) // 250, 1 + (1500 - 500) // 250
    np.testing.assert_allclose(result.psd[0], (na * pa + nb * pb) / (na + nb), rtol=1e-12)
    assert (result.runs_used, result.runs_skipped, result.segments) == (2, 1, na + nb)
    runs = contiguous_runs(stamps)
    assert [(a, b) for a, b, _ in runs] == [(0, 3000), (3000, 4500), (4500, 4600)]
    assert runs[0][2] == pytest.approx(fs) and runs[1][2] == pytest.approx(fs)


def test_psd_peak_ignores_content_below_half_a_hertz():
    fs = 100.0
    t = np.arange(20000) / fs
    x = 50.0 * np.sin(2 * np.pi * 0.2 * t) + np.sin(2 * np.pi * 9.0 * t)
    f, p = scipy.signal.welch(x, fs=fs, nperseg=1000)
    assert f[np.argmax(p)] == pytest.approx(0.2)
    assert psd_peak_hz(f, p) == pytest.approx(9.0)
    assert math.isnan(psd_peak_hz(f[:3], p[:3]))


def test_pitch_acceleration_psd_from_a_gyro_tone():
    # rate = A sin(w t) has derivative A w cos(w t): the band power must agree.
    fs, f0, amplitude = 200.0, 9.0, 0.05
    t = np.arange(40000) / fs
    rate = amplitude * np.sin(2 * np.pi * f0 * t)
    acc = amplitude * 2 * np.pi * f0 * np.cos(2 * np.pi * f0 * t)
    f, p_rate = scipy.signal.welch(rate, fs=fs, nperseg=1000)
    _, p_acc = scipy.signal.welch(acc, fs=fs, nperseg=1000)
    band = np.abs(f - f0) < 1.0
    converted = pitch_acc_psd_from_rate(f, p_rate)
    assert converted[band].sum() == pytest.approx(p_acc[band].sum(), rel=2e-3)
    assert p_acc[band].sum() * (f[1] - f[0]) == pytest.approx(
        (amplitude * 2 * np.pi * f0) ** 2 / 2, rel=1e-2)          # Parseval: A^2/2


def test_log_psd_rmse_is_the_db_distance():
    f_a = np.linspace(0.0, 50.0, 126)
    f_b = np.linspace(0.0, 60.0, 1001)
    # exp(-f/5) is linear in dB, so interpolating b in dB is exact.
    a = np.exp(-f_a / 5.0)
    b = 2.0 * np.exp(-f_b / 5.0)
    assert log_psd_rmse_db(f_a, a, f_b, b) == pytest.approx(10 * math.log10(2.0), rel=1e-9)
    assert log_psd_rmse_db(f_a, a, f_a, a) == 0.0
    # only the 0.5-30 Hz band counts
    c = a.copy()
    c[f_a > 30.0] *= 1e3
    assert log_psd_rmse_db(f_a, a, f_a, c) == 0.0


def test_json_strict_with_nan_and_numpy(tmp_path):
    path = write_json(tmp_path / 'm.json', {'a': math.nan, 'b': np.float64(1.5),
                                             'c': (np.int64(2), math.inf), 'd': np.arange(2)})
    assert json.loads(path.read_text()) == {'a': None, 'b': 1.5, 'c': [2, None], 'd': [0, 1]}
    assert json_ready({'x': np.bool_(True)}) == {'x': True}


def test_plot_psd_writes_a_png(tmp_path):
    f = np.linspace(0, 100, 201)
    curve = PsdCurve(f, 1.0 / (1.0 + f ** 2), 'predicted')
    path = plot_psd(tmp_path / 'p.png', [curve, PsdCurve(f, np.zeros_like(f), 'zeros')],
                    title='t', ylabel='PSD ((m/s$^2$)$^2$/Hz)', f_max_hz=50.0, note='n')
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_importing_the_report_does_not_load_matplotlib():
    code = ('import sys\nimport npts_ros.report\nimport npts_ros.report.plots\n'
            'print("matplotlib" in sys.modules)')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == 'False'


@dataclasses.dataclass(frozen=True)
class _Figures:
    value: float
    count: int
    note: str = 'dropped'


@dataclasses.dataclass(frozen=True)
class _Document:
    name: str
    figures: _Figures = dataclasses.field(metadata=flat(drop=('note',)))
    optional: str | None = dataclasses.field(default=None, metadata=OMIT_IF_NONE)
    nullable: float | None = None
    series: tuple[float, ...] = ()


def test_dataclass_documents_keep_field_order_flatten_and_omit():
    doc = _Document('x', _Figures(math.nan, np.int64(3)), series=(np.float64(0.5), math.inf))
    assert json.dumps(json_ready(doc)) == (
        '{"name": "x", "value": null, "count": 3, "nullable": null, "series": [0.5, null]}')
    with_optional = dataclasses.replace(doc, optional='here', nullable=2.0)
    assert list(json_ready(with_optional)) == ['name', 'value', 'count', 'optional',
                                               'nullable', 'series']
    with pytest.raises(TypeError, match='no JSON form'):
        json_ready({'x': object()})
