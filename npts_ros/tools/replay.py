"""
``replay``: run a recorded floor IMU through the estimator offline (report), or publish it live.

Offline (``replay BAG -o OUT``) :func:`npts_ros.offline.replay_offline` streams the bag in
chunks through one :class:`~npts_ros.estimator.Estimator`, the same pipeline the live node
runs, and writes the output folder: ``predicted.csv``, ``metrics.json``, ``bag/`` (rosbag2,
mcap: the input IMU topics and the predicted ``npts/accel``, ``neonate/accel``) and the PSD
plots of the paper's Figs. 6-8 (predicted vs measured when ``npts/imu``/``neonate/imu``
exist). Live (``replay BAG --live``) the bag's topics are published with their recorded QoS
and ``/clock`` by :mod:`npts_ros.tools.live` (imported only then: offline needs no rclpy).

Decisions the report states in ``metrics.json``:

* settings: every section of ``--params FILE`` (the node's params file: model, input,
  mounting, psd, metrics), so one file gives the same numbers live and offline; the
  options below override it; ``metrics.json`` records the settings used;
* sample times, guards, mounting and the lever arm: the input stage's (the node's) rules;
  ``--time-source`` and ``--mounting ROLL,PITCH,YAW`` (radians, or degrees with a ``deg``
  suffix, URDF ``rpy`` convention) or ``auto`` force them;
* spectra: whole-record Welch PSDs (:func:`npts_ros.report.spectra.record_psd`) with the
  paper's 1000-point segments, or ``samples // 4`` for short records; when the Nyquist
  frequency is below the model's highest natural frequency no spectrum or PSD peak is given,
  because the record cannot contain the band where the NPTS and the neonate respond.

Bad bags end with one line and exit status 2 (:class:`~npts_ros.errors.NptsError`); a
damaged bag first gets the report of what was read before the damage. Ctrl-C, SIGTERM or
SIGHUP stops after the current chunk, writes the report of what was processed (marked
partial; a readable ``bag/``) and exits with 128 + the signal number (130 for Ctrl-C).

This module is the command line only: arguments, and the summary it prints.
"""

from __future__ import annotations

import argparse
import math
import re
import sys

from typing import Any

from npts_ros.config import load_settings
from npts_ros.config.files import OVERRIDE_HELP, parse_overrides
from npts_ros.config.settings import unknown_setting_note
from npts_ros.errors import Interrupted, ParameterError
from npts_ros.offline import ReplayResult, replay_offline
from npts_ros.report.spectra import COMPARISON_BAND_HZ
from npts_ros.report.verdict import verdict_sentence

#: Gravity further than this from the vehicle's up axis is warned about (fit's default), deg.
TILT_WARNING_DEG = 10.0

# TILT_WARNING_DEG and parse_mounting are what ``fit`` shares with the replay's options.
__all__ = ['TILT_WARNING_DEG', 'add_arguments', 'parse_mounting', 'overrides_from', 'run',
           'summary_text']


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the ``replay`` options (offline report and ``--live``)."""
    parser.add_argument('bag', help='rosbag2 folder, .mcap/.db3 file or ROS 1 .bag file')
    parser.add_argument('-o', '--output', metavar='OUT',
                        help='output folder of the offline report (created)')
    parser.add_argument('--imu-topic', metavar='T',
                        help='floor IMU topic (default: floor/imu, else the only Imu topic)')
    parser.add_argument('--params', metavar='FILE',
                        help="the node's ROS 2 params file: every section is used (default: "
                             "the paper's model and the node's defaults)")
    parser.add_argument('-p', dest='param', action='append', default=[],
                        metavar='NAME:=VALUE', help=OVERRIDE_HELP)
    parser.add_argument('--mounting', metavar='auto|ROLL,PITCH,YAW',
                        help='sensor orientation in the vehicle frame, radians (or NNdeg), '
                             'URDF rpy convention; auto = from gravity (default: the params '
                             'file, else 0,0,0)')
    parser.add_argument('--time-source', choices=('auto', 'header', 'receive', 'bag'),
                        help='sample times: header stamps, bag receive times (receive or '
                             'bag), or auto (header unless unusable or far worse; default: '
                             'the params file, else auto)')
    parser.add_argument('--exposure', type=float, metavar='S',
                        help='daily exposure duration for the ISO 2631-1 Annex B caution '
                             'zones, s; VDV(S) is then extrapolated from the record length '
                             '(default: the params file, else 0 = the transport as '
                             'recorded, its own duration)')
    parser.add_argument('--estimation', choices=('open_loop', 'kalman'),
                        help='open_loop, or kalman: the model corrected by the NPTS IMU '
                             '(default: the params file\'s estimation.mode, else open_loop)')
    parser.add_argument('--no-plots', action='store_true', help='skip the PSD plots')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace the files of an earlier replay in OUT')
    parser.add_argument('--chunk-size', type=int, default=10_000, metavar='N',
                        help='IMU samples read per chunk (default 10000)')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    live = parser.add_argument_group('live publishing (--live)')
    live.add_argument('--live', action='store_true',
                      help='publish the bag on ROS 2 instead of writing a report')
    live.add_argument('--rate', type=float, default=1.0, metavar='X',
                      help='playback speed factor (default 1.0)')
    live.add_argument('--loop', action='store_true', help='play the bag again and again')
    live.add_argument('--topics', nargs='+', metavar='T',
                      help='topics to publish (default: every topic of a known type)')
    live.add_argument('--remap', action='append', default=[], metavar='FROM:=TO',
                      help='publish topic FROM as TO (repeatable), e.g. /imu/data:=floor/imu')
    live.add_argument('--clock-hz', type=float, default=100.0, metavar='HZ',
                      help='/clock publication rate, Hz of wall time (default 100; 0: off)')
    live.add_argument('--wait-for', action='append', default=[], metavar='TOPIC',
                      help='wait until TOPIC (published name) has a subscriber (repeatable; '
                           'default: wait for a subscriber on an IMU topic, then start '
                           'anyway after --wait-timeout)')
    live.add_argument('--no-wait', action='store_true',
                      help='start publishing at once, even with no subscriber yet')
    live.add_argument('--wait-timeout', type=float, default=30.0, metavar='S',
                      help='give up waiting for subscribers after S seconds (default 30)')
    live.add_argument('--delay', type=float, default=0.0, metavar='S',
                      help='sleep S seconds after the publishers are created (default 0)')


def run(args: argparse.Namespace) -> int:
    """Run the offline report or, with ``--live``, the live publisher."""
    if args.live:
        from npts_ros.tools import live
        return live.run(args)
    if not args.output:
        raise ParameterError('offline replay needs -o OUT (or --live to publish the bag)')
    settings = load_settings(args.params, overrides=overrides_from(args))
    for key in settings.unknown:
        print(f'npts_ros replay: warning: {settings.source}: {unknown_setting_note(key)}: '
              'ignored, as the node does', file=sys.stderr)
    result = replay_offline(
        args.bag, args.output, imu_topic=args.imu_topic, settings=settings,
        plots=not args.no_plots, overwrite=args.overwrite, chunk_size=args.chunk_size,
        progress=None if args.quiet else sys.stderr)
    print(summary_text(result))
    if result.error is not None:
        raise result.error
    if result.stop_signal is not None:
        raise Interrupted(result.stop_signal)
    return 0


def overrides_from(args: argparse.Namespace) -> dict[str, Any]:
    """The settings the command line gives (``-p``, then ``--mounting``, ``--time-source``,
    ``--exposure``)."""
    overrides: dict[str, Any] = parse_overrides(getattr(args, 'param', None) or [])
    if getattr(args, 'mounting', None):
        mounting = parse_mounting(args.mounting)
        if mounting == 'auto':
            overrides['mounting.mode'] = 'auto'
        else:
            overrides.update({'mounting.mode': 'fixed', 'mounting.roll_rad': mounting[0],
                              'mounting.pitch_rad': mounting[1],
                              'mounting.yaw_rad': mounting[2]})
    if getattr(args, 'estimation', None):
        overrides['estimation.mode'] = args.estimation
    if getattr(args, 'time_source', None):
        overrides['input.stamp_source'] = ('receive' if args.time_source == 'bag'
                                           else args.time_source)
    if getattr(args, 'exposure', None) is not None:
        overrides['metrics.exposure_s'] = args.exposure
    return overrides


def parse_mounting(text: str) -> str | tuple[float, float, float]:
    """
    ``'auto'``, ``ROLL,PITCH,YAW`` or a lone ``ROLL`` (an IMU on its side), in radians (a
    value may end in ``deg`` for degrees).

    :raises ParameterError: not three finite numbers.
    """
    if text.strip().lower() == 'auto':
        return 'auto'
    parts = [p.strip() for p in text.split(',')]
    if len(parts) == 1:
        parts += ['0', '0']             # one angle: the roll (yaw and pitch 0)
    if len(parts) != 3:
        raise ParameterError(f"--mounting must be 'auto', ROLL or ROLL,PITCH,YAW, got {text!r}")
    angles = []
    for part in parts:
        match = re.fullmatch(r'([-+0-9.eE]+)\s*(deg)?', part)
        try:
            value = float(match.group(1)) if match else math.nan
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise ParameterError(f'--mounting value {part!r} is not a number (radians, or '
                                 f"degrees with 'deg'), in {text!r}")
        angles.append(math.radians(value) if match and match.group(2) else value)
    return (angles[0], angles[1], angles[2])


def summary_text(result: ReplayResult) -> str:
    """The short end-of-run summary printed on stdout."""
    m = result.metrics
    lines = [f'replay: {m.input.bag} -> {result.out}']
    lines.append(
        f'  {m.input.floor_topic}: {m.samples} samples used, {m.skipped_samples} skipped, '
        f"{_fmt(m.sample_rate_hz, '.3f')} Hz, {_fmt(m.duration_s, '.2f')} s (sample times: "
        f'{m.time_source.used})')
    aw = ', '.join(f"{name} {_fmt(channel.iso.a_w, '.3f')}"
                   for name, channel in (('neonate', m.neonate), ('NPTS', m.npts),
                                         ('floor', m.floor)))
    lines.append(f'  a_w (ISO 2631-1 Wk, exposure index) m/s^2: {aw}')
    lines.append(f'  verdict: {verdict_sentence(m.to_json())}')
    peaks = ', '.join(f"{key} {_fmt(peak, '.2f')}"
                      for key, peak in (('floor', m.floor.psd_peak_hz),
                                        ('npts', m.npts.psd_peak_hz),
                                        ('npts_pitch', m.npts_pitch.psd_peak_hz),
                                        ('neonate', m.neonate.psd_peak_hz)))
    lines.append(f'  PSD peak Hz: {peaks}')
    reason = m.psd.reason
    if reason and not any(reason in w for w in m.warnings):
        lines.append(f'  spectra: {reason}')
    for key, item in (m.comparison.entries.items() if m.comparison else ()):
        lines.append(f"  measured vs predicted {key}: PSD RMSE {_fmt(item.psd_rmse_db, '.2f')} "
                     f'dB ({COMPARISON_BAND_HZ[0]}-{COMPARISON_BAND_HZ[1]} Hz)')
    if m.input.synthetic:
        lines.append('  synthetic bag: its measured IMUs are the model plus noise (its '
                     'metadata says so); agreement here is no validation of the model')
    for warning in m.warnings:
        lines.append(f'  warning: {warning}')
    lines.append('wrote:')
    lines.extend(f'  {p}' for p in result.paths)
    return '\n'.join(lines)


def _fmt(value: float | None, spec: str) -> str:
    if value is not None and math.isfinite(value):
        return format(value, spec)
    return 'n/a'
