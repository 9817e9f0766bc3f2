"""ISO 2631-1 in three axes (recumbent: Wd x, y; Wk z; k = 1) and rotational comfort figures,
against sines through Annex A's analog weightings typed in here."""

import math

import numpy as np
import pytest
import scipy.signal

from npts_ros.errors import InputError
from npts_ros.vibration.three_axis import ThreeAxisMeter, three_axis_metrics

FS = 1000.0
# ISO 2631-1:1997 Annex A: f1, f2, f3, f4, Q4, f5, Q5, f6, Q6 (None: absent), Q1 = Q2 = 1/sqrt2.
ANNEX_A = {'k': (0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91),
           'd': (0.4, 100.0, 2.0, 2.0, 0.63, None, None, None, None),
           'e': (0.4, 100.0, 1.0, 1.0, 0.63, None, None, None, None)}


def _analog_gain(key, f_hz):
    f1, f2, f3, f4, q4, f5, q5, f6, q6 = ANNEX_A[key]
    s = 2j * np.pi * f_hz
    w = {n: 2 * np.pi * v for n, v in (('1', f1), ('2', f2), ('3', f3), ('4', f4))}
    q = 1 / math.sqrt(2)
    h = s**2 / (s**2 + w['1'] / q * s + w['1']**2)                  # high-pass
    h *= w['2']**2 / (s**2 + w['2'] / q * s + w['2']**2)            # low-pass
    h *= (1 + s / w['3']) / (1 + s / (q4 * w['4']) + (s / w['4'])**2)   # a-v transition
    if f5 is not None:
        w5, w6 = 2 * np.pi * f5, 2 * np.pi * f6
        h *= (s**2 + w5 / q5 * s + w5**2) / (s**2 + w6 / q6 * s + w6**2)   # upward step
    return abs(h)


def _sines(duration_s=40.0):
    t = np.arange(int(duration_s * FS)) / FS
    spec = {'x': (1.0, 1.0), 'y': (0.5, 4.0), 'z': (0.8, 8.0), 'roll': (2.0, 3.0),
            'pitch': (1.5, 6.0)}
    return t, spec, {k: a * np.sin(2 * np.pi * f * t) for k, (a, f) in spec.items()}


def test_the_vector_sum_of_sines_is_their_weighted_rms_combined():
    _, spec, data = _sines()
    m = three_axis_metrics(data['x'], data['y'], data['z'], FS, roll=data['roll'],
                           pitch=data['pitch'], skip_s=10.0)
    weights = {'x': 'd', 'y': 'd', 'z': 'k', 'roll': 'e', 'pitch': 'e'}
    expected = {k: a / math.sqrt(2) * _analog_gain(weights[k], f) for k, (a, f) in spec.items()}
    for k, value in expected.items():
        assert m.axes[k].a_w == pytest.approx(value, rel=1e-3), k   # measured 1.2e-4
    a_v = math.sqrt(expected['x']**2 + expected['y']**2 + expected['z']**2)   # k = 1 each
    assert m.a_v == pytest.approx(a_v, rel=1e-3)
    rot = math.sqrt((0.63 * expected['roll'])**2 + (0.40 * expected['pitch'])**2)
    assert m.a_v_rotational == pytest.approx(rot, rel=1e-3)
    assert m.factors == {'x': 1.0, 'y': 1.0, 'z': 1.0, 'roll': 0.63, 'pitch': 0.40}
    assert 'seated' in m.rotational_note and 'recumbent' in m.rotational_note
    # Wd and Wk differ: the lateral 4 Hz sine is weighted down by Wd, the 8 Hz one not by Wk
    assert _analog_gain('d', 4.0) < 0.6 < 0.95 < _analog_gain('k', 8.0)


def test_a_scipy_filtered_reference_gives_the_same_per_axis_rms():
    """Noise to 20 Hz: each axis's weighted r.m.s. against a scipy-filtered reference, a
    linear-phase FIR (scipy.signal.firwin2) with the typed-in analog weighting's magnitude
    (phase does not change an r.m.s.)."""
    rng = np.random.default_rng(7)
    raw = scipy.signal.sosfilt(scipy.signal.butter(4, 20.0, fs=FS, output='sos'),
                               rng.normal(size=(3, int(90 * FS))), axis=1)
    m = three_axis_metrics(raw[0], raw[1], raw[2], FS, skip_s=20.0)
    for i, (axis, key) in enumerate((('x', 'd'), ('y', 'd'), ('z', 'k'))):
        f = np.geomspace(0.01, 400, 4000)
        taps = scipy.signal.firwin2(32001, np.r_[0, f, FS / 2],
                                    np.r_[0, _analog_gain(key, f), 0], fs=FS)
        delay = len(taps) // 2                          # linear phase: a pure delay
        ref = scipy.signal.fftconvolve(raw[i], taps)[delay + int(20 * FS):delay + raw.shape[1]]
        assert m.axes[axis].a_w == pytest.approx(np.sqrt(np.mean(ref**2)), rel=2e-3), axis


def test_streaming_in_any_chunking_equals_batch():
    _, _, data = _sines(20.0)
    rows = np.column_stack([data[k] for k in ('x', 'y', 'z', 'roll', 'pitch')])
    batch = three_axis_metrics(*rows.T[:3], FS, roll=rows[:, 3], pitch=rows[:, 4],
                               skip_s=2.0)
    meter = ThreeAxisMeter(FS, rotational=True, skip_s=2.0)
    assert meter.axes == ('x', 'y', 'z', 'roll', 'pitch')
    rng = np.random.default_rng(3)
    start = 0
    while start < len(rows):
        n = int(rng.integers(1, 700))
        meter.push(rows[start:start + n] if n > 1 else rows[start])
        start += n
    stream = meter.metrics()
    assert stream.a_v == pytest.approx(batch.a_v, rel=1e-9)
    assert stream.a_v_rotational == pytest.approx(batch.a_v_rotational, rel=1e-9)
    for k in batch.axes:
        for field in ('a_w', 'mtvv', 'vdv', 'peak'):
            assert getattr(stream.axes[k], field) == pytest.approx(
                getattr(batch.axes[k], field), rel=1e-9), (k, field)
    assert stream.as_dict()['axes']['z']['weighting'] == 'Wk'


def test_without_rotations_there_is_no_rotational_figure_and_bad_shapes_are_refused():
    _, _, data = _sines(5.0)
    m = three_axis_metrics(data['x'], data['y'], data['z'], FS)
    assert math.isnan(m.a_v_rotational) and m.as_dict()['a_v_rotational'] is None
    with pytest.raises(InputError, match='same length'):
        three_axis_metrics(data['x'], data['y'][:-1], data['z'], FS)
    with pytest.raises(InputError, match='columns'):
        ThreeAxisMeter(FS).push(np.zeros((4, 5)))
