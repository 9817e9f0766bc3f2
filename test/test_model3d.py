"""
The 3-D model kinds (roll, 3d, 7dof) against independent truth: the facts of their
definition (docs/model3d.md), a second formulation written here from point Jacobians,
scipy.signal.lsim of it, and physical sign cases.
"""

import numpy as np
import pytest
import scipy.signal

from npts_ros.errors import ParameterError
from npts_ros.physics.kinds import (
    KIND_INPUTS,
    build_point_rows,
    build_system,
    modal_analysis_of,
)
from npts_ros.physics.model import state_space
from npts_ros.physics.model3d import (
    KIND_COORDINATES,
    damping_matrix_7dof,
    mass_matrix_7dof,
    mechanics,
    stiffness_matrix_7dof,
)
from npts_ros.physics.params import PAPER_PARAMETERS
from npts_ros.physics.stepper import ModelStepper

G = 9.80665
P = PAPER_PARAMETERS
# An asymmetric stretcher: unequal shares and half-tracks, the neonate off the centreline.
ASYM = P.replace(foot_left_share=0.62, head_left_share=0.41, b_foot=0.22, b_head=0.29,
                 y_patient=0.07, f=0.29, Ix=14.0, Iz=60.0, kx_wheel=4e4, ky_wheel=6.5e4,
                 cx_wheel=420.0, cy_wheel=610.0)
PITCH_OUTPUTS = ('npts_z_acc', 'npts_pitch_acc', 'neonate_z_acc')
FREQS = np.geomspace(0.05, 60.0, 80)


# ---------------------------------------------------------------- facts of the definition

def test_3d_modes_with_symmetric_defaults():
    hz = modal_analysis_of(P, '3d').natural_frequencies_hz
    np.testing.assert_allclose(hz, [4.360, 7.887, 9.253, 12.410], atol=6e-4)
    # the upper three are the pitch model's own
    np.testing.assert_allclose(hz[1:], modal_analysis_of(P, 'pitch').natural_frequencies_hz,
                               rtol=1e-9)


def test_roll_mode_follows_the_roll_stiffness_over_the_roll_inertia():
    for p in (P, P.replace(b_foot=0.2, b_head=0.31, Ix=9.0)):
        expected = np.sqrt((p.K1 * p.b_foot**2 + p.K2 * p.b_head**2)
                           / (p.Ix + p.M * p.r**2 + p.m * p.h**2)) / (2 * np.pi)
        # a single-DOF block: |lambda| = sqrt(k / m) exactly, whatever the damping
        assert modal_analysis_of(p, '3d').natural_frequencies_hz[0] == pytest.approx(
            expected, rel=1e-9)
        assert modal_analysis_of(p, 'roll').natural_frequencies_hz[0] == pytest.approx(
            expected, rel=1e-9)


@pytest.mark.parametrize('changes', [{}, {'C1': 40000.0, 'C2': 40000.0}],
                         ids=['mattress', 'every-mode'])
def test_overdamped_modes_of_the_3d_kind(changes):
    # A 1 kg neonate on a very damped foam (mattress zeta 2.2); with C1 = C2 = 40000 N s/m
    # every mode is over-damped (eight real eigenvalues, paired through the undamped shapes).
    p = P.replace(m=1.0, k=2000.0, c=200.0, **changes)
    modes = modal_analysis_of(p, '3d')
    pitch = modal_analysis_of(p, 'pitch')
    np.testing.assert_allclose(modes.natural_frequencies_hz[1:], pitch.natural_frequencies_hz,
                               rtol=1e-9)
    np.testing.assert_allclose(modes.damping_ratios[1:], pitch.damping_ratios, rtol=1e-9)
    # roll is a single-DOF block: w^2 = k / I and 2 zeta w = c / I, however damped
    inertia = p.Ix + p.M * p.r**2 + p.m * p.h**2
    k_roll = p.K1 * p.b_foot**2 + p.K2 * p.b_head**2
    c_roll = p.C1 * p.b_foot**2 + p.C2 * p.b_head**2
    w_roll = np.sqrt(k_roll / inertia)
    assert modes.natural_frequencies_hz[0] == pytest.approx(w_roll / (2 * np.pi), rel=1e-9)
    assert modes.damping_ratios[0] == pytest.approx(c_roll / (2 * w_roll * inertia), rel=1e-9)
    assert (modes.damping_ratios >= 1.0).sum() == (1 if not changes else 4)
    assert np.all(modes.damped_natural_frequencies_hz[modes.damping_ratios >= 1.0] == 0.0)


@pytest.mark.parametrize('surge_moment', ['paper', 'dalembert'])
@pytest.mark.parametrize('imu_x_m', [0.0, 0.6])
def test_3d_pitch_plane_equals_the_pitch_model_whatever_the_roll_plane_does(surge_moment,
                                                                           imu_x_m):
    pitch = state_space(P, surge_moment=surge_moment, imu_x_m=imu_x_m)
    full = build_system(P, '3d', surge_moment=surge_moment, imu_x_m=imu_x_m)
    h_pitch = pitch.frequency_response(FREQS)
    h_full = full.frequency_response(FREQS)
    rows = [full.output_index(n) for n in PITCH_OUTPUTS]
    same = [full.input_index(n) for n in pitch.input_names]
    others = [full.input_index(n) for n in ('floor_y_acc', 'floor_roll_rate',
                                           'floor_yaw_rate')]
    scale = np.max(np.abs(h_pitch), axis=0)
    assert np.max(np.abs(h_full[:, rows][:, :, same] - h_pitch) / scale) < 1e-9
    # floor roll, lateral and yaw motion do not reach them at all
    assert np.max(np.abs(h_full[:, rows][:, :, others])) < 1e-9 * np.max(scale)


def test_an_offset_neonate_or_unequal_wheels_couple_roll_into_the_vertical():
    for p in (P.replace(y_patient=0.05), P.replace(foot_left_share=0.6)):
        s = build_system(p, '3d')
        h = np.abs(s.frequency_response([5.0, 8.0])[:, s.output_index('neonate_z_acc'),
                                                    s.input_index('floor_roll_rate')])
        assert np.all(h > 1e-3)


def test_low_frequency_transmissibilities_and_the_tilted_imu():
    s = build_system(P, '3d')
    h = s.frequency_response([0.01])[0]
    z, y = s.input_index('floor_z_acc'), s.input_index('floor_y_acc')
    for name in ('npts_z_acc', 'neonate_z_acc'):
        assert abs(h[s.output_index(name), z]) == pytest.approx(1.000, abs=5e-4)
    # a steady lateral load (M r + m h) f_y rolls the NPTS on its wheels by
    # phi = (M r + m h) f_y / (K1 b_foot^2 + K2 b_head^2); the tilted IMU sees g phi more
    lean = (P.M * P.r + P.m * P.h) / (P.K1 * P.b_foot**2 + P.K2 * P.b_head**2)
    for name in ('npts_y_acc', 'neonate_y_acc'):
        assert abs(h[s.output_index(name), y]) == pytest.approx(1 + G * lean, rel=1e-4)
        assert abs(h[s.output_index(name), y]) == pytest.approx(1.024, abs=5e-4)


def test_the_neonate_sees_the_roll_mode_laterally_7_9_times_the_floor():
    s = build_system(P, '3d')
    roll_hz = modal_analysis_of(P, '3d').natural_frequencies_hz[0]
    h = s.frequency_response([roll_hz])[0]
    gain = abs(h[s.output_index('neonate_y_acc'), s.input_index('floor_y_acc')])
    assert gain == pytest.approx(7.9, abs=0.05)


def test_7dof_modes_with_the_default_wheels():
    hz = modal_analysis_of(P, '7dof').natural_frequencies_hz
    np.testing.assert_allclose(hz, [3.30, 4.55, 8.02, 8.70, 9.27, 13.25, 15.85], atol=6e-3)


@pytest.mark.parametrize('p', [P, ASYM], ids=['symmetric', 'asymmetric'])
def test_7dof_with_rigid_wheels_is_the_3d_model(p):
    rigid = p.replace(kx_wheel=1e10, ky_wheel=1e10, cx_wheel=0.0, cy_wheel=0.0)
    np.testing.assert_allclose(modal_analysis_of(rigid, '7dof').natural_frequencies_hz[:4],
                               modal_analysis_of(p, '3d').natural_frequencies_hz, rtol=1e-4)
    # and the same responses to the floor channels 3d takes (not yaw: 3d takes no yaw
    # acceleration, docs/model3d.md)
    s7, s3 = build_system(rigid, '7dof'), build_system(p, '3d')
    f = np.array([1.0, 4.0, 8.0, 12.0, 20.0])
    h7, h3 = s7.frequency_response(f), s3.frequency_response(f)
    for out in s3.output_names:
        for inp in s3.input_names[:5]:
            a = h7[:, s7.output_index(out), s7.input_index(inp)]
            b = h3[:, s3.output_index(out), s3.input_index(inp)]
            scale = np.max(np.abs(h3[:, s3.output_index(out)]))
            assert np.max(np.abs(a - b)) < 1e-4 * scale, (out, inp)


@pytest.mark.parametrize('surge_moment', ['paper', 'dalembert'])
def test_the_pitch_kind_is_todays_model_bit_for_bit_and_the_generic_rule_rebuilds_it(
        surge_moment):
    from npts_ros.physics.kinds import KIND_OUTPUTS, _output_rows, assemble
    for x in (0.0, 0.7):
        ours = build_system(P, 'pitch', surge_moment=surge_moment, imu_x_m=x)
        ref = state_space(P, surge_moment=surge_moment, imu_x_m=x)
        for name in 'ABCD':
            assert np.array_equal(getattr(ours, name), getattr(ref, name))
        # the rule that builds the 3-D kinds, applied to the pitch plane, gives it again
        asm = assemble(P, 'pitch', surge_moment=surge_moment, imu_x_m=x)
        c, d = _output_rows(P, asm, KIND_OUTPUTS['pitch'])
        cols = list(KIND_INPUTS['pitch'])
        for mine, theirs in ((asm.A, ref.A), (asm.B[:, cols], ref.B), (c, ref.C),
                             (d[:, cols], ref.D)):
            assert np.max(np.abs(mine - theirs)) <= 1e-12 * np.max(np.abs(theirs))


# ---------------------------------------------------------------- a second formulation

def _cross_matrix(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _point_jacobian(point, neonate=False):
    """Velocity of a point fixed to the NPTS per 7dof coordinate rate (3, 7)."""
    jac = np.zeros((3, 7))
    for d in range(3):
        jac[d, d] = 1.0
        jac[:, 3 + d] = np.cross(np.eye(3)[d], point)
    if neonate:
        jac[2, 6] = 1.0
    return jac


def _floor_jacobian(point):
    """Velocity of the floor point at ``point`` per floor velocity (3 + 3 rates) (3, 6)."""
    return _point_jacobian(point)[:, :6]


ROTATION = np.hstack([np.zeros((3, 3)), np.eye(3), np.zeros((3, 1))])   # body rates (3, 7)


def _second_formulation(p):
    """M, C, K and the floor-load matrix N (M w'' + C w' + K w = -N A_f) of 7dof, from the
    kinetic energy of each body and point and the stretch of each wheel spring."""
    com, neo = np.array([0.0, 0.0, p.r]), np.array([p.f, p.y_patient, p.h])
    inertia = np.diag([p.Ix, p.Iy, p.Iz])
    j_com, j_neo = _point_jacobian(com), _point_jacobian(neo, neonate=True)
    mass = p.M * j_com.T @ j_com + ROTATION.T @ inertia @ ROTATION + p.m * j_neo.T @ j_neo
    floor_rotation = np.hstack([np.zeros((3, 3)), np.eye(3)])
    loads = (p.M * j_com.T @ _floor_jacobian(com)
             + ROTATION.T @ inertia @ floor_rotation
             + p.m * j_neo.T @ _floor_jacobian(neo))
    stiff, damp = np.zeros((7, 7)), np.zeros((7, 7))
    wheels = [(-p.d1, p.b_foot, p.foot_left_share, p.K1, p.C1),
              (-p.d1, -p.b_foot, 1 - p.foot_left_share, p.K1, p.C1),
              (p.d2, p.b_head, p.head_left_share, p.K2, p.C2),
              (p.d2, -p.b_head, 1 - p.head_left_share, p.K2, p.C2)]
    for x, y, share, k, c in wheels:
        j = _point_jacobian(np.array([x, y, 0.0]))
        stiff += j.T @ np.diag([p.kx_wheel, p.ky_wheel, share * k]) @ j
        damp += j.T @ np.diag([p.cx_wheel, p.cy_wheel, share * c]) @ j
    stiff[6, 6] += p.k       # the mattress stretch is the neonate coordinate itself
    damp[6, 6] += p.c
    return mass, damp, stiff, loads


def _relative_system(p, kind):
    """State space in [w, w'] driven by A_f = (f_O, alpha) at O, outputs as build_system's,
    from the second formulation. 3d drops the floor's yaw acceleration (its definition)."""
    mass, damp, stiff, loads = _second_formulation(p)
    keep = list(KIND_COORDINATES[kind])
    sub = np.ix_(keep, keep)
    mm, cc, kk, nn = mass[sub], damp[sub], stiff[sub], loads[keep].copy()
    if kind == '3d':
        nn[:, 5] = 0.0
    n = len(keep)
    minv = np.linalg.inv(mm)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ kk, -minv @ cc]])
    b = np.vstack([np.zeros((n, 6)), -minv @ nn])
    # w'' = acc_x x + acc_u A_f; the NPTS's absolute accelerations at O
    acc_x, acc_u = a[n:], b[n:]
    expand = np.zeros((7, n))
    expand[keep, range(n)] = 1.0
    floor_taken = np.eye(6)
    if kind == '3d':
        floor_taken[5, 5] = 0.0

    def point(pt, neonate=False):
        j = _point_jacobian(pt, neonate) @ expand
        rx = j @ acc_x
        ru = j @ acc_u + _floor_jacobian(pt) @ floor_taken
        tilt = _cross_matrix([0.0, 0.0, G]) @ (ROTATION @ expand)      # (0,0,g) x theta_rel
        rx[:, :n] += tilt
        return rx, ru

    rot_x = ROTATION @ expand @ acc_x
    rot_u = ROTATION @ expand @ acc_u + np.hstack([np.zeros((3, 3)), np.eye(3)]) @ floor_taken
    npts = point(np.array([0.0, 0.0, p.r]))
    neo = point(np.array([p.f, p.y_patient, p.h]), neonate=True)
    rows = {'npts_x_acc': (npts, 0), 'npts_y_acc': (npts, 1), 'npts_z_acc': (npts, 2),
            'neonate_x_acc': (neo, 0), 'neonate_y_acc': (neo, 1),
            'neonate_z_acc': (neo, 2),
            'npts_roll_acc': ((rot_x, rot_u), 0), 'npts_pitch_acc': ((rot_x, rot_u), 1),
            'npts_yaw_acc': ((rot_x, rot_u), 2)}
    return a, b, rows, (mm, cc, kk, nn)


@pytest.mark.parametrize('kind', ['roll', '3d', '7dof', 'pitch'])
def test_matrices_equal_the_second_formulation(kind):
    mass, damp, stiff, loads = _second_formulation(ASYM)
    for ours, theirs in ((mass_matrix_7dof(ASYM), mass), (damping_matrix_7dof(ASYM), damp),
                         (stiffness_matrix_7dof(ASYM), stiff)):
        assert np.max(np.abs(ours - theirs)) <= 1e-9 * np.max(np.abs(theirs))
    mech = mechanics(ASYM, kind, surge_moment='dalembert')
    keep = list(KIND_COORDINATES[kind])
    nn = loads[keep]
    # the directions a kind keeps as coordinates load it through its own mass matrix (what
    # lets the states take absolute rates and relative velocities) ...
    for i, d in enumerate(mech.directions):
        if d is not None:
            np.testing.assert_allclose(nn[:, d], mech.M[:, i], rtol=0, atol=1e-9 * 300)
    # ... the held ones through the forces F = -N
    held = [d for d in range(6) if d not in mech.directions]
    np.testing.assert_allclose(mech.held_force[:, held], -nn[:, held], rtol=0, atol=1e-9)


@pytest.mark.parametrize('kind', ['roll', '3d', '7dof'])
def test_state_space_equals_the_second_formulation_in_frequency(kind):
    ours = build_system(ASYM, kind)
    a2, b2, rows, _ = _relative_system(ASYM, kind)
    f = np.array([0.3, 2.0, 4.4, 8.0, 12.5, 30.0])
    s = 2j * np.pi * f
    # the second formulation takes alpha = s omega and f_O = f_I (IMU at O)
    cols = list(KIND_INPUTS[kind])
    for name in ours.output_names:
        (rx, ru), axis = rows[name]
        for j, col in enumerate(cols):
            theirs = np.array([
                rx[axis] @ np.linalg.solve(si * np.eye(len(a2)) - a2, b2[:, col])
                + ru[axis, col] for si in s])
            if col >= 3:
                theirs = theirs * s
            mine = ours.frequency_response(f)[:, ours.output_index(name), j]
            scale = max(np.max(np.abs(theirs)), 1e-12)
            assert np.max(np.abs(mine - theirs)) <= 1e-9 * scale + 1e-12, (name, col)


def _multisine(t, amplitudes, freqs):
    """sum a sin^3(2 pi f t) and its derivative: zero value and slope at t = 0."""
    w = 2 * np.pi * np.asarray(freqs)[:, None]
    sn, cs = np.sin(w * t), np.cos(w * t)
    a = np.asarray(amplitudes)[:, None]
    return (a * sn**3).sum(0), (a * 3 * sn**2 * cs * w).sum(0)


@pytest.mark.parametrize('kind', ['3d', '7dof'])
def test_time_series_against_lsim_of_the_second_formulation(kind):
    """All six floor channels, an IMU off O, the asymmetric stretcher: the model's FOH
    stepping (fed the IMU's specific force and rates) against lsim of the second
    formulation (fed the floor's specific force at O and its angular acceleration)."""
    fs, duration = 2000.0, 4.0
    t = np.arange(int(fs * duration)) / fs
    specs = [([0.4, 0.2], [1.1, 6.3]), ([0.5, 0.3], [0.9, 4.2]), ([0.8, 0.5], [2.3, 8.1]),
             ([0.03, 0.02], [1.7, 4.5]), ([0.02, 0.015], [3.3, 11.0]),
             ([0.02, 0.01], [2.9, 7.4])]
    values = [_multisine(t, a, f) for a, f in specs]
    f_o = np.array([v[0] for v in values[:3]]).T
    omega = np.array([v[0] for v in values[3:]]).T
    alpha = np.array([v[1] for v in values[3:]]).T
    imu = np.array([0.45, -0.2, 0.0])
    f_imu = f_o + np.cross(alpha, imu)
    system = build_system(ASYM, kind, imu_x_m=imu[0], imu_y_m=imu[1])
    stepper = ModelStepper(system, initial='rest')
    ours = stepper.run(np.hstack([f_imu, omega]), 1.0 / fs)

    a2, b2, rows, _ = _relative_system(ASYM, kind)
    drive = np.hstack([f_o, alpha])
    if kind == '3d':          # 3d takes no yaw acceleration: the IMU's reading is its f_O
        drive[:, :2] = f_imu[:, :2]
    names = system.output_names
    c2 = np.array([rows[n][0][0][rows[n][1]] for n in names])
    d2 = np.array([rows[n][0][1][rows[n][1]] for n in names])
    _, truth, _ = scipy.signal.lsim((a2, b2, c2, d2), drive, t)
    worst = {n: float(np.max(np.abs(ours[:, i] - truth[:, i])) / np.max(np.abs(truth[:, i])))
             for i, n in enumerate(names)}
    assert max(worst.values()) < 2e-4, worst     # measured 1.0e-4 (7dof pitch), FOH vs lsim
    assert len(names) == (9 if kind == '7dof' else 8)
    # the lever arm matters: the model built for an IMU at O is off by more than 1 %
    at_o = ModelStepper(build_system(ASYM, kind), initial='rest').run(
        np.hstack([f_imu, omega]), 1.0 / fs)
    assert np.max(np.abs(at_o[:, 2] - truth[:, 2])) > 0.01 * np.max(np.abs(truth[:, 2]))


# ---------------------------------------------------------------- point outputs

@pytest.mark.parametrize('kind', ['pitch', '3d', '7dof'])
def test_a_point_output_is_the_rigid_body_kinematics_of_the_npts(kind):
    s = build_system(ASYM, kind)
    x, y, z = 0.5, -0.2, 0.3
    c, d, names = build_point_rows(ASYM, kind, (x, y, z))
    f = np.array([0.7, 3.0, 9.0])
    hp = (c @ np.linalg.solve(2j * np.pi * f[:, None, None] * np.eye(len(s.A)) - s.A, s.B)
          + d)
    h = s.frequency_response(f)
    # the point's vertical: the CoM's plus the rotations' levers (the CoM at height r)
    vert = h[:, s.output_index('npts_z_acc')] - x * h[:, s.output_index('npts_pitch_acc')]
    if kind != 'pitch':
        vert = vert + y * h[:, s.output_index('npts_roll_acc')]
    assert np.max(np.abs(hp[:, names.index('point_z_acc')] - vert)) < 1e-9 * np.max(
        np.abs(vert))
    # longitudinal: the CoM's plus the pitch acceleration over the height difference
    lon = h[:, s.output_index('npts_pitch_acc')] * (z - ASYM.r)
    if kind == 'pitch':
        # the pitch kind has no npts_x_acc output: the point at the CoM height is its own
        c0, d0, _ = build_point_rows(ASYM, kind, (x, y, ASYM.r))
        base = (c0 @ np.linalg.solve(2j * np.pi * f[:, None, None] * np.eye(len(s.A))
                                     - s.A, s.B) + d0)[:, 0]
    else:
        base = h[:, s.output_index('npts_x_acc')]
        if kind == '7dof':
            lon = lon - y * h[:, s.output_index('npts_yaw_acc')]
    assert np.max(np.abs(hp[:, names.index('point_x_acc')] - base - lon)) < 1e-9 * np.max(
        np.abs(base))


def test_bad_choices_are_refused_naming_them():
    with pytest.raises(ParameterError, match='kind'):
        build_system(P, 'yaw')
    with pytest.raises(ParameterError, match='7dof'):
        build_system(P, '7dof', surge_moment='paper')
    with pytest.raises(ParameterError, match='imu_x_m'):
        build_system(P, 'roll', imu_x_m=0.3)
    with pytest.raises(ParameterError, match='imu_y_m'):
        build_system(P, 'pitch', imu_y_m=0.3)
    with pytest.raises(ParameterError, match='position'):
        build_point_rows(P, '3d', (0.0, 1.0))


# ---------------------------------------------------------------- physical sign cases

def _steady(system, u):
    x = -np.linalg.solve(system.A, system.B @ u)
    return x, system.C @ x + system.D @ u


def test_a_steady_left_turn_rolls_the_npts_outward_and_the_imu_reads_more():
    """A left turn at 2 m/s^2 centripetal: the floor's lateral specific force is +y (REP
    103: y left). Each mass feels -mass f_y, to the right, at its height, so the NPTS rolls
    outward, to the right: right side down, which is *positive* roll about x (x forward,
    right-hand rule: +roll lifts the left side). The IMU on the tilted NPTS reads
    gravity's share g phi on its y axis on top of f_y, so it reads more than the floor."""
    s = build_system(P, '3d')
    u = np.zeros(6)
    u[s.input_index('floor_y_acc')] = 2.0
    x, y = _steady(s, u)
    roll = x[s.state_names.index('npts_rel_roll')]
    assert roll > 0.0
    # the right wheels (y < 0) are compressed, the left ones stretched
    heave = x[s.state_names.index('npts_rel_z')]
    assert heave - P.b_foot * roll < 0.0 < heave + P.b_foot * roll
    for name in ('npts_y_acc', 'neonate_y_acc'):
        assert y[s.output_index(name)] == pytest.approx(2.0 * (1 + G * roll / 2.0),
                                                        rel=1e-12)
        assert y[s.output_index(name)] > 2.0
    # nothing vertical or in pitch (symmetric stretcher, neonate on the centreline)
    for name in ('npts_z_acc', 'neonate_z_acc', 'npts_pitch_acc', 'npts_x_acc'):
        assert abs(y[s.output_index(name)]) < 1e-12
    # at the onset (state at rest) the lateral load starts the outward roll: +roll acc
    assert (s.D @ u)[s.output_index('npts_roll_acc')] > 0.0


def test_a_left_wheel_bump_rolls_the_npts_left_side_up_and_throws_it_right():
    """The vehicle's left wheels go over a bump: the floor rolls left side up (+roll about
    x) and back, about O (a 0.1 s raised-cosine pulse of roll rate). The NPTS follows
    through its wheels: it rolls +roll too, lagging the floor at first (relative roll
    < 0, the left wheels compressed). Its CoM, at r above the roll axis, is thrown to the
    right (-y) while the roll accelerates (-r phi''), and the neonate, higher at h, more."""
    s = build_system(P, '3d')
    fs = 2000.0
    t = np.arange(int(0.3 * fs)) / fs
    width, peak = 0.1, 0.2                          # s, rad/s
    rate = np.where(t < width, peak * 0.5 * (1 - np.cos(2 * np.pi * t / width)), 0.0)
    tilt = np.cumsum(rate) / fs                     # floor roll angle, rad
    u = np.zeros((len(t), 6))
    u[:, s.input_index('floor_roll_rate')] = rate
    u[:, s.input_index('floor_y_acc')] = G * tilt   # the tilted floor IMU sees gravity
    out = ModelStepper(s, initial='rest').run(u, 1.0 / fs)
    early = slice(1, int(0.02 * fs))                # roll accelerating, tilt still small
    assert np.all(out[early, s.output_index('npts_roll_acc')] > 0.0)
    assert np.all(out[early, s.output_index('npts_y_acc')] < 0.0)
    assert np.all(out[early, s.output_index('neonate_y_acc')]
                  < out[early, s.output_index('npts_y_acc')])
    states = ModelStepper(s, initial='rest')
    states.run(u[:int(0.02 * fs)], 1.0 / fs)
    assert states.state[s.state_names.index('npts_rel_roll')] < 0.0
