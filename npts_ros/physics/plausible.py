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
- the modal analysis can tell the modes apart
  (:func:`~npts_ros.physics.model.modes_of_state_matrix`).

An over-damped mode (damping ratio >= 1, two real eigenvalues) is a stretcher's: a light
neonate on a very damped foam (``m = 1`` kg, ``k = 2000`` N/m, ``c = 200`` N s/m: the
mattress ``zeta = c / (2 sqrt(k m)) = 2.2``) creeps back without ringing, and the what-if
tool explores that region. Such a set, as any with ``K`` and ``M`` positive definite and
``C`` positive semi-definite, has a stable state matrix, non-singular (``det A = det K /
det M > 0``), so the steady-state response, the exact discretisation and the Kalman filter's
Riccati equation (a stable ``Phi``, ``R > 0``) are solvable: no ``LinAlgError`` can come from
model parameters that pass. (The slow root of a heavily over-damped mode, about
``-w / (2 zeta)``, may lie closer to zero than ``2 pi 0.5`` rad/s: the mode is slow, not
unstable.) The settings (:meth:`~npts_ros.config.Settings.from_values`: params files, the
command line, a live parameter change of the node) refuse any other set with this one line.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg

from npts_ros.errors import ParameterError

if TYPE_CHECKING:
    from npts_ros.physics.params import NptsParameters

#: Band every undamped natural frequency of the model must lie in, Hz.
MODE_BAND_HZ = (0.5, 100.0)


def undamped_frequencies_hz(mass: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """``sqrt(eig(K, M)) / 2 pi`` sorted ascending, Hz (NaN for a non-positive eigenvalue)."""
    squared = scipy.linalg.eigh(stiffness, mass, eigvals_only=True)
    with np.errstate(invalid='ignore'):
        return np.sort(np.sqrt(squared)) / (2.0 * np.pi)


def mode_problem(p: NptsParameters) -> str | None:
    """
    Why the modes of ``p`` are not those of a stretcher (module docstring), or None.

    :returns: one line naming the offending frequencies or the modes that cannot be told
        apart, or None.
    """
    from npts_ros.physics.model import mass_matrix, modal_analysis, stiffness_matrix

    mass, stiffness = mass_matrix(p), stiffness_matrix(p)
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
    try:
        modal_analysis(p)
    except ParameterError as err:
        return f'model parameters give no modal analysis ({err}): check the dampings C1, C2, c'
    return None
