"""Floor motion of an ambulance on a rough road: ISO 8608 profile through a half-car.

This is the physical source of the synthetic floor IMU data (``python -m npts_ros synth``).
Three steps, each a function:

1. :func:`road_profile` draws a random longitudinal road profile whose displacement PSD is
   the ISO 8608:2016 fitted one, Gd(n) = Gd(n0) (n / n0)^-w with n0 = 0.1 cycles/m and
   w = 2, for a roughness class A..H (the classification of its informative annex).
2. :func:`speed_profile` gives the vehicle speed and longitudinal acceleration: a constant
   cruise speed, optional smooth :class:`SpeedEvent` s (gentle braking, acceleration) and an
   optional low-frequency random surge (throttle and traffic modulation).
3. :mod:`npts_ros.sim.halfcar` drives a half-car with the road under the front and rear
   tyres and the longitudinal acceleration (:func:`~npts_ros.sim.halfcar.synthesize_floor_motion`
   chains the three).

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
from scipy import fft, integrate, interpolate, signal

from npts_ros.errors import InputError, ParameterError

__all__ = [
    'ISO8608_BAND_CYCLES_PER_M',
    'ISO8608_GD_N0_M3',
    'ISO8608_N0_CYCLES_PER_M',
    'ISO8608_WAVINESS',
    'RoadProfile',
    'SpeedEvent',
    'iso8608_psd',
    'road_profile',
    'speed_profile',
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
MAX_FRACTION_OF_FS = 0.4
# Grid points per shortest wavelength of the road profile (cubic spline interpolation).
_POINTS_PER_WAVELENGTH = 10
# Simulated time before t = 0 so that the start transient has decayed (s).
RUN_IN_S = 4.0


def class_gd_n0_m3(road_class: str) -> float:
    """Return Gd(n0) (m^3) of an ISO 8608 class letter, validating it."""
    key = str(road_class).strip().upper()
    if key not in ISO8608_GD_N0_M3:
        classes = ', '.join(ISO8608_GD_N0_M3)
        raise ParameterError(f'road_class: expected one of {classes}, got {road_class!r}')
    return ISO8608_GD_N0_M3[key]


def positive_value(name: str, value: float) -> float:
    """Return ``value`` as float if finite and > 0, else raise ParameterError."""
    number = float(value)
    if not np.isfinite(number) or number <= 0.0:
        raise ParameterError(f'{name}: expected a finite value > 0, got {value!r}')
    return number


def checked_band(band_cycles_per_m: tuple[float, float]) -> tuple[float, float]:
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


def uniform_times(t_s: ArrayLike) -> NDArray[np.float64]:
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
    gd_n0 = class_gd_n0_m3(road_class)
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
    class_gd_n0_m3(road_class)
    length = positive_value('length_m', length_m)
    low, high = checked_band(band_cycles_per_m)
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
        positive_value('SpeedEvent.duration_s', self.duration_s)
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
    t = uniform_times(t_s)
    speed0 = positive_value('speed_kmh', speed_kmh) / 3.6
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
