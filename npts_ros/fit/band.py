"""
The fit band: which frequencies the log-PSD criterion compares, checked against the data.

A Welch PSD with ``nperseg`` samples per segment at ``fs`` has bins at multiples of the
resolution ``fs / nperseg`` up to the Nyquist frequency ``fs / 2``; a band must lie in
between (:func:`check_band`). Every bin from the first above DC up to ``f_hi`` is the same
whether ``f_lo`` is a little below the first bin or on it, so a lower edge less than
:data:`ROUNDING_TOLERANCE` (0.1 %) below the resolution is raised to it rather than refused:
a rate estimated from stamps is rarely exactly nominal (an IMU crystal is good to about
100 ppm, stamps made from float seconds are quantised to 256 ns), and ``--band 1 18`` at
1 kHz must not fail because the rate came out at 1000.06 Hz.

Without a band (:func:`choose_band` with ``band_hz=None``) it is taken from the data:

- lower edge: :data:`NOMINAL_BAND_HZ`'s 0.5 Hz (ISO 2631-1's lower limit and the paper's),
  or the PSD resolution if that is coarser (1 Hz for 1000-point segments at 1 kHz);
- upper edge: 30 Hz, or the highest bin below Nyquist for slow IMUs, lowered to just below
  where the IMU noise takes over: the first run of :data:`NOISE_RUN_BINS` consecutive bins
  in which a fitted target's multiple coherence with the floor is below
  :data:`~npts_ros.fit.spectra.GOOD_COHERENCE` (the level the fit warns at). On an ISO 8608
  road the floor's content falls below the IMUs' noise above about 18-22 Hz, and ending the
  band there cuts the bias of the mattress damping ``c`` from +12-14 % to within 1 %
  (synthetic class C records at 400, 500 and 1000 Hz). Single low bins (anti-resonances) do
  not end the band, and it never ends below :data:`MODE_MARGIN` times the start model's
  highest natural frequency (15.5 Hz for the paper's parameters), so it keeps every
  resonance with its upper half-power point (``f (1 + zeta)``, 14.7 Hz for the paper's).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Literal

import numpy as np

from npts_ros.errors import ParameterError
from npts_ros.fit.spectra import GOOD_COHERENCE, MeasuredSpectra
from npts_ros.physics.model import modal_analysis
from npts_ros.physics.params import NptsParameters

#: The band the default starts from, Hz.
NOMINAL_BAND_HZ = (0.5, 30.0)
#: A lower edge this far (relative) below the PSD resolution is raised to it, not refused.
ROUNDING_TOLERANCE = 1e-3
#: Consecutive bins of low coherence that end the default band.
NOISE_RUN_BINS = 3
#: The default band reaches at least this factor times the highest natural frequency.
MODE_MARGIN = 1.25


@dataclasses.dataclass(frozen=True)
class FitBand:
    """
    The band a fit uses: ``f_lo_hz``..``f_hi_hz`` (closed), Hz; ``source`` ``'given'`` or
    ``'default'`` (from the data); ``notes`` say, one line each, how it was chosen or
    adjusted (empty for a band used exactly as given).
    """

    f_lo_hz: float
    f_hi_hz: float
    source: Literal['given', 'default']
    notes: tuple[str, ...] = ()

    @property
    def hz(self) -> tuple[float, float]:
        """``(f_lo, f_hi)``, Hz."""
        return self.f_lo_hz, self.f_hi_hz


def check_band(band_hz: Sequence[float], *, fs: float, nperseg: int) -> tuple[float, float]:
    """
    Check a fit band against what the sample rate and segment length support.

    A lower edge below the PSD resolution ``fs / nperseg`` by less than
    :data:`ROUNDING_TOLERANCE` (relative) is raised to the resolution: the band then holds
    the same bins.

    :returns: ``(f_lo, f_hi)`` in Hz.
    :raises ParameterError: reversed or non-finite band, ``f_hi`` at or above Nyquist
        (``fs / 2``), or ``f_lo`` further below the PSD resolution.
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
    if f_lo < resolution * (1.0 - ROUNDING_TOLERANCE):
        raise ParameterError(f'band lower edge {f_lo:g} Hz is below the PSD resolution '
                             f'fs/nperseg = {fs:g}/{nperseg} = {resolution:g} Hz; raise f_lo '
                             f'or use longer segments (nperseg)')
    return max(f_lo, resolution), f_hi


def choose_band(spectra: MeasuredSpectra, targets: Sequence[str], *,
                band_hz: Sequence[float] | None, start: NptsParameters) -> FitBand:
    """
    The band to fit: ``band_hz`` checked (:func:`check_band`), or the default from the data.

    :param spectra: the measured spectra (rate, resolution, coherence).
    :param targets: the targets fitted (their coherence can end the default band).
    :param band_hz: ``(f_lo, f_hi)`` in Hz, or None for the default (module docstring).
    :param start: the start parameters (their highest mode bounds the default from below).
    :raises ParameterError: a bad given band, or data whose rate leaves no default band.
    """
    fs, nperseg, resolution = spectra.fs, spectra.nperseg, spectra.resolution_hz
    if band_hz is not None:
        f_lo, f_hi = check_band(band_hz, fs=fs, nperseg=nperseg)
        notes = ()
        if f_lo != float(band_hz[0]):
            notes = (f'band lower edge {float(band_hz[0]):g} Hz raised to the PSD resolution '
                     f'fs/nperseg = {fs:.9g}/{nperseg} = {resolution:.9g} Hz (the same bins)',)
        return FitBand(f_lo, f_hi, 'given', notes)

    f = spectra.f_hz
    below_nyquist = f[(f > 0.0) & (2 * np.arange(len(f)) < nperseg)]
    f_lo = max(NOMINAL_BAND_HZ[0], resolution)
    top = min(NOMINAL_BAND_HZ[1], float(below_nyquist[-1])) if len(below_nyquist) else 0.0
    if top <= f_lo:
        msg = (f'the {fs:g} Hz data with {nperseg}-point segments leave no band between the '
               f'PSD resolution {resolution:g} Hz and the Nyquist frequency {fs / 2:g} Hz')
        raise ParameterError(msg)
    notes = [f'band chosen from the data: lower edge {f_lo:g} Hz, 0.5 Hz or the PSD resolution '
             f'fs/nperseg = {fs:.9g}/{nperseg} if higher']
    if top < NOMINAL_BAND_HZ[1]:
        notes.append(f'upper edge {top:g} Hz, the highest PSD bin below the Nyquist frequency '
                     f'{fs / 2:g} Hz')
    f_hi, noise_note = _noise_edge(spectra, targets, f_lo, top, start)
    if noise_note:
        notes.append(noise_note)
    return FitBand(f_lo, f_hi, 'default', tuple(notes))


def _noise_edge(spectra: MeasuredSpectra, targets: Sequence[str], f_lo: float, top: float,
                start: NptsParameters) -> tuple[float, str]:
    """Upper edge ``top`` lowered to where a target's coherence stays low; and why."""
    f = spectra.f_hz
    bins = np.flatnonzero((f >= f_lo * (1 - 1e-9)) & (f <= top * (1 + 1e-9)))
    floor_hz = MODE_MARGIN * float(np.max(modal_analysis(start).natural_frequencies_hz))
    first = int(np.searchsorted(f[bins], floor_hz * (1 - 1e-9)))
    columns = [spectra.target_index(t) for t in targets]
    low = spectra.coherence()[bins][:, columns] < GOOD_COHERENCE
    for i in range(first, len(bins) - NOISE_RUN_BINS + 1):
        run = np.all(low[i:i + NOISE_RUN_BINS], axis=0)
        if np.any(run):
            edge = f[bins[max(i - 1, first)]]
            names = ', '.join(t for t, r in zip(targets, run) if r)
            return float(edge), (
                f'upper edge {edge:g} Hz, not {top:g}: above it the coherence of {names} with '
                f'the floor stays below {GOOD_COHERENCE:g} (IMU noise; the band ends no lower '
                f'than {MODE_MARGIN:g} x the highest natural frequency, {floor_hz:.1f} Hz; a '
                'given band overrides it)')
    return top, ''
