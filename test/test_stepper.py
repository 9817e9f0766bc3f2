"""The discretised model against scipy's continuous-time solvers and the frequency response."""

import dataclasses

import numpy as np
import pytest
import scipy.integrate
import scipy.signal

from npts_ros.errors import InputError
from npts_ros.physics.model import frequency_response, state_space
from npts_ros.physics.params import NptsParameters
from npts_ros.physics.stepper import (
    ModelStepper,
    discretise,
    discretise_modal,
    system_modes,
)


def _band_limited_noise(n, fs, *, seed=0, cutoff_hz=40.0):
    rng = np.random.default_rng(seed)
    b, a = scipy.signal.butter(4, cutoff_hz, fs=fs)
    scale = np.array([1.0, 0.05, 0.5])   # m/s^2, rad/s, m/s^2
    return scipy.signal.lfilter(b, a, rng.standard_normal((n, 3)) * scale, axis=0)


def _chirp_inputs(t):
    return np.column_stack([
        scipy.signal.chirp(t, 0.5, t[-1], 25.0),
        0.02 * scipy.signal.chirp(t, 0.3, t[-1], 15.0, phi=30),
        0.4 * np.sin(2 * np.pi * 1.3 * t),
    ])


def test_step_by_step_equals_whole_array_run(paper_params):
    fs = 1000.0
    u = _band_limited_noise(20000, fs)
    system = state_space(paper_params)
    stepper = ModelStepper(system)
    one_by_one = np.array([stepper.step(sample, 1 / fs) for sample in u])
    batch = ModelStepper(system)
    # split the run in uneven chunks: each call continues where the last one stopped
    whole = np.vstack([batch.run(chunk, 1 / fs) for chunk in np.split(u, [1, 7, 5000, 12345])])
    np.testing.assert_allclose(whole, one_by_one, rtol=0,
                               atol=1e-9 * np.abs(one_by_one).max())
    np.testing.assert_allclose(batch.state, stepper.state, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize('make_input', ['noise', 'chirp'])
def test_matches_scipy_lsim(paper_params, make_input):
    fs = 500.0
    t = np.arange(10000) / fs
    u = _band_limited_noise(len(t), fs, seed=1) if make_input == 'noise' else _chirp_inputs(t)
    system = state_space(paper_params)
    stepper = ModelStepper(system, initial='rest')
    y = stepper.run(u, 1 / fs)
    # lsim interpolates the input linearly between samples, as our first-order hold does
    _, y_lsim, _ = scipy.signal.lsim((system.A, system.B, system.C, system.D), u, t)
    np.testing.assert_allclose(y, y_lsim, rtol=0, atol=1e-9 * np.abs(y_lsim).max())


def test_matches_solve_ivp_on_an_analytic_chirp(paper_params):
    # The continuous system driven by the exact chirp (not its samples): the only error left
    # is the hold's: first-order O((w dt)^2), measured 0.03-0.05 % at 1 kHz up to 25 Hz;
    # zero-order O(w dt), measured 2.6-3.5 %.
    system = state_space(paper_params)
    fs = 1000.0
    t = np.arange(0, 8, 1 / fs)
    duration = t[-1]

    def u_exact(time):
        return np.array([
            scipy.signal.chirp(time, 0.5, duration, 25.0),
            0.02 * scipy.signal.chirp(time, 0.3, duration, 15.0, phi=30),
            0.4 * np.sin(2 * np.pi * 1.3 * time),
        ])

    solution = scipy.integrate.solve_ivp(
        lambda time, x: system.A @ x + system.B @ u_exact(time), (0, duration),
        np.zeros(6), t_eval=t, rtol=1e-10, atol=1e-12, method='DOP853', max_step=1e-3)
    u = np.array([u_exact(time) for time in t])
    y_exact = solution.y.T @ system.C.T + u @ system.D.T
    errors = {}
    for hold, tolerance in (('foh', 2e-3), ('zoh', 0.1)):
        y = ModelStepper(system, hold=hold, initial='rest').run(u, 1 / fs)
        errors[hold] = np.abs(y - y_exact).max(axis=0) / np.abs(y_exact).max(axis=0)
        assert np.all(errors[hold] < tolerance), (hold, errors[hold])
    assert np.all(errors['foh'] < errors['zoh'])   # first-order hold is the better one


@pytest.mark.parametrize('f_hz', [2.0, 8.0, 12.4])
def test_sinusoidal_steady_state_matches_frequency_response(paper_params, f_hz):
    fs = 2000.0
    t = np.arange(0, 4, 1 / fs)
    H = frequency_response(paper_params, [f_hz])[0]
    system = state_space(paper_params)
    for inp, amplitude in ((0, 1.0), (1, 0.02), (2, 0.5)):
        u = np.zeros((len(t), 3))
        u[:, inp] = amplitude * np.sin(2 * np.pi * f_hz * t)
        y = ModelStepper(system, initial='rest').run(u, 1 / fs)
        tail = t > 2.5                      # transients (time constants < 0.2 s) have decayed
        basis = np.column_stack([np.sin(2 * np.pi * f_hz * t[tail]),
                                 np.cos(2 * np.pi * f_hz * t[tail])])
        for out in range(3):
            (s, c), *_ = np.linalg.lstsq(basis, y[tail, out], rcond=None)
            measured = (s + 1j * c) / amplitude     # A sin(wt + phi) = A (cos phi sin + sin phi cos)
            expected = H[out, inp]
            assert abs(measured - expected) <= 2e-3 * abs(expected) + 1e-9, (out, inp)


def test_rate_change_continues_without_a_jump(paper_params):
    # 1 kHz for 1 s, then 400 Hz: the stepper's state is physical, so it must agree with the
    # continuous system driven by the piecewise-linear input on the non-uniform grid.
    t = np.concatenate([np.arange(0, 1, 1e-3), 1 + np.arange(0, 1, 1 / 400)])
    u = _chirp_inputs(t)
    system = state_space(paper_params)
    stepper = ModelStepper(system, initial='rest')
    y = np.array([stepper.step(u[0], 1e-3)] +
                 [stepper.step(u[k], t[k] - t[k - 1]) for k in range(1, len(t))])

    def u_linear(time):
        return np.array([np.interp(time, t, u[:, i]) for i in range(3)])

    solution = scipy.integrate.solve_ivp(
        lambda time, x: system.A @ x + system.B @ u_linear(time), (0, t[-1]), np.zeros(6),
        t_eval=t, rtol=1e-10, atol=1e-13, method='DOP853', max_step=1e-3)
    y_exact = solution.y.T @ system.C.T + u @ system.D.T
    np.testing.assert_allclose(y, y_exact, rtol=0, atol=1e-6 * np.abs(y_exact).max())


def test_steady_start_gives_no_transient_for_constant_acceleration(paper_params):
    # A floor accelerating uniformly upward at 1 m/s^2 carries the NPTS and the neonate with
    # it: both accelerate at 1 m/s^2 from the first sample, and nothing pitches.
    stepper = ModelStepper(state_space(paper_params))
    y = stepper.run(np.tile([1.0, 0.0, 0.0], (500, 1)), 1e-3)
    np.testing.assert_allclose(y, np.tile([1.0, 0.0, 1.0], (500, 1)), atol=1e-9)


def test_changing_parameters_keeps_the_state(paper_params):
    stepper = ModelStepper(state_space(paper_params))
    stepper.run(_band_limited_noise(1000, 1000.0), 1e-3)
    before = stepper.state
    stepper.set_system(state_space(paper_params.replace(k=6000.0)))
    np.testing.assert_array_equal(stepper.state, before)


def test_discretisation_matches_cont2discrete_zoh_and_foh(paper_params):
    system = state_space(paper_params)
    dt = 1 / 250
    abcd = (system.A, system.B, system.C, system.D)
    phi, gamma, *_ = scipy.signal.cont2discrete(abcd, dt, method='zoh')
    zoh = discretise(system, dt, hold='zoh')
    np.testing.assert_allclose(zoh.phi, phi, rtol=1e-12)
    np.testing.assert_allclose(zoh.gamma_prev, gamma, rtol=1e-12, atol=1e-18)
    # scipy's foh uses the state xi = x - Gamma_next u: Bd = Gamma_prev + Phi Gamma_next,
    # Dd = D + C Gamma_next.
    ad, bd, _, dd, _ = scipy.signal.cont2discrete(abcd, dt, method='foh')
    foh = discretise(system, dt, hold='foh')
    np.testing.assert_allclose(foh.phi, ad, rtol=1e-12)
    np.testing.assert_allclose(foh.gamma_prev + foh.phi @ foh.gamma_next, bd, rtol=1e-10,
                               atol=1e-16)
    np.testing.assert_allclose(system.D + system.C @ foh.gamma_next, dd, rtol=1e-10,
                               atol=1e-14)


@pytest.mark.parametrize('hold', ['foh', 'zoh'])
def test_modal_discretisation_matches_cont2discrete(paper_params, hold):
    # Through the eigen-decomposition of A instead of expm: scipy's matrices to rounding.
    system = state_space(paper_params)
    modes = system_modes(system)
    abcd = (system.A, system.B, system.C, system.D)
    for dt in (1e-4, 1 / 400, 1e-2, 0.1):
        modal = discretise_modal(modes, dt, hold=hold)
        ad, bd, _, dd, _ = scipy.signal.cont2discrete(abcd, dt, method=hold)
        np.testing.assert_allclose(modal.phi, ad, rtol=0, atol=1e-13 * abs(ad).max())
        if hold == 'zoh':
            np.testing.assert_allclose(modal.gamma_prev, bd, rtol=0, atol=1e-13 * abs(bd).max())
            assert not modal.gamma_next.any()
        else:   # scipy's foh state: Bd = Gamma_prev + Phi Gamma_next, Dd = D + C Gamma_next
            np.testing.assert_allclose(modal.gamma_prev + modal.phi @ modal.gamma_next, bd,
                                       rtol=0, atol=1e-12 * abs(bd).max())
            np.testing.assert_allclose(system.D + system.C @ modal.gamma_next, dd, rtol=0,
                                       atol=1e-12 * abs(dd).max())


def test_modal_stepper_equals_the_expm_stepper(paper_params):
    fs = 1000.0
    u = _band_limited_noise(20000, fs, seed=3)
    system = state_space(paper_params)
    expm = ModelStepper(system)
    reference = expm.run(u, 1 / fs)
    modal = ModelStepper(system, discretisation='modal')
    steps = ModelStepper(system, discretisation='modal')
    whole = np.vstack([modal.run(chunk, 1 / fs) for chunk in np.split(u, [1, 7, 20, 5000])])
    one_by_one = np.array([steps.step(sample, 1 / fs) for sample in u[:3000]])
    scale = np.abs(reference).max()
    np.testing.assert_allclose(whole, reference, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(one_by_one, reference[:3000], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(modal.state, expm.state, rtol=1e-10, atol=1e-15)


def test_bad_period_and_shape_are_rejected(paper_params):
    stepper = ModelStepper(state_space(paper_params))
    with pytest.raises(InputError, match='sample period'):
        stepper.run(np.zeros((3, 3)), 0.0)
    with pytest.raises(InputError, match=r'shape \(n, 3\), got \(4, 2\)'):
        stepper.run(np.zeros((4, 2)), 1e-3)


def test_an_overdamped_set_discretises_as_scipy_does():
    # A 1 kg neonate on a very damped foam (mattress zeta 2.2): A has two real eigenvalues,
    # which the modal form keeps with weight 1; both forms and the stepper match scipy.
    p = dataclasses.replace(NptsParameters(), m=1.0, k=2000.0, c=200.0)
    system = state_space(p)
    eigenvalues = np.linalg.eigvals(system.A)
    assert np.count_nonzero(eigenvalues.imag == 0.0) == 2
    modes = system_modes(system)
    assert modes is not None and sorted(modes.weight.tolist()) == [1.0, 1.0, 2.0, 2.0]
    abcd = (system.A, system.B, system.C, system.D)
    dt = 1 / 400
    for hold in ('foh', 'zoh'):
        ad, bd, _, dd, _ = scipy.signal.cont2discrete(abcd, dt, method=hold)
        for model in (discretise(system, dt, hold=hold), discretise_modal(modes, dt, hold=hold)):
            np.testing.assert_allclose(model.phi, ad, rtol=0, atol=1e-12 * abs(ad).max())
            np.testing.assert_allclose(model.gamma_prev + model.phi @ model.gamma_next, bd,
                                       rtol=0, atol=1e-12 * abs(bd).max())
            np.testing.assert_allclose(system.D + system.C @ model.gamma_next, dd, rtol=0,
                                       atol=1e-12 * abs(dd).max())
    fs = 400.0
    t = np.arange(4000) / fs
    u = _band_limited_noise(len(t), fs, seed=4, cutoff_hz=40.0)
    _, y_lsim, _ = scipy.signal.lsim(abcd, u, t)
    for discretisation in ('expm', 'modal'):
        y = ModelStepper(system, initial='rest', discretisation=discretisation).run(u, 1 / fs)
        np.testing.assert_allclose(y, y_lsim, rtol=0, atol=1e-9 * np.abs(y_lsim).max())
