"""
Which sample rates can drive the model and the ISO 2631-1 meters.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import NDArray

from npts_ros.physics.model import modal_analysis
from npts_ros.physics.params import NptsParameters
from npts_ros.vibration.weighting import weighting_problem


def rate_problem(fs_hz: float, params: NptsParameters) -> str | None:
    """
    Why a sample rate cannot drive the model and the ISO meters, or None if it can.

    Below twice the model's highest natural frequency the record cannot contain the band
    where the NPTS and the neonate respond (a 20 Hz IMU, Nyquist 10 Hz, misses the 12.4 Hz
    mode); ISO 2631-1 Wk needs its corners below 0.9 Nyquist.
    """
    modes = _natural_frequencies_hz(params)
    problems = []
    if fs_hz / 2.0 <= float(np.max(modes)):
        problems.append(
            f'its Nyquist frequency {fs_hz / 2.0:.2f} Hz lies below the model\'s natural '
            f'frequencies ({np.min(modes):.2f}-{np.max(modes):.2f} Hz), so it cannot contain '
            'the band where the stretcher and the neonate respond')
    weighting = weighting_problem(fs_hz, weighting='k')
    if weighting is not None:
        problems.append(f'ISO 2631-1 Wk cannot be realised ({weighting})')
    if not problems:
        return None
    return f'sample rate {fs_hz:.2f} Hz is too low: ' + '; '.join(problems)


@functools.lru_cache(maxsize=16)
def _natural_frequencies_hz(params: NptsParameters) -> NDArray[np.float64]:
    return modal_analysis(params).natural_frequencies_hz
