"""
``replay BAG --live``: publish a bag's topics on ROS 2 at the recorded pace, with ``/clock``.

This module only starts :mod:`npts_ros.tools.live_player` (what is published and how is
described there). Every ROS process of the project keeps discovery on the loopback
interface: ``ROS_AUTOMATIC_DISCOVERY_RANGE`` defaults to ``LOCALHOST`` unless the
environment sets it, and it is set before rclpy is imported, so importing this module needs
no rclpy.
"""

from __future__ import annotations

import argparse
import os

#: Environment defaults set before rclpy is imported (the environment wins where it is set).
ROS_ENVIRONMENT_DEFAULTS = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}


def run(args: argparse.Namespace) -> int:
    """Publish ``args.bag`` (options of :func:`npts_ros.tools.replay.add_arguments`)."""
    for name, value in ROS_ENVIRONMENT_DEFAULTS.items():
        os.environ.setdefault(name, value)
    from npts_ros.tools import live_player

    return live_player.run(args)
