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


# --- one params file, live and offline ------------------------------------------------------

NON_DEFAULT_PARAMS = '''estimator:
  ros__parameters:
    model: {k: 7000.0, c: 70.0}
    input: {stamp_source: header, full_scale_m_s2: 80.0}
    mounting: {roll_rad: 3.141592653589793, x_m: 0.4, z_m: 0.03}
    psd: {nperseg: 512, noverlap: 128, segments: 4, window: hamming, detrend: linear}
    metrics: {tau_s: 0.5, exposure_s: 3600.0}
'''


def test_node_and_replay_with_one_non_default_params_file_give_the_same_numbers(
        tmp_path, listener):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import AccelStamped
    from std_msgs.msg import Float64MultiArray

    from npts_ros.config import load_settings
    from npts_ros.estimator import PSD_CHANNELS, Estimator
    from npts_ros.node.diagnostics import status_values
    from npts_ros.node.messages import psd_from_message

    params_file = tmp_path / 'params.yaml'
    params_file.write_text(NON_DEFAULT_PARAMS)
    count, fs = 3000, 400.0
    rng = np.random.default_rng(11)
    t = np.arange(count) / fs
    stamps = T0_NS + np.round(t * 1e9).astype(np.int64)
    level = rng.normal(0.0, 0.4, (count, 3)) + [0.0, 0.0, STANDARD_GRAVITY_MPS2]
    level[:, 2] += 0.8 * np.sin(2 * np.pi * 2.0 * t) + 0.5 * np.sin(2 * np.pi * 8.0 * t)
    level_gyro = rng.normal(0.0, 0.02, (count, 3))
    level_gyro[:, 1] += 0.05 * np.sin(2 * np.pi * 3.0 * t)
    upside_down = np.array([1.0, -1.0, -1.0])        # the file's roll of pi undoes this
    acc, gyro = level * upside_down, level_gyro * upside_down
    acc[1234, 2] = 500.0                              # beyond the file's 80 m/s^2 full scale
    bag = tmp_path / 'bag'
    with BagWriter(bag) as writer:
        writer.add_topic('floor/imu', IMU, qos=[profile(QosReliability.RELIABLE, depth=1000)])
        writer.write_many('floor/imu', stamps, imu_cdr(stamps, acc, gyro, frame_id='floor_imu'))

    offline = replay_offline(bag, tmp_path / 'offline', settings=load_settings(params_file),
                             plots=False)
    assert offline.error is None
    expected = read_predicted_csv(tmp_path / 'offline' / 'predicted.csv')
    metrics = offline.metrics.to_json()
    assert metrics['settings']['psd.window'] == 'hamming'
    assert metrics['settings']['mounting.x_m'] == 0.4
    assert metrics['health']['bad'] == {'clipped': 1}
    n = len(expected['time_s'])
    assert n == count - 1

    estimator = start('estimator', '--ros-args', '--params-file', str(params_file), '-p',
                      'use_sim_time:=true', '-p', 'diagnostics.period_s:=0.2', '-p',
                      'qos_overrides./floor/imu.subscription.reliability:=reliable')
    try:
        def ready() -> bool:
            return (listener.node.count_subscribers('/floor/imu') > 0
                    and bool(listener.node.get_publishers_info_by_topic('/npts/accel')))

        assert listener.spin_until(ready, 60.0), 'estimator node never came up'
        for topic in ('/npts/accel', '/neonate/accel'):
            listener.listen(AccelStamped, topic, QoSProfile(
                depth=10000, reliability=ReliabilityPolicy.RELIABLE))
        listener.listen(Float64MultiArray, '/psd', QoSProfile(
            depth=100, reliability=ReliabilityPolicy.RELIABLE))
        listener.listen(DiagnosticArray, '/diagnostics', QoSProfile(
            depth=100, reliability=ReliabilityPolicy.RELIABLE))
        listener.spin_until(lambda: False, 1.0)
        live = start('replay', str(bag), '--live', '--topics', '/floor/imu', '--wait-for',
                     '/floor/imu')

        def neonate_status():
            for msg in reversed(listener.received['/diagnostics']):
                for status in msg.status:
                    values = status_values(status)
                    if status.name.endswith('neonate vibration') and \
                            values.get('samples') == str(n):
                        return values
            return None

        listener.spin_until(lambda: len(listener.received['/neonate/accel']) >= n
                            and neonate_status() is not None, 60.0)
        out, err = live.communicate(timeout=30)
        assert live.returncode == 0, err
    finally:
        node_out, node_err = stop(estimator)
    assert 'Traceback' not in node_err, node_err
    npts, neonate = listener.received['/npts/accel'], listener.received['/neonate/accel']
    assert len(npts) == len(neonate) == n
    csv_ns = np.round(expected['time_s'] * 1e9).astype(np.int64)
    np.testing.assert_allclose([stamp_ns(m) for m in npts], csv_ns, atol=1e3, rtol=0)
    for got, column in (([m.accel.linear.z for m in npts], 'npts_z_acc'),
                        ([m.accel.angular.y for m in npts], 'npts_pitch_acc'),
                        ([m.accel.linear.z for m in neonate], 'neonate_z_acc')):
        np.testing.assert_allclose(got, expected[column], rtol=1e-9, atol=1e-12)
    # ISO 2631-1 figures: the node's /diagnostics and metrics.json
    values = neonate_status()
    assert values is not None
    for key in ('a_w', 'vdv', 'mtvv', 'crest_factor'):
        assert float(values[key]) == pytest.approx(metrics['neonate'][key], rel=1e-9), key
    assert float(values['exposure_s']) == 3600.0
    # the rolling PSD: the node's message against the core on the same samples, same settings
    snapshot = psd_from_message(listener.received['/psd'][-1])
    assert (snapshot.nperseg, snapshot.noverlap, snapshot.window) == (512, 128, 'hamming')
    core = Estimator(load_settings(params_file).params, load_settings(params_file).estimator)
    upto = int(np.searchsorted(stamps, snapshot.stamp_ns, side='right'))
    core.process(stamps[:upto], acc[:upto], gyro[:upto])
    f_hz, psd = core.psd()
    np.testing.assert_allclose(snapshot.f_hz, f_hz, rtol=1e-12)
    np.testing.assert_allclose(np.vstack([snapshot.psd[c] for c in PSD_CHANNELS]), psd,
                               rtol=1e-9, atol=1e-15)


# --- kalman mode and the model validation, live and offline -----------------------------------

def _synth_bag(path: Path, params, *, seed: int, drop_npts_s=None, duration_s=40.0):
    """A synth road bag with npts/imu and neonate/imu; npts/imu silent over ``drop_npts_s``."""
    import dataclasses

    from npts_ros.sim.synth import synthesize_recording
    from npts_ros.tools.synth import write_bag
    rec = synthesize_recording(duration_s=duration_s, fs=200.0, seed=seed, with_measured=True,
                               params=params, start_time_s=100.0, stamp_jitter_s=20e-6)
    if drop_npts_s is not None:
        t = rec.npts.header_stamp_ns / 1e9 - 100.0
        keep = ~((t >= drop_npts_s[0]) & (t < drop_npts_s[1]))
        npts = dataclasses.replace(rec.npts, **{
            f.name: getattr(rec.npts, f.name)[keep] for f in dataclasses.fields(rec.npts)
            if isinstance(getattr(rec.npts, f.name), np.ndarray)})
        rec = dataclasses.replace(rec, npts=npts)
    write_bag(path, rec, compress=False)
    return rec


def _statuses(listener, suffix):
    from npts_ros.node.diagnostics import status_values
    return [(s.level, s.message, status_values(s)) for msg in listener.received['/diagnostics']
            for s in msg.status if s.name.endswith(suffix)]


def _run_node_on(tmp_path, listener, bag, params_file, topics, outputs):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import AccelStamped
    estimator = start('estimator', '--ros-args', '--params-file', str(params_file), '-p',
                      'use_sim_time:=true', '-p', 'diagnostics.period_s:=0.2')
    try:
        def ready() -> bool:
            return (listener.node.count_subscribers('/floor/imu') > 0
                    and listener.node.count_subscribers('/npts/imu') > 0
                    and bool(listener.node.get_publishers_info_by_topic('/neonate/accel')))

        assert listener.spin_until(ready, 60.0), 'estimator node never came up'
        for topic in outputs:
            listener.listen(AccelStamped, topic, QoSProfile(
                depth=20000, reliability=ReliabilityPolicy.RELIABLE))
        listener.listen(DiagnosticArray, '/diagnostics', QoSProfile(
            depth=2000, reliability=ReliabilityPolicy.RELIABLE))
        listener.spin_until(lambda: False, 1.0)
        live = start('replay', str(bag), '--live', '--rate', '2', '--topics', *topics,
                     '--wait-for', '/floor/imu')
        listener.spin_until(lambda: live.poll() is not None, 120.0)   # receive meanwhile
        out, err = live.communicate(timeout=30)
        assert live.returncode == 0, err
        listener.spin_until(lambda: False, 1.5)          # the last outputs and diagnostics
    finally:
        node_out, node_err = stop(estimator)
    assert 'Traceback' not in node_err, node_err


def test_kalman_node_equals_replay_and_falls_back_while_the_npts_imu_is_silent(
        tmp_path, listener):
    from npts_ros.config import load_settings
    bag = tmp_path / 'bag'
    _synth_bag(bag, None, seed=4, drop_npts_s=(15.0, 22.0))
    params_file = tmp_path / 'params.yaml'
    params_file.write_text('estimator:\n  ros__parameters:\n'
                           '    estimation: {mode: kalman}\n'
                           '    psd: {nperseg: 400}\n'
                           '    validation: {warn_after_s: 5.0}\n')
    offline = replay_offline(bag, tmp_path / 'offline', settings=load_settings(params_file),
                             plots=False)
    assert offline.error is None
    expected = read_predicted_csv(tmp_path / 'offline' / 'predicted.csv')
    metrics = offline.metrics.to_json()
    count = len(expected['time_s'])
    _run_node_on(tmp_path, listener, bag, params_file,
                 ('/floor/imu', '/npts/imu', '/neonate/imu'),
                 ('/npts/accel', '/neonate/accel', '/neonate/accel_open_loop'))
    npts, neonate = listener.received['/npts/accel'], listener.received['/neonate/accel']
    open_loop = listener.received['/neonate/accel_open_loop']
    n = len(neonate)
    # every floor sample comes out: the last ones once the NPTS rows covering them arrive
    assert n == count and len(npts) == len(open_loop) == n, (n, count)
    csv_ns = np.round(expected['time_s'][:n] * 1e9).astype(np.int64)
    np.testing.assert_allclose([stamp_ns(m) for m in neonate], csv_ns, atol=1e3, rtol=0)
    for got, column in (([m.accel.linear.z for m in npts], 'npts_z_acc'),
                        ([m.accel.angular.y for m in npts], 'npts_pitch_acc'),
                        ([m.accel.linear.z for m in neonate], 'neonate_z_acc'),
                        ([m.accel.linear.z for m in open_loop], 'neonate_z_acc_open_loop')):
        np.testing.assert_allclose(got, expected[column][:n], rtol=1e-9, atol=1e-12)
    filtered = np.array([m.accel.linear.z for m in neonate])
    assert np.max(np.abs(filtered - expected['neonate_z_acc_open_loop'][:n])) > 1e-3
    # /diagnostics: WARN while the NPTS IMU was silent, OK again after it came back
    estimation = _statuses(listener, ': estimation')
    warned = [m for level, m, _ in estimation if level == b'\x01']
    assert any('stream stopped: open loop' in m for m in warned), warned
    level, message, values = estimation[-1]
    assert level == b'\x00' and message.startswith('Kalman correction on'), message
    assert int(values['corrected']) + int(values['uncorrected']) == n
    assert int(values['uncorrected']) == metrics['estimation']['uncorrected_samples']
    assert int(values['waited_out']) > 0            # live, the gap's samples waited it out
    # the model validation stays silent on a vehicle that matches the model
    validation = _statuses(listener, ': model validation')
    assert validation and all(level == b'\x00' for level, _, _ in validation)
    assert validation[-1][1].startswith('model fits: within 3 dB in 9 of 9 bands'), \
        validation[-1][1]
    assert metrics['validation']['warnings'] == []


def test_floor_samples_waiting_for_the_npts_imu_come_out_when_its_rows_arrive_later(
        tmp_path, listener):
    # The whole floor stream first, then the NPTS stream: the floor samples wait for the NPTS
    # rows covering them, and those rows alone (no floor message after them) release them,
    # corrected. Before, only a floor message released anything: the last 0.25 s (the
    # estimation.max_wait_s) of floor samples stayed unpublished.
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import AccelStamped
    from sensor_msgs.msg import Imu

    from npts_ros.sim.synth import synthesize_recording
    rec = synthesize_recording(duration_s=4.0, fs=200.0, seed=9, with_measured=True,
                               start_time_s=100.0)
    # the NPTS IMU runs 0.2 s longer: its last rows cover the floor's even if a few of them
    # are lost on the way (the node's subscriptions are best effort, sensor data)
    count = len(rec.floor.header_stamp_ns) - 40
    floor_pub = listener.node.create_publisher(Imu, '/floor/imu', QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    npts_pub = listener.node.create_publisher(Imu, '/npts/imu', QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    estimator = start('estimator', '--ros-args', '-p', 'estimation.mode:=kalman',
                      '-p', 'input.stamp_source:=header', '-p', 'diagnostics.period_s:=0.2')
    try:
        assert listener.spin_until(
            lambda: floor_pub.get_subscription_count() > 0
            and npts_pub.get_subscription_count() > 0, 60.0), 'estimator node never came up'
        listener.listen(AccelStamped, '/neonate/accel', QoSProfile(
            depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        listener.listen(DiagnosticArray, '/diagnostics', QoSProfile(
            depth=2000, reliability=ReliabilityPolicy.RELIABLE))
        listener.spin_until(lambda: False, 1.0)
        for pub, arrays, n in ((floor_pub, rec.floor, count),
                               (npts_pub, rec.npts, len(rec.npts.header_stamp_ns))):
            messages = imu_cdr(arrays.header_stamp_ns[:n], arrays.linear_acceleration[:n],
                               arrays.angular_velocity[:n], frame_id='imu')
            for k in range(0, n, 20):            # ~2 kHz, 20 at a time
                for data in messages[k:k + 20]:
                    pub.publish(data)
                listener.spin_until(lambda: False, 0.01)
            listener.spin_until(lambda: False, 1.0)
        listener.spin_until(lambda: False, 1.0)          # the last outputs and diagnostics
    finally:
        _, node_err = stop(estimator)
    assert 'Traceback' not in node_err, node_err
    received = listener.received['/neonate/accel']
    _, _, inputs = _statuses(listener, ': input')[-1]
    used = int(inputs['used'])
    assert used >= 0.9 * count, (used, count)
    assert len(received) == used, (len(received), used)       # none left waiting
    _, message, values = _statuses(listener, ': estimation')[-1]
    assert int(values['corrected']) + int(values['uncorrected']) == used
    # the last floor samples were covered by the NPTS rows that came after them: corrected
    assert int(values['corrected']) >= 40, message


def test_validation_warns_live_on_a_wrong_mattress_as_replay_does(tmp_path, listener):
    from npts_ros.config import load_settings
    from npts_ros.physics.params import PAPER_PARAMETERS as P
    bag = tmp_path / 'bag'
    _synth_bag(bag, P.replace(k=P.k * 0.6, c=P.c * 1.5), seed=6)
    params_file = tmp_path / 'params.yaml'
    params_file.write_text('estimator:\n  ros__parameters:\n'
                           '    psd: {nperseg: 400}\n'
                           '    validation: {warn_after_s: 10.0}\n')
    offline = replay_offline(bag, tmp_path / 'offline', settings=load_settings(params_file),
                             plots=False)
    metrics = offline.metrics.to_json()
    assert metrics['validation']['warnings']
    _run_node_on(tmp_path, listener, bag, params_file,
                 ('/floor/imu', '/npts/imu', '/neonate/imu'), ('/neonate/accel',))
    validation = _statuses(listener, ': model validation')
    warned = [m for level, m, _ in validation if level == b'\x01']
    assert warned and warned[-1].startswith('model does not fit this vehicle: neonate '
                                            'vertical'), warned
    # the figures are replay's: the same core on the same stamps
    _, _, values = validation[-1]
    assert int(values['evaluations']) == metrics['validation']['evaluations']
    for channel, entry in metrics['validation']['channels'].items():
        for band in entry['bands']:
            lo, hi = band['band_hz']
            key = f'{channel} {lo:g}-{hi:g} Hz'
            assert float(values[f'{key} error_db']) == pytest.approx(band['error_db'],
                                                                      rel=1e-9, abs=1e-9)
            assert float(values[f'{key} coherence']) == pytest.approx(band['coherence'],
                                                                       rel=1e-9)


# --- the compensated hold, live and offline -------------------------------------------------

def test_node_and_replay_with_the_compensated_hold_give_the_same_numbers(tmp_path, listener):
    # input.hold: compensated holds each output until 3 more samples came; the node publishes
    # it then, with its own sample's stamp; offline the end of the record drains the last 3.
    from geometry_msgs.msg import AccelStamped

    from npts_ros.config import load_settings
    from npts_ros.physics.equaliser import EQUALISER_DELAY

    params_file = tmp_path / 'params.yaml'
    params_file.write_text('estimator:\n  ros__parameters:\n    input: {hold: compensated, '
                           'stamp_source: header}\n    model: {surge_moment: dalembert}\n')
    count, fs = 2000, 100.0
    rng = np.random.default_rng(12)
    t = np.arange(count) / fs
    stamps = T0_NS + np.round(t * 1e9).astype(np.int64)
    acc = rng.normal(0.0, 0.4, (count, 3)) + [0.0, 0.0, STANDARD_GRAVITY_MPS2]
    gyro = rng.normal(0.0, 0.02, (count, 3))
    bag = tmp_path / 'bag'
    with BagWriter(bag) as writer:
        writer.add_topic('floor/imu', IMU, qos=[profile(QosReliability.RELIABLE, depth=1000)])
        writer.write_many('floor/imu', stamps, imu_cdr(stamps, acc, gyro, frame_id='floor_imu'))
    offline = replay_offline(bag, tmp_path / 'offline', settings=load_settings(params_file),
                             plots=False)
    assert offline.error is None
    expected = read_predicted_csv(tmp_path / 'offline' / 'predicted.csv')
    assert len(expected['time_s']) == count
    n = count - EQUALISER_DELAY                   # live: the last 3 wait for samples to come

    estimator = start('estimator', '--ros-args', '--params-file', str(params_file), '-p',
                      'use_sim_time:=true', '-p',
                      'qos_overrides./floor/imu.subscription.reliability:=reliable')
    try:
        def ready() -> bool:
            return (listener.node.count_subscribers('/floor/imu') > 0
                    and bool(listener.node.get_publishers_info_by_topic('/neonate/accel')))

        assert listener.spin_until(ready, 60.0), 'estimator node never came up'
        for topic in ('/npts/accel', '/neonate/accel'):
            listener.listen(AccelStamped, topic, QoSProfile(
                depth=10000, reliability=ReliabilityPolicy.RELIABLE))
        listener.spin_until(lambda: False, 1.0)
        live = start('replay', str(bag), '--live', '--topics', '/floor/imu', '--wait-for',
                     '/floor/imu')
        listener.spin_until(lambda: len(listener.received['/neonate/accel']) >= n, 60.0)
        listener.spin_until(lambda: False, 0.5)
        out, err = live.communicate(timeout=30)
        assert live.returncode == 0, err
    finally:
        _, node_err = stop(estimator)
    assert 'Traceback' not in node_err, node_err
    npts, neonate = listener.received['/npts/accel'], listener.received['/neonate/accel']
    assert len(npts) == len(neonate) == n
    np.testing.assert_array_equal([stamp_ns(m) for m in neonate], stamps[:n])
    for got, column in (([m.accel.linear.z for m in npts], 'npts_z_acc'),
                        ([m.accel.angular.y for m in npts], 'npts_pitch_acc'),
                        ([m.accel.linear.z for m in neonate], 'neonate_z_acc')):
        np.testing.assert_allclose(got, expected[column][:n], rtol=1e-9, atol=1e-12)
