"""
From floor IMU messages to the model's inputs: samples, mounting, gravity, sample period.

The live node and the offline replay both go through this module, so they cannot diverge:

1. :func:`imu_sample_from_msg` turns a ``sensor_msgs/msg/Imu`` into an :class:`ImuSample`. It
   reads fields by name only, so rclpy messages and rosbags dataclasses (ROS 2 and ROS 1 bags)
   give the same sample; :func:`sample_problem` says why a sample cannot be used.
2. :func:`mounting_rotation` (or :func:`estimate_mounting` for ``--mounting auto``) gives the
   rotation from the sensor frame into the vehicle frame of REP 103 (x forward, y left, z up).
3. :class:`GravityRemover` subtracts the slowly tracked static part of the specific force
   (gravity plus any mounting tilt, REP 145 specific force includes gravity): that part is
   not floor motion (MODEL.md, "Stepping it in real time").
4. :class:`PeriodEstimator` finds the sample period from header stamps robustly and
   classifies every stamp (duplicate, backwards, gap).
5. :func:`model_inputs` orders the vehicle-frame quantities as the model's inputs
   ``u = [z'', theta', x'']`` (MODEL.md, "Driving it from a floor IMU"), in REP 103 axes; the
   model converts to the paper's SAE axes itself. :class:`FloorInputStream` chains 2, 3 and 5.

Every streaming class has a batch twin giving the same numbers: :class:`GravityRemover` and
:func:`remove_gravity`, :class:`PeriodEstimator` and :func:`check_stamps`,
:class:`FloorInputStream` and :func:`floor_inputs`. Stamps are integer nanoseconds, as in
``builtin_interfaces/msg/Time`` and rosbag2, so differences are exact even at epoch times.
This module imports neither rclpy nor any message package.
"""

from __future__ import annotations

import bisect
import collections
import dataclasses
import math
from collections.abc import Iterable
from typing import Any, Literal

import numpy as np
import scipy.ndimage
import scipy.signal
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from npts_ros.errors import InputError, ParameterError

#: Standard gravity (m/s^2), only used to check that data hold gravity at all.
STANDARD_GRAVITY_MPS2 = 9.80665
#: Default cutoff (Hz) of the gravity tracker: well below the 0.5 Hz where ISO 2631-1 starts.
GRAVITY_CUTOFF_HZ = 0.05
#: The model's inputs in order (REP 103): heave acc. (m/s^2), pitch rate (rad/s), surge acc.
MODEL_INPUT_NAMES = ('floor_z_acc', 'floor_pitch_rate', 'floor_x_acc')

_NS_PER_S = 1_000_000_000
_DIRECT_ROWS = 8   # blocks up to this many rows skip scipy's call overhead
_AXES = ('x', 'y', 'z')


# --- messages -> samples -------------------------------------------------------------------

@dataclasses.dataclass(frozen=True, slots=True)
class ImuSample:
    """
    One IMU message as the core uses it (sensor frame, SI units, REP 145).

    ``stamp_ns`` is the header stamp in integer nanoseconds; ``specific_force`` (3,) is
    ``linear_acceleration`` in m/s^2 with gravity included (at rest a level sensor reads
    ``+9.81`` on its up axis); ``angular_velocity`` (3,) is in rad/s. ``has_orientation`` is
    False when ``orientation_covariance[0] == -1`` (REP 145: no orientation estimate); the
    model never uses orientation, so this is information, not a fault.
    """

    stamp_ns: int
    specific_force: NDArray[np.float64]
    angular_velocity: NDArray[np.float64]
    frame_id: str
    has_orientation: bool = True

    @property
    def stamp_s(self) -> float:
        """Header stamp in seconds (float; use ``stamp_ns`` for exact differences)."""
        return self.stamp_ns / _NS_PER_S


def imu_sample_from_msg(msg: Any) -> ImuSample:
    """
    Convert a ``sensor_msgs/msg/Imu`` message into an :class:`ImuSample`.

    Duck-typed: any object with the Imu field names works (rclpy messages, rosbags dataclasses
    of ROS 2 and ROS 1 bags), so live and replayed data take one path. Values are copied, not
    checked: see :func:`sample_problem`.

    :raises InputError: ``msg`` lacks an Imu field.
    """
    try:
        stamp = msg.header.stamp
        acc = msg.linear_acceleration
        gyro = msg.angular_velocity
        return ImuSample(
            stamp_ns=int(stamp.sec) * _NS_PER_S + int(stamp.nanosec),
            specific_force=_frozen_vector((acc.x, acc.y, acc.z)),
            angular_velocity=_frozen_vector((gyro.x, gyro.y, gyro.z)),
            frame_id=str(msg.header.frame_id),
            has_orientation=bool(msg.orientation_covariance[0] != -1.0),
        )
    except AttributeError as err:
        raise InputError(f'message of type {type(msg).__name__} is not a sensor_msgs/msg/Imu: '
                         f'{err}') from err


def sample_problem(sample: ImuSample) -> str | None:
    """
    Say why ``sample`` cannot drive the model, or return None if it can.

    Checked: every ``linear_acceleration`` and ``angular_velocity`` component finite; header
    stamp neither zero (the driver did not stamp it) nor negative. Not problems: a missing
    orientation (covariance -1, REP 145; never used) and the frame_id (compare it with the
    configured one where the mounting is set).
    """
    for field, vector in (('linear_acceleration', sample.specific_force),
                          ('angular_velocity', sample.angular_velocity)):
        for axis, value in zip(_AXES, vector):
            if not math.isfinite(value):
                return f'{field}.{axis} is {value} (expected a finite number)'
    if sample.stamp_ns == 0:
        return 'header.stamp is zero (expected the sample time; the driver did not set it)'
    if sample.stamp_ns < 0:
        return f'header.stamp is negative ({sample.stamp_s} s)'
    return None


@dataclasses.dataclass(frozen=True, slots=True)
class ImuArrays:
    """
    Many samples as arrays: ``stamp_ns`` (n,) int64, ``specific_force`` and
    ``angular_velocity`` (n, 3) float64, sensor frame, units of :class:`ImuSample`.
    """

    stamp_ns: NDArray[np.int64]
    specific_force: NDArray[np.float64]
    angular_velocity: NDArray[np.float64]

    def __post_init__(self) -> None:
        """Check dtypes and shapes once."""
        stamps = np.asarray(self.stamp_ns)
        if stamps.ndim != 1 or not np.issubdtype(stamps.dtype, np.integer):
            raise InputError(f'stamp_ns must be a 1-D integer array (nanoseconds), got shape '
                             f'{stamps.shape} dtype {stamps.dtype}')
        object.__setattr__(self, 'stamp_ns', stamps.astype(np.int64, copy=False))
        for name in ('specific_force', 'angular_velocity'):
            vectors = _as_vectors(name, getattr(self, name))
            if len(vectors) != len(stamps):
                raise InputError(f'{name} has {len(vectors)} rows, expected {len(stamps)} '
                                 f'(one per stamp)')
            object.__setattr__(self, name, vectors)

    def __len__(self) -> int:
        """Number of samples."""
        return len(self.stamp_ns)

    @property
    def stamp_s(self) -> NDArray[np.float64]:
        """Header stamps in seconds (float; use ``stamp_ns`` for exact differences)."""
        return self.stamp_ns / _NS_PER_S

    @classmethod
    def from_samples(cls, samples: Iterable[ImuSample]) -> ImuArrays:
        """Stack samples, in the order given, into arrays."""
        samples = list(samples)
        return cls(stamp_ns=np.array([s.stamp_ns for s in samples], dtype=np.int64),
                   specific_force=np.array([s.specific_force for s in samples]).reshape(-1, 3),
                   angular_velocity=np.array([s.angular_velocity for s in samples])
                   .reshape(-1, 3))


def imu_arrays_from_msgs(msgs: Iterable[Any]) -> ImuArrays:
    """Convert Imu messages with :func:`imu_sample_from_msg` and stack them (no filtering)."""
    return ImuArrays.from_samples(imu_sample_from_msg(msg) for msg in msgs)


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
    forces = _as_vectors('specific_force', specific_force)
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
        block = _as_vectors('specific_force', forces)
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
    forces = _as_vectors('specific_force', specific_force)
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


# --- sample period from stamps --------------------------------------------------------------

StampKind = Literal['first', 'ok', 'duplicate', 'backwards', 'gap']

# Differences within a quarter of the window's median (|k - m| <= m // 4 in integer ns, which
# is |k - m| <= m / 4 exactly) are averaged into the period.
_BAND_DIVISOR = 4
# Window slot not filled yet (sorts after every real difference).
_EMPTY_NS = np.iinfo(np.int64).max
_KIND_CODES = ('first', 'ok', 'duplicate', 'backwards', 'gap')
_ROWS_PER_CHUNK = 4096


@dataclasses.dataclass(frozen=True, slots=True)
class StampCheck:
    """
    What :meth:`PeriodEstimator.update` found for one stamp.

    ``kind``: ``'first'`` (nothing to compare with), ``'ok'``, ``'duplicate'`` (dt == 0),
    ``'backwards'`` (dt < 0), ``'gap'`` (dt > gap_factor * period). ``dt_s`` is the difference
    to the previous stamp (NaN for the first); ``missed`` the samples apparently missing before
    this one, ``max(0, round(dt / period) - 1)`` with the period before this stamp;
    ``period_s`` and ``jitter_s`` the estimates after it (NaN until known);
    ``rate_changed`` True when the period has moved by more than the tolerance.
    """

    kind: StampKind
    dt_s: float
    missed: int
    period_s: float
    jitter_s: float
    rate_changed: bool


class PeriodEstimator:
    """
    Sample period from header stamps: a drifting median of the last stamp differences.

    The last ``window`` positive differences are kept (duplicates and backward steps are not
    periods; gaps are, so that a lasting drop in rate is adopted once it fills half the
    window). Their lower median ``m`` is robust to jitter and to single outliers; the
    period is the mean of the differences within 25 % of ``m``, which is as robust but far
    more precise under stamp jitter (consecutive differences of jittered stamps telescope:
    the mean of N of them errs by ``sqrt(2) sigma / N``, the median by about
    ``1.8 sigma / sqrt(N)``). ``jitter_s`` is the standard deviation of those differences.
    After a backward step the estimator follows the new stamps (a bag loop); call
    :meth:`reset` to forget everything.

    The statistics are computed from the integer nanosecond differences (exact sums, so the
    result does not depend on the order of summation): :meth:`update` keeps the window
    sorted and costs a few microseconds a stamp; :meth:`update_many` is its vectorised twin
    for blocks (the same numbers and the same state afterwards).

    :param window: number of positive differences kept (at least 3).
    :param gap_factor: a difference above ``gap_factor * period`` is a gap (> 1).
    :param rate_change_tolerance: relative change of the period, from the value at the last
        report (or when the window first filled), that counts as a rate change (0 to 1).
    """

    def __init__(self, *, window: int = 64, gap_factor: float = 5.0,
                 rate_change_tolerance: float = 0.1) -> None:
        """Check the options; no stamp seen yet."""
        _check_stamp_options(window, gap_factor, rate_change_tolerance)
        self._window = int(window)
        self._gap_factor = float(gap_factor)
        self._tolerance = float(rate_change_tolerance)
        self.reset()

    def reset(self) -> None:
        """Forget all stamps; the next one is ``'first'``."""
        self._last_ns: int | None = None
        self._dts: collections.deque[int] = collections.deque(maxlen=self._window)  # ns
        self._sorted: list[int] = []        # the same differences, ascending
        self._squares: list[int] = []       # their squares, in the same order
        self._total_ns = 0
        self._period = math.nan
        self._jitter = math.nan
        self._reference = math.nan

    @property
    def period_s(self) -> float:
        """Estimated sample period (s); NaN before two distinct stamps."""
        return self._period

    @property
    def rate_hz(self) -> float:
        """Nominal sample rate, ``1 / period_s`` (Hz)."""
        return 1.0 / self._period

    @property
    def jitter_s(self) -> float:
        """Standard deviation of the in-band stamp differences in the window (s)."""
        return self._jitter

    @property
    def achieved_rate_hz(self) -> float:
        """Samples per second actually received over the window, gaps included (Hz)."""
        return len(self._dts) / (self._total_ns * 1e-9) if self._dts else math.nan

    @property
    def last_stamp_ns(self) -> int | None:
        """The newest stamp seen (ns), None after :meth:`reset`."""
        return self._last_ns

    def update(self, stamp_ns: int) -> StampCheck:
        """Classify a new header stamp (integer ns) and update the period estimate."""
        stamp_ns = int(stamp_ns)
        if self._last_ns is None:
            self._last_ns = stamp_ns
            return self._check('first', math.nan, 0, False)
        diff = stamp_ns - self._last_ns
        if diff == 0:
            return self._check('duplicate', 0.0, 0, False)
        self._last_ns = stamp_ns
        dt = diff * 1e-9
        if diff < 0:
            return self._check('backwards', dt, 0, False)
        before = self._period
        kind: StampKind = 'gap' if dt > self._gap_factor * before else 'ok'
        missed = max(0, int(round(dt / before)) - 1) if math.isfinite(before) else 0
        self._insert(diff)
        self._period, self._jitter = _sorted_window_estimates(self._sorted, self._squares)
        changed = False
        if len(self._dts) == self._window:
            if math.isnan(self._reference):
                self._reference = self._period
            elif abs(self._period / self._reference - 1.0) > self._tolerance:
                self._reference = self._period
                changed = True
        return self._check(kind, dt, missed, changed)

    def update_many(self, stamp_ns: ArrayLike) -> StampReport:
        """
        Classify a block of stamps (integer ns), as :meth:`update` on each one in turn would.

        The report holds the :class:`StampCheck` fields per stamp, and the estimator is left
        in the state those updates would leave it in.
        """
        stamps = _as_stamps(stamp_ns)
        n = len(stamps)
        window = self._window
        diffs = np.empty(n, dtype=np.int64)
        if n:
            diffs[1:] = np.diff(stamps)
            diffs[0] = 0 if self._last_ns is None else stamps[0] - self._last_ns
        dt = diffs * 1e-9
        positive = diffs > 0
        if n and self._last_ns is None:
            dt[0] = math.nan
        new = diffs[positive]
        held = len(self._dts)
        tail = np.array(list(self._dts)[held - min(held, window - 1):], dtype=np.int64)
        period_after, jitter_after = _block_window_estimates(tail, new, window)
        seen = np.cumsum(positive) - 1               # latest positive difference so far
        known = seen >= 0
        period = np.where(known, period_after[np.maximum(seen, 0)] if len(new) else 0.0,
                          self._period)
        jitter = np.where(known, jitter_after[np.maximum(seen, 0)] if len(new) else 0.0,
                          self._jitter)
        before = np.concatenate([[self._period], period[:-1]])[:n]
        code = np.ones(n, dtype=np.int8)
        code[diffs == 0] = 2
        code[diffs < 0] = 3
        with np.errstate(invalid='ignore'):
            code[positive & (dt > self._gap_factor * before)] = 4
            missed = np.where(positive & np.isfinite(before),
                              np.maximum(np.rint(dt / before) - 1.0, 0.0), 0.0).astype(np.int64)
        if n and self._last_ns is None:
            code[0] = 0
        # Rate changes: the reference is set when the window first fills.
        start = 0 if math.isfinite(self._reference) else window - 1 - held
        changes, self._reference = _rate_changes(period_after, start, self._reference,
                                                 self._tolerance)
        changed = np.zeros(n, dtype=bool)
        changed[np.flatnonzero(positive)[changes]] = True
        if n:
            self._last_ns = int(stamps[-1])
            self._period, self._jitter = float(period[-1]), float(jitter[-1])
        if len(new):
            self._dts.extend(new[-window:].tolist())
            self._sorted = sorted(self._dts)
            self._squares = [d * d for d in self._sorted]
            self._total_ns = sum(self._dts)
        return StampReport(kind=np.array(_KIND_CODES)[code], dt_s=dt, missed=missed,
                           period_s=period, jitter_s=jitter, rate_changed=changed)

    def _insert(self, diff_ns: int) -> None:
        """Add a positive difference to the window, dropping the oldest if it is full."""
        if len(self._dts) == self._window:
            oldest = self._dts[0]
            at = bisect.bisect_left(self._sorted, oldest)
            del self._sorted[at], self._squares[at]
            self._total_ns -= oldest
        self._dts.append(diff_ns)
        at = bisect.bisect_left(self._sorted, diff_ns)
        self._sorted.insert(at, diff_ns)
        self._squares.insert(at, diff_ns * diff_ns)
        self._total_ns += diff_ns

    def _check(self, kind: StampKind, dt: float, missed: int, changed: bool) -> StampCheck:
        return StampCheck(kind=kind, dt_s=dt, missed=missed, period_s=self._period,
                          jitter_s=self._jitter, rate_changed=changed)


@dataclasses.dataclass(frozen=True, slots=True)
class StampReport:
    """
    :func:`check_stamps` over n stamps: the fields of :class:`StampCheck` as (n,) arrays.

    ``kind`` holds the :data:`StampKind` strings; ``missed`` is int64, ``rate_changed`` bool.
    """

    kind: NDArray[np.str_]
    dt_s: NDArray[np.float64]
    missed: NDArray[np.int64]
    period_s: NDArray[np.float64]
    jitter_s: NDArray[np.float64]
    rate_changed: NDArray[np.bool_]

    def counts(self) -> dict[str, int]:
        """Number of stamps of each kind (every kind present as a key)."""
        return {kind: int(np.sum(self.kind == kind)) for kind in _KIND_CODES}

    @property
    def achieved_rate_hz(self) -> float:
        """Positive differences per second of their sum, over all stamps (Hz)."""
        positive = self.dt_s[self.dt_s > 0.0]
        return len(positive) / float(np.sum(positive)) if len(positive) else math.nan


def check_stamps(stamp_ns: ArrayLike, *, window: int = 64, gap_factor: float = 5.0,
                 rate_change_tolerance: float = 0.1) -> StampReport:
    """
    Batch twin of :class:`PeriodEstimator`: the same checks over an array of stamps.

    The results equal those of feeding the stamps one by one to a new estimator.

    :param stamp_ns: (n,) integer header stamps (ns), in arrival order.
    Other options as for :class:`PeriodEstimator`.
    """
    estimator = PeriodEstimator(window=window, gap_factor=gap_factor,
                                rate_change_tolerance=rate_change_tolerance)
    return estimator.update_many(stamp_ns)


def _as_stamps(stamp_ns: ArrayLike) -> NDArray[np.int64]:
    stamps = np.asarray(stamp_ns)
    if stamps.ndim != 1 or not np.issubdtype(stamps.dtype, np.integer):
        raise InputError(f'stamp_ns must be a 1-D integer array (nanoseconds), got shape '
                         f'{stamps.shape} dtype {stamps.dtype}')
    return stamps.astype(np.int64, copy=False)


def _estimates_from_sums(median_ns: NDArray[np.float64], used: NDArray[np.float64],
                         sum_ns: NDArray[np.float64], sum_sq_ns2: NDArray[np.float64],
                         ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """
    Period and jitter (s) from exact integer sums over the in-band differences.

    ``sum_ns`` is the sum of ``k - m`` and ``sum_sq_ns2`` of ``(k - m)^2`` over the ``used``
    in-band differences ``k`` around the lower median ``m`` (all ns, exact integers given as
    floats): period ``m + sum / used``, jitter ``sqrt(sum_sq / used - (sum / used)^2)``.
    :func:`_sorted_window_estimates` does the same floating-point operations, so the
    streaming and the vectorised estimates are equal, not merely close.
    """
    mean = sum_ns / used
    variance = sum_sq_ns2 / used - mean * mean
    return (median_ns + mean) * 1e-9, np.sqrt(np.maximum(variance, 0.0)) * 1e-9


def _sorted_window_estimates(values: list[int], squares: list[int]) -> tuple[float, float]:
    """Period and jitter (s) of a sorted window of differences (ns) and their squares."""
    m = values[(len(values) - 1) // 2]
    limit = m // _BAND_DIVISOR
    lo = bisect.bisect_left(values, m - limit)
    hi = bisect.bisect_right(values, m + limit)
    used = hi - lo
    total = sum(values[lo:hi])
    sum_sq = sum(squares[lo:hi]) - 2 * m * total + used * m * m
    # The operations of _estimates_from_sums, on Python floats.
    mean = float(total - used * m) / used
    variance = float(sum_sq) / used - mean * mean
    return (float(m) + mean) * 1e-9, math.sqrt(max(variance, 0.0)) * 1e-9


def _block_window_estimates(tail: NDArray[np.int64], new: NDArray[np.int64],
                            window: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """
    Period and jitter (s) after each of the ``new`` differences (ns), vectorised.

    ``tail`` holds up to ``window - 1`` earlier differences (oldest first); the window after
    ``new[j]`` is the last ``window`` of ``tail, new[:j + 1]``.
    """
    if len(new) == 0:
        return np.empty(0), np.empty(0)
    pad = np.full(window - 1 - len(tail), _EMPTY_NS, dtype=np.int64)
    sequence = np.concatenate([pad, tail, new])
    windows = sliding_window_view(sequence, window)
    median = np.empty(len(new), dtype=np.int64)
    partial = min(len(pad), len(new))   # rows with empty slots (the first ones only)
    if partial:
        rows = np.sort(windows[:partial], axis=1)
        count = window - len(pad) + np.arange(partial)
        median[:partial] = rows[np.arange(partial), (count - 1) // 2]
    if partial < len(new):
        # Sliding lower median over full windows: rank (window - 1) // 2, window ending here.
        ranked = scipy.ndimage.rank_filter(sequence[partial:], rank=(window - 1) // 2,
                                           size=window, origin=(window - 1) // 2)
        median[partial:] = ranked[window - 1:]
    period = np.empty(len(new))
    jitter = np.empty(len(new))
    for start in range(0, len(new), _ROWS_PER_CHUNK):             # bounded memory
        rows = slice(start, start + _ROWS_PER_CHUNK)
        period[rows], jitter[rows] = _window_sums_estimates(windows[rows], median[rows])
    return period, jitter


def _window_sums_estimates(windows: NDArray[np.int64], median: NDArray[np.int64],
                           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Period and jitter (s) of windows of differences (ns) with their lower medians."""
    window = windows.shape[1]
    limit = median // _BAND_DIVISOR
    if int(limit.max()) ** 2 * window >= 2 ** 62:     # int64 sums could overflow: exact ints
        rows = [sorted(v for v in row if v != _EMPTY_NS) for row in windows.tolist()]
        pairs = [_sorted_window_estimates(row, [v * v for v in row]) for row in rows]
        return np.array([p for p, _ in pairs]), np.array([j for _, j in pairs])
    deviation = windows - median[:, np.newaxis]
    band = np.abs(deviation) <= limit[:, np.newaxis]
    deviation = np.where(band, deviation, 0)
    used = np.count_nonzero(band, axis=1)
    sum_ns = deviation.sum(axis=1)
    sum_sq = np.einsum('ij,ij->i', deviation, deviation)
    return _estimates_from_sums(median.astype(float), used.astype(float),
                                sum_ns.astype(float), sum_sq.astype(float))


def _rate_changes(period_after: NDArray[np.float64], start: int, reference: float,
                  tolerance: float) -> tuple[NDArray[np.int64], float]:
    """
    Indices (into ``period_after``) where the period left the tolerance, and the reference.

    With a NaN ``reference`` the reference becomes ``period_after[start]`` (the window has
    just filled there) and the search starts after it; otherwise it starts at 0.
    """
    changes = []
    if math.isnan(reference):
        if not 0 <= start < len(period_after):
            return np.array(changes, dtype=np.int64), reference
        reference = float(period_after[start])
    else:
        start = -1
    while True:
        rest = np.abs(period_after[start + 1:] / reference - 1.0) > tolerance
        if not rest.any():
            break
        start += 1 + int(np.argmax(rest))
        changes.append(start)
        reference = float(period_after[start])
    return np.array(changes, dtype=np.int64), reference


def _check_stamp_options(window: int, gap_factor: float, tolerance: float) -> None:
    if int(window) != window or window < 3:
        raise ParameterError(f'period window must be an integer >= 3, got {window}')
    if not (math.isfinite(gap_factor) and gap_factor > 1.0):
        raise ParameterError(f'gap_factor must be > 1, got {gap_factor}')
    if not 0.0 < tolerance < 1.0:
        raise ParameterError(f'rate_change_tolerance must be in (0, 1), got {tolerance}')


# --- model inputs ---------------------------------------------------------------------------

def model_inputs(floor_accel_vehicle: ArrayLike,
                 angular_velocity_vehicle: ArrayLike) -> NDArray[np.float64]:
    """
    Arrange vehicle-frame floor motion as the model's inputs, REP 103 axes.

    Columns :data:`MODEL_INPUT_NAMES`: ``floor_z_acc`` (m/s^2, up +), ``floor_pitch_rate``
    (rad/s about +y, which points left, so positive is nose down), ``floor_x_acc`` (m/s^2,
    forward +) - the inputs ``u = [z'', theta', x'']`` of MODEL.md in REP 103.

    :param floor_accel_vehicle: (3,) or (n, 3) specific force with gravity removed, m/s^2.
    :param angular_velocity_vehicle: same shape, gyro in the vehicle frame, rad/s.
    """
    accel = np.asarray(floor_accel_vehicle, dtype=float)
    rate = np.asarray(angular_velocity_vehicle, dtype=float)
    _as_vectors('floor_accel_vehicle', accel)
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

    :param rotation: (3, 3) vehicle_from_sensor rotation.
    :param fs: sample rate (Hz); :meth:`set_fs` when it changes.
    :param gravity_cutoff_hz: cutoff of the gravity tracker (Hz).
    """

    def __init__(self, *, rotation: ArrayLike, fs: float,
                 gravity_cutoff_hz: float = GRAVITY_CUTOFF_HZ) -> None:
        """Check the rotation and design the gravity tracker."""
        self._rotation_t = _as_rotation(rotation).T
        self._rotation_rows = self._rotation_t.T.tolist()
        self._gravity = GravityRemover(fs=fs, cutoff_hz=gravity_cutoff_hz)

    @property
    def gravity_remover(self) -> GravityRemover:
        """The vehicle-frame gravity tracker (for its ``gravity`` and ``fs``)."""
        return self._gravity

    def set_fs(self, fs: float) -> None:
        """Re-design the gravity tracker for a new sample rate (Hz)."""
        self._gravity.set_fs(fs)

    def reset(self) -> None:
        """Restart the gravity tracker on the next sample."""
        self._gravity.reset()

    def update(self, specific_force: ArrayLike,
               angular_velocity: ArrayLike) -> NDArray[np.float64]:
        """
        Model inputs for one sample (3,) -> (3,) or a block (n, 3) -> (n, 3).

        :param specific_force: sensor frame, m/s^2, gravity included.
        :param angular_velocity: sensor frame, rad/s.
        """
        forces = np.asarray(specific_force, dtype=float)
        rates = np.asarray(angular_velocity, dtype=float)
        if forces.size == 3 and forces.shape == rates.shape and forces.shape[-1] == 3:
            return self._update_one(forces, rates)     # the live path, in Python floats
        forces = forces @ self._rotation_t
        rates = rates @ self._rotation_t
        if rates.shape != forces.shape:
            raise InputError(f'angular_velocity has shape {rates.shape}, expected '
                             f'{forces.shape} like specific_force')
        return _arranged(self._gravity.update(forces), rates)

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
                 gravity_cutoff_hz: float = GRAVITY_CUTOFF_HZ) -> NDArray[np.float64]:
    """
    Batch twin of :class:`FloorInputStream`: (n, 3) sensor-frame arrays to (n, 3) inputs.

    Columns :data:`MODEL_INPUT_NAMES`; options as for :class:`FloorInputStream`.
    """
    rotation_t = _as_rotation(rotation).T
    forces = _as_vectors('specific_force', specific_force) @ rotation_t
    rates = _as_vectors('angular_velocity', angular_velocity) @ rotation_t
    return model_inputs(remove_gravity(forces, fs=fs, cutoff_hz=gravity_cutoff_hz), rates)


# --- helpers --------------------------------------------------------------------------------

def _frozen_vector(values: tuple[float, float, float]) -> NDArray[np.float64]:
    vector = np.array(values, dtype=float)
    vector.flags.writeable = False
    return vector


def _as_vectors(name: str, values: ArrayLike) -> NDArray[np.float64]:
    """``values`` as an (n, 3) float array; a single (3,) vector becomes (1, 3)."""
    array = np.asarray(values, dtype=float)
    if array.ndim not in (1, 2) or array.shape[-1] != 3:
        raise InputError(f'{name} must have shape (3,) or (n, 3), got {array.shape}')
    return array.reshape(-1, 3)


def _as_rotation(rotation: ArrayLike) -> NDArray[np.float64]:
    matrix = np.asarray(rotation, dtype=float)
    if matrix.shape != (3, 3):
        raise ParameterError(f'mounting rotation must be a (3, 3) matrix, got {matrix.shape}')
    if not (np.allclose(matrix @ matrix.T, np.eye(3), atol=1e-9)
            and np.isclose(np.linalg.det(matrix), 1.0, atol=1e-9)):
        raise ParameterError('mounting rotation must be orthonormal with determinant +1, got '
                             f'{matrix.tolist()}')
    return matrix
