"""
``watch``: a terminal view of a running estimator node, from its /diagnostics and /psd.

Refreshed every ``--period`` seconds (1 s): the neonate's (and NPTS', floor's) ISO 2631-1
a_w, 1 s running r.m.s., MTVV and VDV, m/s^2 (VDV m/s^1.75), with the Annex B zones of a_w
and of the VDV judged (the status level beside them comes from these two) for the node's
exposure: as recorded so far (``metrics.exposure_s`` 0) or a stated daily total, then the
VDV(T) is labelled as extrapolated from the record length; the neonate's exposure and
caution-zone bounds sit under its line (a model prediction, an exposure index for the
neonate, not a health verdict). Every figure follows one rounding rule
(:mod:`npts_ros.vibration.display`: 4 significant digits); the input health
(rate, jitter, refused and missed samples); the rolling PSD's peaks, Hz; the latest shocks
and transients. No ``ros2`` command is needed: it is a plain rclpy node (``npts_watch``)
that only subscribes. ``--count N`` prints N views and exits (``--once``: one), for scripts;
Ctrl-C ends it cleanly. On a terminal each view replaces the last; piped, views follow each
other, separated by a blank line.

Staleness (:mod:`npts_ros.tools.watchstate`): every view says how old the node's last
/diagnostics are; after ``--stale`` seconds without any (the node died) every status shows
STALE with the time it was sent; two nodes of one name are named, and the live one shown.
Without ``--count`` and with no node, the view says "no node" after ``--timeout`` seconds
(until then "waiting").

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
from npts_ros.tools.watchstate import STALE_PERIODS, NodeWatch
from npts_ros.vibration.display import bounds_text, duration_text, figure_text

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
    parser.add_argument('--stale', type=float, default=None,
                        help='seconds without /diagnostics after which the node is shown as '
                             f'stopped (default: {STALE_PERIODS:g} periods of its '
                             'diagnostics, at least 3)')
    parser.add_argument('--diagnostics-topic', default='/diagnostics')
    parser.add_argument('--psd-topic', default='/psd')
    parser.add_argument('--ros-args', nargs=argparse.REMAINDER, default=[],
                        help='ROS arguments for the watcher node (e.g. -r remappings)')


def _g(values: Mapping[str, str], key: str, unit: str = '') -> str:
    """A diagnostic value by the one rounding rule (:func:`~npts_ros.vibration.display.
    figure_text`: 4 significant digits) with its unit, or '-'."""
    return figure_text(values.get(key), unit)


def _pair(text: str | None) -> tuple[float, float] | None:
    """A ``'[lower, upper]'`` diagnostic value as two floats (None when it is not one)."""
    try:
        lower, upper = (float(x) for x in str(text).strip('[]()').split(','))
    except (TypeError, ValueError):
        return None
    return lower, upper


def _extrapolated(v: Mapping[str, str]) -> bool:
    """Whether the status's VDV(T) is extrapolated from the record (its exposure is not the
    record's own duration); older nodes say nothing, so compare the two."""
    if 'exposure_basis' in v:
        return v['exposure_basis'] != 'as_recorded'
    try:
        return not math.isclose(float(v['exposure_s']), float(v['duration_s']), rel_tol=1e-6)
    except (KeyError, ValueError):
        return True


def _vdv_text(v: Mapping[str, str]) -> str:
    """The VDV the zone judges: measured over the record, or VDV(T) labelled extrapolated."""
    if 'exposure_s' not in v:
        return f'VDV {_g(v, "vdv", "m/s^1.75")}'
    if not _extrapolated(v):
        return f'VDV {_g(v, "vdv", "m/s^1.75")} (zone {v.get("vdv_zone", "-")})'
    record = float(v.get('vdv_extrapolated_from_s') or v.get('duration_s') or 'nan')
    return (f'VDV {_g(v, "vdv", "m/s^1.75")}, VDV({duration_text(float(v["exposure_s"]))} '
            f'extrapolated from {duration_text(record)}) {_g(v, "vdv_daily", "m/s^1.75")} '
            f'(zone {v.get("vdv_zone", "-")})')


def _channel_lines(label: str, status: tuple[int, str, Mapping[str, str]] | None) -> list[str]:
    """A channel's figures, its zones and level; for the neonate, its exposure and message."""
    if status is None:
        return [f'{label:<8} (no status yet)']
    level, message, v = status
    zone = f' (zone {v["rms_zone"]})' if 'rms_zone' in v else ''
    what = '  model prediction, exposure index' if label == 'neonate' else ''
    lines = [f'{label:<8} a_w {_g(v, "a_w", "m/s^2")}{zone}  running r.m.s. '
             f'{_g(v, "running_rms", "m/s^2")}  MTVV {_g(v, "mtvv", "m/s^2")}  '
             f'{_vdv_text(v)}  {_LEVELS.get(level, level)}{what}']
    if label == 'neonate' and 'exposure_s' in v:
        exposure = duration_text(float(v['exposure_s']))
        basis = ('as recorded' if not _extrapolated(v)
                 else 'stated daily exposure, VDV extrapolated from the record length')
        lines.append(f'         exposure judged {exposure} ({basis}): caution zone a_w '
                     f'{bounds_text(_pair(v.get("rms_caution_zone")), "m/s^2")}, VDV '
                     f'{bounds_text(_pair(v.get("vdv_caution_zone")), "m/s^1.75")}')
    if label == 'neonate':
        lines.append(f'         {message}')
    return lines


def render_view(statuses: Statuses, psd: Any | None, *, node: str, stamp: str) -> str:
    """
    One view (module docstring) from the node's statuses and its latest PSD.

    :param psd: a :class:`~npts_ros.node.messages.PsdSnapshot` or None.
    :param stamp: the wall time the view is for, as text.
    """
    lines = [f'npts_ros watch: node {node!r}, {stamp} (Ctrl-C to stop)']
    for channel in ('neonate', 'npts', 'floor'):
        lines.extend(_channel_lines(channel, statuses.get(f'{node}: {channel} vibration')))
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


def _no_node_view(node: str, waited_s: float, timeout_s: float) -> str:
    """The view before any /diagnostics of ``node``: waiting, then "no node"."""
    head = f'npts_ros watch: node {node!r}, {time.strftime("%H:%M:%S")} (Ctrl-C to stop)'
    if waited_s <= timeout_s:
        return f'{head}\nwaiting for /diagnostics from node {node!r} ({waited_s:.0f} s)'
    return (f'{head}\nno node: no /diagnostics from node {node!r} for {waited_s:.0f} s '
            '(is it running, on this ROS_DOMAIN_ID?)')


def _nodes_named(watcher: Any, name: str) -> int:
    """Nodes called ``name`` in the ROS graph now (any namespace)."""
    try:
        return sum(n == name for n, _ in watcher.get_node_names_and_namespaces())
    except Exception:  # noqa: BLE001 - the graph is a hint only
        return 1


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

    stale = args.stale
    if stale is not None and not (stale > 0.0 and math.isfinite(stale)):
        raise InputError(f'--stale must be a number of seconds > 0, got {stale:g}')
    rclpy.init(args=['watch', '--ros-args', *args.ros_args])
    watch = NodeWatch(args.node, stale_after_s=stale or 3.0, adaptive=stale is None)
    latest: dict[str, Any] = {}

    def on_diagnostics(msg: Any) -> None:
        received = [(status.name, (int.from_bytes(status.level, 'little')
                                   if isinstance(status.level, bytes) else int(status.level),
                                   status.message, {kv.key: kv.value for kv in status.values}))
                    for status in msg.status]
        watch.add(received, time.monotonic())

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
            now = time.monotonic()
            if not watch.sources:
                waited = now - started
                if count and waited > args.timeout:
                    print(f'npts_ros watch: error: no /diagnostics from node {args.node!r} '
                          f'in {args.timeout:g} s (is it running, on this ROS_DOMAIN_ID?)',
                          file=sys.stderr)
                    return 1
                if not count:       # never blank: say what it waits for
                    print((_CLEAR if tty else ('\n' if shown else ''))
                          + _no_node_view(args.node, waited, args.timeout), flush=True)
                    shown += 1
                continue
            view = render_view(watch.statuses(now), latest.get('psd'), node=args.node,
                               stamp=time.strftime('%H:%M:%S'))
            title, _, rest = view.partition('\n')
            view = '\n'.join([title, *watch.lines(now, nodes_named=_nodes_named(
                node, args.node)), rest])
            print((_CLEAR if tty else ('\n' if shown else '')) + view, flush=True)
            shown += 1
            if count and shown >= count:
                return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
