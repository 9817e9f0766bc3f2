"""
The live bag player behind ``replay BAG --live`` (started by :mod:`npts_ros.tools.live`).

Publishes a bag's topics on ROS 2 at the recorded pace, with ``/clock``; the running
estimator (with ``use_sim_time`` if wanted) then sees the road as in the ambulance. What is
published, and how:

* every topic of the bag whose type the ROS 2 Jazzy type set (or the installed Python
  message packages) knows, or those named with ``--topics``; messages are published as
  serialised CDR (``Publisher.publish(bytes)``: no decode, no re-encode), converted by
  rosbags to the Jazzy wire format first where the bag's definition differs (ROS 1 bags:
  the Header's ``seq`` goes, for instance);
* with the QoS the recorder stored for each topic (``offered_qos_profiles``; several
  publishers with different profiles give the profile every one of them could serve:
  reliable / transient local only if all were); topics without stored QoS (ROS 1 bags)
  get rclpy's default (reliable, volatile, keep last 10);
* ``/clock`` (rosgraph_msgs/msg/Clock) carries the bag receive time, ``--clock-hz`` times a
  second of wall time; a ``/clock`` topic of the bag is not republished;
* messages go out at their bag receive times, spaced by ``1 / --rate`` (behind schedule
  they go at once, none dropped); ``--loop`` starts again at the end (time goes back: the
  estimator restarts its model on the backwards stamp, as after a real bag loop).

Ctrl-C stops cleanly (exit 0 after the summary line). Importing this module imports rclpy:
start it through :func:`npts_ros.tools.live.run`, which sets the discovery default first.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import math
import sys
import time
from collections.abc import Callable, Sequence

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosbags.convert.converter import generate_message_converter
from rosbags.interfaces import (
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.typesys.store import Typestore

from npts_ros.bag.reader import BagReader
from npts_ros.bag.sources import jazzy_typestore
from npts_ros.bag.summary import TopicSummary
from npts_ros.bag.writer import INFINITE_DURATION
from npts_ros.errors import BagError, ParameterError
from npts_ros.imu.samples import NS_PER_S
from npts_ros.msgs.cdr import clock_cdr
from npts_ros.msgs.topics import (
    CLOCK_TOPIC,
    CLOCK_TYPE,
    IMU_TYPE,
    absolute_name,
    topic_name_problem,
)

#: Name of the publishing node.
NODE_NAME = 'npts_replay'
#: QoS of /clock: reliable keep-last 10 serves reliable and best-effort subscribers alike.
CLOCK_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
#: Depth used when the recorder stored none (ros2 bag record stores history UNKNOWN, depth 0).
DEFAULT_DEPTH = 10

# Durations a profile leaves at the middleware's default: zero and infinite.
_ROS_TIMES = (QosTime(0, 0), INFINITE_DURATION)


@dataclasses.dataclass(frozen=True)
class PlannedTopic:
    """
    One topic to publish: ``stored`` name in the bag, ``published`` name, type, QoS, and the
    converter from the bag's bytes to Jazzy CDR.
    """

    stored: str
    published: str
    msgtype: str
    qos: QoSProfile
    messages: int
    convert: Callable[[bytes], bytes]
    msg_class: type


#: Time given to the middleware to deliver the last messages before the node goes, s.
_LINGER_S = 0.5


def run(args: argparse.Namespace) -> int:
    """Publish ``args.bag`` (options of :func:`npts_ros.tools.replay.add_arguments`)."""
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise ParameterError(f'--rate must be > 0, got {args.rate}')
    if not (math.isfinite(args.clock_hz) and args.clock_hz >= 0):
        raise ParameterError(f'--clock-hz must be >= 0 (0: no /clock), got {args.clock_hz}')
    remaps = parse_remaps(args.remap)
    with BagReader(args.bag) as bag:
        plan, skipped = plan_topics(bag, args.topics, remaps)
        for line in skipped:
            print(f'replay --live: {line}', file=sys.stderr)
        rclpy.init(args=[])
        node = rclpy.create_node(NODE_NAME)
        player: _Player | None = None
        interrupted = False
        try:
            publishers = {t.stored: node.create_publisher(t.msg_class, t.published, t.qos)
                          for t in plan}
            clock = (node.create_publisher(_clock_class(), CLOCK_TOPIC, CLOCK_QOS)
                     if args.clock_hz > 0 else None)
            if args.wait_for:
                _wait_for_subscribers(node, args.wait_for, args.wait_timeout,
                                      list(publishers.values()))
            elif not getattr(args, 'no_wait', False):
                _wait_for_any_imu_subscriber(node, plan, publishers, args.wait_timeout)
            if args.delay > 0:
                time.sleep(args.delay)
            names = ', '.join(f'{t.stored}' + (f' as {t.published}' if t.published != t.stored
                                                 else '') for t in plan)
            print(f'replay --live: publishing {names} at rate {args.rate:g}'
                  + (f', /clock at {args.clock_hz:g} Hz' if clock else '')
                  + (', looping' if args.loop else ''), file=sys.stderr)
            player = _Player(bag, plan, publishers, clock, rate=args.rate,
                             clock_hz=args.clock_hz)
            while True:
                player.play_once()
                if not args.loop:
                    break
            # Subscribers may still be owed the last messages: reliable ones are waited for
            # (acknowledgements), best-effort ones have none, and the middleware sends
            # asynchronously, so linger a moment before the publishers go away with the
            # process (without it the last best-effort message was sometimes lost).
            for publisher in publishers.values():
                publisher.wait_for_all_acked(Duration(seconds=2.0))
            time.sleep(_LINGER_S)
        except (KeyboardInterrupt, ExternalShutdownException):
            interrupted = True
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
    status = 'stopped by Ctrl-C' if interrupted else 'done'
    published = player.total if player else 0
    print(f'replay --live: {status}: published {published} messages on {len(plan)} topics')
    return 0


def parse_remaps(items: Sequence[str]) -> dict[str, str]:
    """``FROM:=TO`` items -> {absolute FROM: TO}."""
    remaps = {}
    for item in items:
        source, sep, target = item.partition(':=')
        if not sep or not source.strip() or not target.strip():
            raise ParameterError(f'--remap expects FROM:=TO, got {item!r}')
        problem = topic_name_problem(target.strip())
        if problem is not None:
            raise ParameterError(f'--remap {item}: {target.strip()!r} is not a ROS topic '
                                 f'name: {problem}')
        remaps[absolute_name(source.strip())] = target.strip()
    return remaps


def plan_topics(bag: BagReader, topics: Sequence[str] | None,
                remaps: dict[str, str]) -> tuple[list[PlannedTopic], list[str]]:
    """
    The topics to publish and one line per topic left out (and why).

    :raises BagTopicError: a requested topic is not in the bag.
    :raises BagError: nothing can be published.
    """
    summary = bag.summary
    chosen = [bag.topic(t) for t in topics] if topics else list(summary.topics)
    source_store: Typestore = bag.typestore
    ros2 = bag.is_ros2
    plan: list[PlannedTopic] = []
    unknown: list[str] = []
    notes: list[str] = []
    for topic in chosen:
        if topic.name == CLOCK_TOPIC:
            notes.append('the bag\'s /clock is not republished (regenerated from bag times)')
            continue
        if not topic.message_count:
            continue
        msg_class = _message_class(topic.msgtype)
        convert = _converter(source_store, topic.msgtype, ros2=ros2)
        if msg_class is None or convert is None:
            unknown.append(f'{topic.name} ({topic.msgtype})')
            continue
        published = remaps.get(absolute_name(topic.name), topic.name)
        plan.append(PlannedTopic(topic.name, published, topic.msgtype, qos_for(topic),
                                 topic.message_count, convert, msg_class))
    if unknown:
        notes.append('not published, type not installed or not convertible: '
                     + ', '.join(unknown))
    unused = set(remaps) - {absolute_name(t.stored) for t in plan}
    if unused:
        raise ParameterError(f'--remap names topic(s) not published: {", ".join(sorted(unused))}')
    if not plan:
        raise BagError(f'nothing to publish from bag {bag.path}: ' + ('; '.join(notes) or
                                                                       'no messages'))
    return plan, notes


def qos_for(topic: TopicSummary) -> QoSProfile:
    """The publisher QoS for a recorded topic (see the module docstring)."""
    profiles = topic.offered_qos
    if not profiles:
        return QoSProfile(depth=DEFAULT_DEPTH)
    first = profiles[0]
    reliable = all(p.reliability == QosReliability.RELIABLE for p in profiles)
    if len(set(profiles)) == 1:
        reliable = first.reliability != QosReliability.BEST_EFFORT
    transient = all(p.durability == QosDurability.TRANSIENT_LOCAL for p in profiles)
    keep_all = first.history == QosHistory.KEEP_ALL
    profile = QoSProfile(
        history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
        depth=first.depth if first.history == QosHistory.KEEP_LAST and first.depth > 0
        else DEFAULT_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient
                    else DurabilityPolicy.VOLATILE))
    if len(set(profiles)) == 1:
        for name in ('deadline', 'lifespan', 'liveliness_lease_duration'):
            value: QosTime = getattr(first, name)
            if value not in _ROS_TIMES:
                setattr(profile, name, Duration(seconds=value.sec, nanoseconds=value.nsec))
        if first.liveliness == QosLiveliness.MANUAL_BY_TOPIC:
            profile.liveliness = LivelinessPolicy.MANUAL_BY_TOPIC
    return profile


def _message_class(msgtype: str) -> type | None:
    """The installed Python class of ``pkg/msg/Name``, or None."""
    package, _, name = msgtype.rpartition('/')
    try:
        return getattr(importlib.import_module(package.replace('/', '.')), name)
    except (ImportError, AttributeError, ValueError):
        return None


def _converter(store: Typestore, msgtype: str, *, ros2: bool) -> Callable[[bytes], bytes] | None:
    """Bag bytes -> Jazzy CDR bytes (identity when the wire formats agree), or None."""
    jazzy = jazzy_typestore()
    if msgtype not in jazzy.fielddefs:
        return (lambda data: bytes(data)) if ros2 else None
    try:
        migrate = generate_message_converter(store, jazzy, msgtype, msgtype, {}, src_is2=ros2,
                                             dst_is2=True)
    except Exception:  # noqa: BLE001 - rosbags cannot map this definition onto Jazzy's
        return None
    return lambda data: bytes(migrate(data))


def _clock_class() -> type:
    cls = _message_class(CLOCK_TYPE)
    if cls is None:
        raise BagError(f'{CLOCK_TYPE} is not installed (pip install ros-jazzy-rosgraph-msgs): '
                       'use --clock-hz 0 to publish without /clock')
    return cls


def _wait_for_subscribers(node: Node, topics: Sequence[str], timeout_s: float,
                          publishers: Sequence[Publisher] = ()) -> None:
    """
    Block until every topic has a subscriber, or raise after ``timeout_s``.

    For a topic this node publishes, the subscriber must also be matched by our own
    publisher (DDS discovery is not symmetric: the graph can show a subscriber before our
    writer has matched it, and a best-effort message sent then is lost).
    """
    deadline = time.monotonic() + timeout_s
    ours = {p.topic_name: p for p in publishers}
    for topic in topics:
        name = absolute_name(topic)
        publisher = ours.get(name)
        while not (node.count_subscribers(topic) and
                   (publisher is None or publisher.get_subscription_count())):
            if time.monotonic() > deadline:
                raise BagError(f'no subscriber on {topic} after {timeout_s:g} s '
                               '(is the estimator running on this ROS_DOMAIN_ID?)')
            time.sleep(0.02)


def _wait_for_any_imu_subscriber(node: Node, plan: list[PlannedTopic],
                                 publishers: dict[str, Publisher], timeout_s: float) -> None:
    """
    The default: wait until an IMU topic we publish has a matched subscriber (so the first
    messages are not lost), at most ``timeout_s``; then start anyway, saying so.
    """
    imu = [publishers[t.stored] for t in plan if t.msgtype == IMU_TYPE] or \
        list(publishers.values())
    deadline = time.monotonic() + timeout_s
    while not any(p.get_subscription_count() for p in imu):
        if time.monotonic() > deadline:
            print(f'replay --live: no subscriber on {", ".join(p.topic_name for p in imu)} '
                  f'after {timeout_s:g} s: publishing anyway (--no-wait skips the wait)',
                  file=sys.stderr)
            return
        time.sleep(0.02)
    time.sleep(0.2)          # let discovery settle both ways


class _Player:
    """Publishes one pass of the bag at the recorded pace; /clock in between."""

    def __init__(self, bag: BagReader, plan: list[PlannedTopic],
                 publishers: dict[str, Publisher], clock: Publisher | None, *, rate: float,
                 clock_hz: float) -> None:
        self._bag, self._rate, self._clock = bag, rate, clock
        self._topics = {t.stored: (publishers[t.stored], t.convert) for t in plan}
        self._clock_period = 1.0 / clock_hz if clock_hz > 0 else math.inf
        self.total = 0

    def play_once(self) -> int:
        """Publish every message once; returns the count (``total`` counts all passes)."""
        count = 0
        start_wall = time.monotonic()
        next_clock = start_wall
        first_ns: int | None = None
        for message in self._bag.iter_raw(list(self._topics)):
            if first_ns is None:
                first_ns = message.bag_time_ns
            target = start_wall + (message.bag_time_ns - first_ns) / NS_PER_S / self._rate
            while True:
                now = time.monotonic()
                if self._clock is not None and now >= next_clock:
                    elapsed_ns = int((now - start_wall) * self._rate * NS_PER_S)
                    self._clock.publish(clock_cdr(
                        [min(first_ns + elapsed_ns, message.bag_time_ns)])[0])
                    next_clock += self._clock_period
                    if next_clock <= now:
                        next_clock = now + self._clock_period
                if now >= target:
                    break
                time.sleep(max(min(target, next_clock) - now, 0.0))
            publisher, convert = self._topics[message.topic]
            publisher.publish(convert(message.data))
            count += 1
            self.total += 1
        return count
