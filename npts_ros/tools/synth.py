"""``synth``: write a synthetic road bag (ISO 8608 road, half-car ambulance, IMU model)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from npts_ros.bag.writer import BagWriter
from npts_ros.errors import ParameterError
from npts_ros.config import load_parameters
from npts_ros.msgs.cdr import imu_cdr
from npts_ros.msgs.topics import IMU_TYPE
from npts_ros.physics.params import PAPER_PARAMETERS
from npts_ros.sim.road import ISO8608_GD_N0_M3, SpeedEvent
from npts_ros.sim.synth import synthesize_recording


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the ``synth`` options."""
    parser.add_argument('-o', '--output', required=True, metavar='BAG',
                        help='rosbag2 folder to create (mcap storage)')
    parser.add_argument('--duration', type=float, default=60.0, metavar='S',
                        help='length in seconds (default 60)')
    parser.add_argument('--rate', type=float, default=400.0, metavar='HZ',
                        help='IMU sample rate in Hz (default 400)')
    parser.add_argument('--road-class', default='C', choices=sorted(ISO8608_GD_N0_M3),
                        help='ISO 8608 road class (default C)')
    parser.add_argument('--speed-kmh', type=float, default=70.0, metavar='V',
                        help='cruise speed in km/h (default 70)')
    parser.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    parser.add_argument('--with-measured', action='store_true',
                        help='add npts/imu and neonate/imu simulated from the NPTS model')
    parser.add_argument('--params', metavar='FILE',
                        help='params file for the measured IMUs (default the paper\'s)')
    parser.add_argument('--brake', type=float, nargs=3, action='append', default=[],
                        metavar=('START_S', 'DURATION_S', 'DELTA_KMH'),
                        help='a speed change (repeatable), e.g. --brake 20 6 -20')
    parser.add_argument('--stamp-jitter', type=float, default=20e-6, metavar='S',
                        help='header stamp jitter std in seconds (default 20e-6)')
    parser.add_argument('--no-compress', action='store_true',
                        help='write uncompressed mcap chunks (default: zstd, ~6x smaller)')
    parser.add_argument('--start-time', type=float, default=1.7e9, metavar='S',
                        help='header stamp of the first sample, s since epoch (default 1.7e9)')


def run(args: argparse.Namespace) -> int:
    """Synthesise and write the bag."""
    if args.duration <= 0 or args.rate <= 0:
        raise ParameterError(f'--duration and --rate must be > 0, got {args.duration} s and '
                             f'{args.rate} Hz')
    output = Path(args.output)
    params = load_parameters(args.params) if args.params else PAPER_PARAMETERS
    events = tuple(SpeedEvent(start_s=s, duration_s=d, delta_speed_kmh=v)
                   for s, d, v in args.brake)
    recording = synthesize_recording(
        duration_s=args.duration, fs=args.rate, road_class=args.road_class,
        speed_kmh=args.speed_kmh, seed=args.seed, with_measured=args.with_measured,
        params=params, events=events, stamp_jitter_s=args.stamp_jitter,
        start_time_s=args.start_time)
    with BagWriter(output, compress=not args.no_compress) as bag:
        for record in (recording.floor, recording.npts, recording.neonate):
            if record is None:
                continue
            bag.add_topic(record.topic, IMU_TYPE)
            bag.write_many(record.topic, record.receive_time_ns, imu_cdr(
                record.header_stamp_ns, record.linear_acceleration, record.angular_velocity,
                frame_id=record.frame_id(0),
                angular_velocity_covariance=_isotropic(record.angular_velocity_covariance0[0]),
                linear_acceleration_covariance=_isotropic(
                    record.linear_acceleration_covariance0[0])))
    motion = recording.motion
    print(f'wrote {output}: {len(motion.t_s)} samples at {args.rate:g} Hz, '
          f'{args.duration:g} s, ISO 8608 class {args.road_class} at {args.speed_kmh:g} km/h'
          f'{", with npts/imu and neonate/imu" if args.with_measured else ""}')
    print(f'  floor r.m.s.: vertical {np.std(motion.floor_z_acc):.3f} m/s^2, '
          f'pitch rate {np.std(motion.floor_pitch_rate):.4f} rad/s, '
          f'surge {np.std(motion.floor_x_acc):.3f} m/s^2')
    return 0


def _isotropic(variance: float) -> NDArray[np.float64]:
    """Row-major 3x3 covariance with ``variance`` on the diagonal."""
    return np.diag([variance] * 3).ravel()
