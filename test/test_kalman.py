"""The Kalman correction: simulated road bags with known true parameters are the truth."""

import dataclasses

import numpy as np
import pytest
import scipy.linalg
import scipy.integrate
import scipy.signal

from npts_ros.estimation import AlignedKalman, KalmanConfig, NoiseLevels, design_gain, kalman_batch
from npts_ros.estimator import Estimator, Predictions
from npts_ros.physics.model import frequency_response, mass_matrix, state_space
from npts_ros.physics.params import PAPER_PARAMETERS as P
from npts_ros.sim.synth import synthesize_recording

FS = 100.0
SETTLE = int(10 * FS)     # the gravity trackers' start-up, left out of the errors


def _open_loop(rec):
    est = Estimator(P)
    f = rec.floor
    pred = Predictions.concatenate([
        est.process(f.header_stamp_ns, f.linear_acceleration, f.angular_velocity),
        est.flush()])
    return pred, est.period_s


def _errors(true, seed, duration_s=60.0):
    """R.m.s. neonate error (kalman, open loop) against the true neonate, m/s^2."""
    rec = synthesize_recording(duration_s=duration_s, fs=FS, seed=seed, with_measured=True,
                               params=true)
    pred, period = _open_loop(rec)
    n = rec.npts
    out = kalman_batch(state_space(P), KalmanConfig(), floor_stamp_ns=pred.stamp_ns,
                       floor=pred.floor, open_loop=pred.outputs, period_s=period,
                       npts_stamp_ns=n.header_stamp_ns, npts_specific_force=n.linear_acceleration,
                       npts_angular_velocity=n.angular_velocity, mass=mass_matrix(P))
    assert out.corrected.all()
    truth = rec.truth[np.searchsorted(rec.floor.header_stamp_ns, out.stamp_ns), 2]

    def rms(x):
        return float(np.sqrt(np.mean((x[SETTLE:] - truth[SETTLE:]) ** 2)))
    return rms(out.outputs[:, 2]), rms(out.open_loop[:, 2])


def _wrong_interface(seed):
    """True K1, K2, C1, C2 20-30 % away from the configured (the paper's), random signs."""
    rng = np.random.default_rng(100 + seed)
    s = rng.choice([-1.0, 1.0], 4) * rng.uniform(0.2, 0.3, 4)
    return P.replace(K1=P.K1 * (1 + s[0]), K2=P.K2 * (1 + s[1]), C1=P.C1 * (1 + s[2]),
                     C2=P.C2 * (1 + s[3]))


@pytest.mark.parametrize('seed', [0, 1, 2, 3])
def test_kalman_corrects_a_wrong_stretcher_interface(seed):
    kalman, open_loop = _errors(_wrong_interface(seed), seed)
    assert kalman <= open_loop / 3.0, (kalman, open_loop)


@pytest.mark.parametrize('seed', [0, 1])
def test_kalman_with_the_true_parameters_is_no_worse_than_open_loop(seed):
    kalman, open_loop = _errors(P, seed)
    assert kalman <= 1.01 * open_loop, (kalman, open_loop)


@pytest.mark.parametrize('seed', [0, 1])
def test_kalman_cannot_correct_a_wrong_mattress(seed):
    # k and c act on the NPTS through the neonate's reaction only (m / M ~ 1 %): the
    # filter has nothing to correct them by, and is honestly no better than open loop.
    kalman, open_loop = _errors(P.replace(k=P.k * 1.3, c=P.c * 0.7), seed)
    assert kalman >= 0.95 * open_loop, (kalman, open_loop)


def test_what_the_npts_imu_sees_of_interface_and_mattress_errors():
    # The measured channels' transmissibility (continuous model, no filter involved): a
    # 25 % interface error changes it by dB, a 30 % mattress error by a small fraction.
    f = np.linspace(1.0, 20.0, 400)

    def measured(p):
        h = frequency_response(p, f)[:, 0, 0]          # NPTS vertical per floor vertical
        return 20 * np.log10(np.abs(h))
    base = measured(P)
    interface = np.max(np.abs(measured(P.replace(K1=P.K1 * 1.25, C2=P.C2 * 0.75)) - base))
    mattress = np.max(np.abs(measured(P.replace(k=P.k * 1.3, c=P.c * 0.7)) - base))
    neonate = np.max(np.abs(20 * np.log10(np.abs(
        frequency_response(P.replace(k=P.k * 1.3, c=P.c * 0.7), f)[:, 2, 0]
        / frequency_response(P, f)[:, 2, 0]))))
    assert interface > 2.0 and mattress < 0.25 * interface and neonate > 5.0


@pytest.mark.parametrize('params', [P, dataclasses.replace(P, m=1.0, k=2000.0, c=200.0)],
                         ids=['paper', 'overdamped-mattress'])
def test_gain_is_the_limit_of_the_riccati_recursion(params):
    # Independent of solve_discrete_are: iterate the filter's covariance to convergence.
    # The over-damped mattress (zeta 2.2, two real eigenvalues of A) designs as well.
    g = design_gain(state_space(params), 0.01, NoiseLevels(), mass=mass_matrix(params))
    phi, h, q, r = g.model.phi, g.H, g.Q, g.R
    p = q.copy()
    for _ in range(20000):
        k = p @ h.T @ np.linalg.inv(h @ p @ h.T + r)
        p = phi @ (p - k @ h @ p) @ phi.T + q
    np.testing.assert_allclose(g.P, p, rtol=1e-6, atol=1e-14)
    closed = phi @ (np.eye(6) - g.K @ h)
    assert np.max(np.abs(np.linalg.eigvals(closed))) < 1.0
    assert np.allclose(g.P, g.P.T) and np.all(scipy.linalg.eigvalsh(g.P) > -1e-15)


def _live_feed(rec, pred, period, *, npts_keep, chunks):
    """Feed the aligned filter interleaved chunks, as a live node would get them."""
    filt = AlignedKalman(state_space(P), KalmanConfig(), mass=mass_matrix(P))
    n = rec.npts
    parts = []
    rng = np.random.default_rng(5)
    i = j = 0
    while i < len(pred) or j < len(npts_keep):
        if j < len(npts_keep):
            b = j + int(rng.integers(1, chunks))
            rows = npts_keep[j:b]
            filt.push_npts(n.header_stamp_ns[rows], n.linear_acceleration[rows],
                           n.angular_velocity[rows])
            j = b
        if i < len(pred):
            a = i + int(rng.integers(1, chunks))
            parts.append(filt.push_floor(pred.stamp_ns[i:a], pred.floor[i:a],
                                         pred.outputs[i:a], period))
            i = a
    parts.append(filt.flush())
    from npts_ros.estimation import KalmanOutputs
    return KalmanOutputs.concatenate(parts), filt


def test_live_stream_and_batch_agree_with_other_rates_and_drops():
    rec = synthesize_recording(duration_s=20.0, fs=FS, seed=4, with_measured=True,
                               params=_wrong_interface(0))
    pred, period = _open_loop(rec)
    n = rec.npts
    keep = np.arange(0, len(n), 2)                        # the NPTS IMU at half the rate
    keep = np.delete(keep, np.arange(100, len(keep), 37))  # and some drops
    live, filt = _live_feed(rec, pred, period, npts_keep=keep, chunks=12)
    batch = kalman_batch(state_space(P), KalmanConfig(), floor_stamp_ns=pred.stamp_ns,
                         floor=pred.floor, open_loop=pred.outputs, period_s=period,
                         npts_stamp_ns=n.header_stamp_ns[keep],
                         npts_specific_force=n.linear_acceleration[keep],
                         npts_angular_velocity=n.angular_velocity[keep], mass=mass_matrix(P))
    np.testing.assert_array_equal(live.stamp_ns, batch.stamp_ns)
    np.testing.assert_allclose(live.outputs, batch.outputs, rtol=0, atol=1e-9)
    assert filt.npts_rate_hz == pytest.approx(FS / 2, rel=1e-3)
    assert live.corrected.mean() > 0.99


def test_falls_back_to_open_loop_when_the_npts_stream_stops():
    rec = synthesize_recording(duration_s=30.0, fs=FS, seed=6, with_measured=True,
                               params=_wrong_interface(1))
    pred, period = _open_loop(rec)
    keep = np.arange(int(15 * FS))                        # the NPTS IMU stops at 15 s
    out, filt = _live_feed(rec, pred, period, npts_keep=keep, chunks=8)
    assert any('stopped' in e for e in out.events)
    assert filt.counts['waited_out'] > 0 and filt.counts['uncorrected'] > 10 * FS
    # uncorrected, the filter is the open-loop model: its difference from the open-loop
    # prediction decays with the model's own damping
    gap = np.abs(out.outputs[:, 2] - out.open_loop[:, 2])
    late = out.stamp_ns > out.stamp_ns[0] + int(25e9)
    early = (out.stamp_ns > out.stamp_ns[0] + int(12e9)) & (out.stamp_ns < out.stamp_ns[0]
                                                            + int(15e9))
    assert gap[late].max() < 1e-3 * gap[early].max()


def test_innovation_statistics_of_white_and_coloured_sequences():
    # independent truth: Gaussian innovations drawn with a known covariance S
    from npts_ros.estimation.kalman import innovation_statistics
    rng = np.random.default_rng(0)
    s = np.array([[0.04, 0.001], [0.001, 0.0004]])
    white = rng.multivariate_normal([0.0, 0.0], s, size=20000)
    got = innovation_statistics(white, s)
    assert abs(got['nis_mean'] - 2.0) < 0.05
    np.testing.assert_allclose(got['nis_per_channel'], [1.0, 1.0], atol=0.03)
    assert max(abs(v) for v in got['lag1_autocorrelation']) < 0.03
    assert max(got['outside_95_fraction']) <= 0.16       # about 0.05 of 50 lags
    coloured = scipy.signal.lfilter([1.0], [1.0, -0.8], white, axis=0)  # AR(1), phi 0.8
    got = innovation_statistics(coloured, s)
    np.testing.assert_allclose(got['lag1_autocorrelation'], [0.8, 0.8], atol=0.02)
    assert got['nis_mean'] == pytest.approx(2.0 / (1 - 0.8 ** 2), rel=0.1)
    assert min(got['outside_95_fraction']) > 0.3


@pytest.mark.parametrize('x_p', [0.3, -0.45])
def test_off_centre_measurement_row_is_the_rigid_body_point_output(x_p):
    """The filter's rows for an NPTS IMU ``x_p`` ahead of the CoM against rigid-body geometry
    on scipy's ``lsim`` of the model's states: the point's height is ``q1 - x_p q2`` (REP 103,
    nose-down pitch lowers a point ahead), ``q1 = z + w1``, ``q2 = theta + w2``, its vertical
    acceleration the second difference of that, its gyro ``q2'``."""
    from npts_ros.estimation.kalman import measurement_rows
    from npts_ros.physics.model import STATE_NAMES
    fs, n = 4000.0, 16000
    t = np.arange(n) / fs
    rng = np.random.default_rng(7)
    u = np.zeros((n, 3))
    for f_hz in (0.7, 1.9, 3.1, 5.3, 8.9):
        a, ph = rng.uniform(0.2, 1.0, 3), rng.uniform(0, 2 * np.pi, 3)
        u += a * np.sin(2 * np.pi * f_hz * t[:, None] + ph) * np.array([1.0, 0.05, 0.3])
    system = state_space(P)
    _, _, x = scipy.signal.lsim((system.A, system.B, np.eye(6), np.zeros((6, 3))), u, t)
    floor_z = scipy.integrate.cumulative_trapezoid(
        scipy.integrate.cumulative_trapezoid(u[:, 0], t, initial=0.0), t, initial=0.0)
    theta = scipy.integrate.cumulative_trapezoid(u[:, 1], t, initial=0.0)
    q1 = floor_z + x[:, STATE_NAMES.index('npts_rel_z')]
    q2 = theta + x[:, STATE_NAMES.index('npts_rel_pitch')]
    height = q1 - x_p * q2
    vertical = np.gradient(np.gradient(height, t), t)
    gyro = np.gradient(q2, t)
    h, j = measurement_rows(system, x_p)
    rows = x @ h.T + u @ j.T
    inner = slice(100, n - 100)
    for got, want in ((rows[:, 0], vertical), (rows[:, 1], gyro)):
        err = np.sqrt(np.mean((got[inner] - want[inner]) ** 2))
        assert err < 1e-3 * np.sqrt(np.mean(want[inner] ** 2))
    # the lever matters: the CoM row is off by far more than the tolerance
    com = x @ measurement_rows(system, 0.0)[0][0] + u @ measurement_rows(system, 0.0)[1][0]
    assert np.sqrt(np.mean((com[inner] - vertical[inner]) ** 2)) > 0.01 * np.sqrt(
        np.mean(vertical[inner] ** 2))
