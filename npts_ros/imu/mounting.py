"""
Sensor frame -> vehicle frame (REP 103: x forward, y left, z up): a given rotation or one
found from the gravity direction (``mounting auto``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from npts_ros.errors import InputError, ParameterError
from npts_ros.imu.gravity import STANDARD_GRAVITY_MPS2
from npts_ros.imu.samples import as_vectors

# --- mounting -------------------------------------------------------------------------------

def mounting_rotation(roll_rad: float, pitch_rad: float, yaw_rad: float) -> NDArray[np.float64]:
    """
    Rotation matrix ``R`` (3, 3), vehicle_from_sensor: ``v_vehicle = R @ v_sensor``.

    The angles are the sensor frame's orientation in the vehicle frame (REP 103: x forward,
    y left, z up), as in a URDF joint ``<origin rpy="roll pitch yaw"/>`` or tf2's
    ``setRPY``: ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``, i.e. rotations about the fixed vehicle
    axes x, then y, then z (extrinsic X-Y-Z, equal to intrinsic z-y'-x''; scipy's
    ``Rotation.from_euler('xyz', ...)``). Positive angles turn counter-clockwise seen from
    the positive axis. Example: roll pi/2 puts the sensor's +y on the vehicle's +z.
    """
    angles = np.array([roll_rad, pitch_rad, yaw_rad], dtype=float)
    if not np.all(np.isfinite(angles)):
        raise ParameterError(f'mounting angles must be finite radians, got {angles.tolist()}')
    return Rotation.from_euler('xyz', angles).as_matrix()


@dataclasses.dataclass(frozen=True, slots=True)
class MountingEstimate:
    """
    Mounting found from the gravity direction (:func:`estimate_mounting`).

    ``rotation`` equals ``mounting_rotation(roll_rad, pitch_rad, yaw_rad)``. ``gravity_mps2``
    is the length of the mean specific force; ``residual_rms_mps2`` the r.m.s. distance of the
    samples from that mean (motion and noise the constant-gravity assumption leaves out: the
    tilt is uncertain by about ``residual / gravity / sqrt(samples)`` rad if samples are
    independent, more if the motion is slow).
    """

    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rotation: NDArray[np.float64]
    gravity_mps2: float
    residual_rms_mps2: float
    samples: int

    @property
    def tilt_rad(self) -> float:
        """Angle between the sensor's +z and the vehicle's up axis (rad)."""
        return float(np.arccos(np.clip(self.rotation[2, 2], -1.0, 1.0)))

    def summary(self) -> str:
        """One line for reports: angles in degrees, |g|, residual, sample count."""
        return (f'mounting roll {math.degrees(self.roll_rad):.2f} deg, pitch '
                f'{math.degrees(self.pitch_rad):.2f} deg from gravity, yaw '
                f'{math.degrees(self.yaw_rad):.2f} deg as given (not observable from gravity); '
                f'|g| {self.gravity_mps2:.3f} m/s^2, residual r.m.s. '
                f'{self.residual_rms_mps2:.3f} m/s^2 over {self.samples} samples')


def estimate_mounting(specific_force: ArrayLike, *, yaw_rad: float = 0.0) -> MountingEstimate:
    """
    Find the mounting roll and pitch that put the mean specific force on the vehicle's +z.

    At rest, or averaged over a drive, specific force (REP 145) points up with length g. With
    ``g = mean(specific_force)`` in the sensor frame, ``roll = atan2(g_y, g_z)`` and
    ``pitch = atan2(-g_x, hypot(g_y, g_z))`` solve ``Ry(pitch) Rx(roll) g = |g| z``: the usual
    accelerometer tilt formulas in the convention of :func:`mounting_rotation`. Yaw (rotation
    about the vertical) does not change gravity's direction, so no gravity data can reveal it:
    it is taken from the caller (default 0: sensor x projects onto vehicle forward).

    :param specific_force: (n, 3) sensor-frame specific force, m/s^2, gravity included.
    :raises InputError: empty or non-finite data, or a mean far from 1 g (no gravity in the
        data, gravity already removed, or not m/s^2).
    """
    forces = as_vectors('specific_force', specific_force)
    if len(forces) == 0 or not np.all(np.isfinite(forces)):
        raise InputError(f'specific_force must hold finite samples to find the mounting, got '
                         f'{len(forces)} rows, {int(np.sum(~np.isfinite(forces)))} non-finite')
    mean = forces.mean(axis=0)
    gravity = float(np.linalg.norm(mean))
    if not 0.5 * STANDARD_GRAVITY_MPS2 <= gravity <= 1.5 * STANDARD_GRAVITY_MPS2:
        raise InputError(f'mean specific force is {gravity:.3f} m/s^2, expected about '
                         f'{STANDARD_GRAVITY_MPS2} (gravity included, in m/s^2)')
    roll = math.atan2(mean[1], mean[2])
    pitch = math.atan2(-mean[0], math.hypot(mean[1], mean[2]))
    residual = float(np.sqrt(np.mean(np.sum((forces - mean) ** 2, axis=1))))
    return MountingEstimate(roll_rad=roll, pitch_rad=pitch, yaw_rad=float(yaw_rad),
                            rotation=mounting_rotation(roll, pitch, yaw_rad),
                            gravity_mps2=gravity, residual_rms_mps2=residual,
                            samples=len(forces))


def as_rotation(rotation: ArrayLike) -> NDArray[np.float64]:
    matrix = np.asarray(rotation, dtype=float)
    if matrix.shape != (3, 3):
        raise ParameterError(f'mounting rotation must be a (3, 3) matrix, got {matrix.shape}')
    if not (np.allclose(matrix @ matrix.T, np.eye(3), atol=1e-9)
            and np.isclose(np.linalg.det(matrix), 1.0, atol=1e-9)):
        raise ParameterError('mounting rotation must be orthonormal with determinant +1, got '
                             f'{matrix.tolist()}')
    return matrix


def gravity_tilt_deg(specific_force: ArrayLike) -> float:
    """
    Angle between a (mean) vehicle-frame specific force and the vehicle's up axis, deg.

    At rest specific force points up (REP 145), so 0 is level and 180 upside down; NaN for a
    zero or non-finite vector (no direction to tell).
    """
    vector = np.asarray(specific_force, dtype=float).reshape(3)
    norm = float(np.linalg.norm(vector))
    if not math.isfinite(norm) or norm == 0.0:
        return math.nan
    return math.degrees(math.acos(max(-1.0, min(1.0, vector[2] / norm))))
