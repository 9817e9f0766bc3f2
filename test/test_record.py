"""
``python -m npts_ros record -o BAG TOPIC...``: the pip world's recorder, as a user runs it.

A short synth bag is published by ``replay --live`` (its floor IMU only) while ``record``
runs; Ctrl-C (SIGINT) ends ``record``. The bag it wrote must read, with the project's reader
and with rosbags' own AnyReader, as the messages that were published: each recorded
message's header stamp and specific force equal the source bag's (best-effort delivery may
drop a few on a loaded machine: at least 95 % must arrive), with the sensor-data QoS stored.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')

from test_node import _domain, _env  # noqa: E402

from npts_ros.bag.reader import BagReader  # noqa: E402


@pytest.mark.ros
def test_record_writes_what_was_published_and_stops_cleanly_on_ctrl_c(tmp_path):
    source, recorded = tmp_path / 'source', tmp_path / 'recorded'
    subprocess.run([sys.executable, '-m', 'npts_ros', 'synth', '-o', str(source),
                    '--duration', '3', '--rate', '200', '--seed', '3'], check=True,
                   capture_output=True, timeout=120)
    env = _env(_domain())
    log = (tmp_path / 'record.log').open('w+')
    record = subprocess.Popen([sys.executable, '-m', 'npts_ros', 'record', '-o',
                               str(recorded), '/floor/imu'], env=env, stdout=log,
                              stderr=subprocess.STDOUT, text=True)
    try:
        replay = subprocess.run(
            [sys.executable, '-m', 'npts_ros', 'replay', str(source), '--live', '--topics',
             '/floor/imu', '--clock-hz', '0'], env=env, capture_output=True, text=True,
            timeout=120)
        assert replay.returncode == 0, replay.stdout + replay.stderr
        time.sleep(1.0)                              # the last messages in flight
        record.send_signal(signal.SIGINT)
        assert record.wait(timeout=60) == 0
    finally:
        if record.poll() is None:
            record.kill()
    log.seek(0)
    output = log.read()
    assert 'Traceback' not in output and 'wrote' in output, output
    with BagReader(source) as bag:
        truth = bag.read_imu('/floor/imu')
    with BagReader(recorded) as bag:
        got = bag.read_imu('/floor/imu')
        (topic,) = bag.summary.topics
        assert topic.offered_qos and all(q.reliability.name == 'BEST_EFFORT'
                                         for q in topic.offered_qos)
    assert len(got) >= 0.95 * len(truth) and len(got) <= len(truth)
    index = np.searchsorted(truth.header_stamp_ns, got.header_stamp_ns)
    assert np.array_equal(truth.header_stamp_ns[index], got.header_stamp_ns)
    assert np.array_equal(truth.linear_acceleration[index], got.linear_acceleration)
    assert np.array_equal(truth.angular_velocity[index], got.angular_velocity)
    # rosbags reads it too, as ros2 bag does (a rosbag2 folder, mcap storage, Imu)
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    with AnyReader([recorded], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        (connection,) = reader.connections
        assert connection.msgtype == 'sensor_msgs/msg/Imu'
        first = next(reader.messages(connections=[connection]))
        msg = reader.deserialize(first[2], connection.msgtype)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        assert stamp == got.header_stamp_ns[0]
    assert recorded.joinpath('metadata.yaml').is_file()
