"""
Physical plausibility of the model parameters (issue 25, item 5): per-parameter ranges in the
settings schema and the derived check on the modes (npts_ros/physics/plausible.py), refused
in one line by the settings (params files, the command line, the node's parameter changes).

Truths: the mattress mode's damping ratio ``c / (2 sqrt(k m))`` (nearly decoupled: m << M),
the heave frequency ``sqrt((K1 + K2) / (M + m)) / 2 pi`` of a decoupled set, and the
Kalman filter's Riccati equation solved for every set that passes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from replay_bags import road, write_road_bag

from npts_ros import cli
from npts_ros.config import SETTINGS_BY_NAME, Settings
from npts_ros.errors import ParameterError
from npts_ros.estimation.kalman import KalmanFilter, NoiseLevels, design_gain
from npts_ros.physics.model import mass_matrix, modal_analysis, state_space
from npts_ros.physics.params import PAPER_PARAMETERS, PARAMETER_INFO
from npts_ros.physics.plausible import MODE_BAND_HZ, mode_problem

P = PAPER_PARAMETERS


def test_the_paper_set_is_plausible_and_every_default_within_its_range():
    assert mode_problem(P) is None
    Settings.from_values({})
    for symbol in PARAMETER_INFO:
        lo, hi = SETTINGS_BY_NAME[f'model.{symbol}'].range
        assert lo <= getattr(P, symbol) <= hi, symbol
        assert lo > 0 or symbol in ('C1', 'C2', 'c', 'f', 'y_patient', 'foot_left_share',
                                    'head_left_share', 'cx_wheel', 'cy_wheel'), symbol  # no zero mass or stiffness


@pytest.mark.parametrize('name, value', [('model.k', 1e-300), ('model.M', 1e-9),
                                         ('model.K1', 1e12), ('model.m', 500.0),
                                         ('model.Iy', 1e-6), ('model.d1', 50.0)])
def test_valid_numbers_that_are_not_a_stretcher_are_refused_by_name(name, value):
    with pytest.raises(ParameterError, match=rf'{name} must be .* plausible range') as info:
        Settings.from_values({name: value})
    assert '\n' not in str(info.value) and repr(value) in str(info.value)


def test_an_overdamped_mattress_is_a_stretcher():
    # the mattress mode is nearly decoupled (m = 2.5 kg on 230 kg): its damping ratio is
    # c / (2 sqrt(k m)); over critical (a very damped foam) the set passes too, its mode
    # over-damped, and the Kalman filter designs
    critical = 2.0 * math.sqrt(P.k * P.m)
    for ratio in (0.5, 3.0):
        params = Settings.from_values({'model.c': ratio * critical}).params
        modes = modal_analysis(params)
        assert max(modes.damping_ratios) == pytest.approx(ratio, rel=0.02)
        gain = design_gain(state_space(params), 1.0 / 400.0, NoiseLevels(),
                           mass=mass_matrix(params))
        assert np.all(np.isfinite(gain.K))
    assert min(modes.damped_natural_frequencies_hz) == 0.0


def test_modes_outside_the_band_are_refused_with_the_frequencies():
    # K1 d1 = K2 d2 and f = 0 decouple the pitch, sqrt((K1 d1^2 + K2 d2^2) / J) / 2 pi, from
    # heave and neonate, whose w^2 solve w^4 M m - w^2 ((K1 + K2) m + k (M + m)) + (K1 + K2) k
    # = 0; with the stiffest mounts under a light deck the heave is above 100 Hz
    values = {'model.K1': 5e6, 'model.d1': 1.0, 'model.K2': 5e6, 'model.d2': 1.0,
              'model.f': 0.0, 'model.M': 20.0, 'model.C1': 1e4, 'model.C2': 1e4}
    kh, mass, m, k = 1e7, 20.0, P.m, P.k
    squared = np.roots([mass * m, -(kh * m + k * (mass + m)), kh * k])
    inertia = mass * P.r ** 2 + m * P.h ** 2 + P.Iy
    truth = sorted([*np.sqrt(squared.real), math.sqrt(1e7 / inertia)])
    truth = [w / (2 * math.pi) for w in truth]
    assert truth[-1] > MODE_BAND_HZ[1] and MODE_BAND_HZ[0] < truth[0]
    with pytest.raises(ParameterError, match='outside the plausible 0.5-100 Hz') as info:
        Settings.from_values(values)
    assert ', '.join(f'{f:.3g}' for f in truth) + ' Hz' in str(info.value)
    # a mattress so soft the neonate's mode is below 0.5 Hz: sqrt(k / m) / 2 pi
    soft = {'model.k': 100.0, 'model.m': 20.0, 'model.c': 10.0}
    assert math.sqrt(100.0 / 20.0) / (2 * math.pi) < MODE_BAND_HZ[0]
    with pytest.raises(ParameterError, match='outside the plausible'):
        Settings.from_values(soft)


def test_every_plausible_set_gives_a_kalman_filter_no_linalg_error():
    # Sets drawn log-uniformly within a factor 4 of the paper's (and f of either sign): each
    # one the settings accept has a non-singular, stable model and a solvable Riccati
    # equation at 100, 400 and 1000 Hz; the others are refused in one line
    rng = np.random.default_rng(25)
    accepted = refused = overdamped = 0
    noise = NoiseLevels()                        # a typical MEMS IMU's densities
    for _ in range(60):
        values = {f'model.{s}': float(getattr(P, s) * 4.0 ** rng.uniform(-1, 1))
                  for s in PARAMETER_INFO if s != 'f'}
        values['model.f'] = float(rng.uniform(-1.0, 1.0))
        try:
            params = Settings.from_values(values).params
        except ParameterError as err:
            assert '\n' not in str(err)
            refused += 1
            continue
        accepted += 1
        overdamped += max(modal_analysis(params).damping_ratios) >= 1.0
        system = state_space(params)
        assert np.all(np.linalg.eigvals(system.A).real < 0)
        kalman = KalmanFilter(system, noise, mass=mass_matrix(params))
        for fs in (100.0, 400.0, 1000.0):
            gain = design_gain(system, 1.0 / fs, noise, mass=mass_matrix(params))
            assert np.all(np.isfinite(gain.K)) and np.all(np.isfinite(gain.P))
            outputs, _ = kalman.step(np.array([0.1, 0.0, 0.0]), 1.0 / fs, np.zeros(2))
            assert np.all(np.isfinite(outputs))
    assert accepted >= 20 and refused >= 1 and overdamped >= 1


def test_replay_refuses_an_implausible_params_file_in_one_line(tmp_path, capsys):
    data = road(800)
    bag = write_road_bag(tmp_path / 'road', data, measured=False)
    for text, name in (('k: 1.0e-300', 'model.k'), ('M: 1.0e-9', 'model.M'),
                       ('k: 1.0e+6', 'outside the plausible')):
        params = tmp_path / 'p.yaml'
        params.write_text(f'estimator:\n  ros__parameters:\n    model:\n      {text}\n')
        code = cli.main(['replay', str(bag), '-o', str(tmp_path / 'o'), '--params',
                         str(params), '--estimation', 'kalman'])
        err = capsys.readouterr().err
        assert code == 2 and 'Traceback' not in err
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1 and name in lines[0] and str(params) in lines[0], err
        assert not (tmp_path / 'o').exists()


def test_fit_names_a_fitted_set_the_settings_would_refuse():
    from npts_ros.tools.fit import _implausible

    assert _implausible(P, 'paper') is None
    assert 'model.k must be' in _implausible(P.replace(k=50.0), 'paper')
    # k = 1e6 N/m under 2.5 kg: the mattress mode near sqrt(k / m) / 2 pi = 101 Hz
    assert 'outside the plausible' in _implausible(P.replace(k=1e6), 'dalembert')
    assert _implausible(P.replace(c=3.0 * 2.0 * math.sqrt(P.k * P.m)), 'dalembert') is None
