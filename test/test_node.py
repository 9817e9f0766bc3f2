"""
The live estimator node, run as a user runs it, against real rclpy in separate processes.

The node is started with ``python -m npts_ros estimator --ros-args --params-file ...``; IMU
messages come from a publisher process (this file run as a script: ``python test_node.py
publish DATA.npz``); predictions, PSD and diagnostics are received by a probe node in the
test process. Every process runs on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) and a
random ROS_DOMAIN_ID of its test. The truth is the offline core
(:class:`npts_ros.estimator.Estimator`) run on the same samples. No timing assertions:
timeouts are generous, for two busy cores.
"""

from __future__ import annotations

import argparse
import math
import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import AccelStamped  # noqa: E402
from rcl_interfaces.srv import GetParameters, SetParameters  # noqa: E402
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter, parameter_value_to_python  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from npts_ros.config import load_parameters  # noqa: E402
from npts_ros.estimator import Estimator, EstimatorConfig, Predictions  # noqa: E402
from npts_ros.node import diagnostics, messages  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config' / 'npts_pitch.yaml'
START_NS = 1_700_000_000 * 1_000_000_000
RELIABLE_INPUT = ('-p', 'qos_overrides./floor/imu.subscription.reliability:=reliable')
TIMEOUT_S = 60.0


# --- data -----------------------------------------------------------------------------------

def _floor_record(n: int, fs: float, *, seed: int, start_ns: int = START_NS) -> dict:
    """A level floor IMU: gravity, a few road tones, noise; 1 ns exact stamps."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    heave = (0.6 * np.sin(2 * np.pi * 2.3 * t) + 0.4 * np.sin(2 * np.pi * 8.1 * t + 1.0)
             + 0.1 * rng.standard_normal(n))
    accel = np.column_stack([0.1 * rng.standard_normal(n), 0.05 * rng.standard_normal(n),
                             9.80665 + heave])
    gyro = np.column_stack([0.002 * rng.standard_normal(n),
                            0.03 * np.sin(2 * np.pi * 3.1 * t) + 0.003 * rng.standard_normal(n),
                            0.002 * rng.standard_normal(n)])
    return {'stamp_ns': start_ns + np.arange(n, dtype=np.int64) * int(round(1e9 / fs)),
            'accel': accel, 'gyro': gyro, 'frame_id': np.full(n, 'imu_link', dtype='<U32'),
            'orientation_covariance0': np.zeros(n), 'segments': np.array([n])}


def _offline(record: dict) -> Estimator:
    """The offline core with the params file's model, fed the whole record at once."""
    estimator = Estimator(load_parameters(CONFIG), EstimatorConfig())
    estimator.process(record['stamp_ns'], record['accel'], record['gyro'])
    return estimator


# --- helper processes (this file run as a script) --------------------------------------------

def _publisher_main(argv: list[str]) -> int:
    """Publish the Imu messages of an .npz record on floor/imu (reliable, deep history)."""
    from rclpy.duration import Duration
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu

    parser = argparse.ArgumentParser()
    parser.add_argument('data')
    parser.add_argument('--rate', type=float, default=1000.0, help='Hz; 0 = a burst')
    args = parser.parse_args(argv)
    with np.load(args.data) as archive:
        data = dict(archive)
    n = len(data['stamp_ns'])
    rclpy.init()
    node = rclpy.create_node('imu_publisher')
    qos = QoSProfile(depth=max(n, 10), reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Imu, 'floor/imu', qos)
    raws = [serialize_message(_imu_message(data, i, Imu)) for i in range(n)]
    deadline = time.monotonic() + TIMEOUT_S
    while pub.get_subscription_count() == 0:
        if time.monotonic() > deadline:
            print('publisher: no subscriber', file=sys.stderr)
            return 1
        time.sleep(0.05)
    time.sleep(0.5)
    start = 0
    for k, stop in enumerate(data['segments'].tolist()):
        go = Path(args.data).with_suffix(f'.go{k}')    # the test's go-ahead
        while not go.exists():
            time.sleep(0.02)
        began = time.perf_counter()
        for i in range(start, stop):
            if args.rate > 0:
                delay = began + (i - start) / args.rate - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            pub.publish(raws[i])
        start = stop
        pub.wait_for_all_acked(Duration(seconds=TIMEOUT_S))
    time.sleep(0.3)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _imu_message(data, i: int, imu_type):
    msg = imu_type()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(data['stamp_ns'][i]),
                                                            1_000_000_000)
    msg.header.frame_id = str(data['frame_id'][i])
    msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = (
        float(v) for v in data['accel'][i])
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = (
        float(v) for v in data['gyro'][i])
    msg.orientation_covariance[0] = float(data['orientation_covariance0'][i])
    return msg


# --- test-side helpers -----------------------------------------------------------------------

def _env(domain: int) -> dict[str, str]:
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                PYTHONUNBUFFERED='1')


def _wait(predicate, what: str, *, timeout: float = TIMEOUT_S, log=None) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            tail = log.output()[-3000:] if log is not None else ''
            pytest.fail(f"timed out waiting for {what() if callable(what) else what}\n{tail}")
        time.sleep(0.05)


class NodeProcess:
    """The estimator started the way a user starts it, output captured in a file."""

    def __init__(self, tmp: Path, domain: int, *ros_args: str, command=None) -> None:
        self.path = tmp / 'estimator.log'
        self._file = self.path.open('w')
        cmd = command or [sys.executable, '-m', 'npts_ros', 'estimator']
        self.proc = subprocess.Popen(
            [*cmd, '--ros-args', '--params-file', str(CONFIG), '-p', 'diagnostics.period_s:=0.5',
             *ros_args], env=_env(domain), stdout=self._file, stderr=subprocess.STDOUT,
            cwd=tmp)

    def output(self) -> str:
        return self.path.read_text()

    def stop(self, sig: int = signal.SIGINT) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout=TIMEOUT_S)
        finally:
            self._file.close()

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._file.close()


class Publisher:
    """The IMU publisher process; it starts at once and publishes segment k on go(k)."""

    def __init__(self, tmp: Path, domain: int, record: dict, *, rate: float) -> None:
        self.data = tmp / 'record.npz'
        np.savez(self.data, **record)
        self.proc = subprocess.Popen(
            [sys.executable, __file__, 'publish', str(self.data), '--rate', str(rate)],
            env=_env(domain), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

    def go(self, segment: int = 0) -> None:
        self.data.with_suffix(f'.go{segment}').touch()

    def finished(self) -> bool:
        """Wait for a clean exit."""
        code = self.proc.wait(timeout=TIMEOUT_S)
        assert code == 0, self.proc.stdout.read()
        return True

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


class Probe:
    """A node in the test process (own context on the test's domain), spun in a thread."""

    def __init__(self, domain: int) -> None:
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('probe', context=self.context)
        self._raw: dict[str, list[bytes]] = {'/npts/accel': [], '/neonate/accel': []}
        self._decoded: dict[str, list] = {'/npts/accel': [], '/neonate/accel': []}
        self.psd: list[Float64MultiArray] = []
        self.diagnostics: list[DiagnosticArray] = []
        deep = QoSProfile(depth=20000, reliability=ReliabilityPolicy.RELIABLE)
        self._subs = [self._raw_subscription(topic, deep) for topic in self._raw] + [
            self.node.create_subscription(Float64MultiArray, '/psd', self.psd.append, 10),
            self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                          self.diagnostics.append, 10),
        ]
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except ExternalShutdownException:
            pass

    def _raw_subscription(self, topic: str, qos: QoSProfile):
        """Raw messages, taken in blocks as the node does (keeps up with 1 kHz on busy cores)."""
        store = self._raw[topic]

        def take_all(raw: bytes) -> None:
            store.append(raw)
            with subscription.handle:
                while (taken := subscription.handle.take_message(AccelStamped, True)):
                    store.append(taken[0])

        subscription = self.node.create_subscription(AccelStamped, topic, take_all, qos,
                                                     raw=True)
        return subscription

    def _messages(self, topic: str) -> list:
        raw, decoded = self._raw[topic], self._decoded[topic]
        for data in raw[len(decoded):len(raw)]:
            decoded.append(deserialize_message(data, AccelStamped))
        return decoded

    @property
    def npts(self) -> list[tuple[int, float, float, str]]:
        """(stamp ns, linear.z, angular.y, frame_id) of every npts/accel message so far."""
        return [(_stamp_ns(m), m.accel.linear.z, m.accel.angular.y, m.header.frame_id)
                for m in self._messages('/npts/accel')]

    @property
    def neonate(self) -> list[tuple[int, float]]:
        """(stamp ns, linear.z) of every neonate/accel message so far."""
        return [(_stamp_ns(m), m.accel.linear.z) for m in self._messages('/neonate/accel')]

    def count(self) -> int:
        """Messages received on the least served of the two prediction topics."""
        return min(len(raw) for raw in self._raw.values())

    def connected(self) -> bool:
        """
        Whether the estimator's publishers are matched both ways.

        The probe seeing the writers does not mean the writers see the probe yet (anything
        published before that is lost to it): two diagnostics received show the node's side
        has matched the probe's readers, announced together.
        """
        return all(sub.get_publisher_count() > 0 for sub in self._subs) and \
            len(self.diagnostics) >= 2

    def call(self, srv_type, name: str, request):
        client = self.node.create_client(srv_type, name)
        try:
            _wait(lambda: client.service_is_ready(), f'service {name}')
            future = client.call_async(request)
            _wait(future.done, f'response of {name}')
            return future.result()
        finally:
            self.node.destroy_client(client)

    def set_parameter(self, parameter: Parameter):
        request = SetParameters.Request(parameters=[parameter.to_parameter_msg()])
        return self.call(SetParameters, '/estimator/set_parameters', request).results[0]

    def get_parameter(self, name: str):
        request = GetParameters.Request(names=[name])
        value = self.call(GetParameters, '/estimator/get_parameters', request).values[0]
        return parameter_value_to_python(value)

    def last_status(self, suffix: str, where=lambda values: True):
        for array_msg in reversed(list(self.diagnostics)):
            for status in array_msg.status:
                if status.name.endswith(suffix) and where(diagnostics.status_values(status)):
                    return status
        return None

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=10)


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _domain() -> int:
    return random.SystemRandom().randint(100, 200)


def _received(probe: Probe, count: int) -> bool:
    return probe.count() >= count


def _assert_matches(probe: Probe, reference: Predictions) -> None:
    np.testing.assert_array_equal(np.array([s for s, *_ in probe.npts]), reference.stamp_ns)
    np.testing.assert_array_equal(np.array([s for s, _ in probe.neonate]), reference.stamp_ns)
    got = np.array([(z, p) for _, z, p, _ in probe.npts])
    neonate = np.array([z for _, z in probe.neonate])
    np.testing.assert_allclose(got[:, 0], reference.outputs[:, 0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got[:, 1], reference.outputs[:, 1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(neonate, reference.outputs[:, 2], rtol=0, atol=1e-9)


def _clean_exit(node: NodeProcess, sig: int) -> None:
    code = node.stop(sig)
    output = node.output()
    assert code == 0, output[-3000:]
    assert 'Traceback' not in output, output[-3000:]


# --- a clean 1 kHz stream, shared by several tests ---------------------------------------------

@pytest.fixture(scope='module')
def stream(tmp_path_factory):
    """5000 samples at 1 kHz through the node; everything the probe received."""
    tmp = tmp_path_factory.mktemp('stream')
    domain = _domain()
    record = _floor_record(5000, 1000.0, seed=3)
    node = NodeProcess(tmp, domain, *RELIABLE_INPUT, '-p', 'psd.rate_hz:=4.0')
    publisher = Publisher(tmp, domain, record, rate=1000.0)
    probe = Probe(domain)
    try:
        _wait(probe.connected, 'the estimator on the graph', log=node)
        publisher.go()
        n = len(record['stamp_ns'])
        _wait(lambda: _received(probe, n), f'{n} predictions', log=node)
        last = int(record['stamp_ns'][-1])
        _wait(lambda: any(messages.psd_from_message(m).stamp_ns == last for m in probe.psd),
              'the PSD of the whole record', log=node)
        _wait(lambda: probe.last_status(': input', lambda v: v['received'] == str(n)),
              'diagnostics of the whole record', log=node)
        assert publisher.finished()
        code = node.stop(signal.SIGINT)
        yield {'record': record, 'probe': probe, 'code': code, 'output': node.output()}
    finally:
        publisher.kill()
        node.kill()
        probe.close()


@pytest.mark.ros
def test_predictions_equal_the_offline_core(stream):
    record = stream['record']
    reference = Estimator(load_parameters(CONFIG), EstimatorConfig()).process(
        record['stamp_ns'], record['accel'], record['gyro'])
    _assert_matches(stream['probe'], reference)
    assert {frame for *_, frame in stream['probe'].npts} == {'base_link'}


@pytest.mark.ros
def test_no_message_lost_at_1khz(stream):
    probe, n = stream['probe'], len(stream['record']['stamp_ns'])
    assert len(probe.npts) == len(probe.neonate) == n
    assert len({s for s, *_ in probe.npts}) == n


@pytest.mark.ros
def test_psd_message_is_the_cores_rolling_psd(stream):
    record, probe = stream['record'], stream['probe']
    offline = _offline(record)
    f_hz, psd = offline.psd()
    last = int(record['stamp_ns'][-1])
    msg = next(m for m in reversed(probe.psd) if messages.psd_from_message(m).stamp_ns == last)
    # Decode by the documented layout alone: header, then rows of n bins.
    offset = msg.layout.data_offset
    rows, bins = msg.layout.dim[0].size, msg.layout.dim[1].size
    table = np.asarray(msg.data[offset:]).reshape(rows, bins)
    assert offset == 8 and rows == 5 and bins == 501 == len(f_hz)
    assert msg.layout.dim[0].label.split(', ')[3] == 'neonate_z_acc [(m/s^2)^2/Hz]'
    np.testing.assert_allclose(table[0], f_hz, rtol=1e-12)
    np.testing.assert_allclose(table[1:], psd, rtol=1e-9, atol=1e-15)
    sec, nanosec, fs_hz, nperseg, noverlap, segments, ring, duration = msg.data[:offset]
    assert int(sec) * 1_000_000_000 + int(nanosec) == last
    assert (fs_hz, nperseg, noverlap, ring) == (1000.0, 1000, 500, 8)
    assert segments == offline.psd_estimator.segments_ready == 8
    assert duration == pytest.approx(4.5)
    assert 'window=hann' in msg.layout.dim[1].label


@pytest.mark.ros
def test_diagnostics_report_iso_metrics_and_input_health(stream):
    record, probe = stream['record'], stream['probe']
    n = len(record['stamp_ns'])
    offline = _offline(record)
    health, metrics, guidance = offline.health(), offline.metrics(), offline.guidance()
    f_hz, psd = offline.psd()
    final = probe.last_status(': input', lambda v: v['received'] == str(n))
    values = diagnostics.status_values(final)
    assert int(values['used']) == n and int(values['bad']) == 0 and int(values['missed']) == 0
    assert float(values['rate_hz']) == health.rate_hz
    assert float(values['jitter_s']) == health.jitter_s
    assert int(values['messages']) == n and int(values['batches']) >= 1
    during = probe.last_status(': input', lambda v: 0 < int(v['received']) < n)
    assert during is not None and during.level == diagnostics.OK, during
    for channel in ('floor', 'neonate', 'npts'):
        status = probe.last_status(f': {channel} vibration',
                                   lambda v: v['samples'] == str(metrics[channel].samples))
        assert status is not None, channel
        values = diagnostics.status_values(status)
        for key in ('a_w', 'vdv', 'mtvv', 'crest_factor', 'rms'):
            assert float(values[key]) == pytest.approx(getattr(metrics[channel], key),
                                                       rel=1e-9), (channel, key)
        assert values['rms_zone'] == guidance[channel].rms_zone
        assert 'exposure indices' in values['note']
        assert math.isfinite(float(values['running_rms']))
        row = ('floor_z_acc', 'npts_z_acc', 'neonate_z_acc').index(f'{channel}_z_acc')
        band = f_hz >= 0.5
        assert float(values['psd_peak_hz']) == f_hz[band][np.argmax(psd[row][band])]
    neonate = probe.last_status(': neonate vibration')
    assert 'exposure index' in neonate.message


@pytest.mark.ros
def test_sigint_shuts_down_cleanly(stream):
    assert stream['code'] == 0, stream['output'][-3000:]
    assert 'Traceback' not in stream['output']
    assert '5000 IMU messages, 5000 predictions' in stream['output']


# --- bad input, a burst, SIGTERM ---------------------------------------------------------------

@pytest.mark.ros
def test_bad_messages_are_counted_survived_and_do_not_corrupt_later_outputs(tmp_path):
    record = _floor_record(3000, 1000.0, seed=5)
    stamps = record['stamp_ns']
    record['accel'][100, 0] = np.nan
    record['gyro'][101, 2] = np.inf
    stamps[150] = 0                               # unstamped (counted bad: stamps from header)
    stamps[200] = stamps[199]                     # an exact repeat of a message
    record['accel'][200], record['gyro'][200] = record['accel'][199], record['gyro'][199]
    stamps[400:] -= 500_000_000                   # back 0.5 s: a bag loop
    stamps[800:] += 50_000_000                    # a 50 ms gap
    stamps[1500:] = stamps[1500] + np.arange(1500, dtype=np.int64) * 2_000_000  # 500 Hz
    record['orientation_covariance0'][::2] = -1.0  # REP 145: no orientation
    record['frame_id'][2000:2010] = 'wrong_frame'
    domain = _domain()
    deep = [arg for topic in ('/floor/imu.subscription', '/npts/accel.publisher',
                              '/neonate/accel.publisher')
            for arg in ('-p', f'qos_overrides.{topic}.depth:=5000')]
    # On arrival (batch_period 0): the burst's backlog is taken by the message callbacks.
    node = NodeProcess(tmp_path, domain, *RELIABLE_INPUT, *deep, '-p',
                       'input.stamp_source:=header', '-p', 'input.expected_frame_id:=imu_link',
                       '-p', 'input.batch_period_s:=0.0')
    publisher = Publisher(tmp_path, domain, record, rate=0.0)   # a burst: the node falls behind
    probe = Probe(domain)
    try:
        _wait(probe.connected, 'the estimator on the graph', log=node)
        publisher.go()
        offline = Estimator(load_parameters(CONFIG), EstimatorConfig())
        reference = offline.process(stamps, record['accel'], record['gyro'])
        _wait(lambda: _received(probe, len(reference)),
              lambda: f'{len(reference)} predictions (have {probe.count()})', log=node)
        _wait(lambda: probe.last_status(': input', lambda v: v['received'] == '3000'),
              'diagnostics', log=node)
        _assert_matches(probe, reference)
        values = diagnostics.status_values(
            probe.last_status(': input', lambda v: v['received'] == '3000'))
        health = offline.health()
        assert health.duplicate == 1 and health.backwards == 1 and health.gap == 1
        assert health.rate_changes >= 1 and sum(health.bad.values()) == 3
        for key in ('used', 'duplicate', 'backwards', 'gap', 'missed', 'rate_changes'):
            assert int(values[key]) == getattr(health, key), key
        assert int(values['bad']) == 3
        for reason, count in health.bad.items():
            assert int(values[f'bad: {reason}']) == count
        assert int(values['frame_mismatch']) == 10
        assert int(values['no_orientation']) == 1500
        assert int(values['max_batch']) > 1            # the backlog went in blocks
        assert 'stamp went back' in values['last_events'] or int(values['events']) >= 3
        assert publisher.finished()
        assert node.proc.poll() is None                 # still running
        _clean_exit(node, signal.SIGTERM)
    finally:
        publisher.kill()
        node.kill()
        probe.close()


# --- parameters at run time --------------------------------------------------------------------

@pytest.mark.ros
def test_parameter_set_is_validated_and_re_discretises_without_restart(tmp_path):
    record = _floor_record(2000, 1000.0, seed=7)
    record['segments'] = np.array([1000, 2000])
    domain = _domain()
    # a stated 8 h day (the 2 s record as recorded would lie far below its own zone): the
    # neonate is above the caution zone, an ERROR until the thresholds are raised
    node = NodeProcess(tmp_path, domain, *RELIABLE_INPUT, '-p', 'metrics.exposure_s:=28800.0')
    publisher = Publisher(tmp_path, domain, record, rate=2000.0)
    probe = Probe(domain)
    try:
        _wait(probe.connected, 'the estimator on the graph', log=node)
        for bad, reason in ((Parameter('model.k', value=0.0), 'out of range'),
                            (Parameter('model.k', value=-5.0), 'out of range'),
                            (Parameter('model.k', value=1e-300), 'out of range'),
                            (Parameter('model.M', value=1e-9), 'out of range'),
                            (Parameter('model.k', value=1e6), 'outside the plausible'),
                            (Parameter('model.m', value='heavy'), 'expected a number'),
                            (Parameter('model.c', value=True), 'expected a number'),
                            (Parameter('mounting.roll_rad', value=0.1), 'read-only')):
            result = probe.set_parameter(bad)
            assert not result.successful, bad.name
            assert re.search(reason, result.reason), result.reason
        assert probe.get_parameter('model.k') == 8000.0
        assert probe.get_parameter('model.c') == 60.0
        assert probe.get_parameter('model.M') == 227.5

        publisher.go(0)
        _wait(lambda: _received(probe, 1000), 'the first 1000 predictions', log=node)
        # An integer, as `ros2 param set /estimator model.k 12000` sends it, is fine too.
        result = probe.set_parameter(Parameter('model.k', value=12000))
        assert result.successful, result.reason
        assert probe.get_parameter('model.k') == 12000
        # Raised ERROR thresholds turn the neonate's ERROR (above the caution zone) to WARN.
        for name, value in (('diagnostics.a_w_error', 100.0), ('diagnostics.vdv_error', 1e3)):
            result = probe.set_parameter(Parameter(name, value=value))
            assert result.successful, result.reason
        publisher.go(1)
        _wait(lambda: _received(probe, 2000), 'the next 1000 predictions', log=node)

        params = load_parameters(CONFIG)
        offline = Estimator(params, EstimatorConfig())
        first = offline.process(record['stamp_ns'][:1000], record['accel'][:1000],
                                record['gyro'][:1000])
        offline.set_parameters(params.replace(k=12000.0))
        second = offline.process(record['stamp_ns'][1000:], record['accel'][1000:],
                                 record['gyro'][1000:])
        _assert_matches(probe, Predictions.concatenate([first, second]))
        control = Estimator(params, EstimatorConfig()).process(
            record['stamp_ns'], record['accel'], record['gyro'])
        neonate = np.array([z for _, z in probe.neonate])
        assert np.max(np.abs(neonate[1000:] - control.outputs[1000:, 2])) > 1e-3  # k mattered
        assert 'model parameters changed (k 8000.0 -> 12000.0)' in node.output()
        _wait(lambda: (probe.last_status(': neonate vibration') is not None
                       and probe.last_status(': neonate vibration').level == diagnostics.WARN),
              'the neonate WARN from the raised thresholds', log=node)
        status = probe.last_status(': neonate vibration')
        assert diagnostics.status_values(status)['rms_zone'] == 'above'
        assert publisher.finished()
        _clean_exit(node, signal.SIGINT)
    finally:
        publisher.kill()
        node.kill()
        probe.close()


# --- simulated time ------------------------------------------------------------------------------

@pytest.mark.ros
def test_use_sim_time_and_receive_stamps_follow_clock(tmp_path):
    record = _floor_record(300, 100.0, seed=9)
    record['stamp_ns'][:] = 0                     # an unstamped driver: stamp_source auto
    domain = _domain()
    node = NodeProcess(tmp_path, domain, *RELIABLE_INPUT, '-p', 'use_sim_time:=true')
    publisher = Publisher(tmp_path, domain, record, rate=100.0)
    probe = Probe(domain)
    clock_pub = probe.node.create_publisher(Clock, '/clock', 10)
    sim_start_ns = 1000 * 1_000_000_000
    stop = threading.Event()

    def tick() -> None:
        began = time.monotonic()
        while not stop.is_set():
            msg = Clock()
            elapsed = int((time.monotonic() - began) * 1e9)
            msg.clock.sec, msg.clock.nanosec = divmod(sim_start_ns + elapsed, 1_000_000_000)
            clock_pub.publish(msg)
            time.sleep(0.0025)

    ticker = threading.Thread(target=tick, daemon=True)
    ticker.start()
    try:
        _wait(probe.connected, 'the estimator on the graph', log=node)
        _wait(lambda: probe.diagnostics and _stamp_ns(probe.diagnostics[-1]) >= sim_start_ns,
              'diagnostics on simulated time', log=node)
        publisher.go()
        _wait(lambda: probe.last_status(': input', lambda v: v['received'] == '300'),
              'diagnostics of all 300 samples', log=node)
        values = diagnostics.status_values(
            probe.last_status(': input', lambda v: v['received'] == '300'))
        assert values['time_source'].startswith('receive'), values['time_source']
        # Receive stamps jitter (a busy publisher, /clock steps): each run's warm-up holds
        # samples, so the count comes from the node; every one carries simulated time.
        _wait(lambda: _received(probe, int(values['used'])), 'the predictions', log=node)
        stamps = np.array([s for s, *_ in probe.npts])
        assert len(stamps) == int(values['used']) > 0
        assert np.all(stamps >= sim_start_ns) and np.all(stamps < sim_start_ns + 120e9)
        assert all(sim_start_ns <= _stamp_ns(m) < sim_start_ns + 120e9
                   for m in probe.diagnostics)
        assert 'sample times: receive' in node.output()
        assert publisher.finished()
        _clean_exit(node, signal.SIGTERM)
    finally:
        stop.set()
        ticker.join(timeout=5)
        publisher.kill()
        node.kill()
        probe.close()


@pytest.mark.ros
def test_a_bad_params_file_value_exits_with_one_line(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('estimator:\n  ros__parameters:\n    model:\n      K1: 0.0\n')
    result = subprocess.run(
        [sys.executable, '-m', 'npts_ros', 'estimator', '--ros-args', '--params-file', str(bad)],
        env=_env(_domain()), capture_output=True, text=True, timeout=TIMEOUT_S)
    assert result.returncode == 2
    assert 'Traceback' not in result.stderr
    assert 'K1' in result.stderr and 'range' in result.stderr


@pytest.mark.ros
@pytest.mark.parametrize('args, fragments', [
    (('-p', 'validation.neonate_topic:=bad//topic'),
     ('validation.neonate_topic', "repeated '/'")),
    (('-p', 'estimation.mode:=kalman', '-p', 'estimation.npts_topic:=floor/imu'),
     ('estimation.npts_topic', "the floor IMU's topic")),
    (('-r', 'floor/imu:=/imu/data', '-p', 'estimation.npts_topic:=/imu/data'),
     ('estimation.npts_topic', 'resolves to /imu/data')),
    # item 12: rclpy keeps undeclared overrides aside; a typo of a setting is refused
    (('-p', 'mdoel.K1:=5e5'), ('mdoel.K1 is not a setting', 'did you mean model.K1?')),
    (('-p', 'psd.npersegg:=10'), ('psd.npersegg', 'did you mean psd.nperseg?')),
])
def test_a_measured_topic_or_a_setting_that_cannot_be_is_one_line_at_start(args, fragments):
    # issue 25 item 9: an invalid name was an InvalidTopicNameException traceback; the floor
    # topic as the NPTS topic ran "kalman" with no NPTS stream and no word
    result = subprocess.run(
        [sys.executable, '-m', 'npts_ros', 'estimator', '--ros-args', *args],
        env=_env(_domain()), capture_output=True, text=True, timeout=TIMEOUT_S)
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and 'Traceback' not in result.stderr, result.stderr
    assert lines[0].startswith('npts_ros estimator: error: ')
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


@pytest.mark.ros
def test_an_override_that_is_no_setting_of_ours_is_named_with_a_warning():
    from npts_ros.errors import ParameterError
    from npts_ros.node.parameters import declare_settings, unknown_overrides

    context = rclpy.Context()
    rclpy.init(args=['--ros-args', '-p', 'camera_exposure:=3', '-p', 'use_sim_time:=false',
                     '-p', 'model.k:=9000.0'], context=context)
    try:
        node = rclpy.create_node('estimator', context=context)
        declare_settings(node)
        notes = unknown_overrides(node)
        assert len(notes) == 1 and notes[0].startswith('camera_exposure is not a setting')
        node.destroy_node()
        typo = rclpy.create_node('estimator', context=context,
                                 parameter_overrides=[Parameter('metrics.tau', value=1.0)])
        declare_settings(typo)
        with pytest.raises(ParameterError, match='did you mean metrics.tau_s'):
            unknown_overrides(typo)
        typo.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


# --- what must never stop or poison the node ---------------------------------------------------

@pytest.mark.ros
def test_absurd_samples_never_reach_the_model_and_are_named_on_diagnostics(tmp_path):
    record = _floor_record(4000, 1000.0, seed=12)
    record['accel'][1000, 2] = 1e6                # finite but impossible
    record['accel'][2000, 2] = 1e300
    record['accel'][2500] = 0.0                   # an all-zero message
    record['stamp_ns'][3000] = 0                  # one unstamped message in a stamped stream
    domain = _domain()
    node = NodeProcess(tmp_path, domain, *RELIABLE_INPUT)
    publisher = Publisher(tmp_path, domain, record, rate=1000.0)
    probe = Probe(domain)
    try:
        _wait(probe.connected, 'the estimator on the graph', log=node)
        publisher.go()
        offline = Estimator(load_parameters(CONFIG), EstimatorConfig())
        reference = Predictions.concatenate([
            offline.process(record['stamp_ns'], record['accel'], record['gyro']),
            offline.flush()])
        assert len(reference) == 4000 - 4
        _wait(lambda: _received(probe, len(reference)),
              lambda: f'{len(reference)} predictions (have {probe.count()})', log=node)
        _assert_matches(probe, reference)
        neonate = np.array([z for _, z in probe.neonate])
        assert np.all(np.isfinite(neonate)) and np.max(np.abs(neonate)) < 50.0
        # the samples right after each absurd one are ordinary predictions: no recovery needed
        stamps = np.array([s for s, *_ in probe.npts])
        for row in (1000, 2000, 2500):
            after = np.searchsorted(stamps, record['stamp_ns'][row + 1])
            assert stamps[after] == record['stamp_ns'][row + 1]
            assert abs(neonate[after]) < 10.0
        _wait(lambda: probe.last_status(': input', lambda v: v['received'] == '4000'),
              'diagnostics of all samples', log=node)
        status = probe.last_status(': input', lambda v: v['received'] == '4000')
        values = diagnostics.status_values(status)
        assert values['bad: linear_acceleration implausible'] == '2'
        assert values['bad: linear_acceleration all zero'] == '1'
        assert values['bad: header.stamp zero'] == '1'
        assert int(values['gap']) == 0 and int(values['backwards']) == 0
        vibration = diagnostics.status_values(probe.last_status(': neonate vibration'))
        assert 0.0 < float(vibration['a_w']) < 10.0
        assert publisher.finished()
        _clean_exit(node, signal.SIGTERM)
    finally:
        publisher.kill()
        node.kill()
        probe.close()


@pytest.mark.ros
@pytest.mark.parametrize('ros_args, expected', [
    (('-p', 'psd.window:=notawindow'), "psd.window 'notawindow' is not a scipy.signal window"),
    (('-p', 'psd.nperseg:=1048576', '-p', 'psd.segments:=10000'), 'MiB limit'),
    (('--params-file', '/nonexistent.yaml'), '/nonexistent.yaml: cannot read params file'),
])
def test_settings_that_would_stop_the_output_are_refused_at_start(tmp_path, ros_args, expected):
    result = subprocess.run(
        [sys.executable, '-m', 'npts_ros', 'estimator', '--ros-args', *ros_args],
        env=_env(_domain()), capture_output=True, text=True, timeout=TIMEOUT_S)
    assert result.returncode == 2, result.stderr
    assert 'Traceback' not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and expected in lines[0], result.stderr


if __name__ == '__main__':
    if sys.argv[1:2] == ['publish']:
        sys.exit(_publisher_main(sys.argv[2:]))
    sys.exit(f'usage: {sys.argv[0]} publish DATA.npz [--rate HZ]')
