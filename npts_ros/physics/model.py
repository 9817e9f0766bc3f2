"""
Linear pitch-plane model of the NPTS (paper Eq. 31, left-hand side) driven by a floor IMU.

Generalised coordinates (paper Sec. IV): ``q1`` NPTS vertical displacement, ``q2`` NPTS pitch
angle, ``q3`` neonate displacement relative to the NPTS. The paper works in SAE vehicle axes
(x forward, y right, z down); ROS data follow REP 103 (x forward, y left, z up).

A floor IMU measures accelerations and rates, not floor displacement, so the model is written
in coordinates relative to the floor, ``w = q - [z, theta, 0]`` (springs and dampers see only
``w`` and ``w'``, paper Eq. 16)::

    M w'' + C w' + K w = -M[:, 0] z'' - M[:, 1] theta'' + [0, Iy x'' / r, 0]

The absolute pitch rate ``q2' = w2' + theta'`` is a state, so the floor pitch acceleration is
never needed. States ``[w1, w2, w3, w1', q2', w3']``, inputs ``[z'', theta', x'']``, outputs
``[q1'', q2'', q1'' + q3'' - f q2'']`` (NPTS CoM vertical, NPTS pitch, neonate vertical
acceleration; the last from paper Eq. 2 linearised), all absolute and gravity-free.

The surge moment: ``'dalembert'`` (the default, :data:`DEFAULT_SURGE_MOMENT`) takes the
moment of the inertial forces of a body pivoting at the floor datum: ``-M x''`` at the
centre of mass (height ``r``) and ``-m x''`` at the neonate (height ``h``) do the virtual
work ``(M r + m h) x'' dq2`` (SAE), i.e. the generalised force ``(M r + m h) x''`` on
``q2`` and none on ``q1``, ``q3`` (docs/kalman_and_options.md; the 3-D kinds' Lagrangian
gives the same term, docs/model3d.md). ``'paper'`` keeps the paper's Eq. 29,
``Iy x'' / (r + z - q1)`` linearised to ``Iy x'' / r``: 1.70 times larger with Table I
(+4.63 dB on every surge path), for reproducing the paper's figures.

Axes: :func:`state_space` returns the system in REP 103 axes by default. Going from SAE to
REP 103 flips every vertical and pitch quantity and keeps surge, i.e. conjugates the SAE
system with ``diag(-1, -1, 1)`` on the inputs and ``-I`` on the states and outputs. Heave
spectra cannot show the difference; only the sign of the surge-to-pitch coupling changes.
Under braking (``x'' < 0``) the NPTS pitches nose-down, which is positive pitch in REP 103.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Literal

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import ParameterError

if TYPE_CHECKING:
    from npts_ros.physics.params import NptsParameters

Axes = Literal['rep103', 'sae']
SurgeMoment = Literal['paper', 'dalembert']
#: ``surge_moment`` choices of :func:`state_space`.
SURGE_MOMENTS = ('paper', 'dalembert')
#: The default surge moment: the rigid-body (d'Alembert) term, derived twice independently.
DEFAULT_SURGE_MOMENT: SurgeMoment = 'dalembert'

INPUT_NAMES = ('floor_z_acc', 'floor_pitch_rate', 'floor_x_acc')
INPUT_UNITS = ('m/s^2', 'rad/s', 'm/s^2')
OUTPUT_NAMES = ('npts_z_acc', 'npts_pitch_acc', 'neonate_z_acc')
OUTPUT_UNITS = ('m/s^2', 'rad/s^2', 'm/s^2')
STATE_NAMES = ('npts_rel_z', 'npts_rel_pitch', 'neonate_rel_z',
               'npts_rel_z_rate', 'npts_pitch_rate', 'neonate_rel_z_rate')
COORDINATE_LABELS = ('NPTS heave (q1)', 'NPTS pitch (q2)', 'neonate on mattress (q3)')

# SAE -> REP 103: vertical and pitch flip sign, surge does not.
_REP103_FROM_SAE_INPUT = np.diag([-1.0, -1.0, 1.0])
_REP103_FROM_SAE_STATE = -np.eye(6)
_REP103_FROM_SAE_OUTPUT = -np.eye(3)


def mass_matrix(p: NptsParameters) -> NDArray[np.float64]:
    """Mass matrix of Eq. 31 (kg, kg m, kg m^2), ``J = M r^2 + m (f^2 + h^2) + Iy``."""
    inertia = p.M * p.r**2 + p.m * (p.f**2 + p.h**2) + p.Iy
    return np.array([[p.M + p.m, -p.f * p.m, p.m],
                     [-p.f * p.m, inertia, -p.f * p.m],
                     [p.m, -p.f * p.m, p.m]])


def damping_matrix(p: NptsParameters) -> NDArray[np.float64]:
    """Damping matrix of Eq. 31 (N s/m, N s, N m s)."""
    coupling = p.C1 * p.d1 - p.C2 * p.d2
    return np.array([[p.C1 + p.C2, coupling, 0.0],
                     [coupling, p.C1 * p.d1**2 + p.C2 * p.d2**2, 0.0],
                     [0.0, 0.0, p.c]])


def stiffness_matrix(p: NptsParameters) -> NDArray[np.float64]:
    """Stiffness matrix of Eq. 31 (N/m, N, N m)."""
    coupling = p.K1 * p.d1 - p.K2 * p.d2
    return np.array([[p.K1 + p.K2, coupling, 0.0],
                     [coupling, p.K1 * p.d1**2 + p.K2 * p.d2**2, 0.0],
                     [0.0, 0.0, p.k]])


@dataclasses.dataclass(frozen=True)
class LinearSystem:
    """
    Continuous LTI system ``x' = A x + B u``, ``y = C x + D u`` with named channels.

    ``input_names``, ``output_names``, ``state_names`` name the channels (python-control
    style); empty for a system built without them. :func:`state_space` gives the pitch
    model's :data:`INPUT_NAMES`, :data:`OUTPUT_NAMES`, :data:`STATE_NAMES`;
    :func:`npts_ros.physics.kinds.build_system` those of every model kind.
    """

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    C: NDArray[np.float64]
    D: NDArray[np.float64]
    axes: Axes = 'rep103'
    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    state_names: tuple[str, ...] = ()

    def output_index(self, name: str) -> int:
        """Row of the output ``name``; :class:`ParameterError` naming the known ones."""
        return _index(self.output_names, name, 'output')

    def input_index(self, name: str) -> int:
        """Column of the input ``name``; :class:`ParameterError` naming the known ones."""
        return _index(self.input_names, name, 'input')

    def frequency_response(self, f_hz: ArrayLike) -> NDArray[np.complex128]:
        """
        Complex frequency response ``C (j w I - A)^-1 B + D``.

        :param f_hz: frequencies, Hz.
        :returns: array of shape ``(len(f_hz), n_outputs, n_inputs)``.
        """
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        s = 2j * np.pi * f
        resolvent = s[:, None, None] * np.eye(self.A.shape[0]) - self.A
        return self.C @ np.linalg.solve(resolvent, np.broadcast_to(self.B, (len(f),) +
                                                                   self.B.shape)) + self.D


def _index(names: tuple[str, ...], name: str, what: str) -> int:
    if name not in names:
        raise ParameterError(f'no {what} {name!r}; this system has: '
                             f'{", ".join(names) or "no names"}')
    return names.index(name)


def surge_lever(p: NptsParameters,
                surge_moment: SurgeMoment = DEFAULT_SURGE_MOMENT) -> float:
    """Pitch moment per unit surge acceleration, kg m: ``Iy / r`` or ``M r + m h``."""
    if surge_moment == 'paper':
        return p.Iy / p.r
    if surge_moment == 'dalembert':
        return p.M * p.r + p.m * p.h
    raise ParameterError(f"surge_moment must be 'paper' or 'dalembert', got {surge_moment!r}")


def state_space(p: NptsParameters, *, axes: Axes = 'rep103',
                imu_x_m: float = 0.0,
                surge_moment: SurgeMoment = DEFAULT_SURGE_MOMENT) -> LinearSystem:
    """
    Build the continuous state-space model of the linearised Eq. 31, driven by the floor IMU.

    An IMU ``imu_x_m`` ahead of the reference point (the floor under the NPTS centre of mass)
    measures ``z''_imu = z'' - x theta''`` (rigid floor, small angles; the same form in SAE
    and REP 103 axes). With ``z'' = z''_imu + x theta''`` in ``w1'' = q1'' - z''`` the fourth
    state becomes ``s1 = w1' + x theta' = q1' - z'_imu`` (NPTS heave rate relative to the
    IMU point): then ``s1' = q1'' - z''_imu`` and ``w1' = s1 - x theta'`` (in the damping
    forces and the position row), so the offset enters through ``theta'`` alone, exactly,
    without differentiating the gyro. ``imu_x_m = 0`` is the model above.

    :param p: physical parameters.
    :param axes: ``'rep103'`` (x forward, z up; ROS) or ``'sae'`` (x forward, z down; paper).
    :param imu_x_m: floor IMU position ahead of the reference point, m (x forward in both axes).
    :param surge_moment: ``'dalembert'`` (``(M r + m h) x''``, the default) or ``'paper'``
        (``Iy x'' / r``).
    """
    mass = mass_matrix(p)
    mass_inv = np.linalg.inv(mass)
    damping = damping_matrix(p)
    stiffness = stiffness_matrix(p)

    # Accelerations a = [q1'', q2'', w3''] = M^-1 (-C w' - K w + e2 Iy x'' / r) with
    # w' = [w1', q2' - theta', w3'] (SAE axes).
    acc_from_state = np.hstack([-mass_inv @ stiffness, -mass_inv @ damping])
    acc_from_input = np.column_stack([
        np.zeros(3),                                   # z'' acts through w1'' = q1'' - z''
        mass_inv @ (damping[:, 1] + imu_x_m * damping[:, 0]),   # -C w', w' holds -theta'
        mass_inv @ np.array([0.0, surge_lever(p, surge_moment), 0.0]),   # surge moment
    ])
    a_matrix = np.zeros((6, 6))
    a_matrix[0:3, 3:6] = np.eye(3)
    a_matrix[3:6, :] = acc_from_state
    b_matrix = np.zeros((6, 3))
    b_matrix[0, 1] = -imu_x_m                          # w1' = s1 - x theta'
    b_matrix[1, 1] = -1.0                              # w2' = q2' - theta'
    b_matrix[3:6, :] = acc_from_input
    b_matrix[3, 0] = -1.0                              # w1'' = q1'' - z''

    # Outputs: q1'', q2'', neonate q1'' + q3'' - f q2'' = a1 + a3 - f a2 (Eq. 2 linearised).
    output_from_acc = np.array([[1.0, 0.0, 0.0],
                                [0.0, 1.0, 0.0],
                                [1.0, -p.f, 1.0]])
    c_matrix = output_from_acc @ acc_from_state
    d_matrix = output_from_acc @ acc_from_input

    names = {'input_names': INPUT_NAMES, 'output_names': OUTPUT_NAMES,
             'state_names': STATE_NAMES}
    if axes == 'sae':
        return LinearSystem(a_matrix, b_matrix, c_matrix, d_matrix, axes='sae', **names)
    if axes != 'rep103':
        raise ParameterError(f"axes must be 'rep103' or 'sae', got {axes!r}")
    s_in, s_x, s_out = _REP103_FROM_SAE_INPUT, _REP103_FROM_SAE_STATE, _REP103_FROM_SAE_OUTPUT
    return LinearSystem(
        A=s_x @ a_matrix @ s_x.T,
        B=s_x @ b_matrix @ s_in.T,
        C=s_out @ c_matrix @ s_x.T,
        D=s_out @ d_matrix @ s_in.T,
        axes='rep103', **names,
    )


def frequency_response(p: NptsParameters, f_hz: ArrayLike, *,
                       axes: Axes = 'rep103') -> NDArray[np.complex128]:
    """
    Complex transmissibility from each input to each output.

    ``H[i, o, j]`` is output :data:`OUTPUT_NAMES` ``[o]`` per unit input
    :data:`INPUT_NAMES` ``[j]`` at ``f_hz[i]``: dimensionless for heave to heave and surge
    to heave, 1/s for pitch rate to accelerations, and so on (SI).
    """
    return state_space(p, axes=axes).frequency_response(f_hz)


@dataclasses.dataclass(frozen=True)
class ModalAnalysis:
    """
    Modes of the linearised Eq. 31, each array sorted by natural frequency.

    ``natural_frequencies_hz`` are ``|lambda| / 2 pi`` of the damped system's eigenvalues,
    ``damped_natural_frequencies_hz`` are ``Im(lambda) / 2 pi``, ``damping_ratios`` are
    ``-Re(lambda) / |lambda|`` (an over-damped mode, two real ``l1, l2 < 0``: ``sqrt(l1 l2)
    / 2 pi``, 0 and ``-(l1 + l2) / (2 sqrt(l1 l2)) >= 1``; :func:`modes_of_state_matrix`);
    ``undamped_natural_frequencies_hz`` come from the generalised
    eigenproblem ``K v = w^2 M v`` (sorted on their own). ``mode_shapes[:, i]`` is the
    complex displacement shape ``[q1, q2, q3]`` of mode ``i`` (m, rad, m; relative to the
    floor) scaled so its largest-energy coordinate is 1; ``dominant_coordinates[i]`` names
    the coordinate holding most of that mode's kinetic energy (diagonal of ``M``).
    """

    natural_frequencies_hz: NDArray[np.float64]
    damped_natural_frequencies_hz: NDArray[np.float64]
    undamped_natural_frequencies_hz: NDArray[np.float64]
    damping_ratios: NDArray[np.float64]
    mode_shapes: NDArray[np.complex128]
    dominant_coordinates: tuple[str, ...]

    def as_json_dict(self) -> dict[str, object]:
        """
        Return the ``modes --json`` contract (docs/architecture.md).

        The four contract lists are each sorted ascending, as the contract says; since the
        sorted damping ratios no longer line up with the frequencies, ``modes`` repeats them
        per mode, in natural-frequency order, with the dominant coordinate.
        """
        return {
            'natural_frequencies_hz': sorted(self.natural_frequencies_hz.tolist()),
            'damped_natural_frequencies_hz': sorted(self.damped_natural_frequencies_hz.tolist()),
            'undamped_natural_frequencies_hz': sorted(
                self.undamped_natural_frequencies_hz.tolist()),
            'damping_ratios': sorted(self.damping_ratios.tolist()),
            'modes': [
                {'natural_frequency_hz': float(self.natural_frequencies_hz[i]),
                 'damped_natural_frequency_hz': float(self.damped_natural_frequencies_hz[i]),
                 'damping_ratio': float(self.damping_ratios[i]),
                 'dominant_coordinate': self.dominant_coordinates[i]}
                for i in range(len(self.natural_frequencies_hz))
            ],
        }


def modal_analysis(p: NptsParameters) -> ModalAnalysis:
    """Eigen-analysis of the state matrix of :func:`state_space` and of ``(K, M)``."""
    system = state_space(p, axes='sae')
    return modes_of_state_matrix(system.A, mass_matrix(p), stiffness_matrix(p),
                                 COORDINATE_LABELS)


def modes_of_state_matrix(a_matrix: NDArray[np.float64], mass: NDArray[np.float64],
                          stiffness: NDArray[np.float64], labels: tuple[str, ...], *,
                          what: str = '') -> ModalAnalysis:
    """
    :class:`ModalAnalysis` of ``x' = A x`` whose first ``n`` states are the coordinates of
    ``M q'' + C q' + K q = f`` (``n = len(M)``).

    An under-damped mode is one complex pair ``lambda, conj(lambda)``: natural frequency
    ``|lambda| / 2 pi``, damped ``Im(lambda) / 2 pi``, damping ratio ``-Re(lambda) /
    |lambda|``. An over-damped mode is a pair of real eigenvalues ``l1, l2 < 0`` (the roots
    of ``s^2 + 2 zeta w s + w^2``): natural frequency ``sqrt(l1 l2) / 2 pi``, damped 0,
    damping ratio ``-(l1 + l2) / (2 sqrt(l1 l2)) >= 1``; its shape is the eigenvector of the
    slower root (the one that dominates the response). Two real eigenvalues make one mode; with
    more, each real eigenvalue's shape ``v`` goes to an undamped mode ``phi_j`` of
    ``K phi = w^2 M phi`` not held by an under-damped mode, two to each, by the assignment of
    largest likeness ``|phi_j^T M v|`` (:func:`_real_pairs`). Every array is sorted by
    natural frequency.

    :raises ParameterError: an unstable eigenvalue or an odd count of real ones (not a set of
        damped modes).
    """
    n = len(mass)
    eigenvalues, vectors = np.linalg.eig(a_matrix)
    upper = eigenvalues.imag > 0.0
    real = eigenvalues.imag == 0.0
    n_real = int(np.count_nonzero(real))
    if (int(np.count_nonzero(upper)) * 2 + n_real != 2 * n or n_real % 2
            or np.any(eigenvalues[real].real >= 0.0)):
        raise ParameterError(
            f'the parameters give no {n} damped modes{what} (eigenvalues '
            f'{np.round(eigenvalues, 3).tolist()}): a mode needs a complex pair or two '
            'negative real eigenvalues')
    pairs = _real_pairs(eigenvalues[real].real, vectors[:n, real].real, vectors[:n, upper],
                        mass, stiffness, what)
    lam = eigenvalues[upper]
    natural = np.abs(lam)
    damped = lam.imag
    ratio = -lam.real / np.abs(lam)
    shapes = vectors[:n, upper]
    if pairs:
        real_values, real_vectors = eigenvalues[real].real, vectors[:n, real].real
        l1 = np.array([real_values[i] for i, _ in pairs])
        l2 = np.array([real_values[j] for _, j in pairs])
        slow = [i if abs(real_values[i]) <= abs(real_values[j]) else j for i, j in pairs]
        natural = np.concatenate([natural, np.sqrt(l1 * l2)])
        damped = np.concatenate([damped, np.zeros(len(pairs))])
        ratio = np.concatenate([ratio, -(l1 + l2) / (2.0 * np.sqrt(l1 * l2))])
        shapes = np.hstack([shapes, real_vectors[:, slow].astype(complex)])
    order = np.argsort(natural)
    natural, damped, ratio, shapes = natural[order], damped[order], ratio[order], shapes[:, order]

    energy = np.abs(shapes) ** 2 * np.diag(mass)[:, None]
    dominant = np.argmax(energy, axis=0)
    shapes = shapes / shapes[dominant, np.arange(n)]

    undamped_sq = scipy.linalg.eigh(stiffness, mass, eigvals_only=True)
    return ModalAnalysis(
        natural_frequencies_hz=natural / (2 * np.pi),
        damped_natural_frequencies_hz=damped / (2 * np.pi),
        undamped_natural_frequencies_hz=np.sort(np.sqrt(undamped_sq)) / (2 * np.pi),
        damping_ratios=ratio,
        mode_shapes=shapes,
        dominant_coordinates=tuple(labels[i] for i in dominant),
    )


def _real_pairs(values: NDArray[np.float64], vectors: NDArray[np.float64],
                complex_vectors: NDArray[np.complex128], mass: NDArray[np.float64],
                stiffness: NDArray[np.float64], what: str) -> list[tuple[int, int]]:
    """
    Indices ``(i, j)`` of the real eigenvalues making each over-damped mode
    (:func:`modes_of_state_matrix`).

    Each shape ``v`` is compared with the M-orthonormal undamped shapes ``phi`` by
    ``|phi^T M v| / sqrt(v^H M v)`` (1 for ``v`` along ``phi``): the under-damped modes take
    one undamped mode each, then the real eigenvalues two of each remaining one, both by the
    assignment of largest total likeness (``scipy.optimize.linear_sum_assignment``), so every
    set of damped modes pairs.
    """
    if len(values) == 0:
        return []
    if len(values) == 2:
        return [(0, 1)]

    def likeness(shapes: NDArray) -> NDArray[np.float64]:
        norm = np.sqrt(np.einsum('ij,ik,kj->j', shapes.conj(), mass, shapes).real)
        return np.abs(phi.T @ mass @ shapes) / norm

    _, phi = scipy.linalg.eigh(stiffness, mass)       # M-orthonormal undamped shapes
    free = np.arange(phi.shape[1])
    if complex_vectors.shape[1]:
        _, taken = scipy.optimize.linear_sum_assignment(-likeness(complex_vectors).T)
        free = np.setdiff1d(free, taken)
    slots = np.repeat(free, 2)                        # two real roots per over-damped mode
    if len(slots) != len(values):
        raise ParameterError(f'the over-damped modes{what} cannot be paired: '
                             f'{len(values)} real eigenvalues for {len(free)} modes')
    rows, cols = scipy.optimize.linear_sum_assignment(-likeness(vectors)[slots, :].T)
    owner = slots[cols[np.argsort(rows)]]
    return [tuple(np.flatnonzero(owner == mode).tolist()) for mode in free]
