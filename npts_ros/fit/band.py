"""
The fit band: which frequencies the log-PSD criterion compares, checked against the data.

A Welch PSD with ``nperseg`` samples per segment at ``fs`` has bins at multiples of the
resolution ``fs / nperseg`` up to the Nyquist frequency ``fs / 2``; a band must lie in
between (:func:`check_band`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from npts_ros.errors import ParameterError


def check_band(band_hz: Sequence[float], *, fs: float, nperseg: int) -> tuple[float, float]:
    """
    Check a fit band against what the sample rate and segment length support.

    :returns: ``(f_lo, f_hi)`` in Hz.
    :raises ParameterError: reversed or non-finite band, ``f_hi`` at or above Nyquist
        (``fs / 2``), or ``f_lo`` below the PSD resolution ``fs / nperseg``.
    """
    if len(band_hz) != 2:
        raise ParameterError(f'band must be two frequencies (f_lo, f_hi) in Hz, got {band_hz!r}')
    f_lo, f_hi = (float(v) for v in band_hz)
    if not (math.isfinite(f_lo) and math.isfinite(f_hi) and 0.0 < f_lo < f_hi):
        raise ParameterError(f'band must satisfy 0 < f_lo < f_hi, got {f_lo:g} .. {f_hi:g} Hz')
    if f_hi >= fs / 2.0:
        raise ParameterError(f'band upper edge {f_hi:g} Hz must be below the Nyquist frequency '
                             f'{fs / 2.0:g} Hz of the {fs:g} Hz data')
    resolution = fs / nperseg
    if f_lo < resolution * (1.0 - 1e-9):
        raise ParameterError(f'band lower edge {f_lo:g} Hz is below the PSD resolution '
                             f'fs/nperseg = {fs:g}/{nperseg} = {resolution:g} Hz; raise f_lo '
                             f'or use longer segments (nperseg)')
    return f_lo, f_hi
