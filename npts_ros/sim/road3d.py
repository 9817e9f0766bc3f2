"""Two wheel tracks of an ISO 8608 road, discrete bumps and potholes, and a cornering path.

The 3-D counterpart of :mod:`npts_ros.sim.road` (whose profile generation it reuses) for
``synth --road 3d`` (docs/synth3d.md):

1. :func:`two_track_profiles` draws the left and right wheel tracks, each with the ISO 8608
   PSD Gd(n) of a class, cross-correlated by the **isotropic-road coherence** of Dodds and
   Robson (C. J. Dodds and J. D. Robson, "The description of road surface roughness",
   J. Sound Vib. 31(2), 1973, 175-183): a road surface whose statistics do not depend on
   direction, with a longitudinal PSD ~ n^-w, has for w = 2 a two-dimensional spectrum
   ~ kappa^-3, and two parallel tracks a distance B apart have the real (zero-phase)
   cross-spectrum Gd(n) rho(n) with

       rho(n) = x K_1(x),   x = 2 pi n B      (:func:`isotropic_track_coherence`)

   (K_1 the modified Bessel function of the second kind; the integral
   int_0^inf cos(B k2) / (k1^2 + k2^2)^(3/2) dk2 = (B / k1) K_1(k1 B) over
   int_0^inf dk2 / (k1^2 + k2^2)^(3/2) = 1 / k1^2). rho -> 1 for long waves (both wheels
   ride the same hill), rho -> 0 for waves much shorter than the track. The
   magnitude-squared coherence that scipy.signal.coherence estimates is rho(n)^2. It is
   the ISO 8608 w = 2 case; Bogsjo (Vehicle Syst. Dyn. 45, 2007) compares it with
   measured roads (real roads are a little more coherent at long wavelengths).
   Synthesis: the right track's Fourier coefficients are rho c_L + sqrt(1 - rho^2) c_2,
   with c_L the left track's and c_2 those of an independent profile of the same class
   (both from :func:`npts_ros.sim.road.road_profile`), so each track keeps the PSD Gd(n)
   and their cross-spectrum is rho Gd.
2. :class:`RoadEvent`: a bump (``height_m`` > 0) or pothole (< 0) of length L on the left,
   right or both tracks, the haversine shape h(s) = H (1 - cos(2 pi s / L)) / 2 for
   0 <= s <= L (s the distance past its start), a standard test-track obstacle shape that
   also stands in for the tyre's enveloping of a sharp-edged pothole.
3. :class:`Corner`: a turn of radius R (left positive) entered and left with raised-cosine
   curvature transitions; :func:`path_curvature` gives kappa(t) (1/m, left positive), so
   the lateral (centripetal) acceleration is v^2 kappa and the yaw rate v kappa.

SI units throughout; REP 103 (x forward, y left, z up).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft, special

from npts_ros.errors import ParameterError
from npts_ros.sim.road import (
    ISO8608_BAND_CYCLES_PER_M,
    ISO8608_WAVINESS,
    RoadProfile,
    positive_value,
    road_profile,
)

__all__ = [
    'Corner',
    'RoadEvent',
    'TRACKS',
    'isotropic_track_coherence',
    'path_curvature',
    'two_track_profiles',
]

#: Which wheel track a :class:`RoadEvent` is on.
TRACKS = ('left', 'right', 'both')


def isotropic_track_coherence(n_cycles_per_m: ArrayLike, track_m: float) -> NDArray:
    """Return rho(n) = x K_1(x), x = 2 pi n B: the left/right coherence (module docstring).

    The normalised (real) cross-spectrum of two tracks ``track_m`` = B apart on an
    isotropic ISO 8608 road (w = 2; Dodds and Robson 1973); 1 at n = 0. The
    magnitude-squared coherence is its square.

    :param n_cycles_per_m: spatial frequencies (cycles/m), >= 0.
    :param track_m: distance between the wheel tracks (m), > 0.
    """
    track = positive_value('track_m', track_m)
    x = 2.0 * np.pi * np.asarray(n_cycles_per_m, dtype=float) * track
    with np.errstate(invalid='ignore'):
        rho = x * special.kv(1, x)
    return np.where(x > 0.0, rho, 1.0)


def two_track_profiles(
    *,
    road_class: str,
    length_m: float,
    track_m: float,
    seed: int | np.random.Generator,
    band_cycles_per_m: tuple[float, float] = ISO8608_BAND_CYCLES_PER_M,
    waviness: float = ISO8608_WAVINESS,
) -> tuple[RoadProfile, RoadProfile]:
    """Draw the left and right tracks (module docstring), deterministic for ``seed``.

    :param road_class: ISO 8608 class 'A'..'H'.
    :param length_m: minimum length of the profiles (m).
    :param track_m: track width B, the distance between the wheel tracks (m).
    :param seed: seed or numpy Generator (two independent profiles are drawn from it).
    :param band_cycles_per_m: spatial band with content (cycles/m).
    :param waviness: ISO 8608 exponent w (the coherence model is the w = 2 one).
    :return: (left, right) on the same grid.
    """
    left_seed, other_seed = np.random.default_rng(seed).spawn(2)
    kwargs = dict(road_class=road_class, length_m=length_m,
                  band_cycles_per_m=band_cycles_per_m, waviness=waviness)
    left = road_profile(seed=left_seed, **kwargs)
    other = road_profile(seed=other_seed, **kwargs)
    n_points = left.x_m.size
    n = np.fft.rfftfreq(n_points, d=left.dx_m)
    rho = isotropic_track_coherence(n, track_m)
    spectrum = (rho * fft.rfft(left.elevation_m)
                + np.sqrt(1.0 - rho ** 2) * fft.rfft(other.elevation_m))
    right = RoadProfile(x_m=left.x_m, elevation_m=fft.irfft(spectrum, n=n_points),
                        road_class=left.road_class)
    return left, right


@dataclass(frozen=True)
class RoadEvent:
    """A bump (``height_m`` > 0) or pothole (< 0): a haversine of length L on a track.

    Placed by time or by distance (exactly one of ``time_s``, ``distance_m``).

    :ivar height_m: height H (m); negative for a pothole of depth -H.
    :ivar length_m: length L along the road (m), > 0.
    :ivar track: 'left', 'right' or 'both'.
    :ivar time_s: when the front wheels reach its start (s, output clock).
    :ivar distance_m: its start's distance ahead of the front wheels at t = 0 (m), >= 0.
    """

    height_m: float
    length_m: float
    track: str = 'both'
    time_s: float | None = None
    distance_m: float | None = None

    def __post_init__(self) -> None:
        """Validate the event."""
        positive_value('RoadEvent.length_m', self.length_m)
        if (self.time_s is None) == (self.distance_m is None):
            raise ParameterError(f'RoadEvent: expected exactly one of time_s and distance_m, '
                                 f'got {self!r}')
        place = self.time_s if self.distance_m is None else self.distance_m
        if not (np.isfinite(place) and np.isfinite(self.height_m)):
            raise ParameterError(f'RoadEvent: expected finite values, got {self!r}')
        if self.track not in TRACKS:
            raise ParameterError(f'RoadEvent.track: expected one of {", ".join(TRACKS)}, '
                                 f'got {self.track!r}')

    def on(self, side: str) -> bool:
        """Whether the event is on the ``side`` ('left' or 'right') track."""
        return self.track in (side, 'both')

    def elevation(self, past_start_m: ArrayLike) -> NDArray[np.float64]:
        """Return H (1 - cos(2 pi s / L)) / 2 on 0 <= s <= L, else 0 (m)."""
        s = np.asarray(past_start_m, dtype=float)
        shape = 0.5 * self.height_m * (1.0 - np.cos(2.0 * np.pi * s / self.length_m))
        return np.where((s >= 0.0) & (s <= self.length_m), shape, 0.0)


@dataclass(frozen=True)
class Corner:
    """A turn of radius R: curvature 1/R, entered and left over ``transition_s`` each.

    kappa(t) = w(t) / R, w rising as (1 - cos(pi tau)) / 2 over the first
    ``transition_s``, 1 in between, falling likewise over the last ``transition_s``
    (raised-cosine curvature transitions, a smooth stand-in for clothoids).

    :ivar start_s: start of the entry transition (s, output clock).
    :ivar duration_s: whole turn, transitions included (s), >= 2 ``transition_s``.
    :ivar radius_m: radius R (m), positive for a left turn, negative for a right turn.
    :ivar transition_s: length of each transition (s), > 0.
    """

    start_s: float
    duration_s: float
    radius_m: float
    transition_s: float = 2.0

    def __post_init__(self) -> None:
        """Validate the turn."""
        positive_value('Corner.duration_s', self.duration_s)
        positive_value('Corner.transition_s', self.transition_s)
        if not np.isfinite(self.start_s) or not np.isfinite(self.radius_m) or \
                self.radius_m == 0.0:
            raise ParameterError(f'Corner: expected a finite start and a finite radius != 0, '
                                 f'got {self!r}')
        if self.duration_s < 2.0 * self.transition_s:
            raise ParameterError(f'Corner.duration_s: expected >= 2 transitions '
                                 f'({2 * self.transition_s:g} s), got {self.duration_s:g} s')

    def curvature(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """Return kappa(t) (1/m, left positive) of this turn."""
        t = np.asarray(t_s, dtype=float) - self.start_s
        ramp = self.transition_s
        rise = np.clip(t / ramp, 0.0, 1.0)
        fall = np.clip((self.duration_s - t) / ramp, 0.0, 1.0)
        weight = 0.25 * (1.0 - np.cos(np.pi * rise)) * (1.0 - np.cos(np.pi * fall))
        return weight / self.radius_m


def path_curvature(t_s: ArrayLike, corners: Sequence[Corner] = ()) -> NDArray[np.float64]:
    """Return the path curvature kappa(t) (1/m, left positive): the sum of the turns'."""
    t = np.asarray(t_s, dtype=float)
    kappa = np.zeros_like(t)
    for corner in corners:
        kappa += corner.curvature(t)
    return kappa
