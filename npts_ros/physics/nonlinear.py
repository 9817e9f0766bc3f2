"""
The paper's nonlinear pitch-plane equations (Eq. 31 in full), integrated as a reference.

Derived again from the Lagrangian (Eqs. 15-17) and the generalised forces (Eqs. 28-30,
Table II), in the paper's SAE axes (z down) and absolute coordinates ``q``. With
``a = q1 - r``, ``b = q1 + q3 - h``, ``J(q) = M a^2 + m b^2 + Iy`` and
``u = q1' - f q2' + q3'`` the kinetic energy (Eq. 15) is
``T = M q1'^2 / 2 + J q2'^2 / 2 + m u^2 / 2`` and Lagrange's equation (Eq. 5) gives::

    q1: M q1'' + m u'                  - (M a + m b) q2'^2 + dU/dq1 = Q1
    q2: (J + m f^2) q2'' - f m (q1'' + q3'') + J' q2'      + dU/dq2 = Q2
    q3: m u'                           - m b q2'^2         + dU/dq3 = Q3

with ``J' = 2 M a q1' + 2 m b (q1' + q3')``, the spring stretches of Eq. 16
``s1 = q1 + d1 q2 - z - d1 sin(theta)``, ``s2 = q1 - d2 q2 - z + d2 sin(theta)``, and
``Q1 = -C1 s1' - C2 s2' + (M + m) g``, ``Q2 = -C1 d1 s1' + C2 d2 s2' - m g f
+ Iy x'' / (r + z - q1)``, ``Q3 = -c q3' + m g`` (Eqs. 28-30; the mattress forces on the
two bodies cancel in ``Q1`` and ``Q2``, as printed).

Corrections to the printed equations, each checked against the derivation above:

1. Eq. 31, row 1 right-hand side: ``M q2''^2 (q1 - r) + m q2''^2 (q1 + q3 - h)`` must be
   ``q2'^2`` (centripetal terms from ``dT/dq1``, Eq. 18 has them right).
2. Eq. 31, row 2: the inertia-variation terms ``-2 M q2' (q1^2 - 2 q1 r)`` and
   ``-m q2' (q1^2 + 2 q1 q3 + q3^2 - 2 h q1 - 2 h q3)`` come from ``J(q) q2''`` (Eq. 23):
   they multiply ``q2''``, not ``q2'``, and carry no factor 2.
3. Eq. 21: ``d q2`` in both stretches must be ``d1 q2`` and ``d2 q2`` (Eq. 16).
4. Eq. 23 is right and gives row 2's velocity products ``2 M a q1' q2'`` and
   ``2 m b (q1' + q3') q2'`` exactly once each.

Gravity only sets the static deflection. With ``gravity_m_s2 = 0`` (the default) the
reference has the same equilibrium as the linear model (``q = 0``), so for small floor
motion the two differ only by the velocity-product terms, the ``q``-dependence of ``J``,
``sin``/``cos`` of the floor pitch and the surge lever ``r + z - q1``: all second order.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import scipy.integrate
from numpy.typing import NDArray

from npts_ros.physics.params import NptsParameters


@dataclasses.dataclass(frozen=True)
class AnalyticFloorMotion:
    """
    Analytic floor motion in SAE axes (z down, pitch nose-up positive).

    Each callable maps time (s) to a float: heave ``z`` (m), ``z_rate`` (m/s), ``z_acc``
    (m/s^2), pitch ``theta`` (rad), ``theta_rate`` (rad/s), surge acceleration ``x_acc``
    (m/s^2).
    """

    z: Callable[[float], float]
    z_rate: Callable[[float], float]
    z_acc: Callable[[float], float]
    theta: Callable[[float], float]
    theta_rate: Callable[[float], float]
    x_acc: Callable[[float], float]


@dataclasses.dataclass(frozen=True)
class NonlinearResult:
    """Reference trajectory: ``q`` (n, 3), ``q_rate`` (n, 3), ``q_acc`` (n, 3), SAE, SI."""

    t_s: NDArray[np.float64]
    q: NDArray[np.float64]
    q_rate: NDArray[np.float64]
    q_acc: NDArray[np.float64]


def neonate_vertical_acc(result: NonlinearResult, p: NptsParameters) -> NDArray[np.float64]:
    """Neonate vertical acceleration ``q1'' + q3'' - f q2''`` (Eq. 2 linearised), m/s^2, SAE."""
    return result.q_acc[:, 0] + result.q_acc[:, 2] - p.f * result.q_acc[:, 1]


def accelerations(p: NptsParameters, t: float, q: NDArray[np.float64],
                  q_rate: NDArray[np.float64], floor: AnalyticFloorMotion, *,
                  gravity_m_s2: float = 0.0) -> NDArray[np.float64]:
    """Generalised accelerations ``q''`` (SAE) of the nonlinear Eq. 31 at one instant."""
    q1, q2, q3 = q
    v1, v2, v3 = q_rate
    z, z_rate = floor.z(t), floor.z_rate(t)
    theta, theta_rate = floor.theta(t), floor.theta_rate(t)
    a = q1 - p.r
    b = q1 + q3 - p.h
    inertia = p.M * a**2 + p.m * b**2 + p.Iy
    inertia_rate = 2 * p.M * a * v1 + 2 * p.m * b * (v1 + v3)

    s1 = q1 + p.d1 * q2 - z - p.d1 * np.sin(theta)
    s2 = q1 - p.d2 * q2 - z + p.d2 * np.sin(theta)
    s1_rate = v1 + p.d1 * v2 - z_rate - p.d1 * theta_rate * np.cos(theta)
    s2_rate = v1 - p.d2 * v2 - z_rate + p.d2 * theta_rate * np.cos(theta)
    g = gravity_m_s2

    force_1 = -p.C1 * s1_rate - p.C2 * s2_rate + (p.M + p.m) * g - p.K1 * s1 - p.K2 * s2
    force_2 = (-p.C1 * p.d1 * s1_rate + p.C2 * p.d2 * s2_rate - p.m * g * p.f
               + p.Iy * floor.x_acc(t) / (p.r + z - q1)
               - p.K1 * p.d1 * s1 + p.K2 * p.d2 * s2)
    force_3 = -p.c * v3 + p.m * g - p.k * q3

    mass = np.array([[p.M + p.m, -p.f * p.m, p.m],
                     [-p.f * p.m, inertia + p.m * p.f**2, -p.f * p.m],
                     [p.m, -p.f * p.m, p.m]])
    rhs = np.array([
        force_1 + (p.M * a + p.m * b) * v2**2,
        force_2 - inertia_rate * v2,
        force_3 + p.m * b * v2**2,
    ])
    return np.linalg.solve(mass, rhs)


def simulate_nonlinear(p: NptsParameters, floor: AnalyticFloorMotion,
                       t_eval: NDArray[np.float64], *,
                       q0: NDArray[np.float64] | None = None,
                       q_rate0: NDArray[np.float64] | None = None,
                       gravity_m_s2: float = 0.0, rtol: float = 1e-10,
                       atol: float = 1e-13) -> NonlinearResult:
    """
    Integrate the nonlinear equations with ``scipy.integrate.solve_ivp`` (DOP853).

    :param t_eval: output times (s), increasing; integration starts at ``t_eval[0]``.
    :param q0: initial ``q`` (SAE, m/rad); default the floor's position ``[z, theta, 0]``.
    :param q_rate0: initial ``q'``; default ``[z', theta', 0]``.
    """
    t0 = float(t_eval[0])
    if q0 is None:
        q0 = np.array([floor.z(t0), floor.theta(t0), 0.0])
    if q_rate0 is None:
        q_rate0 = np.array([floor.z_rate(t0), floor.theta_rate(t0), 0.0])

    def rhs(t: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.concatenate([x[3:], accelerations(p, t, x[:3], x[3:], floor,
                                                    gravity_m_s2=gravity_m_s2)])

    solution = scipy.integrate.solve_ivp(rhs, (t0, float(t_eval[-1])),
                                         np.concatenate([q0, q_rate0]), method='DOP853',
                                         t_eval=t_eval, rtol=rtol, atol=atol)
    if not solution.success:
        raise RuntimeError(f'nonlinear reference failed: {solution.message}')
    states = solution.y.T
    q_acc = np.array([accelerations(p, t, x[:3], x[3:], floor, gravity_m_s2=gravity_m_s2)
                      for t, x in zip(solution.t, states)])
    return NonlinearResult(t_s=solution.t, q=states[:, :3], q_rate=states[:, 3:], q_acc=q_acc)
