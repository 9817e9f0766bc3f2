"""
Helper programs the benchmarks start as child processes: ``python -m bench.child MODE ...``.

* ``measure -- CMD...``: run CMD, print its wall time and peak RSS (it is our only child);
* ``deserialize BAG TOPIC``: the offline baseline, rosbags reading and deserialising;
* ``fastread BAG TOPIC``: the project's bulk reader (:meth:`BagReader.iter_imu`);
* ``replay-timed BAG OUT``: ``python -m npts_ros replay BAG -o OUT`` (plots included) in
  this process, printing when its first block of messages was processed;
* ``core-memory SAMPLES FS OUT``: the Estimator over SAMPLES samples, its RSS sampled;
* ``relay EXECUTOR SECONDS``: the bare rclpy relay (``floor/imu`` -> ``relay/imu``);
* ``receiver TOPIC TYPE SECONDS OUT``: records (stamp, receipt time) of every message
  (``OUT.ready`` appears once it sees a publisher);
* ``publisher RAMP_JSON OUT``: publishes ``floor/imu`` at the rates of a ramp.

Every mode ends by itself (deadline or end of work); ROS modes also stop on SIGINT/SIGTERM.
Results are one JSON line on stdout or an ``.npz`` file.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import threading
import time
from array import array
from pathlib import Path

if sys.argv[1:2] == ['replay-timed']:        # the replay's process as `python -m npts_ros`
    from npts_ros.cli import single_threaded_blas   # sets it up: before numpy is imported
    single_threaded_blas()

import numpy as np  # noqa: E402

from npts_ros.msgs.topics import FLOOR_IMU_TOPIC

#: Input QoS of the estimator node (best effort, volatile, keep last 1000).
INPUT_DEPTH = 1000
#: Output QoS of the estimator node (reliable, volatile, keep last 1000).
OUTPUT_DEPTH = 1000
GRAVITY = 9.80665


def measure(command: list[str]) -> None:
    """Run ``command``; print ``{'wall_s', 'peak_rss_mb', 'returncode', 'stdout'}``."""
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    wall = time.perf_counter() - started
    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    if done.returncode != 0:
        sys.stderr.write(done.stderr)
    print(json.dumps({'wall_s': wall, 'peak_rss_mb': peak_kb / 1024.0,
                      'returncode': done.returncode, 'stdout': done.stdout[-4000:]}))
    sys.exit(done.returncode)


def deserialize(bag: str, topic: str) -> None:
    """Baseline: read every ``topic`` message with rosbags and deserialise it (typestore)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    started = time.perf_counter()
    count = 0
    checksum = 0.0
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([Path(bag)], default_typestore=typestore) as reader:
        connections = [c for c in reader.connections if c.topic.lstrip('/') == topic.lstrip('/')]
        for connection, _, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            checksum += msg.linear_acceleration.z
            count += 1
    print(json.dumps({'messages': count, 'seconds': time.perf_counter() - started,
                      'checksum': checksum}))


def fastread(bag: str, topic: str) -> None:
    """The project's reader: Imu arrays in chunks through the numpy CDR decoder."""
    from npts_ros.bag.reader import BagReader

    started = time.perf_counter()
    count = 0
    checksum = 0.0
    with BagReader(bag) as reader:
        for chunk in reader.iter_imu([topic], decoder='auto'):
            count += len(chunk)
            checksum += float(chunk.linear_acceleration[:, 2].sum())
    print(json.dumps({'messages': count, 'seconds': time.perf_counter() - started,
                      'checksum': checksum}))


def replay_timed(bag: str, out: str) -> None:
    """The replay, end to end; prints seconds from process start to the first processed block.

    Instrumented from outside: :meth:`Estimator.process` is wrapped to note when its first call
    returns (the modules it needs are the ones the replay imports anyway).
    """
    import psutil

    from npts_ros import cli
    from npts_ros.estimator import Estimator

    started = psutil.Process().create_time()
    first: list[float] = []
    process = Estimator.process

    def timed(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        result = process(self, *args, **kwargs)
        if not first:
            first.append(time.time())
        return result

    Estimator.process = timed  # type: ignore[method-assign]
    code = cli.main(['replay', bag, '-o', out, '--quiet', '--overwrite'])
    print(json.dumps({'first_message_s': first[0] - started if first else None}))
    sys.exit(code)


def core_memory(samples: int, fs: float, out: str) -> None:
    """The Estimator over ``samples`` jittered samples in 1000-row chunks; RSS sampled."""
    import psutil

    from npts_ros.estimator import Estimator
    from npts_ros.physics.params import PAPER_PARAMETERS

    process = psutil.Process()
    rng = np.random.default_rng(0)
    estimator = Estimator(PAPER_PARAMETERS)
    chunk = 1000
    period_ns = int(round(1e9 / fs))
    start_ns = 1_700_000_000 * 10 ** 9
    series = []
    started = time.perf_counter()
    for first in range(0, samples, chunk):
        n = min(chunk, samples - first)
        index = np.arange(first, first + n, dtype=np.int64)
        stamps = start_ns + index * period_ns + np.round(rng.normal(0, 20e3, n)).astype(np.int64)
        force = np.column_stack([0.2 * rng.standard_normal(n), 0.1 * rng.standard_normal(n),
                                 GRAVITY + 0.5 * rng.standard_normal(n)])
        estimator.process(stamps, force, 0.01 * rng.standard_normal((n, 3)))
        if (first // chunk) % 100 == 0:
            series.append((first + n, time.perf_counter() - started,
                           process.memory_info().rss / 2 ** 20))
    series.append((samples, time.perf_counter() - started, process.memory_info().rss / 2 ** 20))
    np.save(out, np.array(series))
    print(json.dumps({'samples': samples, 'seconds': time.perf_counter() - started}))


# --- ROS programs --------------------------------------------------------------------------

def _qos(*, reliable: bool, depth: int):  # type: ignore[no-untyped-def]
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=(ReliabilityPolicy.RELIABLE if reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=DurabilityPolicy.VOLATILE)


def _executor(name: str):  # type: ignore[no-untyped-def]
    if name == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor()


def _spin_until(executor, seconds: float) -> None:  # type: ignore[no-untyped-def]
    """Spin until the deadline, Ctrl-C or SIGTERM (rclpy's handlers shut the context down)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    timer = threading.Timer(seconds, rclpy.try_shutdown)
    timer.daemon = True
    timer.start()
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        timer.cancel()


def relay(executor_name: str, seconds: float) -> None:
    """A bare relay node: subscribe Imu as the estimator does, publish it again, nothing else."""
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import Imu

    rclpy.init()
    node = Node('bench_relay')
    publisher = node.create_publisher(Imu, 'relay/imu', _qos(reliable=True, depth=OUTPUT_DEPTH))
    node.create_subscription(Imu, FLOOR_IMU_TOPIC, publisher.publish,
                             _qos(reliable=False, depth=INPUT_DEPTH))
    executor = _executor(executor_name)
    executor.add_node(node)
    _spin_until(executor, seconds)
    node.destroy_node()
    rclpy.try_shutdown()


def receiver(topic: str, type_name: str, seconds: float, out: str) -> None:
    """Record the header stamp and the receipt time (system clock, ns) of every message."""
    import rclpy
    from rclpy.node import Node

    if type_name == 'imu':
        from sensor_msgs.msg import Imu as message_type
    else:
        from geometry_msgs.msg import AccelStamped as message_type

    rclpy.init()
    node = Node('bench_receiver')
    stamps = array('q')
    received = array('q')
    unpack = np.frombuffer

    def on_message(raw: bytes) -> None:
        received.append(time.time_ns())
        sec, nanosec = unpack(raw, dtype='<i4', count=2, offset=4)   # header.stamp after CDR
        stamps.append(int(sec) * 1_000_000_000 + int(nanosec))

    subscription = node.create_subscription(message_type, topic, on_message,
                                            _qos(reliable=True, depth=OUTPUT_DEPTH), raw=True)

    def announce() -> None:
        if subscription.get_publisher_count() > 0:
            Path(out + '.ready').touch()        # the driver starts the publisher then
            ready_timer.cancel()

    ready_timer = node.create_timer(0.05, announce)
    executor = _executor('single')
    executor.add_node(node)
    _spin_until(executor, seconds)
    np.savez(out, stamp_ns=np.frombuffer(stamps, dtype=np.int64),
             received_ns=np.frombuffer(received, dtype=np.int64))
    node.destroy_node()
    rclpy.try_shutdown()


def publisher(ramp_json: str, out: str) -> None:
    """
    Publish ``floor/imu`` (raw CDR, stamps on a nominal grid with 20 us jitter) for each
    ``(rate_hz, seconds)`` step of the ramp, pausing between steps; record publish times.

    A step the publisher itself cannot keep up with (below 90 % of its rate) ends the ramp.
    """
    import rclpy
    from rclpy.node import Node
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu

    ramp = json.loads(ramp_json)
    rclpy.init()
    node = Node('bench_publisher')
    # Reliable: compatible with a best-effort or a reliable subscription alike.
    pub = node.create_publisher(Imu, FLOOR_IMU_TOPIC, _qos(reliable=True, depth=INPUT_DEPTH))
    template = Imu()
    template.header.frame_id = 'imu_link'
    template.orientation_covariance[0] = -1.0
    template.linear_acceleration.z = GRAVITY
    message = bytearray(serialize_message(template))
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)                      # let the output side finish matching too
    rng = np.random.default_rng(1)
    stamps, published, steps = array('q'), array('q'), []
    acc_z_offset = len(message) - 8 * 10   # linear_acceleration.z, then its covariance (9)
    for rate, seconds in ramp['steps']:
        count = int(round(rate * seconds))
        period_ns = 1e9 / rate
        jitter = np.round(rng.normal(0.0, ramp.get('jitter_s', 20e-6) * 1e9, count))
        noise = rng.normal(0.0, 0.5, count)
        start_ns = time.time_ns() + 2_000_000
        grid = start_ns + np.round(np.arange(count) * period_ns + jitter).astype(np.int64)
        first = time.monotonic()
        for i in range(count):
            due = int(grid[i])
            ahead = (due - time.time_ns()) * 1e-9
            if ahead > 2e-4:
                time.sleep(ahead - 1e-4)
            message[4:12] = int(due // 1_000_000_000).to_bytes(4, 'little', signed=True) + \
                int(due % 1_000_000_000).to_bytes(4, 'little')
            message[acc_z_offset:acc_z_offset + 8] = np.float64(GRAVITY + noise[i]).tobytes()
            pub.publish(bytes(message))
            published.append(time.time_ns())
            stamps.append(due)
        elapsed = time.monotonic() - first
        steps.append((rate, seconds, count, first, elapsed))
        if count / max(elapsed, 1e-9) < 0.9 * rate:
            break                            # publisher-limited: higher rates mean nothing
        time.sleep(ramp.get('pause_s', 0.7))
    np.savez(out, stamp_ns=np.frombuffer(stamps, dtype=np.int64),
             published_ns=np.frombuffer(published, dtype=np.int64),
             steps=np.array(steps, dtype=float))
    node.destroy_node()
    rclpy.try_shutdown()


def main(argv: list[str]) -> None:
    """Dispatch to a mode (see the module docstring)."""
    mode, args = argv[0], argv[1:]
    if mode == 'measure':
        measure(args[1:] if args and args[0] == '--' else args)
    elif mode == 'deserialize':
        deserialize(args[0], args[1])
    elif mode == 'fastread':
        fastread(args[0], args[1])
    elif mode == 'replay-timed':
        replay_timed(args[0], args[1])
    elif mode == 'core-memory':
        core_memory(int(args[0]), float(args[1]), args[2])
    elif mode == 'relay':
        relay(args[0], float(args[1]))
    elif mode == 'receiver':
        receiver(args[0], args[1], float(args[2]), args[3])
    elif mode == 'publisher':
        publisher(args[0], args[1])
    else:
        raise SystemExit(f'bench.child: unknown mode {mode!r}')


if __name__ == '__main__':
    main(sys.argv[1:])
