"""
``synth``: write a synthetic road bag (ISO 8608 road, half-car ambulance, IMU model).

Every argument is checked before anything is written, and the whole recording is
synthesised in memory first (:data:`MAX_MEMORY_BYTES` bounds it, about
:data:`BYTES_PER_SAMPLE` a sample); the bag is written only then, in blocks. A bag that
cannot be finished (an error, Ctrl-C, SIGTERM, SIGHUP) is removed rather than left half
written. An existing output is replaced only with ``--overwrite``, and only if it is a bag
folder (:func:`npts_ros.offline.outputs.check_bag_path`).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import shutil
from collections.abc import Mapping
from contextlib import suppress
from pathlib import Path

import numpy as np

from npts_ros.bag.summary import SYNTHETIC_KEY, SYNTHETIC_MEASURED_KEY, SYNTHETIC_NOTE_KEY
from npts_ros.bag.writer import BagWriter
from npts_ros.config.files import OVERRIDE_HELP, parse_overrides
from npts_ros.config import load_settings
from npts_ros.imu.samples import NS_PER_S, ImuArrays
from npts_ros.msgs.cdr import imu_cdr
from npts_ros.msgs.topics import IMU_TYPE
from npts_ros.errors import ParameterError
from npts_ros.offline.outputs import check_bag_path, remove_earlier_bag
from npts_ros.offline.stop import raise_on_stop
from npts_ros.physics.model import DEFAULT_SURGE_MOMENT
from npts_ros.physics.model3d import KINDS
from npts_ros.physics.params import PAPER_PARAMETERS
from npts_ros.sim.fullcar import AMBULANCE_VAN_3D
from npts_ros.sim.road import ISO8608_GD_N0_M3, SpeedEvent
from npts_ros.sim.road3d import TRACKS, Corner, RoadEvent
from npts_ros.sim.synth import RoadRecording, synthesize_recording
from npts_ros.sim.synth3d import RoadRecording3D, synthesize_recording_3d

#: Topics and frame ids written.
TOPICS = {'floor': ('floor/imu', 'floor_imu'), 'npts': ('npts/imu', 'npts_imu'),
          'neonate': ('neonate/imu', 'neonate_imu')}
#: Peak memory of the synthesis per sample, bytes: measured 350-560 floor only and 650-700
#: with the measured IMUs (1 kHz at 70 km/h, 400 Hz at 30 km/h, 100 Hz at 120 km/h), rounded up.
BYTES_PER_SAMPLE = 800
#: The same on the 3-D road (``--road 3d``): measured 960 with the measured IMUs (1 kHz,
#: 600 s, 70 km/h), rounded up.
BYTES_PER_SAMPLE_3D = 1100
#: Memory synth may plan to use, bytes (4 GiB: 5.4 million samples, 89 min at 1 kHz).
MAX_MEMORY_BYTES = 4 * 2**30
#: Samples serialised per write (bounds the memory of the messages).
WRITE_BLOCK = 50_000
#: Last second a builtin_interfaces/Time can hold (int32 seconds).
MAX_STAMP_S = 2**31 - 1

_GIB = 2**30


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the ``synth`` options."""
    parser.add_argument('-o', '--output', required=True, metavar='BAG',
                        help='rosbag2 folder to create (mcap storage)')
    parser.add_argument('--duration', type=float, default=60.0, metavar='S',
                        help='length in seconds (default 60; at most '
                             f'{MAX_MEMORY_BYTES // BYTES_PER_SAMPLE:,} samples, '
                             f'{MAX_MEMORY_BYTES // _GIB} GiB of memory)')
    parser.add_argument('--rate', type=float, default=400.0, metavar='HZ',
                        help='IMU sample rate in Hz (default 400)')
    parser.add_argument('--road-class', default='C', choices=sorted(ISO8608_GD_N0_M3),
                        help='ISO 8608 road class (default C)')
    parser.add_argument('--speed-kmh', type=float, default=70.0, metavar='V',
                        help='cruise speed in km/h (default 70)')
    parser.add_argument('--seed', type=int, default=0, help='random seed >= 0 (default 0)')
    parser.add_argument('--with-measured', action='store_true',
                        help='add npts/imu and neonate/imu simulated from the NPTS model')
    parser.add_argument('--params', metavar='FILE',
                        help='params file for the measured IMUs: model.* and model.surge_moment '
                        '(default the paper\'s Tables I and III, surge moment dalembert)')
    parser.add_argument('--npts-clock-offset', type=float, default=0.0, metavar='S',
                        help='with --with-measured: npts/imu header stamps this far ahead of '
                        'the floor IMU\'s (a second device\'s clock; negative: behind; '
                        'default 0)')
    parser.add_argument('--neonate-clock-offset', type=float, default=0.0, metavar='S',
                        help='with --with-measured: the same for neonate/imu (default 0)')
    parser.add_argument('-p', dest='param', action='append', default=[],
                        metavar='NAME:=VALUE', help=OVERRIDE_HELP)
    parser.add_argument('--brake', type=float, nargs=3, action='append', default=[],
                        metavar=('START_S', 'DURATION_S', 'DELTA_KMH'),
                        help='a speed change (repeatable), e.g. --brake 20 6 -20')
    parser.add_argument('--stamp-jitter', type=float, default=20e-6, metavar='S',
                        help='header stamp jitter std in seconds (default 20e-6)')
    parser.add_argument('--no-compress', action='store_true',
                        help='write uncompressed mcap chunks (default: zstd, ~6x smaller)')
    parser.add_argument('--start-time', type=float, default=1.7e9, metavar='S',
                        help='header stamp of the first sample, s since epoch (default 1.7e9)')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace an earlier bag folder at BAG')
    add_road_3d_arguments(parser)


def add_road_3d_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the 3-D road options (docs/synth3d.md); any of them implies ``--road 3d``."""
    group = parser.add_argument_group(
        '3-D road', 'two ISO 8608 wheel tracks, a full car that rolls, corners, bumps and '
        'potholes, six-channel floor IMU (docs/synth3d.md); any option below but --road '
        'implies --road 3d, without them the output is the 2-D road as before')
    group.add_argument('--road', choices=('2d', '3d'), default=None,
                       help='2d: one track, half-car (the default); 3d: two tracks, full car')
    group.add_argument('--kind', choices=KINDS, default=None,
                       help='model kind of the measured IMUs on the 3-D road (default 3d)')
    group.add_argument('--track-width', type=float, default=None, metavar='M',
                       help=f'distance between the wheel tracks, m (default '
                            f'{AMBULANCE_VAN_3D.track_front_m:g})')
    group.add_argument('--corner', type=float, nargs=3, action='append', default=None,
                       metavar=('START_S', 'DURATION_S', 'RADIUS_M'),
                       help='a turn (repeatable), radius > 0 left, < 0 right, with 2 s '
                            'raised-cosine curvature transitions, e.g. --corner 5 12 25')
    group.add_argument('--bump', nargs='+', action='append', default=None,
                       metavar='H L AT [TRACK]',
                       help='a bump H m high and L m long (haversine) that the front wheels '
                            'reach at AT s, or AT m ahead of them at the start when AT ends '
                            'in m (120m), on TRACK left|right|both (default both); '
                            'repeatable, e.g. --bump 0.05 0.5 12 left')
    group.add_argument('--pothole', nargs='+', action='append', default=None,
                       metavar='D L AT [TRACK]',
                       help='a pothole D m deep and L m long, as --bump, e.g. '
                            '--pothole 0.04 0.6 20 right')


def run(args: argparse.Namespace) -> int:
    """Check the arguments, synthesise, then write the bag."""
    output = Path(args.output)
    samples = check_arguments(args)
    check_bag_path(output, overwrite=args.overwrite)
    settings = (load_settings(args.params, overrides=parse_overrides(args.param))
                if args.params or args.param else None)
    params = settings.params if settings else PAPER_PARAMETERS
    events = tuple(SpeedEvent(start_s=s, duration_s=d, delta_speed_kmh=v)
                   for s, d, v in args.brake)
    surge_moment = settings.estimator.surge_moment if settings else DEFAULT_SURGE_MOMENT
    road_3d = road_3d_options(args)
    try:
        if road_3d is not None:
            recording: RoadRecording | RoadRecording3D = synthesize_recording_3d(
                duration_s=args.duration, fs=args.rate, road_class=args.road_class,
                speed_kmh=args.speed_kmh, seed=args.seed, with_measured=args.with_measured,
                params=params, events=events, stamp_jitter_s=args.stamp_jitter,
                start_time_s=args.start_time, surge_moment=surge_moment, **road_3d)
        else:
            recording = synthesize_recording(
                duration_s=args.duration, fs=args.rate, road_class=args.road_class,
                speed_kmh=args.speed_kmh, seed=args.seed, with_measured=args.with_measured,
                params=params, events=events, stamp_jitter_s=args.stamp_jitter,
                start_time_s=args.start_time, surge_moment=surge_moment)
        recording = _clock_offsets(recording, args.npts_clock_offset,
                                   args.neonate_clock_offset)
        _check_stamps(recording, args.start_time)
        if args.overwrite:
            remove_earlier_bag(output)
        write_bag(output, recording, compress=not args.no_compress,
                  custom_data=synthetic_custom_data(args))
    except MemoryError:
        msg = (f'out of memory synthesising {samples} samples (about '
               f'{samples * BYTES_PER_SAMPLE / _GIB:.2g} GiB planned): shorten --duration or '
               'lower --rate')
        raise ParameterError(msg) from None
    motion = recording.motion
    print(f'wrote {output}: {len(motion.t_s)} samples at {args.rate:g} Hz, '
          f'{args.duration:g} s, ISO 8608 class {args.road_class} at {args.speed_kmh:g} km/h'
          f'{", with npts/imu and neonate/imu" if args.with_measured else ""}')
    print(f'  floor r.m.s.: vertical {np.std(motion.floor_z_acc):.3f} m/s^2, '
          f'pitch rate {np.std(motion.floor_pitch_rate):.4f} rad/s, '
          f'surge {np.std(motion.floor_x_acc):.3f} m/s^2')
    if isinstance(recording, RoadRecording3D):
        floor = recording.motion
        print(f'  3-D road (kind {recording.kind}): floor lateral r.m.s. '
              f'{np.std(floor.linear_acc[:, 1]):.3f} m/s^2, roll rate '
              f'{np.std(floor.angular_velocity[:, 0]):.4f} rad/s, peak roll '
              f'{np.degrees(np.abs(floor.roll_rad).max()):.2f} deg')
    return 0


def _clock_offsets(recording: RoadRecording | RoadRecording3D, npts_s: float,
                   neonate_s: float) -> RoadRecording | RoadRecording3D:
    """The measured IMUs' header stamps moved by their clock offsets (receive times kept:
    the recorder's clock)."""
    moved = {}
    for name, offset in (('npts', npts_s), ('neonate', neonate_s)):
        imu = getattr(recording, name)
        if imu is not None and offset:
            moved[name] = dataclasses.replace(
                imu, header_stamp_ns=imu.header_stamp_ns + int(round(offset * 1e9)))
    return dataclasses.replace(recording, **moved) if moved else recording


def road_3d_options(args: argparse.Namespace) -> dict | None:
    """
    The 3-D road's keyword arguments of :func:`synthesize_recording_3d`, or None for the
    2-D road (no 3-D option given, or ``--road 2d``).

    :raises ParameterError: a 3-D option with ``--road 2d``, or a bad value.
    """
    given = [name for name in ('kind', 'track_width', 'corner', 'bump', 'pothole')
             if getattr(args, name, None) is not None]
    road = getattr(args, 'road', None)
    if road == '2d' and given:
        raise ParameterError(f'--{given[0].replace("_", "-")} needs the 3-D road; drop '
                             '--road 2d (any 3-D option implies --road 3d)')
    if road != '3d' and not given:
        return None
    samples = args.duration * args.rate
    if samples * BYTES_PER_SAMPLE_3D > MAX_MEMORY_BYTES:
        limit = MAX_MEMORY_BYTES // BYTES_PER_SAMPLE_3D
        raise ParameterError(
            f'--duration {args.duration:g} s at --rate {args.rate:g} Hz is {samples:.3g} '
            f'samples, above the 3-D road\'s limit of {limit:,} samples '
            f'({BYTES_PER_SAMPLE_3D} bytes a sample, {MAX_MEMORY_BYTES // _GIB} GiB); write '
            'several shorter bags (different --seed)')
    vehicle = AMBULANCE_VAN_3D
    if args.track_width is not None:
        if not (math.isfinite(args.track_width) and 0.5 <= args.track_width <= 3.0):
            raise ParameterError(f'--track-width must be 0.5..3 m, got {args.track_width:g}')
        vehicle = dataclasses.replace(vehicle, track_front_m=args.track_width,
                                      track_rear_m=args.track_width)
    corners = []
    for start, duration, radius in args.corner or ():
        try:
            corners.append(Corner(start_s=start, duration_s=duration, radius_m=radius))
        except ParameterError as error:
            raise ParameterError(f'--corner {start:g} {duration:g} {radius:g}: {error}') \
                from None
    road_events = tuple(_road_event('--bump', tokens, +1.0) for tokens in args.bump or ()) \
        + tuple(_road_event('--pothole', tokens, -1.0) for tokens in args.pothole or ())
    return dict(kind=args.kind or '3d', vehicle=vehicle, corners=tuple(corners),
                road_events=road_events)


def _road_event(option: str, tokens: list[str], sign: float) -> RoadEvent:
    """``H L AT [TRACK]`` of --bump / --pothole as a RoadEvent (one line if wrong)."""
    what = 'height' if sign > 0 else 'depth'
    if len(tokens) not in (3, 4):
        raise ParameterError(f'{option} takes {what.upper()[0]} L AT [TRACK], got '
                             f'{" ".join(tokens)!r}')
    at_token = tokens[2].strip()
    by_distance = at_token.endswith('m')
    try:
        size, length = (float(v) for v in tokens[:2])
        at = float(at_token[:-1] if by_distance else at_token)
    except ValueError:
        raise ParameterError(f'{option} {" ".join(tokens)}: {what}, length and AT (seconds, '
                             'or metres with an m: 120m) must be numbers') from None
    track = tokens[3] if len(tokens) == 4 else 'both'
    if track not in TRACKS:
        raise ParameterError(f'{option} {" ".join(tokens)}: TRACK must be one of '
                             f'{", ".join(TRACKS)}, got {track!r}')
    if not (math.isfinite(size) and 0 < size <= 0.3):
        raise ParameterError(f'{option}: {what} must be > 0 and <= 0.3 m, got {size:g}')
    if not (math.isfinite(length) and length > 0):
        raise ParameterError(f'{option}: length must be > 0 m, got {length:g}')
    place = {'distance_m': at} if by_distance else {'time_s': at}
    return RoadEvent(height_m=sign * size, length_m=length, track=track, **place)


def check_arguments(args: argparse.Namespace) -> int:
    """
    Refuse, in one line, arguments synth cannot honour; returns the number of samples.

    :raises ParameterError: a non-finite or out-of-range value, stamps past what a ROS time
        holds, or a recording larger than :data:`MAX_MEMORY_BYTES`.
    """
    for name, value in (('--duration', args.duration), ('--rate', args.rate)):
        if not (math.isfinite(value) and value > 0):
            raise ParameterError(f'{name} must be a finite number > 0, got {value:g}')
    for name, value in (('--npts-clock-offset', args.npts_clock_offset),
                        ('--neonate-clock-offset', args.neonate_clock_offset)):
        if not (math.isfinite(value) and abs(value) <= 10.0):
            raise ParameterError(f'{name} must be a finite number of seconds within +-10, '
                                 f'got {value:g}')
    samples = args.duration * args.rate
    if samples * BYTES_PER_SAMPLE > MAX_MEMORY_BYTES:
        limit = MAX_MEMORY_BYTES // BYTES_PER_SAMPLE
        raise ParameterError(
            f'--duration {args.duration:g} s at --rate {args.rate:g} Hz is {samples:.3g} '
            f'samples, about {samples * BYTES_PER_SAMPLE / _GIB:.3g} GiB in memory '
            f'({BYTES_PER_SAMPLE} bytes a sample): above synth\'s limit of '
            f'{MAX_MEMORY_BYTES // _GIB} GiB, {limit:,} samples ({limit / args.rate / 3600:.3g} '
            'h at this rate); write several shorter bags (different --seed)')
    if args.seed < 0:
        raise ParameterError(f'--seed must be >= 0 (numpy seeds are non-negative), got '
                             f'{args.seed}')
    if not (math.isfinite(args.start_time) and args.start_time >= 0):
        raise ParameterError(f'--start-time must be a finite number of seconds >= 0 since the '
                             f'epoch, got {args.start_time:g}')
    if args.start_time + args.duration > MAX_STAMP_S:
        raise ParameterError(f'--start-time {args.start_time:g} s + --duration '
                             f'{args.duration:g} s ends past {MAX_STAMP_S} s, the last time a '
                             'ROS stamp (int32 seconds) holds')
    if not (math.isfinite(args.stamp_jitter) and args.stamp_jitter >= 0):
        raise ParameterError(f'--stamp-jitter must be a finite number >= 0 s, got '
                             f'{args.stamp_jitter:g}')
    return round(samples)


def _check_stamps(recording: RoadRecording, start_time_s: float) -> None:
    """Refuse stamps a bag cannot hold (the jitter can put the first ones before 0)."""
    first = min(int(r.header_stamp_ns.min()) for r in _records(recording).values()) / NS_PER_S
    if first < 0:
        raise ParameterError(f'--start-time {start_time_s:g} s with the stamp jitter puts the '
                             f'first header stamp at {first:.3g} s, before the epoch: use a '
                             '--start-time of at least 1 s')


def _records(recording: RoadRecording) -> dict[str, ImuArrays]:
    records = {'floor': recording.floor, 'npts': recording.npts,
               'neonate': recording.neonate}
    return {name: record for name, record in records.items() if record is not None}


def synthetic_custom_data(args: argparse.Namespace) -> dict[str, str]:
    """
    The bag's statement that it is synthetic, for its rosbag2 ``custom_data``
    (:data:`~npts_ros.bag.summary.SYNTHETIC_KEY`): ``replay`` reads it and ``report.html``
    says so, because the "measured" IMUs of a synth bag are the model plus noise.
    """
    measured = ([f'/{TOPICS[k][0]}' for k in ('npts', 'neonate')] if args.with_measured
                else [])
    note = (f'python -m npts_ros synth: /{TOPICS["floor"][0]} a simulated ISO 8608 class '
            f'{args.road_class} road at {args.speed_kmh:g} km/h (seed {args.seed})')
    if measured:
        note += (f'; {" and ".join(measured)} the model ({args.params or "paper parameters"})'
                 ' plus sensor noise')
    return {SYNTHETIC_KEY: 'true', SYNTHETIC_MEASURED_KEY: ','.join(measured),
            SYNTHETIC_NOTE_KEY: note}


def write_bag(output: Path, recording: RoadRecording, *, compress: bool,
              custom_data: Mapping[str, str] | None = None) -> None:
    """
    Write the recording's IMUs as a rosbag2 (mcap) at ``output``, which must not exist,
    with ``custom_data`` in its metadata (:func:`synthetic_custom_data`).

    Stop signals raise at once here (:func:`~npts_ros.offline.stop.raise_on_stop`) and a bag
    that cannot be finished is removed, so a half-written bag never blocks the path.
    """
    with raise_on_stop():
        bag = BagWriter(output, compress=compress)      # refuses an existing path
        try:
            for key, value in (custom_data or {}).items():
                bag.set_custom_data(key, value)
            for name, record in _records(recording).items():
                topic, frame_id = TOPICS[name]
                stamps_ns = record.header_stamp_ns
                gyro_covariance = np.diag([record.angular_velocity_covariance0[0]] * 3).ravel()
                accel_covariance = np.diag(
                    [record.linear_acceleration_covariance0[0]] * 3).ravel()
                bag.add_topic(topic, IMU_TYPE)
                for start in range(0, len(stamps_ns), WRITE_BLOCK):
                    block = slice(start, start + WRITE_BLOCK)
                    bag.write_many(topic, record.receive_time_ns[block], imu_cdr(
                        stamps_ns[block], record.linear_acceleration[block],
                        record.angular_velocity[block], frame_id=frame_id,
                        angular_velocity_covariance=gyro_covariance,
                        linear_acceleration_covariance=accel_covariance))
            bag.close()
        except BaseException:
            with suppress(Exception):
                bag.close()
            shutil.rmtree(output, ignore_errors=True)   # ours: BagWriter created it
            raise
