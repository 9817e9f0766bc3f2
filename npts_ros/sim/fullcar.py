"""The ambulance as a full car (bounce, pitch, roll, four wheel hops) on two wheel tracks.

The 3-D counterpart of :mod:`npts_ros.sim.halfcar` (whose pitch-plane parameters it reuses,
split evenly between left and right), for ``synth --road 3d`` (docs/synth3d.md).
:func:`synthesize_floor_motion_3d` chains :mod:`npts_ros.sim.road3d` (two ISO 8608 tracks,
bumps, potholes, corners), :func:`npts_ros.sim.road.speed_profile` and this vehicle, and
returns the floor's six-channel motion at the stretcher.

Axes REP 103 (x forward, y left, z up); roll about +x (left side up positive), pitch about
+y (nose down positive). Relative to static equilibrium; gravity enters the body roll as
its pendulum moment and the IMUs through :mod:`npts_ros.sim.sensor`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import integrate, linalg, signal

from npts_ros.errors import ParameterError
from npts_ros.imu.gravity import STANDARD_GRAVITY_MPS2
from npts_ros.sim.halfcar import AMBULANCE_VAN, HalfCar, drive
from npts_ros.sim.road import (
    ISO8608_BAND_CYCLES_PER_M,
    SpeedEvent,
    checked_band,
    class_gd_n0_m3,
    positive_value,
)
from npts_ros.sim.road3d import Corner, RoadEvent, path_curvature, two_track_profiles
from npts_ros.sim.sensor import gravity_in_vehicle_frame

__all__ = ['AMBULANCE_VAN_3D', 'FULL_CAR_INPUTS', 'FloorMotion3D', 'FullCar',
           'simulate_full_car', 'synthesize_floor_motion_3d']

#: Names of the full-car inputs u, in order (m for the four roads, m/s^2).
FULL_CAR_INPUTS = ('road_front_left_m', 'road_front_right_m', 'road_rear_left_m',
                   'road_rear_right_m', 'longitudinal_acc', 'lateral_acc')
#: Largest steady lateral acceleration accepted (m/s^2): about what a loaded van's tyres
#: hold on dry asphalt (0.8 g); the linear model knows no grip limit.
MAX_LATERAL_ACC_MPS2 = 8.0
# Output rows of FullCar.state_space.
_OUT = ('floor_z_acc', 'roll_acc', 'pitch_acc', 'roll_rate', 'pitch_rate', 'roll_rad',
        'pitch_rad', 'floor_z_m')


@dataclass(frozen=True)
class FullCar:
    """Full-car vehicle model: body bounce, pitch and roll, four wheel hops.

    Generalised coordinates q = [z_b, theta, phi, z_fl, z_fr, z_rl, z_rr]: body vertical
    displacement at its centre of mass (m), pitch about the centre of mass (rad, nose down
    positive, as the half-car), roll about the roll axis (rad, left side up positive), and
    the four unsprung vertical displacements. Corner i at (x_i, y_i) (front x = a, rear
    x = -b, left y = +T/2, right y = -T/2) has the suspension deflection
    d_i = z_b - x_i theta + y_i phi - z_i and the tyre deflection z_i - r_i (r_i the road
    under it). Each corner has half its axle's spring, damper, tyre and unsprung mass of
    :attr:`pitch_plane`; an anti-roll bar of torsional stiffness k_arb per axle stores
    k_arb (phi - (z_l - z_r) / T)^2 / 2. The body rolls about a roll axis
    ``roll_arm_m`` = h_R below its centre of mass, so its roll inertia about that axis is
    I_x + m_b h_R^2 and gravity's pendulum moment m_b g h_R phi lowers the roll stiffness
    (kept: it is 7 % of it here). A lateral acceleration a_y of the vehicle (the path's
    v^2 kappa) loads the roll with +m_b h_R a_y (outward roll in a turn: a left turn rolls
    the right side down, +phi); a_x the pitch with -m_b h a_x (the half-car's). Inertial
    loads on the unsprung masses and tyre lateral compliance are left out.

    With equal tracks (r_fl = r_fr, r_rl = r_rr) and no a_y, roll is not excited and the
    bounce and pitch are the half-car's exactly (per-corner halves of its axles).

    Assumptions for roll (a Sprinter-class van ambulance; values typical, not measured):
    track T = 1.72 m front and rear, sprung roll inertia about its centre of mass
    2500 kg m^2 (a 3500 kg body about 2 m wide and 2.5 m high, its mass low), roll axis
    0.6 m below the body centre of mass (0.3 m below the floor), front anti-roll bar
    30 kN m/rad, none at the rear. Total roll stiffness, tyres in series, less gravity:
    274 kN m/rad, so 4.3 deg of roll per g of lateral acceleration (vans: 4-6 deg/g;
    Gillespie, Fundamentals of Vehicle Dynamics, SAE 1992, ch. 8) and a body roll mode
    near 1.4 Hz.
    """

    pitch_plane: HalfCar = field(default_factory=lambda: AMBULANCE_VAN)
    track_front_m: float = 1.72
    track_rear_m: float = 1.72
    roll_inertia_kgm2: float = 2500.0
    roll_arm_m: float = 0.6
    anti_roll_front_nm_per_rad: float = 30e3
    anti_roll_rear_nm_per_rad: float = 0.0

    def __post_init__(self) -> None:
        """Validate: positive geometry and inertia, anti-roll bars >= 0."""
        for name in ('track_front_m', 'track_rear_m', 'roll_inertia_kgm2', 'roll_arm_m'):
            positive_value(f'FullCar.{name}', getattr(self, name))
        for name in ('anti_roll_front_nm_per_rad', 'anti_roll_rear_nm_per_rad'):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value < 0.0:
                raise ParameterError(f'FullCar.{name}: expected a finite value >= 0, '
                                     f'got {value!r}')

    def corners(self) -> tuple[tuple[float, float], ...]:
        """Return (x_i, y_i) of the corners fl, fr, rl, rr (m from the centre of mass)."""
        a, b = self.pitch_plane.cg_to_front_axle_m, self.pitch_plane.cg_to_rear_axle_m
        tf, tr = self.track_front_m / 2.0, self.track_rear_m / 2.0
        return ((a, tf), (a, -tf), (-b, tr), (-b, -tr))

    def _corner_values(self, front: float, rear: float) -> NDArray[np.float64]:
        return np.array([front, front, rear, rear]) / 2.0

    def _suspension_gradients(self) -> NDArray[np.float64]:
        """Rows d(d_i)/dq of the four suspension deflections, (4, 7)."""
        rows = np.zeros((4, 7))
        for i, (x, y) in enumerate(self.corners()):
            rows[i, :3] = (1.0, -x, y)
            rows[i, 3 + i] = -1.0
        return rows

    def mass_matrix(self) -> NDArray[np.float64]:
        """Return M (7, 7) in kg and kg m^2 (roll inertia about the roll axis)."""
        car = self.pitch_plane
        roll = self.roll_inertia_kgm2 + car.sprung_mass_kg * self.roll_arm_m ** 2
        unsprung = self._corner_values(car.front_unsprung_mass_kg, car.rear_unsprung_mass_kg)
        return np.diag([car.sprung_mass_kg, car.pitch_inertia_kgm2, roll, *unsprung])

    def damping_matrix(self) -> NDArray[np.float64]:
        """Return C (7, 7) = sum c_i g_i g_i^T (SI)."""
        car = self.pitch_plane
        c = self._corner_values(car.front_damper_ns_per_m, car.rear_damper_ns_per_m)
        g = self._suspension_gradients()
        return g.T @ np.diag(c) @ g

    def stiffness_matrix(self) -> NDArray[np.float64]:
        """Return K (7, 7): springs, anti-roll bars, tyres, roll pendulum (SI)."""
        car = self.pitch_plane
        k = self._corner_values(car.front_spring_n_per_m, car.rear_spring_n_per_m)
        g = self._suspension_gradients()
        stiffness = g.T @ np.diag(k) @ g
        for bar, track, (left, right) in (
                (self.anti_roll_front_nm_per_rad, self.track_front_m, (3, 4)),
                (self.anti_roll_rear_nm_per_rad, self.track_rear_m, (5, 6))):
            twist = np.zeros(7)
            twist[2], twist[left], twist[right] = 1.0, -1.0 / track, 1.0 / track
            stiffness += bar * np.outer(twist, twist)
        tyres = self._corner_values(car.front_tyre_n_per_m, car.rear_tyre_n_per_m)
        stiffness[3:, 3:] += np.diag(tyres)
        stiffness[2, 2] -= car.sprung_mass_kg * STANDARD_GRAVITY_MPS2 * self.roll_arm_m
        return stiffness

    def input_matrix(self) -> NDArray[np.float64]:
        """Return F (7, 6): generalised forces per unit input :data:`FULL_CAR_INPUTS`."""
        car = self.pitch_plane
        forcing = np.zeros((7, 6))
        tyres = self._corner_values(car.front_tyre_n_per_m, car.rear_tyre_n_per_m)
        forcing[3:, :4] = np.diag(tyres)
        forcing[1, 4] = -car.sprung_mass_kg * car.pitch_arm_m
        forcing[2, 5] = car.sprung_mass_kg * self.roll_arm_m
        return forcing

    def undamped_frequencies_hz(self) -> NDArray[np.float64]:
        """Return sqrt(eig(K, M)) / 2 pi (Hz), ascending."""
        eigenvalues = linalg.eigh(self.stiffness_matrix(), self.mass_matrix(),
                                  eigvals_only=True)
        return np.sqrt(eigenvalues) / (2.0 * np.pi)

    def state_space(self, *, stretcher_x_m: float = -1.0,
                    stretcher_y_m: float = 0.0) -> signal.StateSpace:
        """Return x' = A x + B u, y = C x + D u; x = [q, q'], u :data:`FULL_CAR_INPUTS`.

        Outputs, at the floor point P (``stretcher_x_m`` ahead of and ``stretcher_y_m``
        left of the body centre of mass): z_P'' with z_P = z_b - x_P theta + y_P phi, roll
        and pitch accelerations, rates and angles, and z_P.
        """
        x_p, y_p = float(stretcher_x_m), float(stretcher_y_m)
        if not (np.isfinite(x_p) and np.isfinite(y_p)):
            raise ParameterError('stretcher_x_m, stretcher_y_m: expected finite values')
        mass = self.mass_matrix()
        a_matrix = np.block([[np.zeros((7, 7)), np.eye(7)],
                             [-linalg.solve(mass, self.stiffness_matrix()),
                              -linalg.solve(mass, self.damping_matrix())]])
        b_matrix = np.vstack([np.zeros((7, 6)), linalg.solve(mass, self.input_matrix())])
        point = np.zeros(14)
        point[:3] = (1.0, -x_p, y_p)
        c_matrix = np.zeros((len(_OUT), 14))
        d_matrix = np.zeros((len(_OUT), 6))
        c_matrix[0] = point[:7] @ a_matrix[7:]
        d_matrix[0] = point[:7] @ b_matrix[7:]
        c_matrix[1], d_matrix[1] = a_matrix[9], b_matrix[9]
        c_matrix[2], d_matrix[2] = a_matrix[8], b_matrix[8]
        c_matrix[3, 9] = c_matrix[4, 8] = c_matrix[5, 2] = c_matrix[6, 1] = 1.0
        c_matrix[7] = point
        return signal.StateSpace(a_matrix, b_matrix, c_matrix, d_matrix)


#: Typical loaded van-based ambulance in three dimensions (see :class:`FullCar`).
AMBULANCE_VAN_3D = FullCar()


@dataclass(frozen=True)
class FloorMotion3D:
    """Six-channel motion of the floor at the stretcher, REP 103 body axes, no gravity.

    :ivar t_s: sample times (s), uniform.
    :ivar linear_acc: (n, 3) floor acceleration [x'', y'', z''] (m/s^2).
    :ivar angular_velocity: (n, 3) floor rates [roll, pitch, yaw] (rad/s).
    :ivar roll_rad: body roll angle (rad, left side up positive).
    :ivar pitch_rad: body pitch angle (rad, nose down positive).
    :ivar floor_z_m: floor vertical displacement (m) from static equilibrium.
    :ivar road_m: (n, 4) road under the tyres fl, fr, rl, rr (m).
    :ivar speed_mps: vehicle speed (m/s).
    :ivar curvature_per_m: path curvature (1/m, left positive).
    """

    t_s: NDArray[np.float64]
    linear_acc: NDArray[np.float64]
    angular_velocity: NDArray[np.float64]
    roll_rad: NDArray[np.float64]
    pitch_rad: NDArray[np.float64]
    floor_z_m: NDArray[np.float64]
    road_m: NDArray[np.float64]
    speed_mps: NDArray[np.float64]
    curvature_per_m: NDArray[np.float64]

    @property
    def floor_z_acc(self) -> NDArray[np.float64]:
        """Floor vertical acceleration (m/s^2)."""
        return self.linear_acc[:, 2]

    @property
    def floor_pitch_rate(self) -> NDArray[np.float64]:
        """Floor pitch rate (rad/s)."""
        return self.angular_velocity[:, 1]

    @property
    def floor_x_acc(self) -> NDArray[np.float64]:
        """Floor surge acceleration (m/s^2)."""
        return self.linear_acc[:, 0]

    def specific_force_minus_rest(self) -> NDArray[np.float64]:
        """(n, 3) what a level-mounted floor IMU reads minus its rest reading [0, 0, g]:
        a - g_v(roll, pitch) - [0, 0, g] (m/s^2; :mod:`npts_ros.sim.sensor`'s gravity)."""
        return (self.linear_acc - gravity_in_vehicle_frame(self.roll_rad, self.pitch_rad)
                - np.array([0.0, 0.0, STANDARD_GRAVITY_MPS2]))


def simulate_full_car(t_s: ArrayLike, inputs: ArrayLike, *, vehicle: FullCar,
                      stretcher_x_m: float, stretcher_y_m: float
                      ) -> NDArray[np.float64]:
    """lsim of :meth:`FullCar.state_space` from the static equilibrium of ``inputs[0]``;
    returns its outputs (n, 8)."""
    system = vehicle.state_space(stretcher_x_m=stretcher_x_m, stretcher_y_m=stretcher_y_m)
    u = np.asarray(inputs, dtype=float)
    t = np.asarray(t_s, dtype=float)
    x0 = -linalg.solve(system.A, system.B @ u[0])
    _, y, _ = signal.lsim(system, u, t - t[0], X0=x0)
    return y


def synthesize_floor_motion_3d(
    *,
    duration_s: float,
    fs: float,
    road_class: str | None = 'C',
    speed_kmh: float = 70.0,
    seed: int | np.random.Generator = 0,
    vehicle: FullCar = AMBULANCE_VAN_3D,
    stretcher_x_m: float = -1.0,
    stretcher_y_m: float = 0.0,
    floor_below_cg_m: float = 0.3,
    events: Sequence[SpeedEvent] = (),
    surge_rms_mps2: float = 0.0,
    corners: Sequence[Corner] = (),
    road_events: Sequence[RoadEvent] = (),
    band_cycles_per_m: tuple[float, float] = ISO8608_BAND_CYCLES_PER_M,
) -> FloorMotion3D:
    """Floor motion on a 3-D road: two tracks, events, corners, full car (module doc).

    As :func:`npts_ros.sim.halfcar.synthesize_floor_motion` (4 s run-in, band capped at
    0.4 fs / v_max, one Generator: road then surge), plus: the tracks are
    :func:`~npts_ros.sim.road3d.two_track_profiles` (left under the left wheels), zero for
    ``road_class`` None (a smooth road, for the events alone); each
    :class:`~npts_ros.sim.road3d.RoadEvent` is added to its tracks, placed where the front
    wheels are at its time; the path curvature kappa(t) gives the lateral acceleration
    a_y = v^2 kappa and the yaw rate v kappa (no tyre side slip). The floor point P, at
    (x_P, y_P) from the body centre of mass and ``floor_below_cg_m`` below it, moves
    rigidly with the body: x'' = a_x - d theta'' - x_P (v kappa)^2,
    y'' = a_y - e phi'' + x_P (v kappa)' (e = roll_arm_m - d, its height above the roll
    axis), z'' = z_P''.
    """
    if road_class is not None:
        class_gd_n0_m3(road_class)
    checked_band(band_cycles_per_m)
    trip = drive(duration_s, fs, seed=seed, speed_kmh=speed_kmh, events=events,
                 surge_rms_mps2=surge_rms_mps2)
    duration, rate, t, n_run_in = float(duration_s), trip.fs, trip.t_s, trip.n_run_in
    speed, acceleration = trip.speed_mps, trip.acceleration_mps2
    distance = integrate.cumulative_trapezoid(speed, t, initial=0.0)
    wheelbase = vehicle.pitch_plane.wheelbase_m
    front, rear = distance + wheelbase, distance
    road = np.zeros((t.size, 4))          # fl, fr, rl, rr
    if road_class is not None:
        low, high = trip.road_band(band_cycles_per_m)
        track = 0.5 * (vehicle.track_front_m + vehicle.track_rear_m)
        left, right = two_track_profiles(
            road_class=road_class, length_m=front[-1] + 1.0, track_m=track,
            seed=trip.road_seed, band_cycles_per_m=(low, high))
        road += np.column_stack([left.at(front), right.at(front), left.at(rear),
                                 right.at(rear)])
    for event in road_events:
        _check_event(event, duration, rate, speed, float(front[-1] - front[n_run_in]))
        start = (float(np.interp(event.time_s, t, front)) if event.distance_m is None
                 else float(front[n_run_in]) + event.distance_m)
        for column, (position, side) in enumerate(
                ((front, 'left'), (front, 'right'), (rear, 'left'), (rear, 'right'))):
            if event.on(side):
                road[:, column] += event.elevation(position - start)
    kappa = path_curvature(t, corners)
    lateral = speed ** 2 * kappa
    if np.abs(lateral).max() > MAX_LATERAL_ACC_MPS2:
        k = int(np.argmax(np.abs(lateral)))
        raise ParameterError(
            f'corner: {abs(lateral[k]):.3g} m/s^2 lateral acceleration (v^2 / R at '
            f'{3.6 * speed[k]:.3g} km/h, R = {1 / abs(kappa[k]):.3g} m) is beyond the tyres\' '
            f'grip; expected <= {MAX_LATERAL_ACC_MPS2:g} m/s^2 (a larger radius or a lower '
            'speed)')
    yaw_rate = speed * kappa
    yaw_acc = np.gradient(yaw_rate, t)
    inputs = np.column_stack([road, acceleration, lateral])
    y = simulate_full_car(t, inputs, vehicle=vehicle, stretcher_x_m=stretcher_x_m,
                          stretcher_y_m=stretcher_y_m)
    depth = float(floor_below_cg_m)
    above_roll_axis = vehicle.roll_arm_m - depth
    x_acc = acceleration - depth * y[:, 2] - stretcher_x_m * yaw_rate ** 2
    y_acc = lateral - above_roll_axis * y[:, 1] + stretcher_x_m * yaw_acc
    keep = slice(n_run_in, None)
    return FloorMotion3D(
        t_s=t[keep] - t[n_run_in],
        linear_acc=np.column_stack([x_acc, y_acc, y[:, 0]])[keep],
        angular_velocity=np.column_stack([y[:, 3], y[:, 4], yaw_rate])[keep],
        roll_rad=y[keep, 5], pitch_rad=y[keep, 6], floor_z_m=y[keep, 7],
        road_m=road[keep], speed_mps=speed[keep], curvature_per_m=kappa[keep])


def _check_event(event: RoadEvent, duration_s: float, fs: float,
                 speed_mps: NDArray[np.float64], travelled_m: float) -> None:
    """Refuse an event outside the record or too short to be sampled (4 samples)."""
    if event.distance_m is None and not 0.0 <= event.time_s <= duration_s:
        raise ParameterError(f'road event at {event.time_s:g} s: expected a time within the '
                             f'record, 0..{duration_s:g} s')
    if event.distance_m is not None and not 0.0 <= event.distance_m <= travelled_m:
        raise ParameterError(f'road event at {event.distance_m:g} m: expected a distance '
                             f'within the record, 0..{travelled_m:.4g} m')
    passing_s = event.length_m / float(speed_mps.max())
    if passing_s < 4.0 / fs:
        raise ParameterError(
            f'road event of length {event.length_m:g} m: a wheel crosses it in '
            f'{passing_s * 1e3:.3g} ms at {3.6 * speed_mps.max():.3g} km/h, fewer than 4 '
            f'samples at {fs:g} Hz; expected a length >= {4.0 / fs * speed_mps.max():.3g} m')
