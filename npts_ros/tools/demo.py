"""
``demo``: the main job on the bundled sample bag, live and then offline.

1. Live: the estimator node starts as a user starts it (``python -m npts_ros estimator``
   with ``config/npts_pitch.yaml`` and ``use_sim_time``), ``replay --live`` publishes the
   sample bag with ``/clock``, and a listener reads the node's
   ``/diagnostics`` and ``psd`` topics; the node is then stopped with SIGINT.
2. Offline: ``replay`` writes the report folder (CSV, metrics.json, bag, plots).

Every ROS process stays on loopback (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) and on the
``ROS_DOMAIN_ID`` of the environment (a random one in 100-200 if unset).
"""

from __future__ import annotations

import argparse
import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from npts_ros.errors import InputError, Interrupted

_ROOT = Path(__file__).resolve().parents[2]
_SHARE = Path(sys.prefix) / 'share' / 'npts_ros'
SAMPLE_BAG = 'bags/arterial_b70'
PARAMS_FILE = 'config/npts_pitch.yaml'


def packaged(relative: str) -> Path:
    """A file shipped with the package: the source tree first, else the install's share/."""
    for base in (_ROOT, _SHARE):
        if (base / relative).exists():
            return base / relative
    raise InputError(f'{relative} not found in {_ROOT} or {_SHARE}')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the ``demo`` options."""
    parser.add_argument('--bag', help=f'bag to use (default the sample {SAMPLE_BAG})')
    parser.add_argument('-o', '--output', default='demo-out',
                        help='offline report folder (default demo-out, overwritten)')
    parser.add_argument('--rate', type=float, default=4.0,
                        help='live replay speed factor (default 4: the 60 s bag in 15 s)')
    parser.add_argument('--offline-only', action='store_true', help='skip the live part')


def run(args: argparse.Namespace) -> int:
    """Run the live part, then the offline report."""
    bag = Path(args.bag) if args.bag else packaged(SAMPLE_BAG)
    env = _ros_env()
    print(f'npts_ros demo on {bag} (ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]}, discovery on '
          'localhost only)\n')
    status = 0
    if not args.offline_only:
        status = _live(bag, rate=args.rate, env=env)
    print('\n== offline: python -m npts_ros replay '
          f'{bag} -o {args.output} --overwrite')
    from npts_ros.offline import replay_offline
    from npts_ros.tools.replay import summary_text
    result = replay_offline(bag, args.output, overwrite=True, progress=sys.stderr)
    print(summary_text(result))
    if result.stop_signal is not None:
        raise Interrupted(result.stop_signal)
    return status


def _ros_env() -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('ROS_DOMAIN_ID', str(random.randint(100, 200)))
    os.environ.update({k: env[k] for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID')})
    return env


def _live(bag: Path, *, rate: float, env: dict[str, str]) -> int:
    """Node + live replay + listener; print what the node published."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy.executors
    from std_msgs.msg import Float64MultiArray

    from npts_ros.msgs.topics import (DIAGNOSTICS_TOPIC, FLOOR_IMU_TOPIC, PSD_TOPIC,
                                      absolute_name)
    from npts_ros.node.diagnostics import status_values
    from npts_ros.node.messages import psd_from_message

    python = [sys.executable, '-m', 'npts_ros']
    node_cmd = python + ['estimator', '--ros-args', '--params-file',
                         str(packaged(PARAMS_FILE)), '-p', 'use_sim_time:=true']
    print('== live: ' + ' '.join(['python -m npts_ros'] + node_cmd[3:]))
    node = subprocess.Popen(node_cmd, env=env)
    rclpy.init()
    listener = rclpy.create_node('npts_demo_listener')
    latest: dict[str, object] = {}

    def diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            latest[status.name.split(': ', 1)[-1]] = (status.message, status_values(status))

    listener.create_subscription(Float64MultiArray, PSD_TOPIC,
                                 lambda msg: latest.__setitem__('psd', msg), 10)
    listener.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, diagnostics, 10)
    replay_cmd = python + ['replay', str(bag), '--live', '--rate', f'{rate:g}',
                           '--topics', absolute_name(FLOOR_IMU_TOPIC),
                           '--wait-for', FLOOR_IMU_TOPIC]
    print('== live: ' + ' '.join(['python -m npts_ros'] + replay_cmd[3:]))
    replay = subprocess.Popen(replay_cmd, env=env)
    # The listener reads only the low-rate topics (PSD, diagnostics): counting 3 k
    # predictions/s in Python would take a core from the node on a 2-core machine. The node
    # logs its own counts when it stops.
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(listener)
    try:
        while replay.poll() is None and node.poll() is None:
            executor.spin_once(timeout_sec=0.1)
        quiet_until = time.monotonic() + 3.0       # trailing predictions and diagnostics
        while time.monotonic() < quiet_until and node.poll() is None:
            executor.spin_once(timeout_sec=0.1)
    finally:
        if replay.poll() is None:
            replay.send_signal(signal.SIGINT)
        if node.poll() is None:
            node.send_signal(signal.SIGINT)
        node_code = node.wait(timeout=30)
        replay.wait(timeout=30)
        executor.shutdown()
        listener.destroy_node()
        rclpy.try_shutdown()

    print(f'\nlive results (estimator exit status {node_code}; its counts are in the last '
          '[INFO] line above), from the latest /diagnostics:')
    for channel in ('floor', 'npts', 'neonate'):
        message, _ = latest.get(f'{channel} vibration', ('no diagnostics received', {}))
        print(f'  {channel:8s} {message}')
    if 'psd' in latest:
        snapshot = psd_from_message(latest['psd'])
        peaks = ', '.join(f'{name} {snapshot.peak_hz(name):.2f} Hz' for name in snapshot.psd
                          if math.isfinite(snapshot.peak_hz(name)))
        print(f'  rolling PSD peaks above 0.5 Hz ({snapshot.segments} x {snapshot.nperseg}-point '
              f'Hann segments at {snapshot.fs_hz:.1f} Hz): {peaks}')
    return 0 if node_code == 0 and 'neonate vibration' in latest else 1
