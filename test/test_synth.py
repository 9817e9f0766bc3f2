"""Synthetic road recordings and the synth tool."""

import subprocess
import sys

import numpy as np
import pytest
import yaml

from npts_ros.bag.reader import BagReader
from npts_ros.bag.summary import read_custom_data, synthetic_statement
from npts_ros.imu import remove_gravity
from npts_ros.sim.synth import synthesize_recording
from npts_ros.vibration.psd import welch_psd


def test_deterministic_for_a_seed():
    a = synthesize_recording(duration_s=5, fs=200, seed=7, with_measured=True)
    b = synthesize_recording(duration_s=5, fs=200, seed=7, with_measured=True)
    c = synthesize_recording(duration_s=5, fs=200, seed=8)
    np.testing.assert_array_equal(a.floor.linear_acceleration, b.floor.linear_acceleration)
    np.testing.assert_array_equal(a.neonate.linear_acceleration, b.neonate.linear_acceleration)
    assert not np.allclose(a.floor.linear_acceleration, c.floor.linear_acceleration)


def test_road_class_scales_the_floor_motion_by_two_per_class():
    # ISO 8608 classes differ by a factor 4 in displacement PSD, so by 2 in amplitude; the
    # vehicle is linear and the road phases come from the same seed.
    b = synthesize_recording(duration_s=20, fs=200, road_class='B', seed=3, surge_rms_mps2=0)
    c = synthesize_recording(duration_s=20, fs=200, road_class='C', seed=3, surge_rms_mps2=0)
    ratio = np.std(c.motion.floor_z_acc) / np.std(b.motion.floor_z_acc)
    assert ratio == pytest.approx(2.0, rel=1e-6)


def test_floor_spectrum_has_body_and_wheel_hop_content():
    rec = synthesize_recording(duration_s=120, fs=200, road_class='B', speed_kmh=60, seed=1)
    f, p = welch_psd(rec.motion.floor_z_acc, 200)
    low = (f > 0.5) & (f < 4)
    high = (f > 6) & (f < 15)
    assert 1.2 < f[low][np.argmax(p[low])] < 2.5       # body bounce, about 1.8 Hz
    assert 8.0 < f[high][np.argmax(p[high])] < 12.0    # wheel hop, about 9-10 Hz


def test_measured_imus_read_the_model_truth():
    rec = synthesize_recording(duration_s=30, fs=400, road_class='C', seed=2,
                               with_measured=True)
    fs = 400
    for record, column in ((rec.npts, 0), (rec.neonate, 2)):
        vertical = remove_gravity(record.linear_acceleration, fs=fs)[:, 2]
        truth = rec.truth[:, column]
        settled = slice(4 * fs, None)                 # gravity tracker settling
        error = np.std(vertical[settled] - truth[settled]) / np.std(truth[settled])
        assert error < 0.05   # sensor noise and the tracker's small low-frequency loss


def test_synth_tool_writes_a_readable_bag(tmp_path):
    out = tmp_path / 'road'
    result = subprocess.run([sys.executable, '-m', 'npts_ros', 'synth', '-o', str(out),
                             '--duration', '4', '--rate', '250', '--with-measured'],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    with BagReader(out) as bag:
        counts = {t.name: t.message_count for t in bag.summary.topics}
        assert counts == {'/floor/imu': 1000, '/npts/imu': 1000, '/neonate/imu': 1000}
        floor = bag.read_imu('floor/imu')
        stated = synthetic_statement(bag.summary.custom_data)
    assert np.median(np.linalg.norm(floor.linear_acceleration, axis=1)) == pytest.approx(
        9.80665, rel=0.01)
    # the bag says it is synthetic, in its metadata, as rosbags itself reads it back
    assert stated['synthetic'] == 'true'
    assert stated['synthetic_measured_topics'] == '/npts/imu,/neonate/imu'
    assert 'model' in stated['synthetic_note'] and 'noise' in stated['synthetic_note']
    metadata = yaml.safe_load((out / 'metadata.yaml').read_text())
    custom = metadata['rosbag2_bagfile_information']['custom_data']
    assert custom['npts_ros.synthetic'] == 'true'


def test_a_bag_without_the_statement_is_not_called_synthetic(tmp_path):
    assert synthetic_statement({}) == {} and read_custom_data(tmp_path / 'none') == {}
    assert synthetic_statement({'npts_ros.synthetic': 'false'}) == {}
    (tmp_path / 'metadata.yaml').write_text('rosbag2_bagfile_information: {custom_data: null}')
    assert read_custom_data(tmp_path) == {}


def test_synth_refuses_an_existing_output(tmp_path):
    result = subprocess.run([sys.executable, '-m', 'npts_ros', 'synth', '-o', str(tmp_path),
                             '--duration', '1'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'Traceback' not in result.stderr
    assert str(tmp_path) in result.stderr


def test_compressed_bag_reads_like_the_uncompressed_one(tmp_path):
    for name, extra in (('z', []), ('raw', ['--no-compress'])):
        subprocess.run([sys.executable, '-m', 'npts_ros', 'synth', '-o', str(tmp_path / name),
                        '--duration', '5', '--rate', '200', *extra], check=True,
                       capture_output=True, timeout=120)
    with BagReader(tmp_path / 'z') as a, BagReader(tmp_path / 'raw') as b:
        np.testing.assert_array_equal(a.read_imu().linear_acceleration,
                                      b.read_imu().linear_acceleration)
    size = {n: sum(f.stat().st_size for f in (tmp_path / n).glob('*.mcap')) for n in ('z', 'raw')}
    assert size['z'] < size['raw'] / 2
    # and the mcap library (another reader) decompresses it too
    from mcap.reader import make_reader
    with open(next((tmp_path / 'z').glob('*.mcap')), 'rb') as stream:
        assert sum(1 for _ in make_reader(stream).iter_messages()) == 1000


def _limit_memory():
    import resource
    resource.setrlimit(resource.RLIMIT_AS, (2 * 2**30, 2 * 2**30))


def test_synth_states_its_memory_bound_instead_of_running_out(tmp_path):
    # 1e12 s at 400 Hz would need ~3e8 GiB; under a 2 GiB address-space limit it used to
    # die with a MemoryError traceback.
    result = subprocess.run([sys.executable, '-m', 'npts_ros', 'synth', '-o',
                             str(tmp_path / 'huge'), '--duration', '1e12', '--start-time', '0'],
                            capture_output=True, text=True, timeout=120,
                            preexec_fn=_limit_memory)
    assert result.returncode == 2 and 'Traceback' not in result.stderr
    (line,) = result.stderr.strip().splitlines()
    assert '4e+14 samples' in line and 'limit of 4 GiB' in line and '5,368,709 samples' in line
    assert not (tmp_path / 'huge').exists()


def test_synth_refuses_stamps_before_the_epoch_before_writing(tmp_path):
    # seed 1: the stamp jitter (20 us) puts a first stamp just before 0 s
    out = tmp_path / 'early'
    result = subprocess.run([sys.executable, '-m', 'npts_ros', 'synth', '-o', str(out),
                             '--duration', '1', '--start-time', '0', '--seed', '1',
                             '--with-measured'], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and 'Traceback' not in result.stderr
    assert 'before the epoch' in result.stderr and len(result.stderr.splitlines()) == 1
    assert not out.exists()


@pytest.mark.slow
def test_sigterm_while_writing_removes_the_half_written_bag(tmp_path):
    import signal
    import time

    out = tmp_path / 'long'
    proc = subprocess.Popen([sys.executable, '-m', 'npts_ros', 'synth', '-o', str(out),
                             '--duration', '600', '--rate', '1000', '--no-compress'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    mcap = out / 'long.mcap'
    while proc.poll() is None and time.monotonic() < deadline:
        if mcap.exists() and mcap.stat().st_size > 1_000_000:
            break
        time.sleep(0.02)
    assert proc.poll() is None, 'synth ended before it was signalled'
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM
    assert stderr.decode().strip().splitlines() == ['npts_ros synth: interrupted by SIGTERM']
    assert not out.exists()


def test_the_estimators_surge_input_is_the_truths_specific_force():
    # One meaning for synth, the estimator and the docs: the surge input is the floor's
    # longitudinal specific force x'' - g sin(theta). The estimator, fed the synthetic floor
    # IMU, must give the truth's input (RoadRecording.inputs) through its gravity tracker,
    # to the accelerometer's noise, across 0.5-20 Hz (10x the tracker's 0.05 Hz and up).
    from npts_ros.estimator import Estimator, Predictions
    from npts_ros.physics.params import PAPER_PARAMETERS
    from npts_ros.sim.sensor import TYPICAL_ACCEL_NOISE_DENSITY
    fs = 400.0
    rec = synthesize_recording(duration_s=120, fs=fs, road_class='D', speed_kmh=60, seed=4,
                               with_measured=True, surge_rms_mps2=0.1, start_time_s=100.0)
    floor = rec.floor
    estimator = Estimator(PAPER_PARAMETERS)
    pred = Predictions.concatenate([
        estimator.process(floor.header_stamp_ns, floor.linear_acceleration,
                          floor.angular_velocity), estimator.flush()])
    assert len(pred) == len(floor)
    surge = pred.floor[:, 2]

    def tracked(column):             # the tracker's high-pass, on a truth column alone
        zeros = np.zeros_like(column)
        return remove_gravity(np.column_stack([column, zeros, zeros]), fs=fs)[:, 0]

    specific_force = tracked(rec.inputs[:, 2])
    kinematic = tracked(rec.motion.floor_x_acc)
    f, residual = welch_psd(np.vstack([surge - specific_force, surge - kinematic]), fs,
                            nperseg=4000)
    band = (f >= 0.5) & (f <= 20.0)
    noise = TYPICAL_ACCEL_NOISE_DENSITY ** 2              # one-sided, (m/s^2)^2/Hz
    # white at the noise density: over the band, and in every 1 Hz of it (10 bins averaged)
    assert residual[0, band].mean() == pytest.approx(noise, rel=0.1)
    per_hz = residual[0, band][:190].reshape(19, 10).mean(axis=1)
    assert per_hz.max() < 1.5 * noise and per_hz.min() > 0.6 * noise
    # the other meaning (kinematic x'') misses the tilt term: far above the noise where the
    # van pitches (body modes ~1.6 Hz)
    pitch_band = (f >= 1.0) & (f <= 2.5)
    assert residual[1, pitch_band].min() > 100 * noise
