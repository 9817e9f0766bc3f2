"""
Synthetic road data: what the floor IMU (and, for ``fit``, the NPTS and manikin IMUs) record.

ROS-free. The floor motion comes from :mod:`npts_ros.sim.road` (ISO 8608 profile through a
van-ambulance half-car), the IMU readings from :mod:`npts_ros.sim.sensor`. With
``with_measured`` the NPTS model (:mod:`npts_ros.physics.model`, the same discretisation the node
uses) is driven by the *true* floor motion and its outputs are read by two more simulated
IMUs, at the stretcher's centre of mass (``npts/imu``) and at the manikin's chest
(``neonate/imu``): ground truth for ``fit`` and for predicted-vs-measured plots.

The model's surge input is the floor's longitudinal *specific force*
``x'' - g sin(theta)``, not the kinematic ``x''``: the stretcher locks carry the NPTS along
the tilted floor, and the force they carry is its mass times the specific force along the
floor, gravity's component ``g sin(theta)`` included (equivalence principle; derived in
docs/kalman_and_options.md, "Gravity tilt in the surge input"). It is what the floor IMU's
x accelerometer measures, so the truth and the estimator see the same input above the
gravity tracker's cutoff. (The vertical input keeps ``z''``: the tilt's share there,
``g (cos(theta) - 1)``, is second order.)

Simplifications, documented: the measured IMUs see the vertical and pitch motion of the
model plus the floor's surge (the small pitch-induced surge at their height is left out);
the neonate's IMU pitches with the NPTS.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from npts_ros.imu.gravity import STANDARD_GRAVITY_MPS2
from npts_ros.imu.samples import ImuArrays
from npts_ros.msgs.topics import (
    FLOOR_IMU_FRAME_ID,
    FLOOR_IMU_TOPIC,
    NEONATE_IMU_FRAME_ID,
    NEONATE_IMU_TOPIC,
    NPTS_IMU_FRAME_ID,
    NPTS_IMU_TOPIC,
)
from npts_ros.physics.model import DEFAULT_SURGE_MOMENT, LinearSystem, SurgeMoment, state_space
from npts_ros.physics.params import NptsParameters
from npts_ros.physics.stepper import ModelStepper
from npts_ros.sim.halfcar import FloorMotion, synthesize_floor_motion
from npts_ros.sim.road import SpeedEvent
from npts_ros.sim.sensor import simulate_imu

_PITCH_RATE_STATE = 4      # q2' in npts_ros.physics.model.STATE_NAMES
_REL_PITCH_STATE = 1       # w2 = q2 - theta


@dataclasses.dataclass(frozen=True)
class RoadRecording:
    """
    A synthetic recording: the IMUs' readings and the truth behind them.

    ``floor`` (and ``npts``, ``neonate`` when simulated) are the IMUs' readings as
    :class:`~npts_ros.imu.samples.ImuArrays` with their topic and frame_id (sensor frame,
    specific force with gravity, header stamps in ns); ``motion`` is the true
    floor motion; ``truth`` (n, 3) the model's outputs ``[npts_z_acc, npts_pitch_acc,
    neonate_z_acc]`` for the true floor motion (m/s^2, rad/s^2), None without measured IMUs.
    """

    floor: ImuArrays
    motion: FloorMotion
    npts: ImuArrays | None = None
    neonate: ImuArrays | None = None
    truth: NDArray[np.float64] | None = None
    inputs: NDArray[np.float64] | None = None


def model_inputs(motion: FloorMotion) -> NDArray[np.float64]:
    """
    The model inputs ``[z'', theta', x'' - g sin(theta)]`` of true floor motion, (n, 3).

    The surge column is the floor's longitudinal specific force (module docstring), REP 103
    (pitch nose-down positive: nose down, gravity pulls forward, the x accelerometer reads
    ``x'' - g sin(theta)``), m/s^2.
    """
    surge = motion.floor_x_acc - STANDARD_GRAVITY_MPS2 * np.sin(motion.floor_pitch_rad)
    return np.column_stack([motion.floor_z_acc, motion.floor_pitch_rate, surge])


def synthesize_recording(*, duration_s: float, fs: float, road_class: str = 'C',
                         speed_kmh: float = 70.0, seed: int = 0,
                         with_measured: bool = False,
                         params: NptsParameters | None = None,
                         events: tuple[SpeedEvent, ...] = (),
                         surge_rms_mps2: float = 0.2,
                         stamp_jitter_s: float = 0.0,
                         mounting: NDArray[np.float64] | None = None,
                         start_time_s: float = 0.0,
                         surge_moment: SurgeMoment = DEFAULT_SURGE_MOMENT) -> RoadRecording:
    """
    Synthesise a road recording (module docstring), deterministic for ``seed``.

    :param duration_s: length, s. :param fs: IMU rate, Hz.
    :param road_class: ISO 8608 class 'A'..'H'. :param speed_kmh: cruise speed, km/h.
    :param with_measured: also simulate the NPTS and neonate IMUs from the model.
    :param params: model parameters for the measured IMUs (default the paper's).
    :param events: speed changes (braking, accelerating).
    :param surge_rms_mps2: low-frequency random surge of the driver, m/s^2 r.m.s.
    :param stamp_jitter_s: std of the header stamps' jitter, s.
    :param mounting: floor IMU vehicle_from_sensor rotation (identity by default).
    :param start_time_s: header stamp of the first sample, s.
    :param surge_moment: the model's surge moment for the measured IMUs
        (``model.surge_moment``).
    """
    motion = synthesize_floor_motion(duration_s=duration_s, fs=fs, road_class=road_class,
                                     speed_kmh=speed_kmh, seed=seed, events=events,
                                     surge_rms_mps2=surge_rms_mps2)
    t = motion.t_s
    floor = simulate_imu(t + start_time_s, motion.linear_acceleration(),
                         motion.angular_velocity(), vehicle_from_sensor=mounting,
                         pitch_rad=motion.floor_pitch_rad, stamp_jitter_s=stamp_jitter_s,
                         seed=seed + 1, topic=FLOOR_IMU_TOPIC, frame_id=FLOOR_IMU_FRAME_ID)
    if not with_measured:
        return RoadRecording(floor=floor, motion=motion)

    from npts_ros.physics.params import PAPER_PARAMETERS
    system = state_space(params or PAPER_PARAMETERS, surge_moment=surge_moment)
    # Extra outputs: the NPTS absolute pitch rate and its pitch relative to the floor, for
    # the gyro and the gravity tilt the measured IMUs see.
    extended = LinearSystem(
        A=system.A, B=system.B,
        C=np.vstack([system.C, np.eye(6)[[_PITCH_RATE_STATE, _REL_PITCH_STATE]]]),
        D=np.vstack([system.D, np.zeros((2, 3))]), axes=system.axes)
    u = model_inputs(motion)
    y = ModelStepper(extended).run(u, 1.0 / fs)
    npts_z, npts_pitch_acc, neonate_z, pitch_rate, rel_pitch = y.T
    pitch = motion.floor_pitch_rad + rel_pitch
    rates = np.column_stack([np.zeros_like(t), pitch_rate, np.zeros_like(t)])
    npts = simulate_imu(t + start_time_s, np.column_stack([motion.floor_x_acc, np.zeros_like(t),
                                                           npts_z]),
                        rates, pitch_rad=pitch, stamp_jitter_s=stamp_jitter_s, seed=seed + 2,
                        topic=NPTS_IMU_TOPIC, frame_id=NPTS_IMU_FRAME_ID)
    neonate = simulate_imu(t + start_time_s,
                           np.column_stack([motion.floor_x_acc, np.zeros_like(t), neonate_z]),
                           rates, pitch_rad=pitch, stamp_jitter_s=stamp_jitter_s, seed=seed + 3,
                           topic=NEONATE_IMU_TOPIC, frame_id=NEONATE_IMU_FRAME_ID)
    return RoadRecording(floor=floor, motion=motion, npts=npts, neonate=neonate,
                         truth=np.column_stack([npts_z, npts_pitch_acc, neonate_z]), inputs=u)
