"""Argument checks shared by the numerical core, with one style of one-line message."""

from __future__ import annotations

import math

from npts_ros.errors import ParameterError


def check_fs(fs: float) -> float:
    """
    Return ``fs`` as a float if it is a finite, positive sample rate in Hz.

    :raises ParameterError: naming the value otherwise.
    """
    try:
        value = float(fs)
    except (TypeError, ValueError) as err:
        raise ParameterError(f'fs must be a sample rate in Hz, got {fs!r}') from err
    if not math.isfinite(value) or value <= 0.0:
        raise ParameterError(f'fs must be finite and > 0 Hz, got {fs!r}')
    return value
