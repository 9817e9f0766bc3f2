"""What a bag holds: :class:`BagSummary`, one :class:`TopicSummary` per topic.

IMU topics also get a :class:`TopicStamps` of their first messages: whether the header stamps
can serve as sample times or the bag receive times must. ``custom_data`` is the rosbag2
metadata's ``custom_data`` map (empty when absent or unreadable); ``synth`` states there that
a bag's IMUs are synthetic (:data:`SYNTHETIC_KEY`, :func:`synthetic_statement`).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import yaml

import numpy as np
import numpy.typing as npt
from rosbags.interfaces import Connection, ConnectionExtRosbag2, Qos

from npts_ros.bag.sources import OpenedBag, Storage
from npts_ros.imu.samples import NS_PER_S, ImuArrays
from npts_ros.imu.stage import DECIDE_SAMPLES
from npts_ros.imu.stamps import analyse_stamps, choose_time_source
from npts_ros.msgs.topics import IMU_TYPE

__all__ = [
    'BagSummary',
    'TopicStamps',
    'TopicSummary',
    'summarise',
    'synthetic_statement',
]

#: ``custom_data`` keys ``synth`` writes: ``'true'``; which topics are the model plus noise
#: (comma separated); one sentence saying how the bag was made.
SYNTHETIC_KEY = 'npts_ros.synthetic'
SYNTHETIC_MEASURED_KEY = 'npts_ros.synthetic_measured_topics'
SYNTHETIC_NOTE_KEY = 'npts_ros.synthetic_note'

@dataclass(frozen=True)
class TopicStamps:
    """The sample times of an IMU topic, from its first messages, by the input stage's rules.

    The choice and the rate are those of :mod:`npts_ros.imu.stage` and
    :mod:`npts_ros.imu.stamps` (one rule for the node, replay and fit): the header stamps
    unless they are unusable or far worse than the bag receive times, decided on the first
    :data:`~npts_ros.imu.stage.DECIDE_SAMPLES` messages; the long-run rate of the chosen
    times over the messages checked.

    :param messages_checked: number of messages the figures come from.
    :param header_stamps_zero: every checked header stamp is exactly 0 (the recorder never set
        them).
    :param header_minus_bag_s: median of header stamp minus bag receive time, s (NaN when the
        stamps are zero). Large values mean another clock (e.g. simulation time); small
        negative ones are the transport latency.
    :param time_source: ``'header'`` or ``'receive'`` (the bag receive times).
    :param time_source_reason: one line: the choice and why.
    :param rate_hz: long-run sample rate of the chosen times, Hz (NaN if not known).
    """

    messages_checked: int
    header_stamps_zero: bool
    header_minus_bag_s: float
    time_source: str
    time_source_reason: str
    rate_hz: float

    @classmethod
    def from_stamps(
        cls, header_stamp_ns: npt.NDArray[np.int64], bag_time_ns: npt.NDArray[np.int64],
    ) -> TopicStamps:
        """Check header stamps against bag receive times (both int64 ns)."""
        count = len(header_stamp_ns)
        zero = bool(count) and not np.any(header_stamp_ns)
        source, reason = choose_time_source(header_stamp_ns[:DECIDE_SAMPLES],
                                            bag_time_ns[:DECIDE_SAMPLES])
        times = header_stamp_ns if source == 'header' else bag_time_ns
        rate = analyse_stamps(times).rate_hz if count > 2 else float('nan')
        offset = float('nan')
        if count and not zero:
            offset = float(np.median(header_stamp_ns - bag_time_ns)) / NS_PER_S
        return cls(messages_checked=count, header_stamps_zero=zero, header_minus_bag_s=offset,
                   time_source=source, time_source_reason=reason, rate_hz=float(rate))

    @classmethod
    def from_arrays(cls, imu: ImuArrays) -> TopicStamps:
        """Check the header stamps of IMU samples read from a bag against their bag times."""
        return cls.from_stamps(imu.header_stamp_ns, imu.receive_time_ns)


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a bag.

    :param name: topic name as stored (rosbag2 recorders store absolute names, ``/floor/imu``).
    :param msgtype: ROS 2 message type name; several types on one topic are joined with ``|``.
    :param message_count: messages on the topic (from the bag's index or metadata).
    :param offered_qos: QoS profiles the publishers offered (rosbag2 only).
    :param stamps: for IMU topics, the header-stamp check of the first messages.
    """

    name: str
    msgtype: str
    message_count: int
    offered_qos: tuple[Qos, ...] = ()
    stamps: TopicStamps | None = None


@dataclass(frozen=True)
class BagSummary:
    """What a bag holds.

    :param path: the path given to the reader.
    :param storage: ``'mcap'``, ``'sqlite3'`` or ``'rosbag1'``.
    :param ros_distro: as recorded in rosbag2 metadata (None if unknown).
    :param message_count: messages on all topics.
    :param start_ns: bag receive time of the first message, ns (0 for an empty bag).
    :param end_ns: bag receive time of the last message, ns (0 for an empty bag).
    :param topics: the topics, sorted by name.
    :param damage: set when the bag could only be read up to a damage (truncated MCAP).
    :param notes: how the bag was read when it needed a fallback (one line each).
    """

    path: Path
    storage: Storage
    ros_distro: str | None
    message_count: int
    start_ns: int
    end_ns: int
    topics: tuple[TopicSummary, ...]
    damage: str | None = None
    notes: tuple[str, ...] = ()
    custom_data: Mapping[str, str] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        """Time from the first to the last message, s (bag receive times)."""
        return (self.end_ns - self.start_ns) / NS_PER_S

    @property
    def imu_topics(self) -> tuple[str, ...]:
        """Names of the sensor_msgs/msg/Imu topics."""
        return tuple(t.name for t in self.topics if t.msgtype == IMU_TYPE)

    def topic(self, name: str) -> TopicSummary | None:
        """Find a topic by name, with or without the leading slash."""
        by_name = {t.name: t for t in self.topics}
        for candidate in (name, '/' + name.lstrip('/'), name.lstrip('/')):
            if candidate in by_name:
                return by_name[candidate]
        return None

    def topic_list(self) -> str:
        """The topics as ``name:type``, comma separated (for one-line messages)."""
        return ', '.join(f'{t.name}:{t.msgtype}' for t in self.topics) or 'no topics'


def summarise(
    path: Path, opened: OpenedBag, probe: Callable[[str], TopicStamps | None],
) -> BagSummary:
    """The summary of an opened bag; ``probe(topic)`` checks the stamps of an IMU topic."""
    by_topic: dict[str, list[Connection]] = defaultdict(list)
    for conn in opened.source.connections:
        by_topic[conn.topic].append(conn)
    topics = []
    for name in sorted(by_topic):
        conns = by_topic[name]
        msgtype = '|'.join(sorted({c.msgtype for c in conns}))
        count = sum(c.msgcount for c in conns)
        qos = tuple(
            q for c in conns if isinstance(c.ext, ConnectionExtRosbag2)
            for q in c.ext.offered_qos_profiles
        )
        stamps = probe(name) if msgtype == IMU_TYPE and count else None
        topics.append(TopicSummary(name, msgtype, count, qos, stamps))
    count = sum(t.message_count for t in topics)
    return BagSummary(
        path=path,
        storage=opened.storage,
        ros_distro=opened.ros_distro,
        message_count=count,
        start_ns=opened.start_ns if count else 0,
        end_ns=opened.end_ns if count else 0,
        topics=tuple(topics),
        damage=opened.damage,
        notes=opened.notes,
        custom_data=read_custom_data(path),
    )


def read_custom_data(path: Path) -> dict[str, str]:
    """The ``custom_data`` of a rosbag2 folder's ``metadata.yaml`` (``{}`` when the bag has
    none, is a single file, or the metadata cannot be read: the bag's reader reports that)."""
    metadata = Path(path) / 'metadata.yaml'
    try:
        document = yaml.safe_load(metadata.read_text(encoding='utf-8'))
        found = document['rosbag2_bagfile_information'].get('custom_data') or {}
    except (OSError, yaml.YAMLError, TypeError, KeyError, AttributeError, UnicodeError):
        return {}
    if not isinstance(found, dict):
        return {}
    return {str(k): str(v) for k, v in found.items()}


def synthetic_statement(custom_data: Mapping[str, str]) -> dict[str, str]:
    """The bag's statement that it is synthetic (its ``npts_ros.synthetic*`` entries, keys
    without the prefix), or ``{}`` when it makes none (a recorded bag, or an older synth bag)."""
    if custom_data.get(SYNTHETIC_KEY, '').strip().lower() != 'true':
        return {}
    return {k.removeprefix('npts_ros.'): v for k, v in custom_data.items()
            if k.startswith(SYNTHETIC_KEY)}
