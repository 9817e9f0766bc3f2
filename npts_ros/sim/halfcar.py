"""
The ambulance's floor on a road: a half-car (body bounce and pitch, front and rear wheel
hop) driven by the road under its tyres and the longitudinal acceleration.

:func:`simulate_floor_motion` returns the motion of the floor at the stretcher location as
a :class:`FloorMotion`; :func:`synthesize_floor_motion` chains the road profile and speed
profile of :mod:`npts_ros.sim.road` with it. Axes are REP 103 body axes of the vehicle
(x forward, y left, z up; pitch about +y, nose down positive): a body point at x (m ahead
of the sprung centre of mass) and z (m above it) moves by dz = -x theta and dx = z theta.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import integrate, linalg, signal

from npts_ros.errors import InputError, ParameterError
from npts_ros.sim.road import (
    ISO8608_BAND_CYCLES_PER_M,
    MAX_FRACTION_OF_FS,
    RUN_IN_S,
    SpeedEvent,
    checked_band,
    class_gd_n0_m3,
    positive_value,
    road_profile,
    speed_profile,
    uniform_times,
)

HALF_CAR_INPUTS = ('road_front_m', 'road_rear_m', 'longitudinal_acc_mps2')
#: Names of the half-car states x, in order (m, rad, m, m and their rates).
HALF_CAR_STATES = (
    'body_z_m', 'body_pitch_rad', 'front_wheel_z_m', 'rear_wheel_z_m',
    'body_z_vel', 'body_pitch_rate', 'front_wheel_z_vel', 'rear_wheel_z_vel',
)
#: Names of the half-car outputs y, in order: floor vertical acceleration (m/s^2), floor
#: pitch rate (rad/s), floor surge acceleration (m/s^2), floor pitch angle (rad), floor
#: vertical displacement (m), all at the stretcher location, REP 103.
HALF_CAR_OUTPUTS = (
    'floor_z_acc', 'floor_pitch_rate', 'floor_x_acc', 'floor_pitch_rad', 'floor_z_m',
)


@dataclass(frozen=True)
class HalfCar:
    """Pitch-plane (half-car) vehicle model: body bounce and pitch, front and rear wheel hop.

    Generalised coordinates q = [z_b, theta, z_f, z_r]: body (sprung mass) vertical
    displacement at its centre of mass (m, up), body pitch (rad, REP 103: about +y,
    nose down positive), front and rear unsprung (axle) vertical displacements (m, up).
    The front axle is ``cg_to_front_axle_m`` = a ahead of the body centre of mass, the rear
    axle ``cg_to_rear_axle_m`` = b behind it. Suspension deflections (extension positive)
    are d_f = z_b - a theta - z_f and d_r = z_b + b theta - z_r; tyre deflections are
    e_f = z_f - r_f, e_r = z_r - r_r (r the road under each tyre). Potential energy
    V = (k_f d_f^2 + k_r d_r^2 + kt_f e_f^2 + kt_r e_r^2) / 2, dissipation
    D = (c_f d_f'^2 + c_r d_r'^2) / 2 (tyre damping neglected, as usual), kinetic energy
    T = (m_b z_b'^2 + I theta'^2 + m_f z_f'^2 + m_r z_r'^2) / 2. Lagrange's equations give
    M q'' + C q' + K q = F u with u = [r_f, r_r, a_x]: the road enters through the tyre
    springs, and a longitudinal acceleration a_x of the vehicle loads the body with the
    pitch moment -m_b h a_x about +y (h = ``pitch_arm_m``, the height of the body centre
    of mass above the level where the tyre forces act; anti-dive/anti-squat geometry
    neglected), so braking (a_x < 0) pitches the nose down (theta > 0).

    Defaults are typical of a loaded van-based ambulance (e.g. a 3.5-5 t Mercedes-Benz
    Sprinter or Ford Transit chassis; values typical, not of one vehicle): sprung mass
    3500 kg, wheelbase 3.665 m (Sprinter medium wheelbase) with 60 % of the sprung mass on
    the rear axle, pitch inertia ~ m_b a b (dynamic index k^2 / (a b) ~ 1, as for most road
    vehicles; Gillespie, Fundamentals of Vehicle Dynamics, SAE 1992, ch. 5), light-truck
    tyres ~ 350 kN/m each (two front, four rear), axle masses 175 kg / 330 kg. They give
    undamped modes of about 1.55 and 1.70 Hz (body: front-end and rear-end bounce/pitch)
    and 10.8 and 11.2 Hz (front and rear wheel hop), damping ratios ~ 0.19 (body) and
    ~ 0.33 (wheel hop), in line
    with the ~2 Hz and ~10 Hz content of measured ambulance floors (the paper's road data
    peak near 2 and 9 Hz).
    """

    sprung_mass_kg: float = 3500.0
    pitch_inertia_kgm2: float = 11000.0
    cg_to_front_axle_m: float = 2.199
    cg_to_rear_axle_m: float = 1.466
    front_unsprung_mass_kg: float = 175.0
    rear_unsprung_mass_kg: float = 330.0
    front_spring_n_per_m: float = 165e3
    rear_spring_n_per_m: float = 300e3
    front_damper_ns_per_m: float = 8000.0
    rear_damper_ns_per_m: float = 13000.0
    front_tyre_n_per_m: float = 700e3
    rear_tyre_n_per_m: float = 1.2e6
    pitch_arm_m: float = 1.0

    def __post_init__(self) -> None:
        """Validate that every parameter is finite and > 0."""
        for name, value in self.__dict__.items():
            positive_value(f'HalfCar.{name}', value)

    @property
    def wheelbase_m(self) -> float:
        """Wheelbase a + b (m)."""
        return self.cg_to_front_axle_m + self.cg_to_rear_axle_m

    def _gradients(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return d(d_f)/dq and d(d_r)/dq (suspension deflection gradients)."""
        a, b = self.cg_to_front_axle_m, self.cg_to_rear_axle_m
        return np.array([1.0, -a, -1.0, 0.0]), np.array([1.0, b, 0.0, -1.0])

    def mass_matrix(self) -> NDArray[np.float64]:
        """Return M (4, 4): diag(m_b, I, m_f, m_r) in kg and kg m^2."""
        return np.diag([self.sprung_mass_kg, self.pitch_inertia_kgm2,
                        self.front_unsprung_mass_kg, self.rear_unsprung_mass_kg])

    def damping_matrix(self) -> NDArray[np.float64]:
        """Return C (4, 4) = c_f g_f g_f^T + c_r g_r g_r^T (SI), g the deflection gradients."""
        g_f, g_r = self._gradients()
        return (self.front_damper_ns_per_m * np.outer(g_f, g_f)
                + self.rear_damper_ns_per_m * np.outer(g_r, g_r))

    def stiffness_matrix(self) -> NDArray[np.float64]:
        """Return K (4, 4): suspension springs as in C plus the tyres on z_f, z_r (SI)."""
        g_f, g_r = self._gradients()
        return (self.front_spring_n_per_m * np.outer(g_f, g_f)
                + self.rear_spring_n_per_m * np.outer(g_r, g_r)
                + np.diag([0.0, 0.0, self.front_tyre_n_per_m, self.rear_tyre_n_per_m]))

    def input_matrix(self) -> NDArray[np.float64]:
        """Return F (4, 3): generalised forces per unit input u = [r_f, r_r, a_x] (SI)."""
        forcing = np.zeros((4, 3))
        forcing[2, 0] = self.front_tyre_n_per_m
        forcing[3, 1] = self.rear_tyre_n_per_m
        forcing[1, 2] = -self.sprung_mass_kg * self.pitch_arm_m
        return forcing

    def undamped_frequencies_hz(self) -> NDArray[np.float64]:
        """Return the undamped natural frequencies sqrt(eig(K, M)) / 2 pi (Hz), ascending."""
        eigenvalues = linalg.eigh(self.stiffness_matrix(), self.mass_matrix(),
                                  eigvals_only=True)
        return np.sqrt(eigenvalues) / (2.0 * np.pi)

    def state_space(
        self,
        *,
        stretcher_x_m: float = -1.0,
        floor_below_cg_m: float = 0.3,
    ) -> signal.StateSpace:
        """Return the continuous LTI system x' = A x + B u, y = C x + D u.

        States :data:`HALF_CAR_STATES` (x = [q, q']), inputs :data:`HALF_CAR_INPUTS`,
        outputs :data:`HALF_CAR_OUTPUTS` at the floor point P at ``stretcher_x_m`` forward
        of the body centre of mass and ``floor_below_cg_m`` below it:
        z_P = z_b - x_P theta, so z_P'' = z_b'' - x_P theta''; the floor's surge
        acceleration is a_x + z_P theta'' with z_P = -floor_below_cg_m (the body rotates
        about its centre of mass; small angles). Pitch rate and angle are the body's.

        :param stretcher_x_m: longitudinal position of the stretcher (m, + forward of the
            body centre of mass; the default is just ahead of the rear axle).
        :param floor_below_cg_m: height of the body centre of mass above the floor (m).
        """
        x_p = float(stretcher_x_m)
        depth = float(floor_below_cg_m)
        if not (np.isfinite(x_p) and np.isfinite(depth)):
            raise ParameterError('stretcher_x_m, floor_below_cg_m: expected finite values')
        mass = self.mass_matrix()
        m_inv_k = linalg.solve(mass, self.stiffness_matrix())
        m_inv_c = linalg.solve(mass, self.damping_matrix())
        m_inv_f = linalg.solve(mass, self.input_matrix())
        a_matrix = np.block([[np.zeros((4, 4)), np.eye(4)], [-m_inv_k, -m_inv_c]])
        b_matrix = np.vstack([np.zeros((4, 3)), m_inv_f])
        z_acc = a_matrix[4] - x_p * a_matrix[5], b_matrix[4] - x_p * b_matrix[5]
        x_acc = -depth * a_matrix[5], -depth * b_matrix[5] + np.array([0.0, 0.0, 1.0])
        c_matrix = np.zeros((5, 8))
        d_matrix = np.zeros((5, 3))
        c_matrix[0], d_matrix[0] = z_acc
        c_matrix[1, 5] = 1.0
        c_matrix[2], d_matrix[2] = x_acc
        c_matrix[3, 1] = 1.0
        c_matrix[4, 0], c_matrix[4, 1] = 1.0, -x_p
        return signal.StateSpace(a_matrix, b_matrix, c_matrix, d_matrix)


#: Typical loaded van-based ambulance (see :class:`HalfCar`).
AMBULANCE_VAN = HalfCar()


@dataclass(frozen=True)
class FloorMotion:
    """Motion of the vehicle floor at the stretcher, REP 103 body axes, SI, no gravity.

    :ivar t_s: sample times (s), uniform.
    :ivar floor_z_acc: floor vertical acceleration z'' (m/s^2, up positive).
    :ivar floor_pitch_rate: floor pitch rate theta' (rad/s, about +y: nose down positive).
    :ivar floor_x_acc: floor surge acceleration x'' (m/s^2, forward positive).
    :ivar floor_pitch_rad: floor pitch angle theta (rad, nose down positive), relative to
        the static attitude; a sensor model needs it for the tilt of gravity.
    :ivar floor_z_m: floor vertical displacement (m) from static equilibrium.
    :ivar road_front_m: road elevation under the front tyre (m).
    :ivar road_rear_m: road elevation under the rear tyre (m).
    :ivar speed_mps: vehicle speed (m/s), when known.
    """

    t_s: NDArray[np.float64]
    floor_z_acc: NDArray[np.float64]
    floor_pitch_rate: NDArray[np.float64]
    floor_x_acc: NDArray[np.float64]
    floor_pitch_rad: NDArray[np.float64]
    floor_z_m: NDArray[np.float64]
    road_front_m: NDArray[np.float64]
    road_rear_m: NDArray[np.float64]
    speed_mps: NDArray[np.float64] | None = None

    @property
    def fs(self) -> float:
        """Sample rate (Hz)."""
        return float(1.0 / (self.t_s[1] - self.t_s[0]))

    def linear_acceleration(self) -> NDArray[np.float64]:
        """Return (n, 3) floor linear acceleration [x'', 0, z''] (m/s^2, REP 103)."""
        zeros = np.zeros_like(self.floor_z_acc)
        return np.column_stack([self.floor_x_acc, zeros, self.floor_z_acc])

    def angular_velocity(self) -> NDArray[np.float64]:
        """Return (n, 3) floor angular velocity [0, theta', 0] (rad/s, REP 103)."""
        zeros = np.zeros_like(self.floor_pitch_rate)
        return np.column_stack([zeros, self.floor_pitch_rate, zeros])


def simulate_floor_motion(
    t_s: ArrayLike,
    road_front_m: ArrayLike,
    road_rear_m: ArrayLike,
    *,
    longitudinal_acc_mps2: ArrayLike | None = None,
    vehicle: HalfCar = AMBULANCE_VAN,
    stretcher_x_m: float = -1.0,
    floor_below_cg_m: float = 0.3,
) -> FloorMotion:
    """Simulate the half-car for given tyre inputs and return the floor motion.

    Integrates :meth:`HalfCar.state_space` with scipy.signal.lsim (exact for inputs that
    are linear between samples), starting from the static equilibrium of the first input
    sample (x0 = -A^-1 B u[0]), so a flat start has no transient.

    :param t_s: uniformly sampled times (s).
    :param road_front_m: road elevation under the front tyre at ``t_s`` (m).
    :param road_rear_m: road elevation under the rear tyre at ``t_s`` (m).
    :param longitudinal_acc_mps2: vehicle longitudinal acceleration (m/s^2, forward
        positive); zero if omitted.
    :param vehicle: half-car parameters.
    :param stretcher_x_m: stretcher position forward of the body centre of mass (m).
    :param floor_below_cg_m: height of the body centre of mass above the floor (m).
    """
    t = uniform_times(t_s)
    columns = [road_front_m, road_rear_m,
               np.zeros_like(t) if longitudinal_acc_mps2 is None else longitudinal_acc_mps2]
    inputs = np.empty((t.size, 3))
    for k, (name, column) in enumerate(zip(HALF_CAR_INPUTS, columns)):
        values = np.asarray(column, dtype=float)
        if values.shape != t.shape or not np.all(np.isfinite(values)):
            raise InputError(
                f'{name}: expected {t.size} finite values like t_s, got shape {values.shape}')
        inputs[:, k] = values
    system = vehicle.state_space(stretcher_x_m=stretcher_x_m,
                                 floor_below_cg_m=floor_below_cg_m)
    x0 = -linalg.solve(system.A, system.B @ inputs[0])
    _, y, _ = signal.lsim(system, inputs, t - t[0], X0=x0)
    return FloorMotion(
        t_s=t,
        floor_z_acc=y[:, 0],
        floor_pitch_rate=y[:, 1],
        floor_x_acc=y[:, 2],
        floor_pitch_rad=y[:, 3],
        floor_z_m=y[:, 4],
        road_front_m=inputs[:, 0],
        road_rear_m=inputs[:, 1],
    )


@dataclass(frozen=True)
class Drive:
    """
    The drive a floor-motion synthesis starts from (half car and full car alike).

    ``t_s`` runs from ``-RUN_IN_S`` (``n_run_in`` samples, so the output starts in steady
    state) over the output's samples at ``fs``; ``speed_mps`` and ``acceleration_mps2`` are
    :func:`~npts_ros.sim.road.speed_profile`'s. One numpy Generator seeded with ``seed`` is
    split into ``road_seed`` (the road phases) and the surge noise's seed, in that order, so
    the whole synthesis is a deterministic function of its arguments.
    """

    t_s: NDArray[np.float64]
    n_run_in: int
    fs: float
    road_seed: np.random.Generator
    speed_mps: NDArray[np.float64]
    acceleration_mps2: NDArray[np.float64]

    def road_band(self, band_cycles_per_m: tuple[float, float]) -> tuple[float, float]:
        """``band_cycles_per_m`` with its top capped at 0.4 fs / v_max, so the tyre inputs
        are not aliased at the sample rate (cycles/m).

        :raises ParameterError: the band is invalid, or ``fs`` leaves nothing of it.
        """
        low, high = checked_band(band_cycles_per_m)
        top = float(self.speed_mps.max())
        high = min(high, MAX_FRACTION_OF_FS * self.fs / top)
        if high <= low:
            raise ParameterError(
                f'fs: {self.fs:g} Hz is too low for road content above {low:g} cycles/m at '
                f'{3.6 * top:.1f} km/h; expected fs > {low * top / 0.4:g} Hz')
        return low, high


def drive(duration_s: float, fs: float, *, seed: int | np.random.Generator | None,
          speed_kmh: float, events: Sequence[SpeedEvent] = (),
          surge_rms_mps2: float = 0.0) -> Drive:
    """
    The time grid with its run-in, the seeds and the speed profile of a synthesis (:class:`Drive`).

    :param duration_s: duration of the output (s).
    :param fs: sample rate (Hz).
    :raises ParameterError: a duration or rate that is not positive, or under 2 samples.
    """
    duration = positive_value('duration_s', duration_s)
    rate = positive_value('fs', fs)
    rng = np.random.default_rng(seed)
    n_run_in = int(np.ceil(RUN_IN_S * rate))
    n_out = int(round(duration * rate))
    if n_out < 2:
        raise ParameterError(f'duration_s: expected >= 2 samples at fs, got {n_out}')
    t = (np.arange(n_run_in + n_out) - n_run_in) / rate
    road_seed, surge_seed = rng.spawn(2)
    speed, acceleration = speed_profile(
        t, speed_kmh=speed_kmh, events=events, surge_rms_mps2=surge_rms_mps2,
        seed=surge_seed)
    return Drive(t, n_run_in, rate, road_seed, speed, acceleration)


def synthesize_floor_motion(
    *,
    duration_s: float,
    fs: float,
    road_class: str = 'C',
    speed_kmh: float = 70.0,
    seed: int | np.random.Generator = 0,
    vehicle: HalfCar = AMBULANCE_VAN,
    stretcher_x_m: float = -1.0,
    floor_below_cg_m: float = 0.3,
    events: Sequence[SpeedEvent] = (),
    surge_rms_mps2: float = 0.0,
    band_cycles_per_m: tuple[float, float] = ISO8608_BAND_CYCLES_PER_M,
) -> FloorMotion:
    """Return realistic floor motion: ISO 8608 road, speed profile, half-car (module doc).

    The vehicle runs for 4 s before t = 0 so the output starts in steady state. The road
    band is capped at 0.4 fs / v_max (v_max the highest speed) so the tyre inputs are not
    aliased at the sample rate. One numpy Generator seeded with ``seed`` draws the road
    phases first, then the surge noise, so the output is a deterministic function of the
    arguments.

    :param duration_s: duration of the output (s).
    :param fs: sample rate (Hz).
    :param road_class: ISO 8608 class 'A'..'H'.
    :param speed_kmh: cruise speed (km/h) at t = 0 (and before).
    :param seed: seed or numpy Generator.
    :param vehicle: half-car parameters.
    :param stretcher_x_m: stretcher position forward of the body centre of mass (m).
    :param floor_below_cg_m: height of the body centre of mass above the floor (m).
    :param events: speed events (their start times on the output clock).
    :param surge_rms_mps2: r.m.s. of the random surge acceleration (m/s^2).
    :param band_cycles_per_m: spatial band of the road profile (cycles/m).
    :return: floor motion at ``duration_s * fs`` samples from t = 0, with ``speed_mps``.
    """
    class_gd_n0_m3(road_class)
    trip = drive(duration_s, fs, seed=seed, speed_kmh=speed_kmh, events=events,
                 surge_rms_mps2=surge_rms_mps2)
    low, high = trip.road_band(band_cycles_per_m)
    t, n_run_in, speed = trip.t_s, trip.n_run_in, trip.speed_mps
    distance = integrate.cumulative_trapezoid(speed, t, initial=0.0)
    wheelbase = vehicle.wheelbase_m
    profile = road_profile(
        road_class=road_class, length_m=distance[-1] + wheelbase + 1.0, seed=trip.road_seed,
        band_cycles_per_m=(low, high))
    motion = simulate_floor_motion(
        t, profile.at(distance + wheelbase), profile.at(distance),
        longitudinal_acc_mps2=trip.acceleration_mps2, vehicle=vehicle,
        stretcher_x_m=stretcher_x_m, floor_below_cg_m=floor_below_cg_m)
    keep = slice(n_run_in, None)
    return FloorMotion(
        t_s=t[keep] - t[n_run_in],
        floor_z_acc=motion.floor_z_acc[keep],
        floor_pitch_rate=motion.floor_pitch_rate[keep],
        floor_x_acc=motion.floor_x_acc[keep],
        floor_pitch_rad=motion.floor_pitch_rad[keep],
        floor_z_m=motion.floor_z_m[keep],
        road_front_m=motion.road_front_m[keep],
        road_rear_m=motion.road_rear_m[keep],
        speed_mps=speed[keep],
    )
