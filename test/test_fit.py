"""Parameter identification: recovery of known parameters from synthetic road data.

Independent truth: measured outputs are simulated in the time domain by ModelStepper (exact
first-order-hold discretisation, run at twice the analysed rate so its interpolation error is
negligible, then every other sample kept) from floor inputs with known, non-default
parameters, plus white sensor noise; the fit works in the frequency domain from the paper's
values. Expected Welch spectra are checked against scipy.signal.welch of the simulated
outputs, and band and topic errors against the sample rate and the bag's contents.

Tolerances (one realisation per case, fixed seeds, 120 s at 500 Hz, 0.02 m/s^2 and
0.002 rad/s sensor noise): over 16 seeds the r.m.s. recovery error was 0.1-0.4 % per
parameter and the worst 0.8 % (a damping; stiffness 0.4 %), so stiffness is asserted within
1.5 % and damping within 3 %. The reported standard errors were within a factor 2 of the
observed spread (largest |error| / s.e. 3.4 of 96), so recovery is also asserted within
5 reported standard errors.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.signal

from npts_ros.config import load_parameters
from npts_ros.errors import InputError, ParameterError
from npts_ros.fit import (
    SpectrumPredictor,
    check_band,
    fit_parameters,
    measured_spectra,
    welch_kernels,
)
from npts_ros.physics.model import LinearSystem, state_space
from npts_ros.physics.params import PAPER_PARAMETERS, STIFFNESS_DAMPING
from npts_ros.physics.stepper import ModelStepper

FS = 500.0
STIFFNESS = ('K1', 'K2', 'k')
DAMPING = ('C1', 'C2', 'c')
TRUE_RATIOS = {'K1': 1.3, 'K2': 0.8, 'k': 0.75, 'C1': 1.2, 'C2': 0.9, 'c': 1.4}
TRUE = PAPER_PARAMETERS.replace(**{n: getattr(PAPER_PARAMETERS, n) * r
                                   for n, r in TRUE_RATIOS.items()})
ACC_NOISE = 0.02     # m/s^2 r.m.s., a MEMS accelerometer (~130 ug/sqrt(Hz)) over 250 Hz
GYRO_NOISE = 0.002   # rad/s r.m.s.


def floor_motion(fs, duration_s, seed, *, rms=(1.0, 0.05, 0.3)):
    """
    Band-limited (0.3-40 Hz) random heave (m/s^2), pitch rate (rad/s), surge (m/s^2).

    As on a road, pitch is partly the heave seen 25 ms later (the other axle), so the input
    cross-spectra are complex and the full 3 x 3 matrix matters.
    """
    rng = np.random.default_rng(seed)
    sos = scipy.signal.butter(4, [0.3, 40.0], btype='bandpass', fs=fs, output='sos')
    u = scipy.signal.sosfilt(sos, rng.standard_normal((int(fs * duration_s), 3)), axis=0)
    lag = int(round(0.025 * fs))
    u[lag:, 1] = 0.6 * u[lag:, 1] + 0.8 * (u[:-lag, 0] - u[lag:, 0])
    return u / u.std(axis=0) * np.asarray(rms)


def simulate(params, *, fs=FS, duration_s=120.0, seed=0, noise=1.0, output_noise=None,
             rms=(1.0, 0.05, 0.3), oversample=2):
    """Floor inputs and measured series (noisy), the outputs from the time-domain stepper."""
    fine = floor_motion(fs * oversample, duration_s, seed, rms=rms)
    system = state_space(params)
    pitch_rate_state = np.eye(6)[4]       # STATE_NAMES[4] == 'npts_pitch_rate'
    with_rate = LinearSystem(system.A, system.B, np.vstack([system.C, pitch_rate_state]),
                             np.vstack([system.D, np.zeros(3)]))
    y = ModelStepper(with_rate).run(fine, 1.0 / (fs * oversample))[::oversample]
    u = fine[::oversample].copy()
    rng = np.random.default_rng(seed + 1000)
    acc = ACC_NOISE * noise if output_noise is None else output_noise
    u += noise * rng.standard_normal(u.shape) * [ACC_NOISE, GYRO_NOISE, ACC_NOISE]
    measured = {'npts': y[:, 0] + acc * rng.standard_normal(len(y)),
                'pitch': y[:, 3] + noise * GYRO_NOISE * rng.standard_normal(len(y)),
                'neonate': y[:, 2] + acc * rng.standard_normal(len(y))}
    return u, measured, y


@pytest.fixture(scope='module')
def true_data():
    u, measured, _ = simulate(TRUE, seed=3)
    return measured_spectra(u, measured, FS)


@pytest.fixture(scope='module')
def true_fit(true_data):
    return fit_parameters(true_data)


def test_pitch_rate_state_is_the_integral_of_pitch_acceleration(paper_params):
    # The fit models the gyro's pitch rate with the state q2' (STATE_NAMES[4]); its
    # derivative must be the model's pitch-acceleration output: H_acc = j w H_rate.
    system = state_space(paper_params)
    f_hz = np.array([0.7, 3.0, 9.0, 25.0])
    rate = LinearSystem(system.A, system.B, np.eye(6)[4:5], np.zeros((1, 3)))
    np.testing.assert_allclose(2j * np.pi * f_hz[:, None] * rate.frequency_response(f_hz)[:, 0],
                               system.frequency_response(f_hz)[:, 1], rtol=1e-9)


def test_spectra_match_scipy_welch_and_csd():
    u, measured, _ = simulate(TRUE, duration_s=30.0, seed=1)
    spectra = measured_spectra(u, measured, FS)
    f, psd = scipy.signal.welch(measured['neonate'], fs=FS, nperseg=1000)
    np.testing.assert_allclose(spectra.f_hz, f)
    np.testing.assert_allclose(spectra.s_yy[:, spectra.target_index('neonate')], psd, rtol=1e-12)
    _, pxy = scipy.signal.csd(u[:, 1], u[:, 0], fs=FS, nperseg=1000)       # E[U0 conj(U1)]
    np.testing.assert_allclose(spectra.s_uu[:, 0, 1], pxy, rtol=1e-12)
    _, pxy = scipy.signal.csd(u[:, 2], measured['pitch'], fs=FS, nperseg=1000)
    np.testing.assert_allclose(spectra.s_yu[:, spectra.target_index('pitch'), 2], pxy,
                               rtol=1e-12)


@pytest.mark.parametrize('fs, duration_s', [(1000.0, 200.0), (500.0, 200.0)])
def test_welch_consistent_prediction_matches_welch_of_simulated_outputs(fs, duration_s):
    # Noise-free outputs of the true model: the prediction at the true parameters must be
    # the Welch estimate itself, resonances and first-bin detrend leakage included. At
    # 1 kHz (1 Hz bins) predicting from the coarse input matrix is visibly biased.
    u, _, y = simulate(TRUE, fs=fs, duration_s=duration_s, seed=2, noise=0.0)
    spectra = measured_spectra(u, {'npts': y[:, 0], 'pitch': y[:, 3], 'neonate': y[:, 2]}, fs)
    coarse = measured_spectra(u, {'npts': y[:, 0], 'pitch': y[:, 3], 'neonate': y[:, 2]}, fs,
                              fine_factor=1)
    bins = np.flatnonzero((spectra.f_hz >= 1.0) & (spectra.f_hz <= 30.0))
    _, welch = scipy.signal.welch(np.stack([y[:, 0], y[:, 3], y[:, 2]]), fs=fs, nperseg=1000)
    welch_db = 10 * np.log10(welch[:, bins].T)
    error = 10 * np.log10(SpectrumPredictor(spectra, bins).auto_psd(TRUE)) - welch_db
    naive = 10 * np.log10(SpectrumPredictor(coarse, bins).auto_psd(TRUE)) - welch_db
    assert np.sqrt(np.mean(error ** 2)) < 0.06         # dB
    assert np.abs(np.mean(error, axis=0)).max() < 0.03
    assert np.abs(error).max() < 0.3
    assert np.sqrt(np.mean(naive ** 2)) > 1.5 * np.sqrt(np.mean(error ** 2))
    if fs == 1000.0:
        assert np.abs(naive).max() > 0.6                  # the neonate peak, 1 Hz bins


def test_kernel_reproduces_white_noise_welch_level_at_every_bin():
    # A flat two-sided density through the Welch kernels: every bin reads the flat level,
    # except bin 1, which 'constant' detrending lowers by sum|a|^2 / sum w^2 with a the
    # mean-removed windowed DFT weights (for the periodic Hann window: 1 - 1/6).
    rng = np.random.default_rng(0)
    u = rng.standard_normal((40_000, 3))
    spectra = measured_spectra(u, {'npts': u[:, 0]}, FS)
    plus, minus = welch_kernels(spectra, np.arange(1, 12))
    flat = np.full(len(spectra.fine_f_hz), 2.0 / FS)     # one-sided, doubled but DC, Nyquist
    flat[[0, -1]] = 1.0 / FS
    level = (plus + minus) @ flat
    np.testing.assert_allclose(level[0], 2.0 / FS * (1 - 1 / 6), rtol=1e-9)
    np.testing.assert_allclose(level[1:], 2.0 / FS, rtol=1e-9)
    # And the same expectation from scipy: Welch of white noise, many segments.
    _, psd = scipy.signal.welch(rng.standard_normal(2_000_000), fs=FS, nperseg=1000)
    # (4000 segments: each bin scatters by about 1.6 %.)
    assert abs(np.mean(psd[2:12]) / (2.0 / FS) - 1.0) < 0.01
    assert abs(psd[1] / np.mean(psd[2:12]) - (1 - 1 / 6)) < 0.05


def test_recovers_known_parameters_from_the_paper_start():
    u, measured, _ = simulate(TRUE, seed=11)
    result = fit_parameters(measured_spectra(u, measured, FS), spectrum='auto')
    assert result.success and not result.held and not result.warnings
    for name in STIFFNESS_DAMPING:
        estimate = result.estimate(name)
        ratio = estimate.value / getattr(TRUE, name)
        tolerance = 0.015 if name in STIFFNESS else 0.03
        assert abs(ratio - 1) < tolerance, (name, ratio)
        assert abs(np.log(ratio)) < 5 * estimate.rel_std_error, (name, ratio, estimate)
        assert estimate.rel_std_error < 0.01
        assert estimate.identifiable
    for target in ('npts', 'pitch', 'neonate'):
        assert result.rmse_db_start[target] > 1.0          # the paper's values are far off
        assert result.rmse_db_fitted[target] < 0.3          # the fit is at the noise level
    assert result.runtime_s < 10.0


def test_data_made_with_the_paper_parameters_returns_them():
    u, measured, _ = simulate(PAPER_PARAMETERS, seed=5)
    result = fit_parameters(measured_spectra(u, measured, FS))
    for name in STIFFNESS_DAMPING:
        ratio = getattr(result.fitted, name) / getattr(PAPER_PARAMETERS, name)
        assert abs(ratio - 1) < (0.015 if name in STIFFNESS else 0.03), (name, ratio)
    assert max(result.rmse_db_start.values()) < 0.3     # the start is already right


def test_starting_at_the_truth_stays_there(true_data):
    result = fit_parameters(true_data, start=TRUE)
    for name in STIFFNESS_DAMPING:
        assert abs(getattr(result.fitted, name) / getattr(TRUE, name) - 1) < 0.03


def test_report_is_complete_and_json_ready(true_fit):
    document = json.loads(json.dumps(true_fit.as_json_dict(), allow_nan=False))
    assert document['method']['targets'] == ['npts', 'pitch', 'neonate']
    assert [p['name'] for p in document['free_parameters']] == list(STIFFNESS_DAMPING)
    assert set(document['rmse_db']) == {'npts', 'pitch', 'neonate'}
    assert len(document['modes_fitted']['natural_frequencies_hz']) == 3
    matrix = np.array(document['correlation']['matrix'])
    np.testing.assert_allclose(np.diag(matrix), 1.0)
    np.testing.assert_allclose(matrix, matrix.T, atol=1e-6)
    summary = true_fit.summary()
    for name in STIFFNESS_DAMPING:
        assert f'\n{name} ' in summary
    # Plot arrays: pitch shown as acceleration, (2 pi f)^2 times the rate PSD; an FRF fit
    # (the default on these coherent data) shows the floor-coherent PSD S_yu S_uu^-1 S_uy.
    assert true_fit.spectrum == 'frf'
    i = true_fit.targets.index('pitch')
    bins = np.searchsorted(true_fit.spectra.f_hz, true_fit.plot_f_hz)
    s_yu = true_fit.spectra.s_yu[bins, true_fit.spectra.target_index('pitch')]
    rate = np.einsum('fa,fab,fb->f', s_yu, np.linalg.inv(true_fit.spectra.s_uu[bins]),
                     np.conj(s_yu)).real
    np.testing.assert_allclose(true_fit.measured[:, i], (2 * np.pi * true_fit.plot_f_hz) ** 2
                               * rate, rtol=1e-9)


def test_npts_alone_cannot_see_the_mattress(true_data):
    # A 2.5 kg neonate on a 227.5 kg NPTS barely moves the NPTS: k and c must be reported
    # as not identifiable and held at their start values; the rest is still recovered.
    result = fit_parameters(true_data, targets=['npts'])
    assert set(result.not_identifiable) == {'k', 'c'}
    assert {e.name for e in result.held} == {'k', 'c'}
    assert result.fitted.k == PAPER_PARAMETERS.k and result.fitted.c == PAPER_PARAMETERS.c
    for name in ('K1', 'K2', 'C1', 'C2'):
        assert result.estimate(name).identifiable
        assert abs(getattr(result.fitted, name) / getattr(TRUE, name) - 1) < 0.03, name
    assert result.estimate('c').sensitivity_db < 0.05
    assert any('not identifiable' in w and 'k, c' in w for w in result.warnings)
    kept = fit_parameters(true_data, targets=['npts'], unidentifiable='keep')
    assert set(kept.not_identifiable) >= {'c'} and not kept.held
    assert 'warning: not identifiable' in kept.summary()


def test_neonate_alone_leaves_interface_damping_poorly_determined(true_data):
    # With only the neonate target, the interface damping C1 (foot) is determined several
    # times worse than with all targets: the identifiability analysis says so.
    alone = fit_parameters(true_data, targets=['neonate'], unidentifiable='keep')
    assert alone.estimate('C1').rel_std_error > 3 * fit_parameters(
        true_data).estimate('C1').rel_std_error
    assert abs(alone.estimate('C2').correlation) > 0.9


def test_coherent_spectrum_resists_output_noise():
    # 0.3 m/s^2 of white noise on the NPTS and neonate accelerometers (a rattling mount):
    # the auto PSD fit inflates the response (damping biased low); the floor-coherent
    # PSD is unbiased by noise that the floor does not explain. Both on the paper's band (the
    # default band would end where the noise takes over and hide most of the bias).
    u, measured, _ = simulate(TRUE, seed=7, output_noise=0.3)
    spectra = measured_spectra(u, measured, FS)
    auto = fit_parameters(spectra, spectrum='auto', min_coherence=0.0, band_hz=(0.5, 30.0))
    coherent = fit_parameters(spectra, spectrum='coherent', min_coherence=0.0,
                              band_hz=(0.5, 30.0))
    frf = fit_parameters(spectra, spectrum='frf', min_coherence=0.0, band_hz=(0.5, 30.0))
    auto_error = [abs(getattr(auto.fitted, n) / getattr(TRUE, n) - 1) for n in DAMPING]
    coherent_error = [abs(getattr(coherent.fitted, n) / getattr(TRUE, n) - 1) for n in DAMPING]
    frf_error = [abs(getattr(frf.fitted, n) / getattr(TRUE, n) - 1) for n in STIFFNESS_DAMPING]
    assert max(auto_error) > 0.15          # the mattress damping c: +31 %
    assert max(coherent_error) < 0.03
    assert max(frf_error) < 0.03           # the FRF: noise on the measured IMUs drops out
    assert frf.status == 'ok' and frf.noise_ratio < 2.0
    assert auto.status == 'local minimum or model mismatch'   # its bias is far above noise
    assert any('coherence' in w for w in auto.warnings)


def test_min_coherence_drops_noise_dominated_bins():
    # Heave-only floor: the NPTS pitch responds weakly at the band edges, where the gyro
    # noise dominates; those bins are dropped for pitch only.
    u, measured, _ = simulate(TRUE, seed=9, rms=(1.0, 1e-9, 1e-9), noise=3.0)
    spectra = measured_spectra(u, measured, FS)
    result = fit_parameters(spectra, min_coherence=0.8)
    assert result.bins_used['pitch'] < result.bins_in_band
    assert result.bins_used['npts'] == result.bins_in_band
    assert result.fitted_bins[:, result.targets.index('pitch')].sum() == result.bins_used['pitch']
    with pytest.raises(InputError, match='coherence'):
        fit_parameters(spectra, min_coherence=0.999)


@pytest.mark.parametrize('band, match', [
    ((0.5, 250.0), 'Nyquist'),
    ((0.5, 260.0), 'Nyquist'),
    ((0.2, 30.0), 'resolution'),
    ((30.0, 5.0), 'f_lo < f_hi'),
])
def test_band_errors(true_data, band, match):
    with pytest.raises(ParameterError, match=match):
        fit_parameters(true_data, band_hz=band)


def test_band_check_limits():
    assert check_band((0.5, 249.0), fs=500.0, nperseg=1000) == (0.5, 249.0)
    with pytest.raises(ParameterError, match='1 Hz'):
        check_band((0.5, 30.0), fs=1000.0, nperseg=1000)


@pytest.mark.parametrize('free, match', [
    (['K1', 'Kx'], 'unknown free parameter'),
    (['M'], 'cannot be fitted'),
    ([], 'no free parameters'),
    (['K1', 'K1'], 'repeated'),
])
def test_free_parameter_errors(true_data, free, match):
    with pytest.raises(ParameterError, match=match):
        fit_parameters(true_data, free=free)


def test_zero_start_damping_cannot_be_freed(true_data):
    with pytest.raises(ParameterError, match='positive start'):
        fit_parameters(true_data, start=PAPER_PARAMETERS.replace(c=0.0))


def test_unmeasured_target_and_bad_inputs():
    u = np.random.default_rng(0).standard_normal((5000, 3))
    with pytest.raises(InputError, match='not measured'):
        fit_parameters(measured_spectra(u, {'npts': u[:, 0]}, FS), targets=['neonate'])
    with pytest.raises(InputError, match='unknown target'):
        measured_spectra(u, {'stretcher': np.ones(5000)}, FS)
    with pytest.raises(InputError, match=r'shape \(4999,\)'):
        measured_spectra(u, {'npts': np.ones(4999)}, FS)
    with pytest.raises(InputError, match='no signal'):
        fit_parameters(measured_spectra(u, {'npts': np.zeros(5000)}, FS))


# --- end to end: a small bag written with rosbags, the CLI in a subprocess ----------------

def write_imu_bag(path, stamps_ns, topics):
    """A rosbag2 (mcap) with sensor_msgs/msg/Imu topics: name -> (specific force, gyro)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    Imu = store.types['sensor_msgs/msg/Imu']
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    Vector3 = store.types['geometry_msgs/msg/Vector3']
    Quaternion = store.types['geometry_msgs/msg/Quaternion']
    no_orientation = np.zeros(9)
    no_orientation[0] = -1.0
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, (force, gyro) in topics.items():
            connection = writer.add_connection(topic, Imu.__msgtype__, typestore=store)
            for stamp, a, w in zip(stamps_ns, force.tolist(), gyro.tolist()):
                msg = Imu(header=Header(stamp=Time(sec=int(stamp // 10**9),
                                                   nanosec=int(stamp % 10**9)),
                                        frame_id=topic.strip('/').replace('/', '_')),
                          orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
                          orientation_covariance=no_orientation,
                          angular_velocity=Vector3(x=w[0], y=w[1], z=w[2]),
                          angular_velocity_covariance=np.zeros(9),
                          linear_acceleration=Vector3(x=a[0], y=a[1], z=a[2]),
                          linear_acceleration_covariance=np.zeros(9))
                writer.write(connection, int(stamp), store.serialize_cdr(msg, Imu.__msgtype__))


def imu_topics(u, measured, *, with_neonate=True):
    """REP 103 IMUs, level, z up: specific force includes +g on z (REP 145)."""
    g = 9.80665
    n = len(u)
    zeros = np.zeros(n)
    floor = (np.column_stack([u[:, 2], zeros, u[:, 0] + g]),
             np.column_stack([zeros, u[:, 1], zeros]))
    npts = (np.column_stack([zeros, zeros, measured['npts'] + g]),
            np.column_stack([zeros, measured['pitch'], zeros]))
    topics = {'/floor/imu': floor, '/npts/imu': npts}
    if with_neonate:
        topics['/neonate/imu'] = (np.column_stack([zeros, zeros, measured['neonate'] + g]),
                                  np.column_stack([zeros, zeros, zeros]))
    return topics


@pytest.fixture(scope='module')
def small_bag(tmp_path_factory):
    fs, duration = 200.0, 60.0
    u, measured, _ = simulate(TRUE, fs=fs, duration_s=duration, seed=21, oversample=4)
    stamps = 1_700_000_000 * 10**9 + np.arange(len(u)) * 5_000_000
    folder = tmp_path_factory.mktemp('bags')
    write_imu_bag(folder / 'road', stamps, imu_topics(u, measured))
    write_imu_bag(folder / 'no_neonate', stamps[:3000],
                  imu_topics(u[:3000], {k: v[:3000] for k, v in measured.items()},
                             with_neonate=False))
    gap = np.concatenate([stamps[:1500], stamps[1700:3000]])     # 1 s without samples
    write_imu_bag(folder / 'gap', gap,
                  imu_topics(np.delete(u[:3000], np.s_[1500:1700], axis=0),
                             {k: np.delete(v[:3000], np.s_[1500:1700]) for k, v in
                              measured.items()}))
    return folder


def run_cli(*args, cwd, **options):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return subprocess.run([sys.executable, '-m', 'npts_ros', 'fit', *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, env=env, timeout=120,
                          **options)


@pytest.mark.slow
def test_cli_fits_a_bag_and_writes_a_loadable_params_file(small_bag, tmp_path):
    out = tmp_path / 'fitted.yaml'
    result = run_cli(small_bag / 'road', '-o', out, '--report', tmp_path / 'report',
                     cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    fitted = load_parameters(out)
    for name in STIFFNESS_DAMPING:     # 60 s at 200 Hz: looser than the 120 s core tests
        assert abs(getattr(fitted, name) / getattr(TRUE, name) - 1) < 0.05, name
    assert fitted.M == PAPER_PARAMETERS.M
    text = out.read_text()
    assert text.startswith('# Fitted by `python -m npts_ros fit`')
    report = json.loads((tmp_path / 'report' / 'fitted.report.json').read_text())
    assert report['topics'] == {'floor': '/floor/imu', 'npts': '/npts/imu',
                                'neonate': '/neonate/imu'}
    assert report['sample_rate_hz'] == pytest.approx(200.0)
    assert report['parameters_fitted']['K1'] == fitted.K1
    for target in ('npts', 'pitch', 'neonate'):
        assert report['rmse_db'][target]['fitted'] < report['rmse_db'][target]['start']
        assert (tmp_path / 'report' / f'fitted.psd_{target}.png').stat().st_size > 1000
    assert 'natural frequencies' in result.stdout


@pytest.mark.slow
def test_cli_errors_are_one_line(small_bag, tmp_path):
    out = tmp_path / 'x.yaml'
    missing = run_cli(small_bag / 'no_neonate', '-o', out, cwd=tmp_path)
    assert missing.returncode == 2
    assert missing.stderr.count('\n') == 1
    assert "no topic 'neonate/imu'" in missing.stderr and 'neonate' in missing.stderr
    free = run_cli(small_bag / 'no_neonate', '-o', out, '--free', 'K1,q', cwd=tmp_path)
    assert free.returncode == 2 and "unknown free parameter 'q'" in free.stderr
    gap = run_cli(small_bag / 'gap', '-o', out, cwd=tmp_path)
    assert gap.returncode == 2 and gap.stderr.count('\n') == 1
    assert 'gap' in gap.stderr and '1.005 s long' in gap.stderr
    assert not out.exists()


def test_symmetric_stretcher_in_pure_heave_only_shows_the_stiffness_sum():
    # Analytic case: with d1 = d2, K1 = K2, C1 = C2 and the neonate above the centre of mass
    # (f = 0), floor heave cannot excite pitch, so every heave PSD depends on K1 + K2 only:
    # the Jacobian columns of K1 and K2 coincide and the pair must be flagged.
    symmetric = PAPER_PARAMETERS.replace(d1=1.0, d2=1.0, K1=330000.0, K2=330000.0,
                                         C1=1700.0, C2=1700.0, f=0.0)
    u, measured, _ = simulate(symmetric, duration_s=60.0, seed=4, rms=(1.0, 0.0, 0.0),
                              noise=0.0)
    u[:, 1:] = 0.0
    spectra = measured_spectra(u, {'npts': measured['npts'], 'neonate': measured['neonate']},
                               FS)
    result = fit_parameters(spectra, start=symmetric, free=['K1', 'K2', 'k'],
                            unidentifiable='keep')
    for name, other in (('K1', 'K2'), ('K2', 'K1')):
        estimate = result.estimate(name)
        assert not estimate.identifiable
        assert estimate.correlated_with == other
        assert not abs(estimate.correlation) <= 0.98      # +1, or undefined (singular)
    assert result.estimate('k').identifiable
    assert abs(result.weakest_direction['K1'] + result.weakest_direction['K2']) < 1e-3
    held = fit_parameters(spectra, start=symmetric, free=['K1', 'K2', 'k'])
    assert {e.name for e in held.held} == {'K1', 'K2'} and held.fitted_names == ('k',)
