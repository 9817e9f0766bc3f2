"""The ROS-free pipeline: one path for live and offline, bad input handling, wiring."""

import numpy as np
import pytest

from npts_ros.estimator import Estimator, EstimatorConfig, Predictions
from npts_ros.imu import floor_inputs, mounting_rotation
from npts_ros.physics.model import state_space
from npts_ros.physics.stepper import ModelStepper
from npts_ros.vibration import wbv_metrics
from npts_ros.vibration.psd import welch_psd

G = 9.80665


def _record(n=12000, fs=500.0, *, seed=0, jitter_s=0.0, start_s=1.7e9):
    rng = np.random.default_rng(seed)
    # integer nanoseconds: float seconds at epoch times resolve only ~0.2 us
    stamps = (int(round(start_s * 1e9)) + np.arange(n, dtype=np.int64) * int(round(1e9 / fs))
              + np.round(rng.normal(0, jitter_s * 1e9, n)).astype(np.int64))
    force = np.column_stack([0.2 * rng.standard_normal(n), 0.1 * rng.standard_normal(n),
                             G + 0.5 * rng.standard_normal(n)])
    gyro = 0.01 * rng.standard_normal((n, 3))
    return stamps, force, gyro


def _run(estimator, stamps, force, gyro, *, chunk):
    parts = [estimator.process(stamps[i:i + chunk], force[i:i + chunk], gyro[i:i + chunk])
             for i in range(0, len(stamps), chunk)]
    parts.append(estimator.flush())
    return Predictions.concatenate(parts)


def test_sample_by_sample_equals_blocks_with_bad_input(paper_params):
    stamps, force, gyro = _record(jitter_s=2e-5)
    force[100, 2] = np.nan               # bad field
    gyro[150, 0] = np.inf
    stamps[200] = stamps[199]            # an exact repeat of a message: dropped
    force[200], gyro[200] = force[199], gyro[199]
    stamps[250] = stamps[249]            # the same stamp with new values: a burst, kept
    stamps[300] = 0                      # unstamped
    stamps[4000:] += int(3e9)            # gap of 3 s
    stamps[8000:] -= int(30e9)           # backwards: a bag loop
    one = _run(Estimator(paper_params), stamps, force, gyro, chunk=1)
    blocks = Estimator(paper_params)
    many = _run(blocks, stamps, force, gyro, chunk=997)
    np.testing.assert_array_equal(one.stamp_ns, many.stamp_ns)
    np.testing.assert_allclose(one.outputs, many.outputs, rtol=0, atol=1e-9)
    health = blocks.health()
    assert health.received == len(stamps)
    assert health.used == len(stamps) - 4 == len(many)
    assert health.duplicate == 1 and health.gap == 1 and health.backwards == 1
    assert health.bad == {'linear_acceleration not finite': 1,
                          'angular_velocity not finite': 1, 'header.stamp zero': 1}
    # the gap is time, not missed samples; the three refused samples and the repeat (its
    # sample's own message never came) leave one-sample holes in the stamp line
    assert health.stamps.gap_time_s == pytest.approx(3.0, abs=0.01)
    assert health.missed == 4
    assert health.rate_changes == 0


def test_any_chunking_gives_the_same_results(paper_params):
    # Rows sample by sample (short calls) and vectorised (blocks) meet at every size.
    stamps, force, gyro = _record(n=6000, jitter_s=2e-5, seed=8)
    force[700, 1] = np.nan
    stamps[2500:] += int(1e9)            # gap
    stamps[4000:] -= int(20e9)           # backwards
    reference = Estimator(paper_params)
    expected = _run(reference, stamps, force, gyro, chunk=1)
    estimator = Estimator(paper_params)
    sizes = np.random.default_rng(1).choice([1, 2, 7, 8, 9, 40, 333, 1500], 200)
    parts, start = [], 0
    for size in sizes:
        parts.append(estimator.process(stamps[start:start + size], force[start:start + size],
                                       gyro[start:start + size]))
        start += size
    parts.append(estimator.flush())
    result = Predictions.concatenate(parts)
    np.testing.assert_array_equal(result.stamp_ns, expected.stamp_ns)
    np.testing.assert_allclose(result.outputs, expected.outputs, rtol=0, atol=1e-9)
    assert result.events == expected.events
    assert estimator.health() == reference.health()
    for channel, metrics in estimator.metrics().items():
        assert metrics.a_w == pytest.approx(reference.metrics()[channel].a_w, rel=1e-9)


def test_predictions_are_the_model_driven_by_the_floor_inputs(paper_params):
    # Second path: batch floor inputs and the stepper directly, on a clean record.
    fs = 400.0
    stamps, force, gyro = _record(n=6000, fs=fs, seed=2)
    rotation = mounting_rotation(0.02, -0.03, 0.0)
    sensor_force = force @ rotation          # what a tilted sensor reads (R^T f per row)
    sensor_gyro = gyro @ rotation
    config = EstimatorConfig(mounting=rotation)
    result = _run(Estimator(paper_params, config), stamps, sensor_force, sensor_gyro, chunk=500)
    u = floor_inputs(sensor_force, sensor_gyro, rotation=rotation, fs=fs)
    expected = ModelStepper(state_space(paper_params)).run(u, 1 / fs)
    np.testing.assert_allclose(result.floor, u, atol=1e-9)
    np.testing.assert_allclose(result.outputs, expected, atol=1e-9)


def test_rolling_psd_and_metrics_match_the_batch_functions(paper_params):
    fs = 500.0
    stamps, force, gyro = _record(n=8000, fs=fs, seed=3)
    estimator = Estimator(paper_params, EstimatorConfig(psd_segments=6))
    result = _run(estimator, stamps, force, gyro, chunk=333)
    f_hz, psd = estimator.psd()
    start, stop = estimator.psd_estimator.data_window
    channels = np.column_stack([result.floor[:, 0], result.outputs[:, 0],
                                result.outputs[:, 2], result.outputs[:, 1]])
    f_ref, psd_ref = welch_psd(channels[start:stop].T, fs)
    np.testing.assert_allclose(f_hz, f_ref)
    np.testing.assert_allclose(psd, psd_ref, rtol=1e-9, atol=1e-12 * psd_ref.max())
    metrics = estimator.metrics()
    for channel, series in (('floor', result.floor[:, 0]), ('npts', result.outputs[:, 0]),
                            ('neonate', result.outputs[:, 2])):
        batch = wbv_metrics(series, fs)
        assert metrics[channel].a_w == pytest.approx(batch.a_w, rel=1e-9)
        assert metrics[channel].vdv == pytest.approx(batch.vdv, rel=1e-9)
        assert metrics[channel].mtvv == pytest.approx(batch.mtvv, rel=1e-9)


def test_rate_change_is_followed_and_counted(paper_params):
    a = _record(n=4000, fs=200.0, seed=4)
    b = _record(n=8000, fs=400.0, seed=5, start_s=1.7e9 + 20.0 + 1 / 400)
    stamps, force, gyro = (np.concatenate([x, y]) for x, y in zip(a, b))
    estimator = Estimator(paper_params)
    result = _run(estimator, stamps, force, gyro, chunk=1000)
    health = estimator.health()
    assert health.rate_changes == 1
    assert health.rate_hz == pytest.approx(400.0, rel=1e-3)
    assert len(result) == len(stamps)       # every sample predicted, none lost
    metrics = estimator.metrics()['floor']
    # 20 s at each rate; the ~32 samples at 400 Hz before the drifting period adopts the
    # new rate (half the 64-difference window) still count at 1/200 s each: +0.08 s.
    assert 40.0 <= metrics.duration_s <= 40.1


def test_constant_floor_acceleration_is_followed_exactly(paper_params):
    # A sensor at rest reads +g on z: after gravity removal there is no floor motion, and
    # the model predicts none (no start-up transient).
    n = 2000
    stamps = (1e9 + np.arange(n) * 2e6).astype(np.int64)
    force = np.tile([0.0, 0.0, G], (n, 1))
    result = _run(Estimator(paper_params), stamps, force, np.zeros((n, 3)), chunk=100)
    assert np.abs(result.outputs).max() < 1e-12


def test_new_parameters_take_effect_without_a_restart(paper_params):
    stamps, force, gyro = _record(n=3000, seed=6)
    estimator = Estimator(paper_params)
    estimator.process(stamps[:2000], force[:2000], gyro[:2000])
    estimator.set_parameters(paper_params.replace(k=4000.0))
    assert estimator.params.k == 4000.0
    result = estimator.process(stamps[2000:], force[2000:], gyro[2000:])
    assert len(result) == 1000 and np.all(np.isfinite(result.outputs))


@pytest.mark.parametrize('chunk', [1, 7, 100, 1000, 20000])
def test_rate_change_inside_one_block_equals_sample_by_sample(paper_params, chunk):
    # 1 kHz then 500 Hz, jittered: one call with everything must adopt the new rate at the
    # same sample as the sample-by-sample path.
    a = _record(n=6000, fs=1000.0, seed=8, jitter_s=2e-5)
    b = _record(n=4000, fs=500.0, seed=9, jitter_s=2e-5, start_s=1.7e9 + 6.0 + 2e-3)
    stamps, force, gyro = (np.concatenate([x, y]) for x, y in zip(a, b))
    reference = Estimator(paper_params)
    one = _run(reference, stamps, force, gyro, chunk=1)
    estimator = Estimator(paper_params)
    result = _run(estimator, stamps, force, gyro, chunk=chunk)
    np.testing.assert_array_equal(result.stamp_ns, one.stamp_ns)
    np.testing.assert_allclose(result.outputs, one.outputs, rtol=0, atol=1e-9)
    assert estimator.health().rate_changes == reference.health().rate_changes == 1
    assert estimator.health().rate_hz == pytest.approx(500.0, rel=1e-3)


def test_clipped_samples_are_counted_once_and_never_reach_the_model(paper_params):
    stamps, force, gyro = _record(n=2000, seed=10)
    force[[100, 700], 2] = 16 * G                   # a 16 g sensor at full scale
    force[700, 0] = -16 * G                         # two axes, one sample
    estimator = Estimator(paper_params, EstimatorConfig(full_scale_m_s2=16 * G))
    result = _run(estimator, stamps, force, gyro, chunk=500)
    health = estimator.health()
    assert health.clipped == 2 and health.bad == {'clipped': 2}
    assert len(result) == len(stamps) - 2
    assert not np.isin(stamps[[100, 700]], result.stamp_ns).any()


# --- the input stage's decisions -------------------------------------------------------------

def test_a_rate_drop_is_one_rate_change_not_missed_samples(paper_params):
    fast = _record(n=5000, fs=1000.0, seed=21)
    slow = _record(n=1500, fs=100.0, seed=22, start_s=1.7e9 + 5.0)
    stamps, force, gyro = (np.concatenate([x, y]) for x, y in zip(fast, slow))
    estimator = Estimator(paper_params)
    result = _run(estimator, stamps, force, gyro, chunk=256)
    health = estimator.health()
    assert health.rate_changes == 1 and health.missed == 0 and health.gap == 0
    assert health.rate_hz == pytest.approx(100.0, rel=1e-3)
    assert len(result) >= len(stamps) - 10
    assert sum('1000.000 Hz -> 100.' in e for e in result.events) == 1


def test_one_zero_stamp_in_a_stamped_stream_is_refused_without_a_restart(paper_params):
    stamps, force, gyro = _record(n=3000, seed=23)
    stamps[1234] = 0
    estimator = Estimator(paper_params, EstimatorConfig(time_source='auto'))
    receive = stamps + 300_000
    receive[1234] = stamps[1233] + 2_300_000
    parts = [estimator.process(stamps[i:i + 100], force[i:i + 100], gyro[i:i + 100],
                               receive_ns=receive[i:i + 100]) for i in range(0, 3000, 100)]
    result = Predictions.concatenate(parts + [estimator.flush()])
    health = estimator.health()
    assert health.time_source.startswith('header')
    assert health.bad == {'header.stamp zero': 1} and health.gap == 0
    assert health.backwards == 0 and len(result) == 2999


def test_zero_header_stamps_fall_back_to_reception_times_once(paper_params):
    stamps, force, gyro = _record(n=2000, seed=24)
    estimator = Estimator(paper_params)
    result = Predictions.concatenate([
        estimator.process(np.zeros(2000, np.int64), force, gyro, receive_ns=stamps),
        estimator.flush()])
    assert estimator.health().time_source.startswith('receive')
    np.testing.assert_array_equal(result.stamp_ns, stamps)
    assert sum(e.startswith('sample times: receive') for e in result.events) == 1


def test_upside_down_imu_is_reported_and_auto_mounting_corrects_it(paper_params):
    stamps, force, gyro = _record(n=6000, seed=25)
    flipped = force * [1, -1, -1]            # rolled 180 deg about x: gravity on -z
    flipped_gyro = gyro * [1, -1, -1]
    fixed = Estimator(paper_params)
    events = _run(fixed, stamps, flipped, flipped_gyro, chunk=1000).events
    assert fixed.health().tilt_deg > 170.0
    assert any('upside down' in e for e in events)
    auto = Estimator(paper_params, EstimatorConfig(mounting_mode='auto', mounting_auto_s=2.0))
    corrected = _run(auto, stamps, flipped, flipped_gyro, chunk=1000)
    assert auto.health().tilt_deg < 1.0 and 'auto' in auto.health().mounting
    reference = _run(Estimator(paper_params), stamps, force, gyro, chunk=1000)
    assert len(corrected) == len(reference)
    # the found rotation is roll 180 deg, up to the tilt the noise leaves
    np.testing.assert_allclose(corrected.outputs, reference.outputs, atol=0.05)


def test_a_failing_block_is_reported_and_the_next_one_is_processed(paper_params, monkeypatch):
    from npts_ros.estimator import ProcessingError
    from npts_ros.vibration.psd import RollingWelch
    stamps, force, gyro = _record(n=3000, seed=26)
    estimator = Estimator(paper_params)
    estimator.process(stamps[:1000], force[:1000], gyro[:1000])
    original = RollingWelch.push

    def broken(self, x):
        raise MemoryError('simulated')
    monkeypatch.setattr(RollingWelch, 'push', broken)
    with pytest.raises(ProcessingError, match='MemoryError: simulated'):
        estimator.process(stamps[1000:2000], force[1000:2000], gyro[1000:2000])
    monkeypatch.setattr(RollingWelch, 'push', original)
    after = Predictions.concatenate([estimator.process(stamps[2000:], force[2000:], gyro[2000:]),
                                     estimator.flush()])
    assert len(after) == 1000 and np.all(np.isfinite(after.outputs))
    assert estimator.health().processing_errors == 1


def test_a_non_finite_model_state_is_restarted_and_counted(paper_params, monkeypatch):
    from npts_ros.physics.stepper import ModelStepper
    stamps, force, gyro = _record(n=3000, seed=27)
    estimator = Estimator(paper_params)
    estimator.process(stamps[:1000], force[:1000], gyro[:1000])
    original = ModelStepper.run
    calls = []

    def poisoned(self, u, dt_s, **kwargs):
        out = original(self, u, dt_s, **kwargs)
        if not calls:
            calls.append(1)
            out[len(out) // 2:] = np.inf
        return out
    monkeypatch.setattr(ModelStepper, 'run', poisoned)
    result = estimator.process(stamps[1000:2000], force[1000:2000], gyro[1000:2000])
    later = estimator.process(stamps[2000:], force[2000:], gyro[2000:])
    health = estimator.health()
    assert health.state_restarts == 1 and health.bad['model state not finite'] == 500
    assert len(result) == 500 and len(later) == 1000
    assert np.all(np.isfinite(later.outputs))
    assert all(np.isfinite(m.a_w) for m in estimator.metrics().values())
