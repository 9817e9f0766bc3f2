"""npts_ros.estimation.live (the node's measured IMUs, ROS-free): guards, held rows, and the
Kalman it feeds against replay's batch filter on the same record."""

from __future__ import annotations

import dataclasses

import numpy as np

from npts_ros.config import Settings
from npts_ros.estimation.live import MeasuredImus
from npts_ros.estimation.offline import kalman_replay
from npts_ros.estimator import Estimator, Predictions
from npts_ros.physics.params import PAPER_PARAMETERS as P
from npts_ros.sim.synth import synthesize_recording

FS = 200.0


def _rows(arrays, sel):
    return dataclasses.replace(arrays, **{
        f.name: getattr(arrays, f.name)[sel] for f in dataclasses.fields(arrays)
        if isinstance(getattr(arrays, f.name), np.ndarray)})


def _record():
    true = P.replace(K1=P.K1 * 0.75, K2=P.K2 * 1.25, C1=P.C1 * 1.3, C2=P.C2 * 0.8)
    rec = synthesize_recording(duration_s=30.0, fs=FS, seed=9, with_measured=True,
                               params=true, start_time_s=50.0, stamp_jitter_s=20e-6)
    settings = Settings.from_values({'estimation.mode': 'kalman'})
    est = Estimator(P, settings.estimator)
    f = rec.floor
    pred = Predictions.concatenate([est.process(f.header_stamp_ns, f.linear_acceleration,
                                                f.angular_velocity), est.flush()])
    return rec, settings, pred, est.period_s


def _feed(settings, rec, pred, period, *, time_source=lambda k: 'header', chunk=7):
    """NPTS rows and predictions interleaved in chunks, as the node takes them."""
    live = MeasuredImus(settings)
    parts, waiting = [], []
    npts = rec.npts
    j = 0
    for k, i in enumerate(range(0, len(pred), chunk)):
        upto = int(np.searchsorted(npts.header_stamp_ns, pred.stamp_ns[min(i + chunk, len(pred))
                                                                      - 1], side='right'))
        if upto > j:
            live.push_measured('npts', _rows(npts, slice(j, upto)), time_source(k))
            j = upto
        live.decided(time_source(k))
        waiting.append(Predictions(pred.stamp_ns[i:i + chunk], pred.floor[i:i + chunk],
                                   pred.outputs[i:i + chunk]))
        if time_source(k) is None:      # the estimator holds its rows until it decides too
            continue
        block = Predictions.concatenate(waiting)
        waiting = []
        parts.append(live.push_predictions(block, period).predictions)
    return live, Predictions.concatenate(parts)


def test_bad_npts_rows_are_counted_and_skipped_and_the_filter_is_replays():
    rec, settings, pred, period = _record()
    bad = {100: 'nan', 2000: 'implausible', 3000: 'zero'}
    acc = rec.npts.linear_acceleration.copy()
    stamps = rec.npts.header_stamp_ns.copy()
    acc[100, 2] = np.nan
    acc[2000, 0] = 500.0
    acc[3000] = 0.0
    corrupted = dataclasses.replace(rec, npts=dataclasses.replace(
        rec.npts, linear_acceleration=acc, header_stamp_ns=stamps))
    live, out = _feed(settings, corrupted, pred, period)
    assert sum(live.bad['npts'].values()) == len(bad)
    assert len(live.bad['npts']) == 3                 # one reason each
    clean = _rows(rec.npts, np.setdiff1d(np.arange(len(rec.npts)), list(bad)))
    offline = kalman_replay(pred, clean, settings, period_s=period)
    n = len(out)
    assert n >= len(pred) - 2
    np.testing.assert_array_equal(out.stamp_ns, offline.predictions.stamp_ns[:n])
    np.testing.assert_allclose(out.outputs, offline.predictions.outputs[:n], rtol=1e-12,
                               atol=1e-12)
    assert live.kalman.counts['corrected'] > 0.95 * n
    assert np.all(np.isfinite(live.innovation_rms))


def test_rows_held_until_the_time_source_is_decided_give_the_same_estimate():
    rec, settings, pred, period = _record()
    _, known = _feed(settings, rec, pred, period)
    held, later = _feed(settings, rec, pred, period,
                        time_source=lambda k: None if k < 20 else 'header')
    assert held.received['npts'] == len(rec.npts)
    np.testing.assert_allclose(later.outputs, known.outputs[:len(later)], rtol=0, atol=0)
    assert len(later) == len(known)
