"""Floor motion of an ambulance on a rough road: ISO 8608 profile through a half-car.

This is the physical source of the synthetic floor IMU data (``python -m npts_ros synth``).
Three steps, each a function:

1. :func:`road_profile` draws a random longitudinal road profile whose displacement PSD is
   the ISO 8608:2016 fitted one, Gd(n) = Gd(n0) (n / n0)^-w with n0 = 0.1 cycles/m and
   w = 2, for a roughness class A..H (the classification of its informative annex).
2. :func:`speed_profile` gives the vehicle speed and longitudinal acceleration: a constant
   cruise speed, optional smooth :class:`SpeedEvent` s (gentle braking, acceleration) and an
   optional low-frequency random surge (throttle and traffic modulation).
3. :func:`simulate_floor_motion` drives a :class:`HalfCar` (body bounce and pitch, front and
   rear wheel hop) with the road under the front and rear tyres and the longitudinal
   acceleration, and returns the motion of the floor at the stretcher location as a
   :class:`FloorMotion`. :func:`synthesize_floor_motion` chains the three.

Axes are REP 103 body axes of the vehicle: x forward, y left, z up. Pitch is the rotation
about +y, so a positive pitch angle is nose DOWN (the +x axis turns towards -z). A point of
the body at longitudinal position x (m, forward of the sprung centre of mass) and height z
(m, above it) moves by dz = -x theta vertically and dx = z theta longitudinally for a small
pitch angle theta. All quantities are SI and relative to static equilibrium (gravity is
not in the model; the sensor model :mod:`npts_ros.sim.sensor` adds it).

Road synthesis (why it is done this way): the profile is a sum of cosines at the spatial
frequencies n_j = j / X of a road of length X, with deterministic amplitudes
sqrt(2 Gd(n_j) dn) and independent uniform random phases (the spectral representation
used, e.g., by Agostinacchio, Ciampa and Olita, Eur. Transp. Res. Rev. 6 (2014) 267-275,
for ISO 8608 profiles), evaluated at once with an inverse real FFT on a uniform grid of
positions. The tyres then read the profile at their distance travelled: the front tyre at
s(t) + L, the rear tyre at s(t) (L the wheelbase), so the rear input is the front input
delayed by L / v at constant speed, and the delay follows the speed when it changes. The
profile is interpolated between grid points with a cubic spline (grid step 1/10 of the
shortest wavelength). Spatial content outside ``band_cycles_per_m`` is zero; the default
band 0.011..2.83 cycles/m is the range over which ISO 8608 classifies roads, and the upper
limit stands in for the tyre's enveloping (low-pass) effect. Temporal frequency is f = n v,
and the temporal PSD of a tyre input at constant speed is Gd(f / v) / v (m^2/Hz).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft, integrate, interpolate, linalg, signal

from npts_ros.errors import InputError, ParameterError

__all__ = [
    'AMBULANCE_VAN',
    'FloorMotion',
    'HALF_CAR_INPUTS',
    'HALF_CAR_OUTPUTS',
    'HALF_CAR_STATES',
    'HalfCar',
    'ISO8608_BAND_CYCLES_PER_M',
    'ISO8608_GD_N0_M3',
    'ISO8608_N0_CYCLES_PER_M',
    'ISO8608_WAVINESS',
    'RoadProfile',
    'SpeedEvent',
    'iso8608_psd',
    'road_profile',
    'simulate_floor_motion',
    'speed_profile',
    'synthesize_floor_motion',
]

#: Reference spatial frequency n0 of ISO 8608:2016 (cycles/m).
ISO8608_N0_CYCLES_PER_M = 0.1
#: Waviness exponent w of the ISO 8608:2016 fitted PSD (dimensionless).
ISO8608_WAVINESS = 2.0
#: Geometric mean of Gd(n0) per roughness class, m^3 (= m^2 / (cycles/m)).
#: Source: ISO 8608:2016, road roughness classification (informative annex; the same
#: table as ISO 8608:1995), column 'geometric mean': class A is 16e-6 m^3 (16 cm^3) and
#: each further class is 4 times the previous one; the class limits lie a factor 2 either
#: side of the geometric mean.
ISO8608_GD_N0_M3 = MappingProxyType({
    'A': 16e-6,
    'B': 64e-6,
    'C': 256e-6,
    'D': 1024e-6,
    'E': 4096e-6,
    'F': 16384e-6,
    'G': 65536e-6,
    'H': 262144e-6,
})
#: Spatial frequency range of the ISO 8608 classification (cycles/m): wavelengths from
#: about 90 m down to 0.35 m.
ISO8608_BAND_CYCLES_PER_M = (0.011, 2.83)

# The profile contains no temporal frequency above this fraction of the sample rate, so the
# sampled tyre inputs (linearly interpolated between samples by lsim) are not aliased.
_MAX_FRACTION_OF_FS = 0.4
# Grid points per shortest wavelength of the road profile (cubic spline interpolation).
_POINTS_PER_WAVELENGTH = 10
# Simulated time before t = 0 so that the start transient has decayed (s).
_RUN_IN_S = 4.0


def _road_class(road_class: str) -> float:
    """Return Gd(n0) (m^3) of an ISO 8608 class letter, validating it."""
    key = str(road_class).strip().upper()
    if key not in ISO8608_GD_N0_M3:
        classes = ', '.join(ISO8608_GD_N0_M3)
        raise ParameterError(f'road_class: expected one of {classes}, got {road_class!r}')
    return ISO8608_GD_N0_M3[key]


def _positive(name: str, value: float) -> float:
    """Return ``value`` as float if finite and > 0, else raise ParameterError."""
    number = float(value)
    if not np.isfinite(number) or number <= 0.0:
        raise ParameterError(f'{name}: expected a finite value > 0, got {value!r}')
    return number


def _band(band_cycles_per_m: tuple[float, float]) -> tuple[float, float]:
    """Validate a (low, high) spatial frequency band in cycles/m."""
    low, high = (float(v) for v in band_cycles_per_m)
    if not (np.isfinite(low) and np.isfinite(high) and 0.0 < low < high):
        raise ParameterError(
            f'band_cycles_per_m: expected 0 < low < high, got {band_cycles_per_m!r}')
    return low, high


def _fft_length(n_min: int) -> int:
    """Return an even FFT-friendly length >= n_min (scipy.fft.next_fast_len)."""
    length = fft.next_fast_len(max(n_min, 2), real=True)
    while length % 2:
        length = fft.next_fast_len(length + 1, real=True)
    return length


def _uniform_times(t_s: ArrayLike) -> NDArray[np.float64]:
    """Validate 1-D, finite, strictly increasing, uniformly spaced times (s)."""
    t = np.asarray(t_s, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise InputError(f't_s: expected a 1-D array of >= 2 times, got shape {t.shape}')
    step = np.diff(t)
    if not np.all(np.isfinite(t)) or np.any(step <= 0.0):
        raise InputError('t_s: expected finite, strictly increasing times')
    if not np.allclose(step, step[0], rtol=1e-6, atol=0.0):
        raise InputError(
            f't_s: expected uniform sampling, got steps from {step.min():g} to '
            f'{step.max():g} s')
    return t


def iso8608_psd(
    n_cycles_per_m: ArrayLike,
    road_class: str = 'C',
    *,
    waviness: float = ISO8608_WAVINESS,
) -> NDArray[np.float64]:
    """Return the ISO 8608 displacement PSD Gd(n) of a roughness class.

    Gd(n) = Gd(n0) (n / n0)^-w, n0 = 0.1 cycles/m (ISO 8608:2016 fitted PSD and road
    classification), one-sided, in m^3 = m^2 / (cycles/m).

    :param n_cycles_per_m: spatial frequencies n (cycles/m), > 0.
    :param road_class: ISO 8608 class letter 'A'..'H' (geometric mean of the class).
    :param waviness: exponent w (ISO 8608 fixes w = 2 for the classification).
    :return: Gd(n) in m^3, same shape as ``n_cycles_per_m``.
    """
    gd_n0 = _road_class(road_class)
    n = np.asarray(n_cycles_per_m, dtype=float)
    if np.any(~np.isfinite(n)) or np.any(n <= 0.0):
        raise ParameterError('n_cycles_per_m: expected finite spatial frequencies > 0')
    return gd_n0 * (n / ISO8608_N0_CYCLES_PER_M) ** (-float(waviness))


@dataclass(frozen=True)
class RoadProfile:
    """A longitudinal road profile on a uniform grid of positions.

    :ivar x_m: positions along the road (m), uniform, starting at 0.
    :ivar elevation_m: road elevation at ``x_m`` (m), zero mean.
    :ivar road_class: ISO 8608 class letter it was drawn from.
    """

    x_m: NDArray[np.float64]
    elevation_m: NDArray[np.float64]
    road_class: str

    @property
    def dx_m(self) -> float:
        """Grid step (m)."""
        return float(self.x_m[1] - self.x_m[0])

    def at(self, position_m: ArrayLike) -> NDArray[np.float64]:
        """Return the elevation (m) at arbitrary positions (cubic spline interpolation).

        :param position_m: positions (m) within [x_m[0], x_m[-1]].
        """
        x = np.asarray(position_m, dtype=float)
        if x.size and (x.min() < self.x_m[0] or x.max() > self.x_m[-1]):
            raise InputError(
                f'position_m: expected positions within [{self.x_m[0]:g}, '
                f'{self.x_m[-1]:g}] m, got [{x.min():g}, {x.max():g}] m')
        spline = interpolate.make_interp_spline(self.x_m, self.elevation_m, k=3)
        return np.asarray(spline(x), dtype=float)


def road_profile(
    *,
    road_class: str,
    length_m: float,
    seed: int | np.random.Generator,
    band_cycles_per_m: tuple[float, float] = ISO8608_BAND_CYCLES_PER_M,
    waviness: float = ISO8608_WAVINESS,
) -> RoadProfile:
    """Draw a random road profile with the ISO 8608 PSD of a class (spectral synthesis).

    h(x) = sum_j sqrt(2 Gd(n_j) dn) cos(2 pi n_j x + phi_j), n_j = j dn, dn = 1 / X, for
    n_j within the band, phi_j independent and uniform on [0, 2 pi) (module docstring).
    Its one-sided PSD is Gd(n) on the band, and its variance the integral of Gd over it.
    The profile is periodic with period X; nothing longer than X is ever read from it.

    :param road_class: ISO 8608 class letter 'A'..'H'.
    :param length_m: minimum length X of the profile (m); rounded up to an FFT-friendly
        number of grid points.
    :param seed: seed or numpy Generator (deterministic for a given seed).
    :param band_cycles_per_m: (low, high) spatial frequency band with content (cycles/m).
    :param waviness: ISO 8608 exponent w.
    :return: the profile on a uniform grid of step 1 / (10 high).
    """
    _road_class(road_class)
    length = _positive('length_m', length_m)
    low, high = _band(band_cycles_per_m)
    rng = np.random.default_rng(seed)
    dx = 1.0 / (_POINTS_PER_WAVELENGTH * high)
    n_points = _fft_length(int(np.ceil(length / dx)) + 1)
    dn = 1.0 / (n_points * dx)
    n = np.arange(n_points // 2 + 1) * dn
    in_band = (n >= low) & (n <= high)
    amplitude = np.zeros_like(n)
    amplitude[in_band] = np.sqrt(
        2.0 * iso8608_psd(n[in_band], road_class, waviness=waviness) * dn)
    phase = rng.uniform(0.0, 2.0 * np.pi, size=n.size)
    # irfft(c)[k] = sum_j A_j cos(2 pi j k / N + phi_j) for c_j = N A_j exp(i phi_j) / 2.
    spectrum = 0.5 * n_points * amplitude * np.exp(1j * phase)
    elevation = fft.irfft(spectrum, n=n_points)
    return RoadProfile(
        x_m=np.arange(n_points) * dx,
        elevation_m=elevation,
        road_class=str(road_class).strip().upper(),
    )


@dataclass(frozen=True)
class SpeedEvent:
    """A smooth speed change: a raised-cosine pulse of longitudinal acceleration.

    a(t) = (dv / T) (1 - cos(2 pi (t - t0) / T)) for t0 <= t <= t0 + T, else 0, so the
    speed changes by dv with zero jerk at both ends and a peak acceleration 2 dv / T.
    Gentle service braking of an ambulance is about 1-2 m/s^2 at the peak.

    :ivar start_s: start time t0 (s, same clock as the output, 0 = first sample).
    :ivar duration_s: duration T (s), > 0.
    :ivar delta_speed_kmh: speed change dv (km/h); negative for braking.
    """

    start_s: float
    duration_s: float
    delta_speed_kmh: float

    def __post_init__(self) -> None:
        """Validate the duration."""
        _positive('SpeedEvent.duration_s', self.duration_s)
        if not np.isfinite(self.start_s) or not np.isfinite(self.delta_speed_kmh):
            raise ParameterError(f'SpeedEvent: expected finite values, got {self!r}')

    def acceleration(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """Return the longitudinal acceleration (m/s^2) of this event at times ``t_s`` (s)."""
        t = np.asarray(t_s, dtype=float)
        tau = (t - self.start_s) / self.duration_s
        dv_mps = self.delta_speed_kmh / 3.6
        pulse = dv_mps / self.duration_s * (1.0 - np.cos(2.0 * np.pi * tau))
        return np.where((tau >= 0.0) & (tau <= 1.0), pulse, 0.0)


def speed_profile(
    t_s: ArrayLike,
    *,
    speed_kmh: float,
    events: Sequence[SpeedEvent] = (),
    surge_rms_mps2: float = 0.0,
    surge_band_hz: tuple[float, float] = (0.05, 0.5),
    seed: int | np.random.Generator = 0,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return vehicle speed (m/s) and longitudinal acceleration (m/s^2) at times ``t_s``.

    Acceleration = sum of the events' pulses + a random surge: Gaussian white noise through
    a 2nd-order Butterworth band-pass ``surge_band_hz`` (scipy.signal.butter, sosfilt),
    scaled to the r.m.s. ``surge_rms_mps2`` over the record. Speed = ``speed_kmh`` / 3.6 at
    t_s[0] plus the time integral of the acceleration (trapezoidal rule).

    :param t_s: uniformly sampled times (s).
    :param speed_kmh: speed at t_s[0] (km/h), > 0.
    :param events: speed events; the speed must stay >= 0 (no reversing).
    :param surge_rms_mps2: r.m.s. of the random surge acceleration (m/s^2), >= 0.
    :param surge_band_hz: (low, high) band of the random surge (Hz).
    :param seed: seed or numpy Generator for the surge noise.
    :return: (speed_mps, longitudinal_acc_mps2), each shaped like ``t_s``.
    """
    t = _uniform_times(t_s)
    speed0 = _positive('speed_kmh', speed_kmh) / 3.6
    acceleration = np.zeros_like(t)
    for event in events:
        acceleration += event.acceleration(t)
    surge_rms = float(surge_rms_mps2)
    if not np.isfinite(surge_rms) or surge_rms < 0.0:
        raise ParameterError(
            f'surge_rms_mps2: expected a finite value >= 0, got {surge_rms_mps2!r}')
    if surge_rms > 0.0:
        fs = 1.0 / (t[1] - t[0])
        low, high = (float(v) for v in surge_band_hz)
        if not 0.0 < low < high < 0.5 * fs:
            raise ParameterError(
                f'surge_band_hz: expected 0 < low < high < fs/2 = {0.5 * fs:g} Hz, '
                f'got {surge_band_hz!r}')
        sos = signal.butter(2, [low, high], btype='bandpass', fs=fs, output='sos')
        rng = np.random.default_rng(seed)
        run_in = int(np.ceil(10.0 / low * fs))
        noise = signal.sosfilt(sos, rng.standard_normal(t.size + run_in))[run_in:]
        acceleration += surge_rms * noise / np.sqrt(np.mean(noise ** 2))
    speed = speed0 + integrate.cumulative_trapezoid(acceleration, t, initial=0.0)
    if speed.min() < 0.0:
        k = int(np.argmin(speed))
        raise ParameterError(
            f'events: the speed must stay >= 0 km/h, got {3.6 * speed[k]:.2f} km/h '
            f'at t = {t[k]:.2f} s')
    return speed, acceleration


#: Names of the half-car inputs u, in order (SI: m, m, m/s^2).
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
            _positive(f'HalfCar.{name}', value)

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
    t = _uniform_times(t_s)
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
    duration = _positive('duration_s', duration_s)
    rate = _positive('fs', fs)
    _road_class(road_class)
    low, high = _band(band_cycles_per_m)
    rng = np.random.default_rng(seed)
    n_run_in = int(np.ceil(_RUN_IN_S * rate))
    n_out = int(round(duration * rate))
    if n_out < 2:
        raise ParameterError(f'duration_s: expected >= 2 samples at fs, got {n_out}')
    t = (np.arange(n_run_in + n_out) - n_run_in) / rate
    road_seed, surge_seed = rng.spawn(2)
    speed, acceleration = speed_profile(
        t, speed_kmh=speed_kmh, events=events, surge_rms_mps2=surge_rms_mps2,
        seed=surge_seed)
    high = min(high, _MAX_FRACTION_OF_FS * rate / speed.max())
    if high <= low:
        raise ParameterError(
            f'fs: {rate:g} Hz is too low for road content above {low:g} cycles/m at '
            f'{3.6 * speed.max():.1f} km/h; expected fs > {low * speed.max() / 0.4:g} Hz')
    distance = integrate.cumulative_trapezoid(speed, t, initial=0.0)
    wheelbase = vehicle.wheelbase_m
    profile = road_profile(
        road_class=road_class, length_m=distance[-1] + wheelbase + 1.0, seed=road_seed,
        band_cycles_per_m=(low, high))
    motion = simulate_floor_motion(
        t, profile.at(distance + wheelbase), profile.at(distance),
        longitudinal_acc_mps2=acceleration, vehicle=vehicle,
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
