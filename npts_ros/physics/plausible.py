"""
Is a parameter set a stretcher? The derived check on the modes of Eq. 31.

Every value of :class:`~npts_ros.physics.params.NptsParameters` has its own plausibility
range in the settings schema (``config/schema.py``, ``model.*``); a set of plausible values
can still make no NPTS (a stiff mount under a light deck, a mattress too soft for the
neonate). :func:`mode_problem` checks what the set implies, from the matrices of Eq. 31:

- every undamped natural frequency, ``sqrt(eig(K, M)) / 2 pi``, lies in
  :data:`MODE_BAND_HZ` (0.5-100 Hz: the paper's modes are 7.9, 9.3 and 12.5 Hz; an
  ambulance floor carries little below 0.5 Hz and a floor IMU at 400-1000 Hz resolves no
  mode above 100 Hz);
- every mode is under-damped: the state matrix ``[[0, I], [-M^-1 K, -M^-1 C]]`` has one
  complex-conjugate pair per coordinate (damping ratios < 1; the paper's are 0.16-0.21).

Such a set has a stable, non-singular state matrix whose eigenvalues are at least
``2 pi 0.5`` rad/s from zero, so the steady-state response, the exact discretisation and the
Kalman filter's Riccati equation (a stable ``Phi``, ``R > 0``) are always solvable: no
``LinAlgError`` can come from model parameters that pass. The settings
(:meth:`~npts_ros.config.Settings.from_values`: params files, the command line, a live
parameter change of the node) refuse any other set with this one line.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg

if TYPE_CHECKING:
    from npts_ros.physics.params import NptsParameters

#: Band every undamped natural frequency of the model must lie in, Hz.
MODE_BAND_HZ = (0.5, 100.0)


def undamped_frequencies_hz(mass: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """``sqrt(eig(K, M)) / 2 pi`` sorted ascending, Hz (NaN for a non-positive eigenvalue)."""
    squared = scipy.linalg.eigh(stiffness, mass, eigvals_only=True)
    with np.errstate(invalid='ignore'):
        return np.sort(np.sqrt(squared)) / (2.0 * np.pi)


def underdamped_modes(mass: np.ndarray, damping: np.ndarray, stiffness: np.ndarray) -> int:
    """Number of complex-conjugate eigenvalue pairs of ``M q'' + C q' + K q = 0``."""
    n = len(mass)
    inverse = np.linalg.solve(mass, np.hstack([stiffness, damping]))
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-inverse[:, :n], -inverse[:, n:]]])
    eigenvalues = np.linalg.eigvals(a)
    scale = max(float(np.abs(eigenvalues).max()), 1.0)
    return int(np.count_nonzero(eigenvalues.imag > 1e-9 * scale))


def mode_problem(p: NptsParameters) -> str | None:
    """
    Why the modes of ``p`` are not those of a stretcher (module docstring), or None.

    :returns: one line naming the offending frequencies or the over-damped modes, or None.
    """
    from npts_ros.physics.model import damping_matrix, mass_matrix, stiffness_matrix

    mass, damping, stiffness = mass_matrix(p), damping_matrix(p), stiffness_matrix(p)
    lo, hi = MODE_BAND_HZ
    try:
        frequencies = undamped_frequencies_hz(mass, stiffness)
    except (np.linalg.LinAlgError, ValueError) as err:
        return f'model parameters give no modes ({err}): not a stretcher'
    shown = ', '.join(f'{f:.3g}' for f in frequencies)
    if not np.all((frequencies >= lo) & (frequencies <= hi)):
        return (f'model parameters give undamped natural frequencies {shown} Hz, outside the '
                f'plausible {lo:g}-{hi:g} Hz of every mode (check the stiffnesses K1, K2, k '
                'against the masses M, m and the inertia Iy)')
    under = underdamped_modes(mass, damping, stiffness)
    if under < len(mass):
        return (f'model parameters make {len(mass) - under} of the {len(mass)} modes '
                f'over-damped (damping ratio >= 1; natural frequencies {shown} Hz): check the '
                'dampings C1, C2, c')
    return None
