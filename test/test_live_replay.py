"""ROS integration tests of ``replay --live``: real rclpy processes on a private domain.

Truth: the bag's own messages (what a subscriber receives must be them, byte for byte in
value), the QoS stored in the bag (seen through the ROS graph), and the offline replay's
predicted.csv (the estimator node fed live must give the same predictions).
"""

from __future__ import annotations

import importlib.util
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import (  # noqa: E402
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosReliability  # noqa: E402

from npts_ros.bag import BagReader  # noqa: E402
from npts_ros.bag.summary import TopicSummary  # noqa: E402
from npts_ros.bag.writer import SENSOR_DATA_QOS, BagWriter  # noqa: E402
from npts_ros.imu import STANDARD_GRAVITY_MPS2  # noqa: E402
from npts_ros.msgs.cdr import imu_cdr  # noqa: E402
from npts_ros.offline import replay_offline  # noqa: E402
from npts_ros.report import read_predicted_csv  # noqa: E402
from npts_ros.tools.live_player import qos_for  # noqa: E402

pytestmark = pytest.mark.ros

DOMAIN_ID = random.Random(f'{os.getpid()}-{time.time_ns()}').randint(100, 200)
ENV = {**os.environ, 'ROS_DOMAIN_ID': str(DOMAIN_ID),
       'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'PYTHONUNBUFFERED': '1'}
T0_NS = 1_700_000_000_000_000_000
IMU = 'sensor_msgs/msg/Imu'


def profile(reliability, durability=QosDurability.VOLATILE, history=QosHistory.KEEP_LAST,
            depth=5):
    base = SENSOR_DATA_QOS[0]
    return Qos(history=history, depth=depth, reliability=reliability, durability=durability,
               deadline=base.deadline, lifespan=base.lifespan, liveliness=base.liveliness,
               liveliness_lease_duration=base.liveliness_lease_duration,
               avoid_ros_namespace_conventions=False)


def summary(*profiles):
    return TopicSummary('/t', IMU, 1, tuple(profiles))


# --- QoS from the bag ---------------------------------------------------------------------

def test_qos_recorded_profiles():
    sensor = qos_for(summary(*SENSOR_DATA_QOS))
    assert sensor.reliability == ReliabilityPolicy.BEST_EFFORT
    assert (sensor.history, sensor.depth) == (HistoryPolicy.KEEP_LAST, 5)
    # ros2 bag record stores history UNKNOWN, depth 0
    recorded = qos_for(summary(profile(QosReliability.RELIABLE, history=QosHistory.UNKNOWN,
                                       depth=0)))
    assert recorded.reliability == ReliabilityPolicy.RELIABLE
    assert (recorded.history, recorded.depth) == (HistoryPolicy.KEEP_LAST, 10)
    latched = qos_for(summary(profile(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)))
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL
    # two publishers, one best effort: only best effort serves what both offered
    mixed = qos_for(summary(profile(QosReliability.RELIABLE), profile(QosReliability.BEST_EFFORT)))
    assert mixed.reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos_for(summary()).reliability == ReliabilityPolicy.RELIABLE     # ROS 1: none stored


# --- helpers ------------------------------------------------------------------------------

def write_bag(path: Path, *, count: int, fs: float = 200.0, reliable: bool = True) -> Path:
    rng = np.random.default_rng(7)
    stamps = T0_NS + np.round(np.arange(count) / fs * 1e9).astype(np.int64)
    acc = rng.normal(0.0, 0.5, (count, 3)) + [0.0, 0.0, STANDARD_GRAVITY_MPS2]
    acc[:, 2] += 0.8 * np.sin(2 * np.pi * 2.0 * np.arange(count) / fs)
    gyro = rng.normal(0.0, 0.02, (count, 3))
    qos = [profile(QosReliability.RELIABLE, depth=1000)] if reliable else None
    with BagWriter(path) as bag:
        bag.add_topic('floor/imu', IMU, qos=qos)
        bag.write_many('floor/imu', stamps, imu_cdr(stamps, acc, gyro, frame_id='floor_imu'))
        bag.add_topic('chatter', 'std_msgs/msg/String',
                      qos=[profile(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)])
        string = bag.typestore.types['std_msgs/msg/String']
        bag.write_message('chatter', int(stamps[0]), string('hello'))
    return path


class Listener:
    """A node in the test process, on the private domain, that records what it receives."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        self.node = rclpy.create_node('test_listener', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received: dict[str, list] = {}

    def listen(self, msg_class, topic: str, qos: QoSProfile) -> None:
        self.received[topic] = []
        self.node.create_subscription(msg_class, topic, self.received[topic].append, qos)

    def spin_until(self, done, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if done():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return done()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def listener():
    node = Listener()
    yield node
    node.close()


def start(*argv: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', 'npts_ros', *argv], env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def stop(proc: subprocess.Popen, timeout_s: float = 20.0) -> tuple[str, str]:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate()


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


# --- publishing ---------------------------------------------------------------------------

def test_live_publishes_the_bag_with_its_qos_and_clock(tmp_path, listener):
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu
    from std_msgs.msg import String

    bag = write_bag(tmp_path / 'bag', count=300)
    listener.listen(Imu, '/floor/imu', QoSProfile(depth=1000,
                                                  reliability=ReliabilityPolicy.RELIABLE))
    listener.listen(Clock, '/clock', QoSProfile(depth=1000,
                                                reliability=ReliabilityPolicy.RELIABLE))
    listener.listen(String, '/chatter', QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    proc = start('replay', str(bag), '--live', '--rate', '2', '--wait-for', '/floor/imu',
                 '--delay', '0.5')
    infos = {}

    def graph_seen() -> bool:
        for topic in ('/floor/imu', '/chatter'):
            found = listener.node.get_publishers_info_by_topic(topic)
            if found:
                infos[topic] = found[0].qos_profile
        return len(infos) == 2

    assert listener.spin_until(graph_seen, 30.0), 'live publisher never appeared'
    listener.spin_until(lambda: len(listener.received['/floor/imu']) >= 300, 30.0)
    out, err = proc.communicate(timeout=30)
    listener.spin_until(lambda: False, 0.3)
    assert proc.returncode == 0, err
    assert 'Traceback' not in err
    assert 'published 301 messages on 2 topics' in out          # 300 IMU + 1 String
    assert infos['/floor/imu'].reliability == ReliabilityPolicy.RELIABLE
    assert infos['/chatter'].durability == DurabilityPolicy.TRANSIENT_LOCAL
    with BagReader(bag) as reader:
        truth = reader.read_imu('/floor/imu')
    got = listener.received['/floor/imu']
    assert [stamp_ns(m) for m in got] == truth.header_stamp_ns.tolist()
    np.testing.assert_array_equal([[m.linear_acceleration.x, m.linear_acceleration.y,
                                    m.linear_acceleration.z] for m in got],
                                  truth.linear_acceleration)
    assert got[0].header.frame_id == 'floor_imu'
    assert [m.data for m in listener.received['/chatter']] == ['hello']
    clock = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for m in listener.received['/clock']]
    assert len(clock) >= 2
    assert clock == sorted(clock)
    assert truth.receive_time_ns[0] <= clock[0] and clock[-1] <= truth.receive_time_ns[-1]


def test_ctrl_c_stops_a_looping_replay_cleanly(tmp_path, listener):
    from sensor_msgs.msg import Imu

    bag = write_bag(tmp_path / 'bag', count=200)
    listener.listen(Imu, '/floor/imu', QoSProfile(depth=100,
                                                  reliability=ReliabilityPolicy.RELIABLE))
    proc = start('replay', str(bag), '--live', '--loop', '--rate', '4', '--topics',
                 '/floor/imu', '--wait-for', '/floor/imu')
    # more than one pass: the loop restarted
    assert listener.spin_until(lambda: len(listener.received['/floor/imu']) > 250, 30.0)
    out, err = stop(proc)
    assert proc.returncode == 0, err
    assert 'Traceback' not in err
    assert 'stopped by Ctrl-C' in out
    stamps = [stamp_ns(m) for m in listener.received['/floor/imu']]
    assert any(b < a for a, b in zip(stamps, stamps[1:]))      # time went back at the loop


def test_live_bad_bag_and_bad_options_are_one_line(tmp_path):
    result = subprocess.run([sys.executable, '-m', 'npts_ros', 'replay', str(tmp_path / 'no'),
                             '--live'], env=ENV, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip().count('\n') == 0 and 'does not exist' in result.stderr
    bag = write_bag(tmp_path / 'bag', count=10)
    result = subprocess.run([sys.executable, '-m', 'npts_ros', 'replay', str(bag), '--live',
                             '--remap', '/nothing:=/x'], env=ENV, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip().count('\n') == 0 and '/nothing' in result.stderr


# --- offline equals live ------------------------------------------------------------------

@pytest.mark.skipif(importlib.util.find_spec('npts_ros.node.estimator_node') is None,
                    reason='npts_ros.node.estimator_node (the live estimator node) does not exist yet')
def test_offline_equals_live_through_the_estimator_node(tmp_path, listener):
    from geometry_msgs.msg import AccelStamped

    bag = write_bag(tmp_path / 'bag', count=600)
    offline = replay_offline(bag, tmp_path / 'offline', plots=False)
    assert offline.error is None
    expected = read_predicted_csv(tmp_path / 'offline' / 'predicted.csv')
    count = len(expected['time_s'])
    estimator = start('estimator', '--ros-args', '-p', 'use_sim_time:=true')
    try:
        def ready() -> bool:
            return (listener.node.count_subscribers('/floor/imu') > 0
                    and bool(listener.node.get_publishers_info_by_topic('/npts/accel'))
                    and bool(listener.node.get_publishers_info_by_topic('/neonate/accel')))

        assert listener.spin_until(ready, 60.0), 'estimator node never came up'
        for topic in ('/npts/accel', '/neonate/accel'):
            offered = listener.node.get_publishers_info_by_topic(topic)[0].qos_profile
            listener.listen(AccelStamped, topic, QoSProfile(
                depth=10000, reliability=offered.reliability, durability=offered.durability))
        listener.spin_until(lambda: False, 1.0)            # let the subscriptions match
        live = start('replay', str(bag), '--live', '--topics', '/floor/imu', '--wait-for',
                     '/floor/imu')
        listener.spin_until(lambda: all(len(listener.received[t]) >= count
                                        for t in ('/npts/accel', '/neonate/accel')), 60.0)
        out, err = live.communicate(timeout=30)
        assert live.returncode == 0, err
    finally:
        node_out, node_err = stop(estimator)
    assert 'Traceback' not in node_err, node_err
    npts = listener.received['/npts/accel']
    neonate = listener.received['/neonate/accel']
    assert len(npts) == count and len(neonate) == count, (len(npts), len(neonate), count)
    csv_ns = np.round(expected['time_s'] * 1e9).astype(np.int64)   # float s: 0.24 us apart
    np.testing.assert_allclose([stamp_ns(m) for m in npts], csv_ns, atol=1e3, rtol=0)
    np.testing.assert_allclose([m.accel.linear.z for m in npts], expected['npts_z_acc'],
                               rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose([m.accel.angular.y for m in npts], expected['npts_pitch_acc'],
                               rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose([m.accel.linear.z for m in neonate], expected['neonate_z_acc'],
                               rtol=1e-8, atol=1e-12)
