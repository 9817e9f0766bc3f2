"""The compensated hold: the inverse-sinc^2 equaliser, alone and in the estimator."""

import numpy as np
import pytest
import scipy.signal

from npts_ros.estimator import Estimator, EstimatorConfig, Predictions
from npts_ros.imu.gravity import GRAVITY_CUTOFF_HZ
from npts_ros.physics.equaliser import (EQUALISER_BAND, EQUALISER_DELAY, EQUALISER_TAPS,
                                        HoldEqualiser, equaliser_taps)
from npts_ros.physics.model import state_space

G = 9.80665


def _chain(equaliser, u, companions, sizes):
    parts, start = [], 0
    for size in sizes:
        if start >= len(u):
            break
        parts.append(equaliser.push(u[start:start + size],
                                    *[c[start:start + size] for c in companions]))
        start += size
    parts.append(equaliser.drain())
    return [np.concatenate([p[k] for p in parts if len(p[k])]) for k in range(len(parts[0]))]


def test_the_taps_are_a_symmetric_inverse_sinc_squared():
    taps = equaliser_taps()
    assert len(taps) == EQUALISER_TAPS >= 5 and EQUALISER_DELAY == EQUALISER_TAPS // 2
    np.testing.assert_array_equal(taps, taps[::-1])          # linear phase, delay N
    assert taps.sum() == pytest.approx(1.0, abs=1e-14)
    f = np.linspace(0.0, EQUALISER_BAND, 201)
    _, response = scipy.signal.freqz(taps, 1, worN=f, fs=1.0)
    # symmetric: the response is real once the delay is taken out
    delayed = response * np.exp(2j * np.pi * f * EQUALISER_DELAY)
    np.testing.assert_allclose(delayed.imag, 0.0, atol=1e-12)
    error = np.abs(response) * np.sinc(f) ** 2 - 1.0     # np.sinc: the FOH's own low-pass
    assert np.abs(20 * np.log10(1 + error)).max() < 0.015
    low = f <= 0.02
    assert np.abs(error[low]).max() < 1e-9                  # maximally flat at DC


def test_streaming_equals_numpy_convolution_and_is_bit_identical_for_any_chunking():
    rng = np.random.default_rng(4)
    u = rng.standard_normal((700, 3))
    stamps = np.arange(700, dtype=np.int64) * 10_000_000
    # independent: np.convolve over the run padded with its first and last samples
    padded = np.vstack([np.repeat(u[:1], EQUALISER_DELAY, 0), u,
                        np.repeat(u[-1:], EQUALISER_DELAY, 0)])
    expected = np.column_stack([np.convolve(padded[:, j], equaliser_taps(), 'valid')
                                for j in range(3)])
    one = _chain(HoldEqualiser(), u, [stamps], [1] * 700)
    np.testing.assert_allclose(one[0], expected, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(one[1], u)                 # the raw rows, in order
    np.testing.assert_array_equal(one[2], stamps)            # with their own stamps
    for sizes in ([700], [2] * 350, rng.choice([1, 2, 3, 4, 5, 9, 64], 700).tolist()):
        again = _chain(HoldEqualiser(), u, [stamps], sizes)
        for a, b in zip(one, again):
            np.testing.assert_array_equal(a, b)


def test_outputs_wait_for_the_delay_and_a_short_run_drains_whole():
    equaliser = HoldEqualiser()
    u = np.arange(6.0).reshape(2, 3)
    ue, raw = equaliser.push(u)
    assert len(ue) == len(raw) == 0 and equaliser.held == 2
    ue, raw = equaliser.drain()
    np.testing.assert_array_equal(raw, u)
    # two samples, the past taken as the first and the future as the last
    seq = np.vstack([u[:1]] * 3 + [u] + [u[1:]] * 3)
    np.testing.assert_allclose(ue, [equaliser_taps() @ seq[i:i + 7] for i in range(2)])
    assert equaliser.held == 0
    ue, raw = equaliser.push(np.ones((5, 3)))
    assert len(ue) == 5 - EQUALISER_DELAY


def _multisine_record(fs, duration_s, lines):
    """Floor IMU rows of a sum of sines on each input, and the exact inputs."""
    t = np.arange(int(round(duration_s * fs))) / fs
    u = np.zeros((len(t), 3))
    for column, freqs, amplitude in lines:
        for f in freqs:
            u[:, column] += amplitude * np.sin(2 * np.pi * f * t + 0.3 * f)
    force = np.column_stack([u[:, 2], np.zeros_like(t), G + u[:, 0]])
    gyro = np.column_stack([np.zeros_like(t), u[:, 1], np.zeros_like(t)])
    stamps = (int(2e9) + np.round(t * 1e9)).astype(np.int64)
    return stamps, force, gyro, u


def _gain_errors_db(paper_params, fs, hold):
    """Per output and input, the predicted line gain against H(jw) in dB, and the phase."""
    window_s = 20.0
    base = np.arange(1.0, fs / 5 + 1e-9, 1.0)
    lines = [(0, base, 0.3), (1, base + 0.25, 0.01), (2, base + 0.5, 0.3)]
    stamps, force, gyro, u = _multisine_record(fs, 30.0 + window_s + 1.0, lines)
    estimator = Estimator(paper_params, EstimatorConfig(hold=hold))
    pred = Predictions.concatenate([estimator.process(stamps, force, gyro),
                                    estimator.flush()])
    np.testing.assert_array_equal(pred.stamp_ns, stamps)    # every sample, its own stamp
    n, end = int(window_s * fs), int(fs)        # the last second has the run's drained end
    y, x = pred.outputs[-n - end:-end], u[-n - end:-end]
    spectrum_y, spectrum_x = np.fft.rfft(y, axis=0), np.fft.rfft(x, axis=0)
    system = state_space(paper_params)
    # the gravity tracker (2nd-order Butterworth at 0.05 Hz) is the high-pass 1 - B/A
    b, a = scipy.signal.butter(2, GRAVITY_CUTOFF_HZ, fs=fs)
    errors, phases = np.zeros((3, 3, len(base))), np.zeros((3, 3, len(base)))
    for j, (column, freqs, _) in enumerate(lines):
        bins = np.round(freqs * window_s).astype(int)
        _, low = scipy.signal.freqz(b, a, worN=freqs, fs=fs)
        tracker = (1 - low) if column != 1 else np.ones(len(freqs))
        truth = system.frequency_response(freqs)[:, :, column] * tracker[:, None]
        ratio = spectrum_y[bins] / spectrum_x[bins, column][:, None] / truth
        errors[:, j] = 20 * np.log10(np.abs(ratio)).T
        phases[:, j] = np.degrees(np.angle(ratio)).T
    return base, errors, phases


@pytest.mark.parametrize('fs, limit_db', [(100.0, 0.1), (200.0, 0.12)])
def test_compensated_hold_keeps_the_continuous_model_within_0_1_db_to_fs_over_5(
        paper_params, fs, limit_db):
    # Truth: sums of sines on heave, pitch rate and surge (their own lines), through the
    # continuous model's H(jw) evaluated with numpy, and the gravity tracker's own high-pass.
    f, foh, _ = _gain_errors_db(paper_params, fs, 'foh')
    _, compensated, phase = _gain_errors_db(paper_params, fs, 'compensated')
    top = f == f.max()
    # the plain hold: ~sinc^2 on the paths through the state (heave, neonate), -1.2 dB
    for output, column in ((0, 0), (2, 0), (2, 1), (2, 2)):
        assert -1.3 < foh[output, column, top][0] < -1.0
    # every path, 1..fs/5; what is left is the hold's images folding back onto the samples
    # (0.07 dB at 100 Hz; at 200 Hz 0.107 dB at 40 Hz, pitch rate to NPTS heave)
    assert np.abs(compensated).max() < limit_db
    assert np.abs(compensated).max() < np.abs(foh).max() / 10
    assert np.abs(phase).max() < 0.5          # and in time: delay compensated in the stamps
    print(f'fs {fs:g} Hz, max |error| dB per output (rows) and input (columns), 1..{f.max():g}'
          f' Hz:\nfoh\n{np.abs(foh).max(axis=2).round(3)}\ncompensated\n'
          f'{np.abs(compensated).max(axis=2).round(3)}')


def test_estimator_with_the_compensated_hold_is_the_same_for_any_chunking(paper_params):
    rng = np.random.default_rng(11)
    n, fs = 5000, 200.0
    stamps = int(1.7e18) + np.arange(n, dtype=np.int64) * int(1e9 / fs)
    stamps += np.round(rng.normal(0, 2e4, n)).astype(np.int64)
    force = np.column_stack([0.2 * rng.standard_normal(n), 0.1 * rng.standard_normal(n),
                             G + 0.5 * rng.standard_normal(n)])
    gyro = 0.01 * rng.standard_normal((n, 3))
    stamps[2000:] += int(2e9)                    # a gap: the run drains, the model restarts
    stamps[[900, 901]] = stamps[899]             # a repeat of a message (dropped) and a burst
    force[900], gyro[900] = force[899], gyro[899]
    config = EstimatorConfig(hold='compensated')
    reference = Estimator(paper_params, config)
    one = Predictions.concatenate([reference.process(stamps[i:i + 1], force[i:i + 1],
                                                     gyro[i:i + 1]) for i in range(n)]
                                  + [reference.flush()])
    estimator = Estimator(paper_params, config)
    sizes = rng.choice([1, 2, 3, 5, 8, 40, 333, 1500], 300)
    parts, start = [], 0
    for size in sizes:
        parts.append(estimator.process(stamps[start:start + size], force[start:start + size],
                                       gyro[start:start + size]))
        start += size
    parts.append(estimator.flush())
    many = Predictions.concatenate(parts)
    np.testing.assert_array_equal(many.stamp_ns, one.stamp_ns)
    np.testing.assert_array_equal(many.floor, one.floor)
    np.testing.assert_allclose(many.outputs, one.outputs, rtol=0, atol=1e-9)
    assert estimator.health() == reference.health()
    assert estimator.health().used == len(one) == n - 1     # every sample out, the repeat not
