"""The live model validation (npts_ros.estimation.validation): truth from analytic scalings,
scipy's coherence, and road simulations with other parameters than the configured ones."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from npts_ros.config import Settings
from npts_ros.errors import ParameterError
from npts_ros.estimation.validation import (
    ModelValidation,
    ValidationConfig,
    validation_config,
    warning_text,
)
from npts_ros.estimator import Estimator, Predictions
from npts_ros.imu import STANDARD_GRAVITY_MPS2
from npts_ros.physics.params import PAPER_PARAMETERS as P
from npts_ros.sim.synth import synthesize_recording

FS = 200.0
T0 = 1_700_000_000_000_000_000


def _signal(n, seed):
    rng = np.random.default_rng(seed)
    b, a = scipy.signal.butter(4, [3.0, 20.0], btype='band', fs=FS)
    return scipy.signal.lfilter(b, a, rng.standard_normal(n))


def _rows(values):
    n = len(values)
    acc = np.column_stack([np.zeros(n), np.zeros(n), values + STANDARD_GRAVITY_MPS2])
    return acc, np.zeros((n, 3))


def test_a_measured_neonate_twice_the_prediction_is_6_02_db_above_with_coherence_1():
    n = int(120 * FS)
    stamps = T0 + np.round(np.arange(n) / FS * 1e9).astype(np.int64)
    neonate = _signal(n, 1)
    outputs = np.column_stack([np.zeros(n), np.zeros(n), neonate])
    v = ModelValidation(ValidationConfig(nperseg=400, segments=8, warn_after_s=20.0))
    v.push_measured('neonate', stamps, *_rows(2.0 * neonate))
    v.push_predictions(stamps, outputs, 1.0 / FS)
    snap = v.snapshot()
    figures = {f.key: f for f in snap.figures}
    assert set(figures) == {'neonate_vertical 2-6 Hz', 'neonate_vertical 6-10 Hz',
                            'neonate_vertical 10-16 Hz'}
    for f in figures.values():
        assert f.error_db == pytest.approx(20 * np.log10(2.0), abs=0.01)   # 6.02 dB
        assert f.coherence == pytest.approx(1.0, abs=1e-4)
        assert f.mismatch and f.mismatch_s >= 20.0
    assert snap.warning is not None
    assert snap.warning.startswith('model does not fit this vehicle: neonate vertical 6.0 dB '
                                   'above prediction ')
    # the first warning comes once the mismatch has lasted warn_after_s of sample time
    summary = v.summary()
    first = summary['warnings'][0]
    hop_s = 200 / FS
    window_s = (400 + 7 * 200) / FS
    start_s = (stamps[0] - 0) / 1e9 + window_s - 1 / FS           # the first evaluation
    assert first['time_s'] == pytest.approx(start_s + 20.0, abs=hop_s + 1e-6)
    assert 'for 20 s' in first['text']


def test_band_coherence_is_scipy_coherence_of_the_aligned_series():
    n = int(60 * FS)
    stamps = T0 + np.round(np.arange(n) / FS * 1e9).astype(np.int64)
    rng = np.random.default_rng(4)
    neonate = _signal(n, 2)
    measured = neonate + 1.5 * np.std(neonate) * rng.standard_normal(n)   # partly coherent
    v = ModelValidation(ValidationConfig(nperseg=400, segments=8))
    v.push_measured('neonate', stamps, *_rows(measured))
    v.push_predictions(stamps, np.column_stack([np.zeros(n), np.zeros(n), neonate]), 1.0 / FS)
    snap = v.snapshot()
    last = int(np.searchsorted(stamps, snap.time_ns)) + 1
    window = 400 + 7 * 200
    # the gravity tracker removes the (constant) gravity; what is left is the measured motion
    x, y = neonate[last - window:last], measured[last - window:last]
    f, coh = scipy.signal.coherence(x, y, fs=FS, nperseg=400, noverlap=200)
    for fig in snap.figures:
        lo, hi = fig.band_hz
        sel = (f >= lo) & (f <= hi)
        assert fig.coherence == pytest.approx(np.mean(coh[sel]), abs=2e-3)
        assert 0.1 < fig.coherence < 0.9


def test_chunked_interleaved_streams_give_the_batch_figures():
    rec = synthesize_recording(duration_s=60.0, fs=FS, seed=5, with_measured=True,
                               params=P.replace(k=P.k * 0.6), start_time_s=100.0,
                               stamp_jitter_s=20e-6)
    est = Estimator(P, Settings.from_values().estimator)
    f = rec.floor
    pred = Predictions.concatenate([est.process(f.header_stamp_ns, f.linear_acceleration,
                                                f.angular_velocity), est.flush()])
    cfg = ValidationConfig(warn_after_s=10.0)
    batch = ModelValidation(cfg)
    for source, imu in (('npts', rec.npts), ('neonate', rec.neonate)):
        batch.push_measured(source, imu.header_stamp_ns, imu.linear_acceleration,
                            imu.angular_velocity)
    batch.push_predictions(pred.stamp_ns, pred.outputs, est.period_s)
    live = ModelValidation(cfg)
    rng = np.random.default_rng(0)
    i = j = 0
    while i < len(pred) or j < len(rec.npts):
        k = int(rng.integers(1, 40))
        for source, imu in (('npts', rec.npts), ('neonate', rec.neonate)):
            live.push_measured(source, imu.header_stamp_ns[j:j + k],
                               imu.linear_acceleration[j:j + k], imu.angular_velocity[j:j + k])
        j += k
        # predictions up to 0.1 s ahead of the measured ones: within the alignment wait
        ahead = int(np.searchsorted(pred.stamp_ns, rec.npts.header_stamp_ns[min(j, len(
            rec.npts)) - 1] + 100_000_000)) if j < len(rec.npts) else len(pred)
        m = min(int(rng.integers(1, 40)), max(ahead - i, 0))
        live.push_predictions(pred.stamp_ns[i:i + m], pred.outputs[i:i + m], est.period_s)
        i += m
    a, b = batch.snapshot(), live.snapshot()
    assert a.evaluations == b.evaluations > 10
    assert a.warning == b.warning and a.warning is not None
    for x, y in zip(a.figures, b.figures, strict=True):
        assert x.key == y.key
        assert x.error_db == pytest.approx(y.error_db, rel=1e-9, abs=1e-9)
        assert x.coherence == pytest.approx(y.coherence, rel=1e-9, abs=1e-12)


def _validate(true_params, seed=3):
    rec = synthesize_recording(duration_s=120.0, fs=FS, seed=seed, with_measured=True,
                               params=true_params, start_time_s=100.0, stamp_jitter_s=20e-6)
    est = Estimator(P, Settings.from_values().estimator)
    f = rec.floor
    pred = Predictions.concatenate([est.process(f.header_stamp_ns, f.linear_acceleration,
                                                f.angular_velocity), est.flush()])
    v = ModelValidation(ValidationConfig(warn_after_s=30.0))
    for source, imu in (('npts', rec.npts), ('neonate', rec.neonate)):
        v.push_measured(source, imu.header_stamp_ns, imu.linear_acceleration,
                        imu.angular_velocity)
    v.push_predictions(pred.stamp_ns, pred.outputs, est.period_s)
    v.flush()
    snap = v.snapshot()
    return snap, {f.key: f for f in snap.figures}


@pytest.mark.parametrize('seed', [3, 8])
def test_silent_on_a_matching_vehicle(seed):
    snap, figures = _validate(P, seed)
    assert snap.warning is None
    assert all(abs(f.error_db) < 0.5 and f.judged for f in figures.values())


def test_a_wrong_mattress_shows_on_the_neonate_imu_only():
    snap, figures = _validate(P.replace(k=P.k * 0.7, c=P.c * 1.3))
    assert snap.warning is not None and 'neonate vertical' in snap.warning
    assert figures['neonate_vertical 10-16 Hz'].error_db < -3.0
    # the NPTS IMU cannot see it: the mattress acts on the NPTS through m / (M + m) ~ 1 %
    assert all(abs(f.error_db) < 0.5 for k, f in figures.items() if k.startswith('npts'))


def test_a_wrong_stretcher_interface_shows_on_the_npts_imu():
    snap, figures = _validate(P.replace(K1=P.K1 * 0.75, K2=P.K2 * 1.25, C1=P.C1 * 1.3,
                                        C2=P.C2 * 0.8))
    assert snap.warning is not None and 'NPTS pitch' in snap.warning
    assert figures['npts_pitch 10-16 Hz'].mismatch


def test_settings_and_the_warning_wording():
    cfg = validation_config(Settings.from_values({'validation.bands_hz': '1-3,  6-10',
                                                  'validation.warn_after_s': 5.0}))
    assert cfg.bands_hz == ((1.0, 3.0), (6.0, 10.0)) and cfg.warn_after_s == 5.0
    with pytest.raises(ParameterError, match="validation.bands_hz: band '10-6'"):
        Settings.from_values({'validation.bands_hz': '2-6, 10-6'})
    from npts_ros.estimation.validation import BandFigure
    fig = BandFigure('npts_vertical', (6.0, 10.0), 6.1, 0.9, True, True, 60.0)
    assert warning_text([fig], 60.0) == ('model does not fit this vehicle: NPTS vertical '
                                         '6.1 dB above prediction 6-10 Hz for 60 s')
    assert warning_text([fig], 61.0) is None


def _replay(tmp_path, name, true_params, mode='open_loop'):
    import json

    import yaml

    from npts_ros import cli
    from npts_ros.tools.synth import write_bag
    rec = synthesize_recording(duration_s=60.0, fs=FS, seed=2, with_measured=True,
                               params=true_params, start_time_s=100.0, stamp_jitter_s=20e-6)
    bag = tmp_path / f'{name}_bag'
    write_bag(bag, rec, compress=False)
    params = tmp_path / f'{name}.yaml'
    params.write_text(yaml.safe_dump({'estimator': {'ros__parameters': {
        'validation': {'warn_after_s': 10.0}, 'estimation': {'mode': mode}}}}))
    out = tmp_path / name
    assert cli.main(['replay', str(bag), '-o', str(out), '--params', str(params),
                     '--quiet']) == 0
    return json.loads((out / 'metrics.json').read_text()), (out / 'report.html').read_text()


def test_replay_writes_the_validation_to_metrics_json_and_the_report(tmp_path):
    metrics, html = _replay(tmp_path, 'mattress', P.replace(k=P.k * 0.6, c=P.c * 1.5))
    v = metrics['validation']
    assert v['topics'] == {'npts': '/npts/imu', 'neonate': '/neonate/imu'}
    assert v['warn_after_s'] == 10.0 and v['warnings']
    assert all('neonate vertical' in w['text'] for w in v['warnings'])
    bands = {tuple(b['band_hz']): b for b in v['channels']['neonate_vertical']['bands']}
    assert bands[(10.0, 16.0)]['warned'] and bands[(10.0, 16.0)]['error_db'] < -3.0
    assert not any(b['warned'] for ch in ('npts_vertical', 'npts_pitch')
                   for b in v['channels'][ch]['bands'])
    assert any('model does not fit this vehicle' in w for w in metrics['warnings'])
    assert 'id="validation"' in html and 'model does not fit this vehicle' in html
    # the same core the node runs, fed the same record: the same figures
    # kalman mode checks the open-loop model too (not the filtered one)
    kalman, _ = _replay(tmp_path, 'mattress_k', P.replace(k=P.k * 0.6, c=P.c * 1.5), 'kalman')
    assert kalman['validation']['channels'] == v['channels']
    matching, html = _replay(tmp_path, 'matching', P)
    assert matching['validation']['warnings'] == []
    assert 'the model fits' in html
