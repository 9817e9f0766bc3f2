"""
The rclpy recorder behind ``python -m npts_ros record`` (:mod:`npts_ros.tools.record`).

Like :mod:`npts_ros.tools.live_player` it is the one place where rclpy meets a bag: each
topic is subscribed raw (the serialised CDR, no decode) with sensor-data QoS and a deep
history (:data:`RECORD_QOS`), and every message goes into the bag as it arrives, at its
receive time (wall clock, ns). Importing this module imports rclpy.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu

from npts_ros.bag.writer import BagWriter
from npts_ros.msgs.topics import IMU_TYPE

#: Sensor-data QoS (best effort, volatile; rclpy.qos.qos_profile_sensor_data) with a deep
#: reader history: a best-effort reader matches reliable and best-effort publishers alike.
RECORD_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST,
                        depth=1000)
RECORDED_BY_KEY = 'npts_ros.recorded_by'


def record(output: Path, topics: Sequence[str], *, duration_s: float = 0.0,
           compress: bool = True) -> dict[str, int]:
    """
    Record ``topics`` (sensor_msgs/msg/Imu) into a new bag at ``output`` until Ctrl-C,
    SIGTERM or ``duration_s`` (> 0); the bag is closed on every exit. Returns the messages
    written per topic (absolute names).
    """
    with BagWriter(output, compress=compress) as bag:
        for topic in topics:
            bag.add_topic(topic, IMU_TYPE)
        bag.set_custom_data(RECORDED_BY_KEY, 'python -m npts_ros record')
        rclpy.init(args=['record'])
        node = rclpy.create_node('npts_record')

        def writer(topic: str):  # noqa: ANN202 - an rclpy callback
            def on_message(data: bytes) -> None:
                bag.write(topic, time.time_ns(), data)
            return on_message

        for topic in topics:
            node.create_subscription(Imu, topic, writer(topic), RECORD_QOS, raw=True)
        stop_at = time.monotonic() + duration_s if duration_s > 0.0 else None
        try:
            while rclpy.ok() and (stop_at is None or time.monotonic() < stop_at):
                rclpy.spin_once(node, timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
        return bag.message_counts
