"""
The model kinds behind one interface: ``pitch | roll | 3d | 7dof`` as state spaces driven by
a floor IMU, with named channels, point outputs and modes (docs/model3d.md).

:func:`build_system` is the entry point. ``pitch`` is :func:`npts_ros.physics.model.
state_space` itself (bit for bit, its three inputs and outputs). The others are assembled
from :func:`npts_ros.physics.model3d.mechanics` by one rule, the pitch model's generalised:

**Inputs.** The floor IMU's specific force minus its rest value ``f_I`` (x, y, z, m/s^2;
gravity tilt included, as the pitch model's surge input) and its angular rates ``omega``
(roll, pitch, yaw, rad/s): :data:`INPUT_NAMES_3D` (``roll`` takes the roll plane's three,
:data:`KIND_INPUTS`). The IMU sits at ``(imu_x_m, imu_y_m, 0)`` from O on the rigid floor,
so it reads ``f_I = f_O + alpha x p_I``.

**States** ``[w, v]``: the relative coordinates ``w`` and one velocity per coordinate, chosen
so that no gyro is ever differentiated:

* a rotation (roll, pitch, yaw): its absolute rate, ``v = w' + omega`` (the pitch model's
  ``q2'``), so ``v' = a`` and the floor rate enters only through ``w' = v - omega``;
* a translation along floor direction ``t`` (heave; in 7dof also surge and sway): the
  velocity relative to the IMU point, ``v = w' + (p_I x omega)_t`` (the pitch model's
  ``s1 = w1' + x theta'``), so ``v' = a - f_I,t`` with ``f_O = f_I + p_I x alpha``, exactly;
* the neonate: its velocity on the mattress.

Then ``a = M^-1 (-K w - C (v - H omega) + F f_I)`` (``H`` the rows above, ``F`` the held
directions' forces) and ``A``, ``B`` follow; the floor's angular acceleration never appears.

**The 3d yaw constraint.** ``3d`` holds the NPTS to the floor in x, y and yaw. The floor's
yaw *rate* exerts nothing in the linear model (Coriolis and centripetal terms are second
order); only its acceleration would, through the held yaw: the rigid term ``x yaw''`` in
the lateral and ``-y yaw''`` in the longitudinal acceleration of every point, and the
moments ``m f h yaw''`` (roll) and ``m h y_patient yaw''`` (pitch). Yaw is not a coordinate
of ``3d``, so no state can absorb it: taking it would need the gyro differentiated. ``3d``
therefore takes **no floor yaw acceleration** (its ``floor_yaw_rate`` column is zero, and
the IMU's horizontal lever terms, which are yaw accelerations too, are taken as part of
``f_I``). ``7dof`` has yaw as a coordinate and takes it exactly through the wheels. Likewise
``roll`` takes no pitch (it holds pitch), so ``imu_x_m`` must be 0 there (remove the
pitch lever upstream), and ``pitch`` takes no roll (``imu_y_m`` must be 0).

**Outputs**, what an IMU fixed to the NPTS reads minus its reading at rest, in NPTS body
axes: at a body point ``P`` (from O) the specific force in floor axes is
``A_t + A_r x P`` (``A`` the NPTS's absolute accelerations: a coordinate's ``a``, or the
floor's ``f_I`` along a held translation), and the body axes, tilted by the relative roll
and pitch, see gravity: ``+ g roll_rel`` on y and ``- g pitch_rel`` on x (the steady lean
in a turn; docs/model3d.md, the 1.024 fact). The neonate adds its mattress acceleration on
z. ``npts_*`` are at the CoM ``(0, 0, r)``, ``neonate_*`` at ``(f, y_patient, h)``;
:func:`point_rows` gives the rows for any other point (an NPTS IMU off the CoM).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import ParameterError
from npts_ros.physics.model import (
    COORDINATE_LABELS,
    LinearSystem,
    ModalAnalysis,
    modal_analysis as pitch_modal_analysis,
    modes_of_state_matrix,
    state_space,
)
from npts_ros.physics.model3d import (
    COORDINATE_LABELS_7DOF,
    KIND_COORDINATES,
    KINDS,
    Mechanics,
    mechanics,
)

if TYPE_CHECKING:
    from npts_ros.physics.params import NptsParameters

#: Standard gravity, m/s^2 (as :data:`npts_ros.imu.gravity.STANDARD_GRAVITY_MPS2`).
GRAVITY_M_S2 = 9.80665

#: The six floor IMU channels of the 3-D kinds, REP 103.
INPUT_NAMES_3D = ('floor_x_acc', 'floor_y_acc', 'floor_z_acc', 'floor_roll_rate',
                  'floor_pitch_rate', 'floor_yaw_rate')
#: Each kind's inputs, as indices into :data:`INPUT_NAMES_3D` (``pitch`` keeps its order).
KIND_INPUTS: dict[str, tuple[int, ...]] = {
    'pitch': (2, 4, 0), 'roll': (1, 2, 3), '3d': (0, 1, 2, 3, 4, 5), '7dof': (0, 1, 2, 3, 4, 5),
}
_NPTS_3D = ('npts_x_acc', 'npts_y_acc', 'npts_z_acc', 'npts_roll_acc', 'npts_pitch_acc')
_NEONATE_3D = ('neonate_x_acc', 'neonate_y_acc', 'neonate_z_acc')
#: Each kind's outputs (m/s^2; rad/s^2 for the angular ones), NPTS body axes.
KIND_OUTPUTS: dict[str, tuple[str, ...]] = {
    'pitch': ('npts_z_acc', 'npts_pitch_acc', 'neonate_z_acc'),
    'roll': ('npts_y_acc', 'npts_z_acc', 'npts_roll_acc', 'neonate_y_acc', 'neonate_z_acc'),
    '3d': _NPTS_3D + _NEONATE_3D,
    '7dof': _NPTS_3D + ('npts_yaw_acc',) + _NEONATE_3D,
}
_AXES = ('x', 'y', 'z')
_ANGULAR = {'npts_roll_acc': 3, 'npts_pitch_acc': 4, 'npts_yaw_acc': 5}


@dataclasses.dataclass(frozen=True)
class Assembly:
    """
    A kind's state space before its outputs are chosen (REP 103, SI).

    States ``[w, v]`` (:func:`build_system`), all six inputs ``[f_I, omega]``
    (:data:`INPUT_NAMES_3D`, columns the kind does not take are zero). ``acc_x``, ``acc_u``
    give the coordinates' absolute accelerations ``a``; ``body_x``, ``body_u`` the NPTS's
    six absolute accelerations at O (x, y, z specific force; roll, pitch, yaw).
    """

    mech: Mechanics
    A: NDArray[np.float64]
    B: NDArray[np.float64]
    acc_x: NDArray[np.float64]
    acc_u: NDArray[np.float64]
    body_x: NDArray[np.float64]
    body_u: NDArray[np.float64]
    state_names: tuple[str, ...]


def assemble(p: NptsParameters, kind: str, *, surge_moment: str = 'dalembert',
             imu_x_m: float = 0.0, imu_y_m: float = 0.0) -> Assembly:
    """The state-space rule of the module docstring applied to ``mechanics(p, kind)``."""
    mech = mechanics(p, kind, surge_moment=surge_moment)
    directions = mech.directions
    if kind == 'roll' and imu_x_m != 0.0:
        raise ParameterError(f'imu_x_m = {imu_x_m} m: the roll kind takes no floor pitch, so '
                             f'the pitch lever of an IMU off O in x must be removed upstream')
    if kind == 'pitch' and imu_y_m != 0.0:
        raise ParameterError(f'imu_y_m = {imu_y_m} m: the pitch kind takes no floor roll, so '
                             f'the roll lever of an IMU off O in y must be removed upstream')
    n = len(directions)
    lever = np.array([imu_x_m, imu_y_m, 0.0])
    cross = np.array([[0.0, -lever[2], lever[1]],          # cross @ v = p_I x v
                      [lever[2], 0.0, -lever[0]],
                      [-lever[1], lever[0], 0.0]])
    rate_rows = np.zeros((n, 3))        # H: w' = v - H omega
    force_rows = np.zeros((n, 3))       # P: v' = a - P f_I
    for i, d in enumerate(directions):
        if d is None:
            continue
        if d >= 3:
            rate_rows[i, d - 3] = 1.0
        else:
            rate_rows[i] = cross[d]
            force_rows[i, d] = 1.0
    mass_inv = np.linalg.inv(mech.M)
    taken = np.zeros(6, dtype=bool)
    taken[list(KIND_INPUTS[kind])] = True
    held_translation = mech.held_force[:, :3] * taken[:3]   # held rotations: not taken
    acc_x = np.hstack([-mass_inv @ mech.K, -mass_inv @ mech.C])
    acc_u = np.hstack([mass_inv @ held_translation, mass_inv @ mech.C @ rate_rows])
    a_matrix = np.zeros((2 * n, 2 * n))
    a_matrix[:n, n:] = np.eye(n)
    a_matrix[n:] = acc_x
    b_matrix = np.zeros((2 * n, 6))
    b_matrix[:n, 3:] = -rate_rows
    b_matrix[n:] = acc_u
    b_matrix[n:, :3] -= force_rows
    # The NPTS's absolute accelerations at O: a coordinate's, or the floor's where held.
    body_x = np.zeros((6, 2 * n))
    body_u = np.zeros((6, 6))
    for i, d in enumerate(directions):
        if d is not None:
            body_x[d], body_u[d] = acc_x[i], acc_u[i]
    for d in range(3):
        if d not in directions and taken[d]:
            body_u[d, d] = 1.0
    b_matrix[:, ~taken] = 0.0
    body_u[:, ~taken] = 0.0
    acc_u = acc_u * taken
    velocity_names = tuple(_velocity_name(c, d) for c, d in zip(mech.coordinates, directions))
    return Assembly(mech=mech, A=a_matrix, B=b_matrix, acc_x=acc_x, acc_u=acc_u,
                    body_x=body_x, body_u=body_u,
                    state_names=mech.coordinates + velocity_names)


def _velocity_name(coordinate: str, direction: int | None) -> str:
    if direction is not None and direction >= 3:
        return coordinate.replace('_rel_', '_') + '_rate'       # absolute rate
    return coordinate + '_rate'


def point_rows(asm: Assembly, position_m: ArrayLike, *,
               on_mattress: bool = False) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """
    ``C`` (3, states) and ``D`` (3, 6) rows of the specific force minus rest that an IMU
    fixed to the NPTS at ``position_m`` (x, y, z from O, m, REP 103) reads in NPTS body axes.

    :param on_mattress: the point rides the mattress (the neonate): its acceleration on it
        is added on z.
    """
    point = np.asarray(position_m, dtype=float)
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        raise ParameterError(f'point position must be three finite numbers (x, y, z in m), '
                             f'got {position_m!r}')
    # A_t + A_r x P = A_t - P x A_r
    skew = np.array([[0.0, -point[2], point[1]], [point[2], 0.0, -point[0]],
                     [-point[1], point[0], 0.0]])
    rows_x = asm.body_x[:3] - skew @ asm.body_x[3:]
    rows_u = asm.body_u[:3] - skew @ asm.body_u[3:]
    directions = asm.mech.directions
    if 3 in directions:                        # relative roll tilts body y: + g roll_rel
        rows_x[1, directions.index(3)] += GRAVITY_M_S2
    if 4 in directions:                        # relative pitch tilts body x: - g pitch_rel
        rows_x[0, directions.index(4)] -= GRAVITY_M_S2
    if on_mattress:
        neonate = directions.index(None)
        rows_x[2] += asm.acc_x[neonate]
        rows_u[2] += asm.acc_u[neonate]
    return rows_x, rows_u


def _output_rows(p: NptsParameters, asm: Assembly,
                 names: tuple[str, ...]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    npts = point_rows(asm, (0.0, 0.0, p.r))
    neonate = point_rows(asm, (p.f, p.y_patient, p.h), on_mattress=True)
    c_rows, d_rows = [], []
    for name in names:
        if name in _ANGULAR:
            c_rows.append(asm.body_x[_ANGULAR[name]])
            d_rows.append(asm.body_u[_ANGULAR[name]])
            continue
        body, axis = name.rsplit('_', 2)[0], _AXES.index(name.rsplit('_', 2)[1])
        rows = npts if body == 'npts' else neonate
        c_rows.append(rows[0][axis])
        d_rows.append(rows[1][axis])
    return np.array(c_rows), np.array(d_rows)


def build_system(p: NptsParameters, kind: str = 'pitch', *, surge_moment: str = 'dalembert',
                 imu_x_m: float = 0.0, imu_y_m: float = 0.0) -> LinearSystem:
    """
    The continuous state space of ``kind`` in REP 103 axes with named channels.

    :param kind: ``'pitch'`` (:func:`npts_ros.physics.model.state_space`, unchanged),
        ``'roll'``, ``'3d'`` or ``'7dof'`` (module docstring, docs/model3d.md).
    :param surge_moment: ``'dalembert'`` or ``'paper'`` (``pitch`` and ``3d`` only).
    :param imu_x_m: floor IMU ahead of O, m; :param imu_y_m: left of O, m (taken exactly
        through the relative-velocity states; not with ``roll`` / ``pitch`` respectively).
    """
    if kind == 'pitch':
        mechanics(p, kind, surge_moment=surge_moment)          # validates the choices
        if imu_y_m != 0.0:
            assemble(p, kind, imu_y_m=imu_y_m)                 # raises, naming imu_y_m
        return state_space(p, imu_x_m=imu_x_m, surge_moment=surge_moment)  # type: ignore
    asm = assemble(p, kind, surge_moment=surge_moment, imu_x_m=imu_x_m, imu_y_m=imu_y_m)
    columns = list(KIND_INPUTS[kind])
    names = KIND_OUTPUTS[kind]
    c_matrix, d_matrix = _output_rows(p, asm, names)
    return LinearSystem(asm.A, asm.B[:, columns], c_matrix, d_matrix[:, columns],
                        input_names=tuple(INPUT_NAMES_3D[i] for i in columns),
                        output_names=names, state_names=asm.state_names)


def build_point_rows(p: NptsParameters, kind: str, position_m: ArrayLike, *,
                     surge_moment: str = 'dalembert', imu_x_m: float = 0.0,
                     imu_y_m: float = 0.0) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                    tuple[str, ...]]:
    """
    ``C``, ``D`` rows (in :func:`build_system`'s states and inputs) of an IMU fixed to the
    NPTS at ``position_m`` (x, y, z from O, m), and their names: the body-axis specific
    forces the kind predicts (``pitch``: x, z; ``roll``: y, z; else x, y, z).
    """
    asm = assemble(p, kind, surge_moment=surge_moment, imu_x_m=imu_x_m, imu_y_m=imu_y_m)
    rows_x, rows_u = point_rows(asm, position_m)
    axes = {'pitch': (0, 2), 'roll': (1, 2)}.get(kind, (0, 1, 2))
    return (rows_x[list(axes)], rows_u[np.ix_(axes, KIND_INPUTS[kind])],
            tuple(f'point_{_AXES[a]}_acc' for a in axes))


def modal_analysis_of(p: NptsParameters, kind: str = 'pitch') -> ModalAnalysis:
    """
    Modes of ``kind`` (as :func:`npts_ros.physics.model.modal_analysis`, which ``pitch``
    is): ``|lambda| / 2 pi`` of the state matrix, damping ratios, undamped ``eig(K, M)``,
    shapes of the relative coordinates and the coordinate holding most kinetic energy.
    """
    if kind == 'pitch':
        return pitch_modal_analysis(p)
    asm = assemble(p, kind)
    mech = asm.mech
    return modes_of_state_matrix(asm.A, mech.M, mech.K, mech.labels, what=f' for kind {kind}')


def coordinate_labels(kind: str) -> tuple[str, ...]:
    """Readable names of ``kind``'s coordinates (the modal table's shape columns)."""
    if kind == 'pitch':
        return COORDINATE_LABELS
    if kind not in KINDS:
        raise ParameterError(f'model kind must be one of {", ".join(KINDS)}, got {kind!r}')
    return tuple(COORDINATE_LABELS_7DOF[i] for i in KIND_COORDINATES[kind])
