"""The nonlinear reference (Eq. 31 in full) against the linear model."""

import numpy as np
import pytest

from npts_ros.physics.model import (
    damping_matrix,
    mass_matrix,
    state_space,
    stiffness_matrix,
)
from npts_ros.physics.nonlinear import (
    AnalyticFloorMotion,
    accelerations,
    neonate_vertical_acc,
    simulate_nonlinear,
)
from npts_ros.physics.stepper import ModelStepper


def _floor(scale):
    """Heave 1 mm at 8 Hz, pitch 1 mrad at 3 Hz, surge 0.5 m/s^2 at 1.5 Hz, times scale."""
    z0, wz = 1e-3 * scale, 2 * np.pi * 8.0
    th0, wt = 1e-3 * scale, 2 * np.pi * 3.0
    x0, wx = 0.5 * scale, 2 * np.pi * 1.5
    return AnalyticFloorMotion(
        z=lambda t: z0 * np.sin(wz * t), z_rate=lambda t: z0 * wz * np.cos(wz * t),
        z_acc=lambda t: -z0 * wz**2 * np.sin(wz * t),
        theta=lambda t: th0 * np.sin(wt * t), theta_rate=lambda t: th0 * wt * np.cos(wt * t),
        x_acc=lambda t: x0 * np.sin(wx * t))


def _relative_difference(params, scale, fs=4000.0, duration=2.0):
    floor = _floor(scale)
    t = np.arange(0, duration, 1 / fs)
    reference = simulate_nonlinear(params, floor, t)
    y_ref = np.column_stack([reference.q_acc[:, 0], reference.q_acc[:, 1],
                             neonate_vertical_acc(reference, params)])
    u = np.column_stack([[floor.z_acc(s) for s in t], [floor.theta_rate(s) for s in t],
                         [floor.x_acc(s) for s in t]])
    # the reference integrates the paper's Eq. 31, whose surge moment is Iy x'' / (r + z - q1)
    stepper = ModelStepper(state_space(params, axes='sae', surge_moment='paper'))
    stepper.reset([0, 0, 0, 0, floor.theta_rate(0.0), 0])   # the reference's initial state
    y_lin = stepper.run(u, 1 / fs)
    return np.abs(y_lin - y_ref).max(axis=0) / np.abs(y_ref).max(axis=0)


def test_linearisation_at_rest_is_the_linear_model(paper_params):
    # Jacobian of the nonlinear accelerations at q = q' = 0, floor at rest, no gravity:
    # must be -M^-1 K and -M^-1 C of Eq. 31's left-hand side.
    still = AnalyticFloorMotion(*(lambda t: 0.0,) * 6)
    eps = 1e-7
    jac = np.zeros((3, 6))
    for j in range(6):
        x = np.zeros(6)
        x[j] = eps
        plus = accelerations(paper_params, 0.0, x[:3], x[3:], still)
        minus = accelerations(paper_params, 0.0, -x[:3], -x[3:], still)
        jac[:, j] = (plus - minus) / (2 * eps)
    mass_inv = np.linalg.inv(mass_matrix(paper_params))
    np.testing.assert_allclose(jac[:, :3], -mass_inv @ stiffness_matrix(paper_params),
                               rtol=1e-6)
    np.testing.assert_allclose(jac[:, 3:], -mass_inv @ damping_matrix(paper_params), rtol=1e-6,
                               atol=1e-6)


def test_small_floor_motion_agrees_with_the_linear_model(paper_params):
    # 1 mm heave at 8 Hz (7.4 m/s^2 peak, a strong road), 1 mrad pitch, 0.5 m/s^2 surge.
    difference = _relative_difference(paper_params, 1.0)
    assert difference[0] < 2e-3      # NPTS heave: measured 0.08 %
    assert difference[1] < 2e-2      # NPTS pitch: measured 1.2 % (small signal, see below)
    assert difference[2] < 2e-3      # neonate: measured 0.04 %


def test_the_difference_is_second_order_in_the_amplitude(paper_params):
    # If the linear model is the exact linearisation, the absolute difference scales with the
    # amplitude squared, so the relative difference halves when the amplitude halves. (The
    # pitch difference comes mostly from J(q) = M (q1 - r)^2 + ... changing with heave.)
    full = _relative_difference(paper_params, 1.0)
    half = _relative_difference(paper_params, 0.5)
    np.testing.assert_allclose(full / half, 2.0, rtol=0.15)


def test_gravity_only_sets_a_static_deflection(paper_params):
    # With gravity and no floor motion, the static deflection K^-1 [(M+m) g, -m g f, m g]
    # (SAE, z down) is an equilibrium of the nonlinear equations up to second-order terms.
    g = 9.80665
    p = paper_params
    static = np.linalg.solve(stiffness_matrix(p), [(p.M + p.m) * g, -p.m * g * p.f, p.m * g])
    still = AnalyticFloorMotion(*(lambda t: 0.0,) * 6)
    residual = accelerations(p, 0.0, static, np.zeros(3), still, gravity_m_s2=g)
    assert np.abs(residual).max() < 1e-9
    t = np.linspace(0, 0.5, 51)
    result = simulate_nonlinear(p, still, t, q0=static, q_rate0=np.zeros(3), gravity_m_s2=g)
    assert np.abs(result.q - static).max() == pytest.approx(0.0, abs=1e-9)
