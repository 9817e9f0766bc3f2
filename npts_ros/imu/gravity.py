"""
Gravity removal: the slowly tracked static part of the specific force is not floor motion.

REP 145 specific force includes gravity; :class:`GravityRemover` subtracts a 2nd-order
Butterworth low-pass estimate of it per axis; :func:`remove_gravity` is its batch twin.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import ParameterError
from npts_ros.imu.samples import as_vectors

#: Standard gravity (m/s^2), only used to check that data hold gravity at all.
STANDARD_GRAVITY_MPS2 = 9.80665
#: Default cutoff (Hz) of the gravity tracker: well below the 0.5 Hz where ISO 2631-1 starts.
GRAVITY_CUTOFF_HZ = 0.05
_DIRECT_ROWS = 8   # blocks up to this many rows skip scipy's call overhead


# --- gravity removal ------------------------------------------------------------------------

class GravityRemover:
    """
    Subtract a slowly tracked gravity vector from specific force, sample by sample.

    The tracker is a 2nd-order Butterworth low-pass (``scipy.signal.butter``'s design, one
    second-order section run by ``scipy.signal.sosfilt``) at ``cutoff_hz`` on each axis; its
    output is the gravity estimate and ``specific_force - gravity`` is returned. Transfer
    function of the output, analog prototype: ``1 - wc^2 / (s^2 + sqrt(2) wc s + wc^2)``:
    zero at DC (constant gravity and any tilt vanish), and above the cutoff
    ``|H| ~ 1 + (fc/f)^2`` with phase ``~ sqrt(2) (fc/f)^3`` rad; with the default 0.05 Hz at
    2 Hz that is +0.06 % and 1e-3 deg.

    The tracker starts at rest on the first sample, so the output starts at zero instead of
    at -9.81 m/s^2; what remains is the first sample's own motion, which decays with time
    constant ``sqrt(2) / (2 pi fc)`` (4.5 s at 0.05 Hz). A new sample rate (:meth:`set_fs`)
    keeps the gravity estimate and its rate of change. Sustained accelerations (braking for
    several seconds, a ramp) are partly taken for gravity: one accelerometer cannot tell them
    from tilt. The filter runs on the deviation from that first sample, with a gain of
    exactly 1 at DC for its stored coefficients: a constant input comes out as exactly zero,
    and the rounding in the recursion (amplified by about ``(fs / (2 pi fc))^2``, 4e8 at
    1 kHz) acts on the motion, not on the 9.81 m/s^2 of gravity.

    :param fs: sample rate (Hz) the filter is designed for.
    :param cutoff_hz: tracker cutoff (Hz), below 0.5 Hz and below ``fs / 2``.
    """

    def __init__(self, *, fs: float, cutoff_hz: float = GRAVITY_CUTOFF_HZ) -> None:
        """Design the tracker; the state starts on the first sample given."""
        self._cutoff_hz = cutoff_hz
        self._sos = _gravity_sos(fs, cutoff_hz)
        self._fs = float(fs)
        self.reset()

    # The offset (the first sample) is kept as an array; the estimate, the one before and
    # the last input are deviations from it, kept as given (arrays, or lists of floats on
    # the single-sample path) and made arrays where arithmetic needs them.

    @property
    def fs(self) -> float:
        """Sample rate (Hz) the tracker is designed for."""
        return self._fs

    @property
    def gravity(self) -> NDArray[np.float64] | None:
        """Current gravity estimate (3,), m/s^2, in the input's frame; None before data."""
        if self._gravity is None or self._offset is None:
            return None
        return self._offset + np.asarray(self._gravity, dtype=float)

    def set_fs(self, fs: float) -> None:
        """Re-design for a new sample rate (Hz), keeping the estimate and its rate of change."""
        sos = _gravity_sos(fs, self._cutoff_hz)
        if self._gravity is not None:
            # The estimate one new period ago, on the line through the last two estimates.
            gravity = np.asarray(self._gravity, dtype=float)
            earlier = gravity - (gravity - np.asarray(self._earlier)) * (self._fs / fs)
            self._zi = _tracker_state(sos, np.asarray(self._input, dtype=float), gravity,
                                      earlier)
        self._sos, self._fs = sos, float(fs)

    def reset(self) -> None:
        """Forget the state; the next sample initialises the tracker again."""
        self._offset: NDArray[np.float64] | None = None    # the first sample
        self._zi: NDArray[np.float64] | None = None
        self._gravity: NDArray[np.float64] | list[float] | None = None     # y[n], the estimate
        self._earlier: NDArray[np.float64] | list[float] | None = None     # y[n-1]
        self._input: NDArray[np.float64] | list[float] | None = None       # x[n]

    def update(self, specific_force: ArrayLike) -> NDArray[np.float64]:
        """
        Remove gravity from one sample (3,) or a block (n, 3), m/s^2; same shape out.

        A block gives exactly the numbers of the same samples given one by one.
        """
        forces = np.asarray(specific_force, dtype=float)
        block = as_vectors('specific_force', forces)
        if len(block) == 0:
            return forces.copy()
        if len(block) == 1:
            out = np.array(self.remove_one(block[0].tolist()))
            return out.reshape(forces.shape)
        if self._offset is None:
            self._offset = block[0].copy()
            self._zi = np.zeros((1, 2, 3))
        deviation = block - self._offset
        if len(block) <= _DIRECT_ROWS:      # sosfilt's checks alone cost ~40 us a call
            tracked = _direct_section(self._sos[0], deviation, self._zi[0])
        else:
            tracked, self._zi = scipy.signal.sosfilt(self._sos, deviation, axis=0,
                                                     zi=self._zi)
        self._earlier = tracked[-2] if len(block) > 1 else self._gravity
        self._gravity, self._input = tracked[-1], deviation[-1]
        return (deviation - tracked).reshape(forces.shape)

    def remove_one(self, specific_force: list[float]) -> list[float]:
        """
        :meth:`update` for one sample given as a list of 3 floats (m/s^2), without arrays.

        The live path: the same recursion in plain Python floats, a few microseconds.
        """
        if self._offset is None:
            self._offset = np.array(specific_force, dtype=float)
            self._zi = np.zeros((1, 2, 3))
        b0, b1, b2, _, a1, a2 = self._sos[0].tolist()
        state = self._zi[0]
        z0, z1 = state.tolist()
        x = [fi - oi for fi, oi in zip(specific_force, self._offset.tolist())]
        y = [b0 * xi + zi for xi, zi in zip(x, z0)]
        state[:] = ([b1 * xi - a1 * yi + zi for xi, yi, zi in zip(x, y, z1)],
                    [b2 * xi - a2 * yi for xi, yi in zip(x, y)])
        self._earlier = y if self._gravity is None else self._gravity
        self._gravity, self._input = y, x
        return [xi - yi for xi, yi in zip(x, y)]


def remove_gravity(specific_force: ArrayLike, *, fs: float,
                   cutoff_hz: float = GRAVITY_CUTOFF_HZ) -> NDArray[np.float64]:
    """
    Batch twin of :class:`GravityRemover`: the same filter over a whole (n, 3) array.

    :param specific_force: (n, 3) specific force, m/s^2, gravity included.
    :param fs: sample rate (Hz).
    :param cutoff_hz: tracker cutoff (Hz).
    :returns: (n, 3) specific force minus the tracked gravity, m/s^2.
    """
    forces = as_vectors('specific_force', specific_force)
    sos = _gravity_sos(fs, cutoff_hz)
    if len(forces) == 0:
        return forces.copy()
    deviation = forces - forces[0]
    tracked, _ = scipy.signal.sosfilt(sos, deviation, axis=0, zi=np.zeros((1, 2, 3)))
    return deviation - tracked


def _gravity_sos(fs: float, cutoff_hz: float) -> NDArray[np.float64]:
    """The gravity tracker's single second-order section, parameters checked."""
    if not (math.isfinite(fs) and fs > 0.0):
        raise ParameterError(f'fs must be a positive sample rate in Hz, got {fs}')
    if not (math.isfinite(cutoff_hz) and 0.0 < cutoff_hz < min(0.5, fs / 2.0)):
        raise ParameterError(f'gravity cutoff_hz must be in (0, {min(0.5, fs / 2.0)}) Hz '
                             f'(below 0.5 Hz and fs/2), got {cutoff_hz}')
    # scipy.signal.butter(2, cutoff_hz, fs=fs, output='sos') in closed form: the bilinear
    # transform of wc^2 / (s^2 + sqrt(2) wc s + wc^2) with the cutoff pre-warped,
    # K = tan(pi fc / fs). Equal to scipy's design (test_imu), in ~2 us instead of ~200 us:
    # the estimator re-designs the tracker at every refinement of the period.
    k = math.tan(math.pi * cutoff_hz / fs)
    norm = 1.0 + math.sqrt(2.0) * k + k * k
    a1 = 2.0 * (k * k - 1.0) / norm
    a2 = (1.0 - math.sqrt(2.0) * k + k * k) / norm
    # b0 = k^2 / norm, taken as (1 + a1 + a2) / 4, which float arithmetic gives exactly
    # (Sterbenz): the tracker's gain at DC is then exactly 1 for the stored coefficients, so
    # no gravity leaks through their rounding (b0 moves by ~1e-16 / k^2 relative, nothing).
    b0 = ((1.0 + a1) + a2) / 4.0
    return np.array([[b0, 2.0 * b0, b0, 1.0, a1, a2]])


def _direct_section(section: NDArray[np.float64], rows: NDArray[np.float64],
                    state: NDArray[np.float64]) -> NDArray[np.float64]:
    """
    A few rows (n, c) through one second-order section, in plain Python floats.

    The recursion of ``scipy.signal.sosfilt`` (transposed direct form II, the same operations
    in the same order), for blocks too short to be worth its call overhead. ``state`` (2, c)
    is the section's ``zi`` and is updated in place.
    """
    b0, b1, b2, _, a1, a2 = section.tolist()
    z0, z1 = state.tolist()
    out = []
    for x in rows.tolist():
        y = [b0 * xi + zi for xi, zi in zip(x, z0)]
        z0 = [b1 * xi - a1 * yi + zi for xi, yi, zi in zip(x, y, z1)]
        z1 = [b2 * xi - a2 * yi for xi, yi in zip(x, y)]
        out.append(y)
    state[:] = (z0, z1)
    return np.array(out)


def _tracker_state(sos: NDArray[np.float64], last_input: NDArray[np.float64],
                   estimate: NDArray[np.float64],
                   earlier: NDArray[np.float64]) -> NDArray[np.float64]:
    """
    ``sosfilt`` state (1, 2, 3) after the output ``estimate``, ``earlier`` one period before.

    Transposed direct form II: ``z2 = b2 x[n] - a2 y[n]``,
    ``z1 = b1 x[n] - a1 y[n] + b2 x[n-1] - a2 y[n-1]``, with ``x[n-1]`` taken as ``x[n]``:
    the input terms are ``(2 pi fc / fs)^2`` small. Equal estimates and input give rest.
    """
    b0, b1, b2, _, a1, a2 = sos[0].tolist()
    state = np.empty((1, 2, len(last_input)))
    state[0, 1] = b2 * last_input - a2 * estimate
    state[0, 0] = (b1 + b2) * last_input - a1 * estimate - a2 * earlier
    return state
