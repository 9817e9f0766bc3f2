"""
The model's inputs ``u = [z'', theta', x'']`` from vehicle-frame IMU quantities.

:class:`FloorInputStream` chains mounting, gravity removal and input ordering sample by
sample; :func:`floor_inputs` is its batch twin.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError
from npts_ros.imu.gravity import GRAVITY_CUTOFF_HZ, GravityRemover, remove_gravity
from npts_ros.imu.mounting import as_rotation
from npts_ros.imu.samples import as_vectors



# --- model inputs ---------------------------------------------------------------------------

def model_inputs(floor_accel_vehicle: ArrayLike,
                 angular_velocity_vehicle: ArrayLike) -> NDArray[np.float64]:
    """
    Arrange vehicle-frame floor motion as the model's inputs, REP 103 axes.

    Columns :data:`npts_ros.physics.model.INPUT_NAMES`: ``floor_z_acc`` (m/s^2, up +),
    ``floor_pitch_rate`` (rad/s about +y, which points left, so positive is nose down),
    ``floor_x_acc`` (m/s^2, forward +) - the inputs ``u = [z'', theta', x'']`` of the model
    (docs/model.md), REP 103.

    :param floor_accel_vehicle: (3,) or (n, 3) specific force with gravity removed, m/s^2.
    :param angular_velocity_vehicle: same shape, gyro in the vehicle frame, rad/s.
    """
    accel = np.asarray(floor_accel_vehicle, dtype=float)
    rate = np.asarray(angular_velocity_vehicle, dtype=float)
    as_vectors('floor_accel_vehicle', accel)
    if rate.shape != accel.shape:
        raise InputError(f'angular_velocity_vehicle has shape {rate.shape}, expected '
                         f'{accel.shape} like floor_accel_vehicle')
    return _arranged(accel, rate)


def _arranged(accel: NDArray[np.float64], rate: NDArray[np.float64]) -> NDArray[np.float64]:
    """The columns of :func:`model_inputs`, shapes already checked."""
    return np.concatenate((accel[..., 2:3], rate[..., 1:2], accel[..., 0:1]), axis=-1)


class FloorInputStream:
    """
    Sensor-frame IMU data to model inputs, sample by sample: rotate, remove gravity, arrange.

    ``u = model_inputs(GravityRemover(R f), R w)`` with ``R`` the vehicle_from_sensor
    mounting rotation (:func:`mounting_rotation`); gravity is tracked in the vehicle frame.
    A constant gyro bias needs no removal: it is a constant floor pitch rate, which moves
    nothing in the model.

    An IMU away from the model's reference point (``position_m`` = (x, y, z), REP 103,
    relative to the floor under the NPTS centre of mass) is corrected by
    :class:`LeverArm` for everything but the pitch lever ``-x theta''`` of the vertical input,
    which the model takes exactly (``state_space(..., imu_x_m=x)``).

    :param rotation: (3, 3) vehicle_from_sensor rotation.
    :param fs: sample rate (Hz); :meth:`set_fs` when it changes.
    :param gravity_cutoff_hz: cutoff of the gravity tracker (Hz).
    :param position_m: IMU position relative to the reference point, m (REP 103).
    """

    def __init__(self, *, rotation: ArrayLike, fs: float,
                 gravity_cutoff_hz: float = GRAVITY_CUTOFF_HZ,
                 position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Check the rotation and design the gravity tracker."""
        self._rotation_t = as_rotation(rotation).T
        self._rotation_rows = self._rotation_t.T.tolist()
        self._gravity = GravityRemover(fs=fs, cutoff_hz=gravity_cutoff_hz)
        self._lever = LeverArm(position_m, fs=fs) if any(position_m) else None

    @property
    def gravity_remover(self) -> GravityRemover:
        """The vehicle-frame gravity tracker (for its ``gravity`` and ``fs``)."""
        return self._gravity

    def set_fs(self, fs: float) -> None:
        """Re-design the gravity tracker for a new sample rate (Hz)."""
        self._gravity.set_fs(fs)
        if self._lever is not None:
            self._lever.fs = fs

    def reset(self) -> None:
        """Restart the gravity tracker (and the lever arm's rate history) on the next sample."""
        self._gravity.reset()
        self.new_run()

    def new_run(self) -> None:
        """A new run of samples (after a gap): forget the previous rate, keep gravity."""
        if self._lever is not None:
            self._lever.reset()

    def set_rotation(self, rotation: ArrayLike) -> None:
        """Use another vehicle_from_sensor rotation from the next sample on."""
        self._rotation_t = as_rotation(rotation).T
        self._rotation_rows = self._rotation_t.T.tolist()

    def update(self, specific_force: ArrayLike, angular_velocity: ArrayLike, *,
               periods: ArrayLike | None = None) -> NDArray[np.float64]:
        """
        Model inputs for one sample (3,) -> (3,) or a block (n, 3) -> (n, 3).

        :param specific_force: sensor frame, m/s^2, gravity included.
        :param angular_velocity: sensor frame, rad/s.
        :param periods: (n,) sample periods since the previous sample (after drops), for the
            lever arm's angular accelerations; None: 1 each.
        """
        forces = np.asarray(specific_force, dtype=float)
        rates = np.asarray(angular_velocity, dtype=float)
        if forces.size == 3 and forces.shape == rates.shape and forces.shape[-1] == 3 \
                and self._lever is None:
            return self._update_one(forces, rates)     # the live path, in Python floats
        shape = forces.shape
        forces = forces.reshape(-1, 3) @ self._rotation_t
        rates = rates.reshape(-1, 3) @ self._rotation_t
        if rates.shape != forces.shape:
            raise InputError(f'angular_velocity has shape {rates.shape}, expected '
                             f'{forces.shape} like specific_force')
        if self._lever is not None:
            forces = self._lever.update(forces, rates, periods=periods)
        out = _arranged(self._gravity.update(forces), rates)
        return out.reshape(shape) if len(shape) == 1 else out

    def _update_one(self, force: NDArray[np.float64],
                    rate: NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`update` for one sample, shape (3,) or (1, 3) kept."""
        f = force.ravel().tolist()
        w = rate.ravel().tolist()
        rows = self._rotation_rows
        vehicle = [r[0] * f[0] + r[1] * f[1] + r[2] * f[2] for r in rows]
        pitch = rows[1][0] * w[0] + rows[1][1] * w[1] + rows[1][2] * w[2]
        accel = self._gravity.remove_one(vehicle)
        return np.array([accel[2], pitch, accel[0]]).reshape(force.shape)


def floor_inputs(specific_force: ArrayLike, angular_velocity: ArrayLike, *,
                 rotation: ArrayLike, fs: float,
                 gravity_cutoff_hz: float = GRAVITY_CUTOFF_HZ,
                 position_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 ) -> NDArray[np.float64]:
    """
    Batch twin of :class:`FloorInputStream`: (n, 3) sensor-frame arrays to (n, 3) inputs.

    Columns :data:`npts_ros.physics.model.INPUT_NAMES`; options as for :class:`FloorInputStream`.
    """
    rotation_t = as_rotation(rotation).T
    forces = as_vectors('specific_force', specific_force) @ rotation_t
    rates = as_vectors('angular_velocity', angular_velocity) @ rotation_t
    if any(position_m):
        forces = LeverArm(position_m, fs=fs).update(forces, rates)
    return model_inputs(remove_gravity(forces, fs=fs, cutoff_hz=gravity_cutoff_hz), rates)


class LeverArm:
    """
    Specific force at the reference point from an IMU at ``position_m`` on the rigid floor.

    Rigid-body kinematics (REP 103, vehicle frame): ``a_imu = a_ref + alpha x p +
    omega x (omega x p)``, so ``a_ref = a_imu - alpha x p - omega x (omega x p)`` with
    ``omega`` the gyro and ``p`` the IMU position. Every term is removed here except
    ``-alpha_y x`` of the vertical component (the pitch lever of an IMU ahead of or behind
    the reference point), which the model takes exactly through its state
    (:func:`npts_ros.physics.model.state_space` ``imu_x_m``), with no differentiation of the
    gyro. The remaining angular accelerations are the slopes of the gyro rates between
    samples, ``alpha_k = (omega_k - omega_{k-1}) fs``: the first-order hold's own picture of
    the rates (piecewise linear), at the cost of half a sample of delay; they are zero on
    the first sample after a reset. They matter for ``y`` (roll lever on the vertical) and
    ``z`` (pitch lever on the surge); the centripetal terms are second order in the rates.

    :param position_m: (x, y, z) of the IMU relative to the reference point, m.
    :param fs: sample rate, Hz.
    """

    def __init__(self, position_m: tuple[float, float, float], *, fs: float) -> None:
        """Keep the position; no rate seen yet."""
        self._p = np.asarray(position_m, dtype=float)
        self.fs = float(fs)
        self._previous_rate: NDArray[np.float64] | None = None

    def reset(self) -> None:
        """Forget the previous rate (a new run)."""
        self._previous_rate = None

    def update(self, forces: NDArray[np.float64], rates: NDArray[np.float64], *,
               periods: ArrayLike | None = None) -> NDArray[np.float64]:
        """
        Corrected (n, 3) vehicle-frame specific force from (n, 3) forces and rates.

        :param periods: (n,) sample periods since the previous sample (``m + 1`` after ``m``
            dropped ones), so a slope across a hole is not taken as ``m + 1`` times steeper.
        """
        if not len(rates):
            return forces
        before = rates[:1] if self._previous_rate is None else self._previous_rate[None]
        alpha = np.diff(rates, axis=0, prepend=before) * self.fs
        if periods is not None:
            alpha /= np.asarray(periods, dtype=float).reshape(-1, 1)
        self._previous_rate = rates[-1].copy()
        tangential = np.cross(alpha, self._p)
        tangential[:, 2] += alpha[:, 1] * self._p[0]     # -alpha_y x: taken by the model
        centripetal = np.cross(rates, np.cross(rates, self._p))
        return forces - tangential - centripetal
