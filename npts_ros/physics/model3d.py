"""
The NPTS in three dimensions: Lagrange's equations of the seven-degree-of-freedom model and
of the kinds obtained from it by constraints (docs/model3d.md).

Geometry (REP 103: x forward, y left, z up; NPTS body axes aligned with the floor's at
rest). O is the point on the floor under the NPTS centre of mass (CoM), the model's
reference point. CoM at ``(0, 0, r)``; neonate, a point mass ``m``, at
``(f, y_patient, h)`` on a vertical mattress (``k``, ``c``). Four wheel interfaces at floor
level: the foot pair at ``x = -d1``, the head pair at ``x = +d2``, at ``y = +-b_foot`` and
``+-b_head``; the foot pair carries the paper's ``K1``, ``C1``, the head pair ``K2``, ``C2``,
split left/right by ``foot_left_share`` / ``head_left_share``. Vertically the wheels are
the paper's spring-dampers; in ``7dof`` each wheel also has ``kx_wheel``, ``cx_wheel``
(along x) and ``ky_wheel``, ``cy_wheel`` (along y).

Generalised coordinates, all relative to the floor's rigid motion about O (small)::

    w = [x_rel, y_rel, z_rel, roll_rel, pitch_rel, yaw_rel, neonate_rel_z]

the first six are the NPTS as a rigid body rotating about O (a translation of its point at
O and a rotation about O), the last the neonate along the mattress. The absolute motion of
the NPTS is the floor's plus ``w``. Its kinetic energy, with ``X', Y', Z'`` the absolute
velocity of the NPTS point at O and ``p', q', s'`` (roll, pitch, yaw) its absolute
rates (a point ``P`` of the body moves at ``V + omega x P``)::

    2 T = M [(X' + r q')^2 + (Y' - r p')^2 + Z'^2] + Ix p'^2 + Iy q'^2 + Iz s'^2
        + m [(X' + h q' - y_patient s')^2 + (Y' + f s' - h p')^2
             + (Z' + y_patient p' - f q' + n')^2]

(``n`` the neonate on the mattress). The wheel ``i`` at ``(x_i, y_i, 0)`` is stretched by
``z_rel + y_i roll_rel - x_i pitch_rel`` vertically and by ``x_rel - y_i yaw_rel``,
``y_rel + x_i yaw_rel`` horizontally (roll and pitch about O move floor-level points only
vertically, yaw only horizontally); the mattress by ``neonate_rel_z``.
:func:`mass_matrix_7dof`, :func:`stiffness_matrix_7dof`, :func:`damping_matrix_7dof`
are the Hessians of ``T`` and of the potential and dissipation functions.

Equations of motion in the floor's (accelerating, rotating) frame, linear: each mass feels
``-mass`` times the floor's specific force at its place, ``f_O + alpha x P`` (``f_O`` at O,
gravity tilt included, as the pitch model's surge input; ``alpha`` the floor's angular
acceleration), so with ``a`` the absolute accelerations of the coordinates::

    M a + C w' + K w = F A_f,        A_f = [f_Ox, f_Oy, f_Oz, alpha_x, alpha_y, alpha_z]

For a coordinate that is a floor direction (all but the neonate's), its floor acceleration
is moved into ``a`` (``a = w'' + A_f`` along it); what is left, ``F``, acts through the
floor directions a kind holds rigidly (constraints): ``F = -M_full[:, held]``.

Kinds (:data:`KIND_COORDINATES`): ``7dof`` all seven; ``3d`` the paper's floor constraint
extended: x, y and yaw held to the floor (heave, roll, pitch, neonate); ``roll`` also pitch
held (heave, roll, neonate: the roll plane); ``pitch`` also roll held (heave, pitch,
neonate: the paper's model, exactly). Gravity's pendulum stiffness on the relative rotations
(``-(M r + m h) g``: 0.14 % of the pitch stiffness, 2.4 % of the roll stiffness with the
defaults) is left out, as the paper and the pitch model leave it out; gravity enters through
the specific forces and the body-axis outputs (:mod:`npts_ros.physics.kinds`).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

from npts_ros.errors import ParameterError

if TYPE_CHECKING:
    from npts_ros.physics.params import NptsParameters

Kind = Literal['pitch', 'roll', '3d', '7dof']
#: The model kinds, simplest first.
KINDS: tuple[str, ...] = ('pitch', 'roll', '3d', '7dof')

#: The seven coordinates of ``7dof`` (relative to the floor; m and rad).
COORDINATES_7DOF = ('npts_rel_x', 'npts_rel_y', 'npts_rel_z', 'npts_rel_roll',
                    'npts_rel_pitch', 'npts_rel_yaw', 'neonate_rel_z')
#: Readable labels of the coordinates (modal tables).
COORDINATE_LABELS_7DOF = ('NPTS surge (x)', 'NPTS sway (y)', 'NPTS heave (z)', 'NPTS roll',
                          'NPTS pitch', 'NPTS yaw', 'neonate on mattress')
#: The floor direction each 7dof coordinate moves along (0-2: x, y, z; 3-5: roll, pitch,
#: yaw about O); None for the neonate, which moves relative to the NPTS.
FLOOR_DIRECTION_7DOF: tuple[int | None, ...] = (0, 1, 2, 3, 4, 5, None)
#: The 7dof coordinates each kind keeps (the others are held to the floor).
KIND_COORDINATES: dict[str, tuple[int, ...]] = {
    'pitch': (2, 4, 6), 'roll': (2, 3, 6), '3d': (2, 3, 4, 6), '7dof': (0, 1, 2, 3, 4, 5, 6),
}

#: Floor directions: translations (specific force) then rotations.
FLOOR_DIRECTIONS = ('x', 'y', 'z', 'roll', 'pitch', 'yaw')


@dataclasses.dataclass(frozen=True)
class Wheel:
    """One wheel interface at floor level: position (m), vertical and horizontal stiffness
    (N/m) and damping (N s/m)."""

    x_m: float
    y_m: float
    kz: float
    cz: float
    kx: float
    ky: float
    cx: float
    cy: float


def wheels(p: NptsParameters) -> tuple[Wheel, ...]:
    """Foot left, foot right, head left, head right (MODEL3D geometry, REP 103)."""
    fl, hl = p.foot_left_share, p.head_left_share
    horizontal = (p.kx_wheel, p.ky_wheel, p.cx_wheel, p.cy_wheel)
    return (Wheel(-p.d1, p.b_foot, p.K1 * fl, p.C1 * fl, *horizontal),
            Wheel(-p.d1, -p.b_foot, p.K1 * (1 - fl), p.C1 * (1 - fl), *horizontal),
            Wheel(p.d2, p.b_head, p.K2 * hl, p.C2 * hl, *horizontal),
            Wheel(p.d2, -p.b_head, p.K2 * (1 - hl), p.C2 * (1 - hl), *horizontal))


def mass_matrix_7dof(p: NptsParameters) -> NDArray[np.float64]:
    """Hessian of ``2 T`` above in ``[X', Y', Z', p', q', s', n']`` (kg, kg m, kg m^2)."""
    big, m, r, h, f, yp = p.M, p.m, p.r, p.h, p.f, p.y_patient
    lever = big * r + m * h                          # the d'Alembert surge/sway lever
    mm = np.zeros((7, 7))
    mm[0, 0] = mm[1, 1] = mm[2, 2] = big + m
    mm[0, 4] = lever                                 # X' q': M r + m h
    mm[0, 5] = -m * yp                               # X' s'
    mm[1, 3] = -lever                                # Y' p'
    mm[1, 5] = m * f                                 # Y' s'
    mm[2, 3] = m * yp                                # Z' p'
    mm[2, 4] = -m * f                                # Z' q'
    mm[2, 6] = m                                     # Z' n'
    mm[3, 3] = p.Ix + big * r**2 + m * (h**2 + yp**2)
    mm[3, 4] = -m * yp * f
    mm[3, 5] = -m * f * h
    mm[3, 6] = m * yp
    mm[4, 4] = p.Iy + big * r**2 + m * (h**2 + f**2)
    mm[4, 5] = -m * h * yp
    mm[4, 6] = -m * f
    mm[5, 5] = p.Iz + m * (f**2 + yp**2)
    mm[6, 6] = m
    return np.triu(mm) + np.triu(mm, 1).T


def _spring_matrix(p: NptsParameters, vertical: str, x_name: str, y_name: str,
                   mattress: float) -> NDArray[np.float64]:
    """Hessian of a quadratic form of the wheel stretches (``vertical``, ``x_name``,
    ``y_name`` pick the Wheel attributes: stiffness or damping) plus the mattress."""
    kk = np.zeros((7, 7))
    for w in wheels(p):
        kz, kx, ky = getattr(w, vertical), getattr(w, x_name), getattr(w, y_name)
        # vertical stretch z_rel + y roll_rel - x pitch_rel
        kk[2, 2] += kz
        kk[2, 3] += kz * w.y_m
        kk[2, 4] -= kz * w.x_m
        kk[3, 3] += kz * w.y_m**2
        kk[3, 4] -= kz * w.x_m * w.y_m
        kk[4, 4] += kz * w.x_m**2
        # horizontal stretches x_rel - y yaw_rel and y_rel + x yaw_rel
        kk[0, 0] += kx
        kk[0, 5] -= kx * w.y_m
        kk[1, 1] += ky
        kk[1, 5] += ky * w.x_m
        kk[5, 5] += kx * w.y_m**2 + ky * w.x_m**2
    kk[6, 6] = mattress
    return np.triu(kk) + np.triu(kk, 1).T


def stiffness_matrix_7dof(p: NptsParameters) -> NDArray[np.float64]:
    """Hessian of the potential energy of the wheels and the mattress (N/m, N, N m)."""
    return _spring_matrix(p, 'kz', 'kx', 'ky', p.k)


def damping_matrix_7dof(p: NptsParameters) -> NDArray[np.float64]:
    """Hessian of the dissipation function of the wheels and the mattress (N s/m, ...)."""
    return _spring_matrix(p, 'cz', 'cx', 'cy', p.c)


@dataclasses.dataclass(frozen=True)
class Mechanics:
    """
    ``M a + C w' + K w = F A_f`` of one kind (REP 103, SI).

    ``coordinates`` name ``w``; ``directions[i]`` is the floor direction (index into
    :data:`FLOOR_DIRECTIONS`) coordinate ``i`` moves along, None for the neonate.
    ``held_force`` ``F`` (n, 6) is the generalised force per unit floor specific force /
    angular acceleration at O through the directions the kind holds; its columns for the
    directions the kind keeps as coordinates are zero.
    """

    kind: str
    coordinates: tuple[str, ...]
    labels: tuple[str, ...]
    directions: tuple[int | None, ...]
    M: NDArray[np.float64]
    C: NDArray[np.float64]
    K: NDArray[np.float64]
    held_force: NDArray[np.float64]


def mechanics(p: NptsParameters, kind: str, *, surge_moment: str = 'dalembert') -> Mechanics:
    """
    The matrices of ``kind``: the 7dof ones restricted to its coordinates, and the forces
    of the held directions ``F = -M_full[kept, held]`` (the held directions' absolute
    accelerations are the floor's).

    :param surge_moment: ``'dalembert'`` (the rigid-body term, ``M r + m h`` per unit surge
        specific force on the pitch) or ``'paper'`` (``Iy / r``, Eq. 29 linearised): the
        pitch moment of a held surge, so only for ``pitch`` and ``3d``; ``7dof`` has surge
        as a coordinate and takes the rigid-body coupling through ``M``.
    """
    if kind not in KIND_COORDINATES:
        raise ParameterError(f'model kind must be one of {", ".join(KINDS)}, got {kind!r}')
    if surge_moment not in ('paper', 'dalembert'):
        raise ParameterError(f"surge_moment must be 'paper' or 'dalembert', got "
                             f'{surge_moment!r}')
    if kind == '7dof' and surge_moment == 'paper':
        raise ParameterError("surge_moment 'paper' applies to the kinds that hold surge "
                             "(pitch, 3d); 7dof has the NPTS free in surge and takes the "
                             "rigid-body (dalembert) coupling")
    keep = list(KIND_COORDINATES[kind])
    full = mass_matrix_7dof(p)
    held = [j for j in range(6) if j not in keep]
    force = np.zeros((len(keep), 6))
    force[:, held] = -full[np.ix_(keep, held)]
    if surge_moment == 'paper' and 4 in keep:
        force[keep.index(4), 0] = -p.Iy / p.r       # REP 103: braking pitches nose-down
    sub = np.ix_(keep, keep)
    return Mechanics(kind=kind, coordinates=tuple(COORDINATES_7DOF[i] for i in keep),
                     labels=tuple(COORDINATE_LABELS_7DOF[i] for i in keep),
                     directions=tuple(FLOOR_DIRECTION_7DOF[i] for i in keep),
                     M=full[sub], C=damping_matrix_7dof(p)[sub],
                     K=stiffness_matrix_7dof(p)[sub], held_force=force)
