"""The fit band from the data, and fits on bags whose stamps were made from float seconds.

Independent truth: the PSD resolution and Nyquist frequency from fs and nperseg; the
coherence of a target made of low-passed floor heave plus white noise of known level, from
the filter's response (|H|^2 / (|H|^2 + sigma^2), both white); and the known parameters a
synthetic recording (:func:`npts_ros.sim.synth.synthesize_recording`, ISO 8608 class C road,
IMU noise) was made with, written to bags whose header stamps are
``int(round((t0 + k / fs) * 1e9))`` in float64 seconds with ``t0 = 1.7e9`` s, as a Python
driver calling ``Time(seconds=t)`` makes them (quantised to 256 ns: the median of their
differences is 38-64 ppm off the nominal rate).

Tolerance of the recovery: over seeds 1-4 at each of 400, 500 and 1000 Hz (40 s records,
default band) the worst error was 2.9 % (c) and 1.6 % for a stiffness, so 5 % is asserted,
as for the other bag test (test_fit.py, 60 s at 200 Hz).
"""

import json

import numpy as np
import pytest
import scipy.signal
from test_fit import TRUE, run_cli

from npts_ros.bag.writer import BagWriter
from npts_ros.config import load_parameters
from npts_ros.errors import ParameterError
from npts_ros.fit import check_band, fit_parameters, measured_spectra
from npts_ros.fit.band import choose_band
from npts_ros.msgs.cdr import imu_cdr
from npts_ros.msgs.topics import IMU_TYPE
from npts_ros.physics.params import PAPER_PARAMETERS, STIFFNESS_DAMPING
from npts_ros.sim.synth import synthesize_recording

T0_S = 1.7e9
DURATION_S = 40.0
RATES_HZ = (400.0, 500.0, 1000.0)
#: A 1 kHz IMU whose crystal runs 60 ppm fast: its resolution is 1.00006 Hz.
FAST_CLOCK = 1.0 + 60e-6


def float_second_stamps_ns(count, fs):
    """Stamps as a driver makes them from float seconds: t = t0 + k / fs, then ns."""
    seconds = T0_S + np.arange(count) / fs
    return np.array([int(round(t * 1e9)) for t in seconds.tolist()], dtype=np.int64)


def write_recording(path, recording, stamps_ns):
    """The recording's three IMUs, stamped (header and bag time) with ``stamps_ns``."""
    with BagWriter(path) as bag:
        for topic, record in (('floor/imu', recording.floor), ('npts/imu', recording.npts),
                              ('neonate/imu', recording.neonate)):
            bag.add_topic(topic, IMU_TYPE)
            bag.write_many(topic, stamps_ns, imu_cdr(stamps_ns, record.linear_acceleration,
                                                     record.angular_velocity))


@pytest.fixture(scope='module')
def float_stamp_bags(tmp_path_factory):
    folder = tmp_path_factory.mktemp('float_stamps')
    bags = {}
    for fs in RATES_HZ:
        recording = synthesize_recording(duration_s=DURATION_S, fs=fs, road_class='C', seed=1,
                                         with_measured=True, params=TRUE)
        count = len(recording.floor)
        stamps = float_second_stamps_ns(count, fs)
        write_recording(folder / f'road_{fs:g}', recording, stamps)
        bags[fs] = (folder / f'road_{fs:g}', stamps)
        if fs == 1000.0:
            write_recording(folder / 'fast_clock', recording,
                            float_second_stamps_ns(count, fs * FAST_CLOCK))
    return folder, bags


@pytest.mark.slow
@pytest.mark.parametrize('fs', RATES_HZ)
def test_default_fit_works_on_float_second_stamps_and_recovers_the_truth(float_stamp_bags,
                                                                         tmp_path, fs):
    folder, bags = float_stamp_bags
    bag, stamps = bags[fs]
    # The stamps are the issue's: quantised, so a median of differences is ppm off nominal.
    median_rate = 1e9 / np.median(np.diff(stamps))
    assert abs(median_rate / fs - 1) > 1e-5
    out = tmp_path / 'fitted.yaml'
    result = run_cli(bag, '-o', out, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / 'fitted.report.json').read_text())
    assert report['sample_rate_hz'] == pytest.approx(fs, rel=1e-6)
    band = report['method']['band_hz']
    assert report['method']['band_source'] == 'default'
    assert band[0] == pytest.approx(max(0.5, fs / 1000), rel=1e-6)      # nperseg 1000
    assert 15.0 < band[1] <= 30.0
    assert f'{band[0]:g}-{band[1]:g} Hz from the data' in result.stdout
    fitted = load_parameters(out)
    for name in STIFFNESS_DAMPING:
        assert abs(getattr(fitted, name) / getattr(TRUE, name) - 1) < 0.05, name


@pytest.mark.slow
def test_given_band_a_rounding_step_below_the_resolution_is_raised_with_a_note(
        float_stamp_bags, tmp_path):
    folder, _ = float_stamp_bags
    out = tmp_path / 'fitted.yaml'
    result = run_cli(folder / 'fast_clock', '-o', out, '--band', '1.0', '18', cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    notes = [line for line in result.stdout.splitlines() if 'raised to the PSD resolution' in line]
    assert len(notes) == 1 and notes[0].startswith('note: band lower edge 1 Hz')
    report = json.loads((tmp_path / 'fitted.report.json').read_text())
    assert report['method']['band_source'] == 'given'
    assert report['method']['band_hz'] == pytest.approx([FAST_CLOCK, 18.0], rel=1e-6)
    refused = run_cli(folder / 'fast_clock', '-o', tmp_path / 'other.yaml', '--band', '0.9',
                      '18', cwd=tmp_path)
    assert refused.returncode == 2 and 'below the PSD resolution' in refused.stderr


def test_check_band_raises_a_rounding_level_lower_edge_and_refuses_more():
    fs = 1000.064                      # what a median made of 1 kHz float-second stamps
    assert check_band((1.0, 18.0), fs=fs, nperseg=1000) == (fs / 1000, 18.0)
    assert check_band((0.5, 30.0), fs=500.0, nperseg=1000) == (0.5, 30.0)
    with pytest.raises(ParameterError, match='below the PSD resolution'):
        check_band((0.99, 18.0), fs=1000.0, nperseg=1000)
    with pytest.raises(ParameterError, match='Nyquist'):
        check_band((1.0, fs / 2), fs=fs, nperseg=1000)


def white_floor(fs, seconds, seed=0):
    return np.random.default_rng(seed).standard_normal((int(fs * seconds), 3))


def test_default_band_follows_resolution_and_nyquist():
    # The targets are the floor itself (coherence 1): only fs and nperseg limit the band.
    for fs, nperseg, expected in ((1000.064, 1000, (1000.064 / 1000, 30.0)),
                                  (500.0, 1000, (0.5, 30.0)), (40.0, 1000, (0.5, 19.96))):
        u = white_floor(fs, 200.0)
        spectra = measured_spectra(u, {'npts': u[:, 0].copy()}, fs, nperseg=nperseg)
        band = choose_band(spectra, ['npts'], band_hz=None, start=PAPER_PARAMETERS)
        assert band.source == 'default'
        assert band.hz == pytest.approx(expected, rel=1e-9)
        assert band.f_hi_hz < fs / 2


def test_default_band_ends_where_noise_takes_over():
    # Target: floor heave through a 4th-order 20 Hz Butterworth low-pass plus white noise
    # of 0.1 times the floor's level. Coherence |H|^2 / (|H|^2 + 0.01) falls through 0.9 where
    # |H|^2 = 0.09 (about 27 Hz).
    fs = 500.0
    u = white_floor(fs, 600.0)
    b, a = scipy.signal.butter(4, 20.0, fs=fs)
    noise = 0.1 * np.random.default_rng(1).standard_normal(len(u))
    spectra = measured_spectra(u, {'npts': scipy.signal.lfilter(b, a, u[:, 0]) + noise}, fs)
    f_hz, h = scipy.signal.freqz(b, a, worN=np.linspace(15.0, 30.0, 1501), fs=fs)
    edge_hz = f_hz[np.argmax(np.abs(h) ** 2 < 0.09)]
    assert 26.0 < edge_hz < 28.0
    band = choose_band(spectra, ['npts'], band_hz=None, start=PAPER_PARAMETERS)
    assert band.source == 'default'
    assert edge_hz - 1.0 < band.f_hi_hz < edge_hz
    assert any('coherence of npts' in note for note in band.notes)
    # A given band is used as given; so is the paper's in fit_parameters.
    given = choose_band(spectra, ['npts'], band_hz=(0.5, 30.0), start=PAPER_PARAMETERS)
    assert given.hz == (0.5, 30.0) and given.source == 'given' and not given.notes


def test_default_band_never_ends_below_the_models_resonances():
    # Noise everywhere (coherence ~0 at every bin): the band still reaches 1.25 times the
    # start model's highest natural frequency (12.41 Hz for the paper's, Table II).
    fs = 500.0
    u = white_floor(fs, 120.0)
    noisy = np.random.default_rng(2).standard_normal(len(u))
    spectra = measured_spectra(u, {'npts': 0.01 * u[:, 0] + noisy}, fs)
    band = choose_band(spectra, ['npts'], band_hz=None, start=PAPER_PARAMETERS)
    assert 1.25 * 12.41 - 0.5 <= band.f_hi_hz <= 1.25 * 12.41 + 0.5
    result = fit_parameters(spectra, targets=['npts'], min_coherence=0.0,
                            free=['K1', 'C1'])
    assert result.band_hz == band.hz and result.band_source == 'default'
