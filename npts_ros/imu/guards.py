"""
Input guards: checks that keep impossible samples away from the model.

:func:`count_clipped` counts samples at the sensor's full scale.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from npts_ros.errors import ParameterError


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
