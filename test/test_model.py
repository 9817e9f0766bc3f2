"""The linear model: eigenvalues vs the paper, frequency response vs a second formulation,
and the axis signs checked with physical cases."""

import dataclasses

import numpy as np
import pytest
import scipy.linalg

from npts_ros.physics.model import (
    damping_matrix,
    frequency_response,
    mass_matrix,
    modal_analysis,
    state_space,
    stiffness_matrix,
)
from npts_ros.physics.params import NptsParameters

PAPER_NATURAL_HZ = [7.93, 9.26, 12.41]      # paper Sec. V
PAPER_DAMPED_HZ = [7.82, 9.05, 12.20]       # paper Sec. V
MODEL_MD_UNDAMPED_HZ = [7.86, 9.25, 12.46]  # design note, eig(K, M)


def test_natural_and_damped_frequencies_within_one_percent_of_paper(paper_params):
    modes = modal_analysis(paper_params)
    np.testing.assert_allclose(modes.natural_frequencies_hz, PAPER_NATURAL_HZ, rtol=0.01)
    np.testing.assert_allclose(modes.damped_natural_frequencies_hz, PAPER_DAMPED_HZ, rtol=0.01)
    np.testing.assert_allclose(modes.undamped_natural_frequencies_hz, MODEL_MD_UNDAMPED_HZ,
                               rtol=0.005)
    assert np.all((modes.damping_ratios > 0.1) & (modes.damping_ratios < 0.3))


def test_state_matrix_eigenvalues_solve_the_quadratic_eigenproblem(paper_params):
    # Second formulation: det(lambda^2 M + lambda C + K) = 0 as a generalised eigenproblem
    # of the companion pencil, independent of how state_space arranges its states.
    mass, damping, stiffness = (mass_matrix(paper_params), damping_matrix(paper_params),
                                stiffness_matrix(paper_params))
    zero, eye = np.zeros((3, 3)), np.eye(3)
    lhs = np.block([[zero, eye], [-stiffness, -damping]])
    rhs = np.block([[eye, zero], [zero, mass]])
    expected = scipy.linalg.eigvals(lhs, rhs)
    for axes in ('sae', 'rep103'):
        got = np.linalg.eigvals(state_space(paper_params, axes=axes).A)
        distance = np.abs(got[:, None] - expected[None, :])
        assert np.all(distance.min(axis=1) < 1e-9 * np.abs(got))
        assert sorted(distance.argmin(axis=1)) == list(range(6))


def test_heave_frequency_response_matches_second_order_solution(paper_params):
    # Second formulation: for floor heave z'' = Z e^{jwt}, w = W e^{jwt} solves
    # (K + jw C - w^2 M) W = -M[:, 0] Z; outputs q1'' = -w^2 W1 + Z, neonate adds -w^2 W3
    # (no pitch input, so f q2'' = -f w^2 W2 enters too).
    f_hz = np.linspace(0.1, 40, 400)
    mass, damping, stiffness = (mass_matrix(paper_params), damping_matrix(paper_params),
                                stiffness_matrix(paper_params))
    H = frequency_response(paper_params, f_hz, axes='sae')
    for i, f in enumerate(f_hz):
        w = 2 * np.pi * f
        W = np.linalg.solve(stiffness + 1j * w * damping - w**2 * mass, -mass[:, 0])
        acc = -w**2 * W
        npts = acc[0] + 1.0
        neonate = npts + acc[2] - paper_params.f * acc[1]
        np.testing.assert_allclose(H[i, 0, 0], npts, rtol=1e-9)
        np.testing.assert_allclose(H[i, 1, 0], acc[1], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(H[i, 2, 0], neonate, rtol=1e-9)


def test_heave_transmissibility_is_one_and_in_phase_at_low_frequency(paper_params):
    H = frequency_response(paper_params, [0.1])[0]
    for output in (0, 2):   # NPTS and neonate vertical acceleration per floor heave
        assert abs(H[output, 0]) == pytest.approx(1.0, abs=1e-3)
        assert abs(np.angle(H[output, 0], deg=True)) < 0.5


def test_neonate_amplifies_floor_heave_about_eightfold_near_eight_hz(paper_params):
    f_hz = np.linspace(5, 15, 2001)
    gain = np.abs(frequency_response(paper_params, f_hz)[:, 2, 0])
    assert f_hz[np.argmax(gain)] == pytest.approx(8.0, abs=0.3)
    assert 7.0 < gain.max() < 9.0
    # the NPTS itself amplifies much less than the neonate on its mattress
    assert np.abs(frequency_response(paper_params, f_hz)[:, 0, 0]).max() < 0.5 * gain.max()


def test_rep103_and_sae_differ_only_in_the_surge_column(paper_params):
    f_hz = np.array([0.5, 3.0, 9.0])
    rep = frequency_response(paper_params, f_hz, axes='rep103')
    sae = frequency_response(paper_params, f_hz, axes='sae')
    np.testing.assert_allclose(rep[:, :, :2], sae[:, :, :2], rtol=1e-12)
    np.testing.assert_allclose(rep[:, :, 2], -sae[:, :, 2], rtol=1e-12)


def test_braking_pitches_the_npts_nose_down(paper_params):
    # Braking: floor surge acceleration x'' < 0. The NPTS (CoM r above the floor) keeps
    # moving forward, so it pitches nose-down about the floor: positive pitch about +y (left)
    # in REP 103. The neonate sits f = 0.335 m ahead of the CoM, so the mattress under it
    # first moves down; the neonate itself, held only by the mattress spring (at rest at
    # t = 0+), starts with no acceleration at all.
    system = state_space(paper_params)      # the default surge moment, dalembert
    braking = np.array([0.0, 0.0, -3.0])
    instant = system.D @ braking            # response at t = 0+, state still at rest
    assert instant[1] > 0                   # pitch acceleration nose-down
    assert instant[0] - paper_params.f * instant[1] < 0   # the mattress under it goes down
    assert abs(instant[2]) < 1e-12 * instant[1]           # the neonate: not yet
    steady = -np.linalg.solve(system.A, system.B @ braking)
    assert steady[1] > 0                    # settles leaning nose-down (REP 103 +pitch)
    # magnitude: static lean = (M r + m h) x'' (d'Alembert) or Iy x'' / r (the paper's
    # Eq. 29) over the pitch stiffness K1 d1^2 + K2 d2^2 (the heave coupling K1 d1 - K2 d2
    # couples it to heave; solve the static balance exactly).
    p = paper_params
    stiffness = stiffness_matrix(p)
    for moment, lever in (('dalembert', p.M * p.r + p.m * p.h), ('paper', p.Iy / p.r)):
        s = state_space(p, surge_moment=moment)
        steady = -np.linalg.solve(s.A, s.B @ braking)
        lean = np.linalg.solve(stiffness, [0.0, lever * 3.0, 0.0])[1]
        assert steady[1] == pytest.approx(lean, rel=1e-9)


def test_floor_pitching_nose_down_lowers_the_neonate(paper_params):
    # A slow nose-down floor pitch (REP 103 theta' > 0) is followed rigidly: the NPTS pitch
    # acceleration is theta'' = j w theta', the CoM does not heave, and the neonate ahead of
    # the CoM moves down by f theta: vertical acceleration -f theta''.
    f = 0.05
    H = frequency_response(paper_params, [f])[0]
    jw = 2j * np.pi * f
    assert H[1, 1] == pytest.approx(jw, rel=1e-3)
    assert abs(H[0, 1]) < 1e-3 * abs(jw)
    assert H[2, 1] == pytest.approx(-paper_params.f * jw, rel=1e-2)


def test_modes_are_labelled_by_dominant_coordinate(paper_params):
    modes = modal_analysis(paper_params)
    assert set(modes.dominant_coordinates) == {
        'NPTS heave (q1)', 'NPTS pitch (q2)', 'neonate on mattress (q3)'}
    # the mattress mode: close to sqrt(k/m)/2pi = 9.0 Hz of the neonate alone on its mattress
    mattress = modes.dominant_coordinates.index('neonate on mattress (q3)')
    alone = np.sqrt(paper_params.k / paper_params.m) / (2 * np.pi)
    assert modes.natural_frequencies_hz[mattress] == pytest.approx(alone, rel=0.05)


def test_an_imu_ahead_of_the_reference_point_is_taken_exactly():
    """
    A floor IMU x = 0.8 m ahead of the reference point reads z''_imu = z'' - x theta''. The
    model built for that position, fed what the IMU reads, must give what the centred model
    gives fed the reference point's motion (scipy lsim, independent of our stepper).
    """
    import scipy.signal

    from npts_ros.physics.params import PAPER_PARAMETERS
    from npts_ros.physics.stepper import ModelStepper

    fs, x = 1000.0, 0.8
    t = np.arange(8000) / fs
    w1, w2 = 2 * np.pi * 6.0, 2 * np.pi * 9.0
    z_acc = 0.8 * np.sin(w1 * t)
    theta_rate = 0.02 * np.cos(w2 * t)                   # theta = 0.02/w2 sin(w2 t)
    theta_acc = -0.02 * w2 * np.sin(w2 * t)
    u_ref = np.column_stack([z_acc, theta_rate, np.zeros_like(t)])
    u_imu = np.column_stack([z_acc - x * theta_acc, theta_rate, np.zeros_like(t)])
    centred = state_space(PAPER_PARAMETERS)
    lti = scipy.signal.StateSpace(centred.A, centred.B, centred.C, centred.D)
    x0 = -np.linalg.solve(centred.A, centred.B @ u_ref[0])
    _, truth, _ = scipy.signal.lsim(lti, u_ref, t, X0=x0)
    offset = ModelStepper(state_space(PAPER_PARAMETERS, imu_x_m=x)).run(u_imu, 1 / fs)
    settled = t > 3.0
    error = np.sqrt(np.mean((offset[settled] - truth[settled]) ** 2, axis=0))
    scale = np.sqrt(np.mean(truth[settled] ** 2, axis=0))
    assert np.all(error < 2e-3 * scale), error / scale
    ignored = ModelStepper(centred).run(u_imu, 1 / fs)   # the offset ignored: clearly wrong
    wrong = np.sqrt(np.mean((ignored[settled] - truth[settled]) ** 2, axis=0))
    assert wrong[0] > 0.1 * scale[0] and wrong[2] > 0.1 * scale[2]


def test_dalembert_surge_moment_is_the_virtual_work_of_the_inertial_forces():
    # Independent derivation: rotate the two mass points (CoM at height r, neonate at
    # (f, h)) about the datum by a small pitch and take the virtual work of the inertial
    # forces -M x'' and -m x'' numerically (SAE: z down, pitch nose up). The static pitch
    # response to a constant surge then follows from K q = Q.
    from npts_ros.physics.model import mass_matrix, state_space, stiffness_matrix
    from npts_ros.physics.params import PAPER_PARAMETERS as p
    import numpy as np

    def x_of(point, angle):            # SAE x of a point (x, z) after pitch `angle`
        x, z = point
        return x * np.cos(angle) + z * np.sin(angle)
    eps = 1e-7
    work = 0.0
    for mass, point in ((p.M, (0.0, -p.r)), (p.m, (p.f, -p.h))):
        dx = (x_of(point, eps) - x_of(point, -eps)) / (2 * eps)
        work += -mass * 1.0 * dx                     # unit surge acceleration
    q = np.array([0.0, work, 0.0])
    static = np.linalg.solve(stiffness_matrix(p), q)
    s = state_space(p, axes='sae', surge_moment='dalembert')
    x_static = -np.linalg.solve(s.A, s.B[:, 2])      # steady state for unit surge
    np.testing.assert_allclose(x_static[:3], static, rtol=1e-9, atol=1e-15)
    b_paper = state_space(p, axes='sae', surge_moment='paper').B[3:, 2]
    np.testing.assert_allclose(b_paper, np.linalg.solve(mass_matrix(p),
                                                        [0.0, p.Iy / p.r, 0.0]), rtol=1e-12,
                               atol=1e-15)
    assert work == np.float64(work) and abs(work - (p.M * p.r + p.m * p.h)) < 1e-6


def _overdamped_baby(**changes):
    # A 1 kg neonate on a very damped foam: zeta = c / (2 sqrt(k m)) = 200 / (2 sqrt(2000)) = 2.24.
    return dataclasses.replace(NptsParameters(), **{'m': 1.0, 'k': 2000.0, 'c': 200.0, **changes})


@pytest.mark.parametrize('changes, n_overdamped', [
    ({}, 1), ({'C1': 40000.0, 'C2': 40000.0}, 3),
    # heavy, non-proportional damping: three real roots look most like one undamped mode
    ({'C1': 15980.0, 'C2': 13600.0, 'c': 5349.0, 'm': 0.3387, 'k': 82430.0}, None),
], ids=['mattress', 'mattress-heave-pitch', 'unequal-heavy'])
def test_overdamped_modes_keep_the_invariants_of_the_state_matrix(changes, n_overdamped):
    """
    A mode from two real roots l1, l2 of s^2 + 2 zeta w s + w^2: w^2 = l1 l2, 2 zeta w =
    -(l1 + l2). Whatever the pairing, the product of the w^2 is det(A) = det(M^-1 K) and
    the sum of the 2 zeta w is -trace(A) = trace(M^-1 C).
    """
    p = _overdamped_baby(**changes)
    modes = modal_analysis(p)
    w = 2 * np.pi * modes.natural_frequencies_hz
    mass, damping, stiffness = mass_matrix(p), damping_matrix(p), stiffness_matrix(p)
    assert np.prod(w ** 2) == pytest.approx(np.linalg.det(stiffness) / np.linalg.det(mass),
                                            rel=1e-9)
    assert np.sum(2 * modes.damping_ratios * w) == pytest.approx(
        np.trace(np.linalg.solve(mass, damping)), rel=1e-9)
    assert np.all(np.diff(modes.natural_frequencies_hz) >= 0)
    overdamped = modes.damping_ratios >= 1.0
    assert np.all(modes.damped_natural_frequencies_hz[overdamped] == 0.0)
    assert np.all(modes.damped_natural_frequencies_hz[~overdamped] > 0.0)
    real_roots = np.count_nonzero(np.linalg.eigvals(state_space(p).A).imag == 0.0)
    assert 2 * overdamped.sum() == real_roots
    assert n_overdamped is None or overdamped.sum() == n_overdamped
    # each mode's roots solve the quadratic eigenproblem det(l^2 M + l C + K) = 0
    zeta, dominant = modes.damping_ratios, modes.dominant_coordinates
    for wi, zi in zip(w, zeta):
        root = -wi * (zi - np.emath.sqrt(zi ** 2 - 1))
        sigma = np.linalg.svd(root ** 2 * mass + root * damping + stiffness, compute_uv=False)
        assert sigma[-1] < 1e-9 * sigma[0]
    assert 'neonate on mattress (q3)' in dominant


def test_an_overdamped_mattress_is_the_neonate_alone_on_its_foam():
    # m << M: the mattress mode is close to the single-dof sqrt(k/m), c / (2 sqrt(k m)).
    p = _overdamped_baby()
    modes = modal_analysis(p)
    mattress = modes.dominant_coordinates.index('neonate on mattress (q3)')
    assert modes.damping_ratios[mattress] == pytest.approx(p.c / (2 * np.sqrt(p.k * p.m)),
                                                           rel=0.02)
    assert modes.natural_frequencies_hz[mattress] == pytest.approx(
        np.sqrt(p.k / p.m) / (2 * np.pi), rel=0.02)
    assert modes.damped_natural_frequencies_hz[mattress] == 0.0
    # the NPTS modes stay under-damped, near the paper's heave and pitch
    others = [i for i in range(3) if i != mattress]
    assert np.all(modes.damping_ratios[others] < 0.3)
    document = modes.as_json_dict()
    assert document['damped_natural_frequencies_hz'][0] == 0.0
    assert max(document['damping_ratios']) == pytest.approx(modes.damping_ratios[mattress])
