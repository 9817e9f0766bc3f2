"""
Synthetic road data in three dimensions: six-channel floor IMU, measured IMUs of a model kind.

ROS-free; ``synth --road 3d`` (docs/synth3d.md). The floor motion comes from
:func:`npts_ros.sim.fullcar.synthesize_floor_motion_3d` (two ISO 8608 tracks with the
isotropic-road coherence, bumps, potholes and corners through a full-car ambulance); the
floor IMU records all six channels (:func:`npts_ros.sim.sensor.simulate_imu`, specific force
with gravity in its sensor frame, the body's roll and pitch tilting gravity).

With ``with_measured`` the NPTS model of ``kind`` (:func:`npts_ros.physics.kinds.
build_system`, inputs by name from the floor's six channels: its specific force minus the
rest reading ``[0, 0, g]``, gravity's tilt included, and its angular rates; the floor IMU is
at O, the point under the NPTS centre of mass) is driven by the *true* floor motion and read
by two more IMUs (the model starts in the steady state of the first input, as the node's
:class:`~npts_ros.physics.stepper.ModelStepper` does, and is stepped by it: first-order
hold, what ``scipy.signal.lsim`` computes):

- ``npts/imu`` at the NPTS centre of mass ``(0, 0, r)``: the kind's body-axis specific
  forces there (:func:`~npts_ros.physics.kinds.build_point_rows`) and the NPTS's absolute
  angular rates (the kind's rate states);
- ``neonate/imu`` at the neonate ``(f, y_patient, h)``, on the mattress: the kind's
  ``neonate_*_acc`` outputs (a channel a kind has no neonate output for, the x of
  ``pitch``, is the NPTS point there, the mattress moving only along z), the NPTS's rates.

A channel the kind does not model (it holds that direction to the floor: ``roll`` holds x,
pitch and yaw; ``pitch`` holds y, roll and yaw; ``3d`` holds yaw) reads the floor's. The
model outputs are specific force minus rest in NPTS body axes, so each IMU reads them plus
``[0, 0, g]`` (``simulate_imu`` with a level attitude), plus its noise.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from npts_ros.imu.samples import ImuArrays
from npts_ros.msgs.topics import (
    FLOOR_IMU_FRAME_ID,
    FLOOR_IMU_TOPIC,
    NEONATE_IMU_FRAME_ID,
    NEONATE_IMU_TOPIC,
    NPTS_IMU_FRAME_ID,
    NPTS_IMU_TOPIC,
)
from npts_ros.physics.kinds import INPUT_NAMES_3D, build_point_rows, build_system
from npts_ros.physics.model import DEFAULT_SURGE_MOMENT, LinearSystem, SurgeMoment
from npts_ros.physics.params import PAPER_PARAMETERS, NptsParameters
from npts_ros.physics.stepper import ModelStepper
from npts_ros.sim.fullcar import AMBULANCE_VAN_3D, FloorMotion3D, FullCar, \
    synthesize_floor_motion_3d
from npts_ros.sim.road import SpeedEvent
from npts_ros.sim.road3d import Corner, RoadEvent
from npts_ros.sim.sensor import (
    TYPICAL_ACCEL_NOISE_DENSITY,
    TYPICAL_GYRO_NOISE_DENSITY,
    simulate_imu,
)

__all__ = ['RoadRecording3D', 'floor_inputs_6', 'measured_system', 'synthesize_recording_3d']

_AXES = ('x', 'y', 'z')
_ROTATIONS = ('roll', 'pitch', 'yaw')


@dataclasses.dataclass(frozen=True)
class RoadRecording3D:
    """
    A synthetic 3-D recording: the IMUs' readings and the truth behind them.

    ``floor`` (``npts``, ``neonate`` with measured IMUs) as
    :class:`~npts_ros.imu.samples.ImuArrays`; ``motion`` the true floor motion; ``truth``
    (n, outputs) the kind's outputs ``output_names`` for it, ``inputs`` the model inputs
    (n, 6: :data:`~npts_ros.physics.kinds.INPUT_NAMES_3D`).
    """

    floor: ImuArrays
    motion: FloorMotion3D
    kind: str
    npts: ImuArrays | None = None
    neonate: ImuArrays | None = None
    truth: NDArray[np.float64] | None = None
    inputs: NDArray[np.float64] | None = None
    output_names: tuple[str, ...] = ()


def floor_inputs_6(motion: FloorMotion3D) -> NDArray[np.float64]:
    """(n, 6) the floor's :data:`~npts_ros.physics.kinds.INPUT_NAMES_3D`: specific force
    minus rest (m/s^2, gravity tilt included) and angular rates (rad/s)."""
    return np.column_stack([motion.specific_force_minus_rest(), motion.angular_velocity])


def measured_system(params: NptsParameters, kind: str, *,
                    surge_moment: SurgeMoment = DEFAULT_SURGE_MOMENT
                    ) -> tuple[LinearSystem, dict[str, int | None]]:
    """
    The kind's system with the measured IMUs' channels appended as outputs.

    :return: the system (its outputs: the kind's, then the appended ones) and, for each of
        ``npts_{x,y,z}_acc_imu``, ``neonate_{x,y,z}_acc_imu``, ``npts_{roll,pitch,yaw}_rate``,
        its output row, or None where the kind holds that direction to the floor.
    """
    system = build_system(params, kind, surge_moment=surge_moment)
    rows_c, rows_d, rows = [system.C], [system.D], {}
    count = system.C.shape[0]

    def append(name: str, c_row: NDArray, d_row: NDArray) -> None:
        nonlocal count
        rows_c.append(c_row[None])
        rows_d.append(d_row[None])
        rows[name] = count
        count += 1

    for body, point in (('npts', (0.0, 0.0, params.r)),
                        ('neonate', (params.f, params.y_patient, params.h))):
        c_point, d_point, names = build_point_rows(params, kind, point,
                                                   surge_moment=surge_moment)
        for axis in _AXES:
            output = f'{body}_{axis}_acc'
            if body == 'neonate' and output in system.output_names:
                row = system.output_index(output)
                append(f'{output}_imu', system.C[row], system.D[row])
            elif f'point_{axis}_acc' in names:
                row = names.index(f'point_{axis}_acc')
                append(f'{output}_imu', c_point[row], d_point[row])
            else:
                rows[f'{output}_imu'] = None
    states = system.state_names
    for rotation in _ROTATIONS:
        name = f'npts_{rotation}_rate'
        if name in states:
            append(name, np.eye(len(states))[states.index(name)], np.zeros(system.B.shape[1]))
        else:
            rows[name] = None
    extended = dataclasses.replace(system, C=np.vstack(rows_c), D=np.vstack(rows_d),
                                   output_names=system.output_names + tuple(
                                       name for name, row in rows.items() if row is not None))
    return extended, rows


def synthesize_recording_3d(
    *,
    duration_s: float,
    fs: float,
    road_class: str | None = 'C',
    speed_kmh: float = 70.0,
    seed: int = 0,
    with_measured: bool = False,
    kind: str = '3d',
    params: NptsParameters | None = None,
    events: Sequence[SpeedEvent] = (),
    surge_rms_mps2: float = 0.2,
    corners: Sequence[Corner] = (),
    road_events: Sequence[RoadEvent] = (),
    vehicle: FullCar = AMBULANCE_VAN_3D,
    stamp_jitter_s: float = 0.0,
    mounting: NDArray[np.float64] | None = None,
    start_time_s: float = 0.0,
    surge_moment: SurgeMoment = DEFAULT_SURGE_MOMENT,
    noise: bool = True,
) -> RoadRecording3D:
    """
    Synthesise a 3-D road recording (module docstring), deterministic for ``seed``.

    Arguments as :func:`npts_ros.sim.synth.synthesize_recording`, plus ``kind`` (the model
    kind of the measured IMUs), ``corners``, ``road_events`` (bumps and potholes),
    ``vehicle`` (the full car; its tracks set the track width), ``road_class`` None for a
    smooth road and ``noise`` False for noise-free IMUs. The random draws (road, surge,
    then IMU noise from ``seed + 1..3``) follow :func:`~npts_ros.sim.synth.
    synthesize_recording`'s.
    """
    motion = synthesize_floor_motion_3d(
        duration_s=duration_s, fs=fs, road_class=road_class, speed_kmh=speed_kmh, seed=seed,
        vehicle=vehicle, events=events, surge_rms_mps2=surge_rms_mps2, corners=corners,
        road_events=road_events)
    t = motion.t_s + start_time_s
    densities = dict(accel_noise_density=TYPICAL_ACCEL_NOISE_DENSITY if noise else 0.0,
                     gyro_noise_density=TYPICAL_GYRO_NOISE_DENSITY if noise else 0.0)
    floor = simulate_imu(t, motion.linear_acc, motion.angular_velocity,
                         vehicle_from_sensor=mounting, roll_rad=motion.roll_rad,
                         pitch_rad=motion.pitch_rad, stamp_jitter_s=stamp_jitter_s,
                         seed=seed + 1, topic=FLOOR_IMU_TOPIC, frame_id=FLOOR_IMU_FRAME_ID,
                         **densities)
    if not with_measured:
        return RoadRecording3D(floor=floor, motion=motion, kind=kind)
    p = params or PAPER_PARAMETERS
    system, rows = measured_system(p, kind, surge_moment=surge_moment)
    inputs = floor_inputs_6(motion)
    u = inputs[:, [INPUT_NAMES_3D.index(name) for name in system.input_names]]
    y = ModelStepper(system).run(u, 1.0 / fs)

    def channel(name: str, floor_column: int) -> NDArray[np.float64]:
        row = rows[name]
        return inputs[:, floor_column] if row is None else y[:, row]

    rates = np.column_stack([channel(f'npts_{r}_rate', 3 + i)
                             for i, r in enumerate(_ROTATIONS)])
    readings = {}
    for body, seed_offset, topic, frame in (
            ('npts', 2, NPTS_IMU_TOPIC, NPTS_IMU_FRAME_ID),
            ('neonate', 3, NEONATE_IMU_TOPIC, NEONATE_IMU_FRAME_ID)):
        force = np.column_stack([channel(f'{body}_{a}_acc_imu', i)
                                 for i, a in enumerate(_AXES)])
        readings[body] = simulate_imu(t, force, rates, stamp_jitter_s=stamp_jitter_s,
                                      seed=seed + seed_offset, topic=topic, frame_id=frame,
                                      **densities)
    n_kind = len(system.output_names) - sum(row is not None for row in rows.values())
    return RoadRecording3D(floor=floor, motion=motion, kind=kind, npts=readings['npts'],
                           neonate=readings['neonate'], truth=y[:, :n_kind], inputs=inputs,
                           output_names=system.output_names[:n_kind])
