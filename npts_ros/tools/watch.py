"""
``watch``: a terminal view of a running estimator node, from its /diagnostics and /psd.

Refreshed every ``--period`` seconds (1 s): the neonate's (and NPTS', floor's) ISO 2631-1
a_w, 1 s running r.m.s., MTVV and VDV, m/s^2 (VDV m/s^1.75), with the Annex B zone for the
node's exposure (an exposure index for the neonate, not a health verdict); the input health
(rate, jitter, refused and missed samples); the rolling PSD's peaks, Hz; the latest shocks
and transients. No ``ros2`` command is needed: it is a plain rclpy node (``npts_watch``)
that only subscribes. ``--count N`` prints N views and exits (``--once``: one), for scripts;
Ctrl-C ends it cleanly. On a terminal each view replaces the last; piped, views follow each
other, separated by a blank line.

:func:`render_view` is the ROS-free part: statuses and a PSD snapshot to text.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Mapping
from typing import Any

from npts_ros.errors import InputError, NptsError
from npts_ros.msgs.topics import topic_name_problem

_LEVELS = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}
_CLEAR = '\x1b[H\x1b[2J'

#: (level, message, values) of a status, by its name.
Statuses = Mapping[str, tuple[int, str, Mapping[str, str]]]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``python -m npts_ros watch``."""
    parser.add_argument('--node', default='estimator',
                        help='name of the estimator node whose statuses to show (estimator)')
    parser.add_argument('--period', type=float, default=1.0, help='refresh period, s (1)')
    parser.add_argument('--count', type=int, default=0,
                        help='print this many views, then exit (default: until Ctrl-C)')
    parser.add_argument('--once', action='store_true', help='print one view and exit')
    parser.add_argument('--timeout', type=float, default=30.0,
                        help='with --count/--once: give up after this many seconds without '
                             '/diagnostics from the node (30)')
    parser.add_argument('--diagnostics-topic', default='/diagnostics')
    parser.add_argument('--psd-topic', default='/psd')
    parser.add_argument('--ros-args', nargs=argparse.REMAINDER, default=[],
                        help='ROS arguments for the watcher node (e.g. -r remappings)')


def _g(values: Mapping[str, str], key: str, unit: str = '') -> str:
    """A diagnostic value with 4 significant digits (and its unit), or '-'."""
    text = values.get(key)
    try:
        number = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return text or '-'
    if not math.isfinite(number):
        return '-'
    return f'{number:.4g}{" " + unit if unit else ""}'


def _channel_line(label: str, status: tuple[int, str, Mapping[str, str]] | None) -> str:
    if status is None:
        return f'{label:<8} (no status yet)'
    level, message, v = status
    zone = v.get('rms_zone', '-')
    line = (f'{label:<8} a_w {_g(v, "a_w", "m/s^2")}  running r.m.s. '
            f'{_g(v, "running_rms", "m/s^2")}  MTVV {_g(v, "mtvv", "m/s^2")}  VDV '
            f'{_g(v, "vdv", "m/s^1.75")}  zone {zone} ({_LEVELS.get(level, level)})')
    if label == 'neonate':
        line += f'\n         {message}'
    return line


def render_view(statuses: Statuses, psd: Any | None, *, node: str, stamp: str) -> str:
    """
    One view (module docstring) from the node's statuses and its latest PSD.

    :param psd: a :class:`~npts_ros.node.messages.PsdSnapshot` or None.
    :param stamp: the wall time the view is for, as text.
    """
    lines = [f'npts_ros watch: node {node!r}, {stamp} (Ctrl-C to stop)']
    for channel in ('neonate', 'npts', 'floor'):
        lines.append(_channel_line(channel, statuses.get(f'{node}: {channel} vibration')))
    neonate = statuses.get(f'{node}: neonate vibration')
    if neonate is not None and 'exposure_s' in neonate[2]:
        v = neonate[2]
        lines.append(f'         exposure {_g(v, "exposure_s", "s")}: caution zone a_w '
                     f'{v.get("rms_caution_zone", "-")} m/s^2; VDV({_g(v, "exposure_s")} s) '
                     f'{_g(v, "vdv_daily", "m/s^1.75")} zone {v.get("vdv_zone", "-")}')
    health = statuses.get(f'{node}: input')
    if health is None:
        lines.append('input    (no status yet)')
    else:
        level, message, v = health
        lines.append(f'input    {_LEVELS.get(level, level)}  rate {_g(v, "rate_hz", "Hz")}, '
                     f'jitter {_g(v, "jitter_s", "s")}, received {v.get("received", "-")}, '
                     f'used {v.get("used", "-")}, bad {v.get("bad", "-")}, missed '
                     f'{v.get("missed", "-")}: {message}')
    if psd is None:
        lines.append('PSD      (none yet)')
    else:
        peaks = ', '.join(f'{name} {psd.peak_hz(name):.4g} Hz' for name in psd.psd)
        lines.append(f'PSD      {psd.segments}/{psd.n_segments} segments, '
                     f'{psd.duration_s:.4g} s at {psd.fs_hz:.4g} Hz; peaks: {peaks}')
    events = statuses.get(f'{node}: events')
    lines.append(f'events   {events[1] if events else "(no status yet)"}')
    return '\n'.join(lines)


def run(args: argparse.Namespace) -> int:
    """Subscribe, print a view each period; 0 on Ctrl-C or after ``--count`` views."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    count = 1 if args.once else args.count
    if count < 0 or not (args.period > 0.0 and math.isfinite(args.period)):
        raise InputError('--count must be >= 0 and --period > 0 s')
    if not (math.isfinite(args.timeout) and args.timeout >= 0.0):   # nan: never gave up
        raise InputError(f'--timeout must be a finite number of seconds >= 0, got '
                         f'{args.timeout:g}')
    for option, topic in (('--diagnostics-topic', args.diagnostics_topic),
                          ('--psd-topic', args.psd_topic)):
        problem = topic_name_problem(topic)
        if problem is not None:
            raise InputError(f'{option} {topic!r} is not a ROS topic name: {problem}')
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import ExternalShutdownException
    from std_msgs.msg import Float64MultiArray

    from npts_ros.node.messages import psd_from_message

    rclpy.init(args=['watch', '--ros-args', *args.ros_args])
    statuses: dict[str, tuple[int, str, Mapping[str, str]]] = {}
    latest: dict[str, Any] = {}

    def on_diagnostics(msg: Any) -> None:
        for status in msg.status:
            statuses[status.name] = (int.from_bytes(status.level, 'little')
                                     if isinstance(status.level, bytes) else int(status.level),
                                     status.message, {kv.key: kv.value for kv in status.values})
        latest['diagnostics'] = time.monotonic()

    def on_psd(msg: Any) -> None:
        try:
            latest['psd'] = psd_from_message(msg)
        except NptsError:
            pass

    node = rclpy.create_node('npts_watch')
    node.create_subscription(DiagnosticArray, args.diagnostics_topic, on_diagnostics, 10)
    node.create_subscription(Float64MultiArray, args.psd_topic, on_psd, 10)
    tty = sys.stdout.isatty()
    shown, started = 0, time.monotonic()
    try:
        next_view = time.monotonic() + args.period
        while True:
            rclpy.spin_once(node, timeout_sec=max(0.0, next_view - time.monotonic()))
            if time.monotonic() < next_view:
                continue
            next_view += args.period
            if not any(name.startswith(f'{args.node}: ') for name in statuses):
                if count and time.monotonic() - started > args.timeout:
                    print(f'npts_ros watch: error: no /diagnostics from node {args.node!r} '
                          f'in {args.timeout:g} s (is it running, on this ROS_DOMAIN_ID?)',
                          file=sys.stderr)
                    return 1
                continue
            view = render_view(statuses, latest.get('psd'), node=args.node,
                               stamp=time.strftime('%H:%M:%S'))
            print((_CLEAR if tty else ('\n' if shown else '')) + view, flush=True)
            shown += 1
            if count and shown >= count:
                return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
