"""Identification that cannot be confidently wrong: global search, residual against the noise,
standard errors that cover the truth, the FRF criterion (npts_ros.fit.multistart, .noise,
.confidence, .identify).

Independent truth: outputs simulated in the time domain (test_fit.simulate: ModelStepper at
twice the analysed rate, white sensor noise on every IMU) with parameters drawn 0.5-1.5x
(0.5-1.7x for the local-minimum case) the paper's; the fit works in the frequency domain
from the paper's values. Bin correlations are checked against scipy.signal.welch of white
noise. The surge moment is passed explicitly (the schema default, whichever it is).

Measured over 12 seeds of 60 s at 500 Hz (bench/fit_coverage.py runs more): errors within
0.5 %, residual 1.3-1.6 x its noise level, 2-s.e. coverage 0.92; the single-start fit stopped
in a local minimum for 3 of 12 truths drawn 0.5-1.7x, at 3.8-35 x the noise.
"""

import numpy as np
import pytest
import scipy.signal

from npts_ros.config.schema import SETTINGS_BY_NAME
from npts_ros.fit import fit_parameters, measured_spectra
from npts_ros.fit.identify import MISMATCH, MISMATCH_RATIO, NO_CHANGE, OK
from npts_ros.fit.noise import bin_correlation
from npts_ros.physics.params import PAPER_PARAMETERS, STIFFNESS_DAMPING
from test_fit import FS, simulate

SURGE_MOMENT = SETTINGS_BY_NAME['model.surge_moment'].default
STIFFNESS = ('K1', 'K2', 'k')


def drawn_truth(seed, low=0.5, high=1.5):
    rng = np.random.default_rng(100 + seed)
    ratios = dict(zip(STIFFNESS_DAMPING, rng.uniform(low, high, 6)))
    return PAPER_PARAMETERS.replace(**{n: getattr(PAPER_PARAMETERS, n) * r
                                       for n, r in ratios.items()})


def simulated_spectra(truth, seed, duration_s=60.0):
    u, measured, _ = simulate(truth, seed=seed, duration_s=duration_s)
    return measured_spectra(u, measured, FS)


@pytest.fixture(scope='module')
def sweep():
    results = []
    for seed in range(3):
        truth = drawn_truth(seed)
        results.append((truth, fit_parameters(simulated_spectra(truth, seed),
                                              surge_moment=SURGE_MOMENT)))
    return results


def test_global_fit_from_the_paper_start_recovers_truths_half_to_one_and_a_half(sweep):
    for truth, result in sweep:
        assert result.spectrum == 'frf'          # coherent IMUs: the FRF criterion
        assert result.status == OK, result.status_line
        assert not result.held and result.success
        for name in STIFFNESS_DAMPING:
            error = getattr(result.fitted, name) / getattr(truth, name) - 1
            assert abs(error) < (0.05 if name in STIFFNESS else 0.10), (name, error)
            assert abs(error) < 0.01, (name, error)      # measured: within 0.5 %
        # residual at the noise level: about 1.4 x (the floor IMU's own noise is not in the
        # noise model), far below the local minima's 3.8-35 x
        assert 0.7 < result.noise_ratio < 2.0, result.noise_ratio
        assert result.noise_ratio_start > 10.0          # the paper's values are far off


def test_standard_errors_cover_the_truth(sweep):
    z = [np.log(e.value / getattr(truth, e.name)) / e.rel_std_error
         for truth, result in sweep for e in result.estimates]
    assert len(z) == 18
    # 2 s.e. coverage over 12 seeds is 0.92 (bench/fit_coverage.py sweeps more; 0.99
    # without the floor IMU's noise, whose errors-in-variables bias of H1 the standard
    # errors do not include); three seeds give 18 draws: at least 14 within 2 s.e. (the
    # chance of fewer at a true coverage of 0.92 is 3 %), none outside 3.5.
    assert np.mean(np.abs(z) < 2.0) >= 14 / 18, z
    assert np.max(np.abs(z)) < 3.5, z


def test_correlated_pairs_are_named(sweep):
    _, result = sweep[0]
    pairs = result.correlated_pairs
    for a, b, rho in pairs:
        i, j = result.fitted_names.index(a), result.fitted_names.index(b)
        assert rho == pytest.approx(result.correlation[i, j]) and abs(rho) > 0.8
    document = result.as_json_dict()
    assert len(document['correlated_pairs']) == len(pairs)
    if pairs:
        assert 'correlated estimates:' in result.summary()


def test_single_start_local_minimum_is_flagged_and_the_global_fit_escapes_it():
    # Truth 6 of the 0.5-1.7x draws: from the paper's start one trust-region fit (the former
    # method) stops with C1/C2/c far off at many times the noise.
    truth = drawn_truth(6, 0.5, 1.7)
    spectra = simulated_spectra(truth, 6)
    single = fit_parameters(spectra, spectrum='auto', search='single',
                            surge_moment=SURGE_MOMENT)
    assert single.status == MISMATCH, single.status_line
    assert single.noise_ratio > MISMATCH_RATIO
    assert any(MISMATCH in w for w in single.warnings)
    assert 'ok' not in [line.split()[-1] for line in single.summary().splitlines()
                        if line.split() and line.split()[0] in STIFFNESS_DAMPING]
    found = fit_parameters(spectra, spectrum='auto', search='global',
                           surge_moment=SURGE_MOMENT)
    assert found.status == OK and found.start_fit_was_local and found.minima_found >= 2
    for name in STIFFNESS_DAMPING:
        error = getattr(found.fitted, name) / getattr(truth, name) - 1
        assert abs(error) < (0.05 if name in STIFFNESS else 0.10), (name, error)


def test_swapped_mount_dampings_start_is_flagged_not_ok():
    truth = drawn_truth(1)
    spectra = simulated_spectra(truth, 1)
    swapped = truth.replace(C1=truth.C2 * 3.0, C2=truth.C1 / 3.0)
    single = fit_parameters(spectra, start=swapped, search='single', spectrum='auto',
                            surge_moment=SURGE_MOMENT)
    if single.status != MISMATCH:
        # the single fit may also reach the truth from there; then it must have found it
        for name in STIFFNESS_DAMPING:
            error = getattr(single.fitted, name) / getattr(truth, name) - 1
            assert abs(error) < (0.05 if name in STIFFNESS else 0.10), (name, error)
    found = fit_parameters(spectra, start=swapped, surge_moment=SURGE_MOMENT)
    assert found.status == OK
    for name in STIFFNESS_DAMPING:
        assert abs(getattr(found.fitted, name) / getattr(truth, name) - 1) < 0.02


def test_data_within_the_noise_of_the_start_give_no_significant_change():
    truth = drawn_truth(2)
    spectra = simulated_spectra(truth, 2)
    result = fit_parameters(spectra, start=truth, surge_moment=SURGE_MOMENT)
    assert result.status == NO_CHANGE, result.status_line
    assert result.fitted == truth           # the start values are kept
    assert result.noise_ratio_start < 2.0


def test_sample_bag_says_no_significant_change():
    from npts_ros.fit.bagdata import read_fit_data

    data = read_fit_data('bags/arterial_b70', targets=('npts', 'pitch', 'neonate'),
                         tilt_warning_deg=10.0)
    spectra = measured_spectra(data.floor_inputs, data.measured, data.fs)
    # The bag was made (make sample-bag) with the surge moment that was the default then;
    # the one whose start fits the bag better is it (paper: 5.2 x the noise, d'Alembert 5.8 x
    # for the bag made with 'paper'), and with it the fit must not move.
    result = min((fit_parameters(spectra, surge_moment=moment)
                  for moment in ('paper', 'dalembert')), key=lambda r: r.noise_ratio_start)
    assert result.status == NO_CHANGE, result.status_line
    assert result.fitted == PAPER_PARAMETERS
    assert 'no significant change' in result.summary()


def test_auto_psd_criterion_stays_selectable_and_low_coherence_chooses_it():
    truth = drawn_truth(0)
    u, measured, _ = simulate(truth, seed=0, duration_s=60.0, output_noise=2.0)
    spectra = measured_spectra(u, measured, FS)
    chosen = fit_parameters(spectra, free=['K1', 'K2', 'k'], surge_moment=SURGE_MOMENT)
    assert chosen.spectrum == 'auto'       # noisy IMUs: mean coherence below 0.9
    assert min(chosen.mean_coherence[t] for t in ('npts', 'neonate')) < 0.9
    coherent = simulated_spectra(truth, 0)
    assert fit_parameters(coherent, spectrum='auto', free=['K1'],
                          surge_moment=SURGE_MOMENT).spectrum == 'auto'


def test_bin_correlation_matches_scipy_welch_of_white_noise():
    rng = np.random.default_rng(0)
    estimates = []
    for _ in range(400):
        _, psd = scipy.signal.welch(rng.standard_normal(20_000), fs=FS, nperseg=1000)
        estimates.append(psd[50:150])
    estimates = np.log(np.array(estimates))
    estimates -= estimates.mean(axis=0)
    observed = [np.mean(estimates[:, :-lag] * estimates[:, lag:]) / np.mean(estimates ** 2)
                for lag in (1, 2)]
    window = scipy.signal.get_window('hann', 1000)
    predicted = bin_correlation(window, 500, 39)
    # log-PSD correlations are a little below the PSD's own (about rho^1.05 here)
    assert observed[0] == pytest.approx(predicted[1], abs=0.04)
    assert observed[1] == pytest.approx(predicted[2], abs=0.02)
    assert bin_correlation(window)[1] == pytest.approx(4 / 9)
