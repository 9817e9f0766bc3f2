"""
``record -o BAG TOPIC...``: record IMU topics to an MCAP rosbag2, in the pip world.

``ros2 bag record`` needs a full ROS 2 install; this records ``sensor_msgs/msg/Imu`` topics
with nothing but the package's ``.venv``: a plain rclpy node (``npts_record``) subscribes
to each topic with sensor-data QoS (best effort, volatile; a deep history, 1000, so a burst
is not dropped by the reader) and writes each message's CDR bytes as they arrived, at their
receive time (wall clock, ns, as ``ros2 bag record``), through :class:`~npts_ros.bag.writer.
BagWriter`: a rosbag2 folder (``metadata.yaml`` + ``.mcap``) with the topics' sensor-data
QoS, which ``ros2 bag``, rosbags and the project's own reader read. Ctrl-C (or SIGTERM, or
``--duration``) ends it cleanly: the bag is closed with its index and metadata, and one line
says what was recorded. The rclpy part is :mod:`npts_ros.tools.recorder`, imported only when
recording starts (after ``ROS_AUTOMATIC_DISCOVERY_RANGE`` defaults to ``LOCALHOST``).
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from npts_ros.errors import InputError
from npts_ros.offline.outputs import check_bag_path, remove_earlier_bag


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``python -m npts_ros record``."""
    parser.add_argument('topics', nargs='+', metavar='TOPIC',
                        help='sensor_msgs/msg/Imu topics to record, e.g. /imu/data')
    parser.add_argument('-o', '--output', required=True, metavar='BAG',
                        help='the rosbag2 folder to write (must not exist)')
    parser.add_argument('--duration', type=float, default=0.0, metavar='S',
                        help='stop after S seconds (default 0: until Ctrl-C)')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace an earlier bag folder at BAG')
    parser.add_argument('--no-compress', action='store_true',
                        help='write the MCAP chunks uncompressed')


def run(args: argparse.Namespace) -> int:
    """Record until Ctrl-C / SIGTERM / ``--duration``; 0 when the bag was closed cleanly."""
    output = Path(args.output)
    if not (math.isfinite(args.duration) and args.duration >= 0.0):
        raise InputError(f'--duration must be >= 0 s, got {args.duration!r}')
    check_bag_path(output, overwrite=args.overwrite)
    if args.overwrite:
        remove_earlier_bag(output)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    from npts_ros.tools import recorder

    counts = recorder.record(output, args.topics, duration_s=args.duration,
                             compress=not args.no_compress)
    listed = ', '.join(f'{topic} {n}' for topic, n in counts.items())
    print(f'npts_ros record: wrote {output}: {sum(counts.values())} messages ({listed})')
    for topic, n in counts.items():
        if n == 0:
            print(f'npts_ros record: warning: no message on {topic} (is it published, on '
                  f'this ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}?)')
    return 0
