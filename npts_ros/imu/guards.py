"""
Input guards: which samples must never reach the model, the PSD or the ISO meters.

One vectorised check (:func:`sample_problems`) serves the live node and the offline tools
alike. A sample is refused, and counted under exactly one reason (the first that applies,
in this order), when

1. a ``linear_acceleration`` or ``angular_velocity`` component is not finite;
2. its header stamp is zero (the driver did not stamp it) or negative;
3. ``linear_acceleration`` is exactly zero on all three axes (a placeholder: a real
   accelerometer always measures gravity, REP 145);
4. a ``linear_acceleration`` component is at or beyond the accelerometer's full scale
   (``full_scale_m_s2``, when known: the sensor saturated, the value is not the motion);
5. a component is beyond the plausibility limit: :data:`MAX_SPECIFIC_FORCE_M_S2` (about
   20 g; IMU accelerometers commonly span 2-16 g) or :data:`MAX_ANGULAR_VELOCITY_RAD_S`
   (about 2300 deg/s; gyros commonly span 250-2000 deg/s), or the limits given.

A refused sample leaves a hole of one period, which the sample clock counts as a drop:
the model steps over it. :func:`count_clipped` counts saturated samples in any array.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import ParameterError

#: Plausibility limit of one specific-force component, m/s^2 (~20 g).
MAX_SPECIFIC_FORCE_M_S2 = 200.0
#: Plausibility limit of one angular-velocity component, rad/s (~2300 deg/s).
MAX_ANGULAR_VELOCITY_RAD_S = 40.0
#: Longest frame_id taken as given; longer ones are cut (and counted) by the intake.
MAX_FRAME_ID_LENGTH = 256

#: The reasons a sample is refused, each counted under this name.
REASONS = ('linear_acceleration not finite', 'angular_velocity not finite',
           'header.stamp zero', 'header.stamp negative', 'linear_acceleration all zero',
           'clipped', 'linear_acceleration implausible', 'angular_velocity implausible')


def sample_problems(stamp_ns: ArrayLike, specific_force: ArrayLike,
                    angular_velocity: ArrayLike, *, full_scale_m_s2: float | None = None,
                    max_specific_force_m_s2: float = MAX_SPECIFIC_FORCE_M_S2,
                    max_angular_velocity_rad_s: float = MAX_ANGULAR_VELOCITY_RAD_S,
                    ) -> dict[int, str]:
    """
    The reason (one of :data:`REASONS`) per refused row, by row index.

    :param stamp_ns: (n,) header stamps, integer ns.
    :param specific_force: (n, 3) ``linear_acceleration``, m/s^2.
    :param angular_velocity: (n, 3) rad/s.
    :param full_scale_m_s2: accelerometer full scale, m/s^2 (None: unknown).
    :param max_specific_force_m_s2: plausibility limit per component, m/s^2.
    :param max_angular_velocity_rad_s: plausibility limit per component, rad/s.
    """
    stamps = np.asarray(stamp_ns)
    forces = np.asarray(specific_force, dtype=float)
    rates = np.asarray(angular_velocity, dtype=float)
    with np.errstate(invalid='ignore'):
        force_limit = max_specific_force_m_s2
        if full_scale_m_s2 is not None:
            force_limit = min(force_limit, full_scale_m_s2 * (1.0 - 1e-6))
        abs_force = np.abs(forces).max(axis=1)
        abs_rate = np.abs(rates).max(axis=1)
        suspect = ~(abs_force < force_limit) | ~(abs_rate < max_angular_velocity_rad_s) \
            | (stamps <= 0) | ~np.any(forces, axis=1)
    problems: dict[int, str] = {}
    for i in np.flatnonzero(suspect).tolist():
        problems[i] = _reason(int(stamps[i]), forces[i], rates[i], full_scale_m_s2,
                              max_specific_force_m_s2, max_angular_velocity_rad_s)
    return problems


def _reason(stamp: int, force: NDArray[np.float64], rate: NDArray[np.float64],
            full_scale: float | None, max_force: float, max_rate: float) -> str:
    if not np.all(np.isfinite(force)):
        return REASONS[0]
    if not np.all(np.isfinite(rate)):
        return REASONS[1]
    if stamp == 0:
        return REASONS[2]
    if stamp < 0:
        return REASONS[3]
    if not np.any(force):
        return REASONS[4]
    if full_scale is not None and np.abs(force).max() >= full_scale * (1.0 - 1e-6):
        return REASONS[5]
    if np.abs(force).max() >= max_force:
        return REASONS[6]
    return REASONS[7]


def count_clipped(x: ArrayLike, full_scale: float, *, rtol: float = 1e-3,
                  axis: int | None = None) -> int:
    """
    Samples at or beyond the sensor's full scale: ``|x| >= full_scale * (1 - rtol)``.

    :param x: samples in the sensor's unit (e.g. specific force, m/s^2), any shape.
    :param full_scale: the sensor's full-scale magnitude in that unit (e.g. 16 g =
        156.9 m/s^2), > 0.
    :param rtol: relative margin below full scale that still counts as clipped.
    :param axis: ``None`` counts every clipped value; an axis counts the samples with any
        clipped component along it (e.g. ``axis=1`` for (n, 3) IMU rows).
    :returns: number of clipped values or samples.
    """
    if not math.isfinite(full_scale) or full_scale <= 0.0:
        raise ParameterError(f'full_scale must be finite and > 0, got {full_scale!r}')
    if not 0.0 <= rtol < 1.0:
        raise ParameterError(f'rtol must be in [0, 1), got {rtol!r}')
    clipped = np.abs(np.asarray(x, dtype=float)) >= full_scale * (1.0 - rtol)
    return int(np.count_nonzero(clipped if axis is None else clipped.any(axis=axis)))
