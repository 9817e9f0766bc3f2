"""
A rosbag2 (mcap storage) written in bulk: what the offline replay's output bag needs, fast.

:class:`BulkBagWriter` writes the same bag :class:`~npts_ros.bag.writer.BagWriter` writes
(rosbag2 format version 9: the ``.mcap`` file with its ``ros2`` profile, message definitions,
``offered_qos_profiles`` channel metadata and ``rosbag2`` metadata record, and
``metadata.yaml``), but through :class:`~npts_ros.bag.mcap_bulk.McapBulkWriter`: a whole
array of fixed-layout messages per call (:func:`npts_ros.msgs.cdr.imu_records` and the like)
instead of one Python call per message. Message definitions and hashes come from the rosbags
typestore, the QoS and metadata documents are dumped as rosbags dumps them.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from importlib.metadata import version
from io import StringIO
from pathlib import Path
from types import TracebackType

import numpy as np
import numpy.typing as npt
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML

from npts_ros.atomic import is_disk_error, write_text_atomically
from npts_ros.bag.errors import BagFormatError, BagTopicError, one_line
from npts_ros.bag.mcap_bulk import McapBulkWriter
from npts_ros.bag.writer import RELIABLE_QOS, SENSOR_DATA_QOS, new_topic_name
from npts_ros.msgs.topics import IMU_TYPE, absolute_name

__all__ = ['FORMAT_VERSION', 'BulkBagWriter']

#: rosbag2 metadata version written (rosbags' Writer.VERSION_LATEST).
FORMAT_VERSION = 9


def _yaml(document: object) -> str:
    """``document`` dumped as rosbags dumps it (ruamel safe, block style)."""
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    stream = StringIO()
    yaml.dump(document, stream)
    return stream.getvalue()


class BulkBagWriter:
    """
    A rosbag2 being written in bulk (mcap storage, uncompressed or zstd chunks).

    ::

        with BulkBagWriter(out / 'bag') as bag:
            bag.add_topic('/floor/imu', IMU_TYPE)
            bag.write_records('/floor/imu', bag_times_ns, imu_records(...))

    :param path: folder to create (must not exist).
    :param compress: zstd-compress each chunk (in the writing thread).
    :raises BagFormatError: the folder exists or cannot be created.
    """

    def __init__(self, path: str | os.PathLike[str], *, compress: bool = False,
                 typestore: Typestore | None = None) -> None:
        """Create the folder and the ``.mcap`` file."""
        self.path = Path(path)
        self.typestore = typestore or get_typestore(Stores.ROS2_JAZZY)
        self._topics: dict[str, tuple[int, str, str, list[Qos]]] = {}
        self._schemas: dict[str, int] = {}
        self._custom: dict[str, str] = {}
        try:
            self.path.mkdir(mode=0o755, parents=True)
        except OSError as exc:
            if is_disk_error(exc):
                raise
            msg = f'cannot create bag {self.path}: {one_line(str(exc))}'
            raise BagFormatError(msg) from exc
        self._closed = False
        self._mcap = McapBulkWriter(
            self.path / f'{self.path.name}.mcap', profile='ros2',
            library=f'rosbags-{version("rosbags")}', compression='zstd' if compress else '')

    def __enter__(self) -> BulkBagWriter:
        """Return self; the bag is already open."""
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        """Close the bag properly however the block ends (the exception still propagates)."""
        self.close()

    def _open(self) -> McapBulkWriter:
        if self._closed:
            msg = f'bag {self.path} is closed'
            raise BagFormatError(msg)
        return self._mcap

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written per topic."""
        counts = self._mcap.message_counts
        return {topic: counts[cid] for topic, (cid, *_) in self._topics.items()}

    def set_custom_data(self, key: str, value: str) -> None:
        """Store ``key: value`` in the bag's ``custom_data``, written when it is closed."""
        self._open()
        self._custom[key] = value

    def add_topic(self, topic: str, msgtype: str, *, qos: Sequence[Qos] | None = None) -> None:
        """Register a topic (stored absolute); QoS: sensor data for Imu, reliable otherwise.

        :raises BagTopicError: the topic is already registered or the type is unknown.
        """
        mcap = self._open()
        topic = new_topic_name(topic, msgtype, self._topics, self.typestore, self.path)
        offered = list(SENSOR_DATA_QOS if msgtype == IMU_TYPE else RELIABLE_QOS) \
            if qos is None else list(qos)
        if msgtype not in self._schemas:
            msgdef, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
            encoding = 'ros2idl' if msgdef.startswith('=' * 80 + '\nIDL: ') else 'ros2msg'
            self._schemas[msgtype] = mcap.add_schema(msgtype, encoding, msgdef.encode())
        dumped = _yaml(dump_qos_v9(offered)).strip()
        cid = mcap.add_channel(topic, self._schemas[msgtype], 'cdr',
                               {'offered_qos_profiles': dumped})
        self._topics[topic] = (cid, msgtype, self.typestore.hash_rihs01(msgtype), offered)

    def _channel(self, topic: str) -> int:
        try:
            return self._topics[absolute_name(topic)][0]
        except KeyError:
            msg = f'topic {topic!r} was not added to bag {self.path} (call add_topic first)'
            raise BagTopicError(msg) from None

    def write_records(self, topic: str, bag_time_ns: npt.ArrayLike,
                      payloads: npt.NDArray[np.uint8]) -> int:
        """Write ``n`` serialised messages of one length, (n, size) bytes; returns ``n``."""
        self._open().write_fixed(self._channel(topic), bag_time_ns, payloads)
        return len(payloads)

    def write_many(self, topic: str, bag_time_ns: npt.ArrayLike,
                   data: Sequence[bytes | memoryview]) -> int:
        """Write serialised messages of any lengths with their bag times; returns how many."""
        self._open().write_many(self._channel(topic), bag_time_ns, data)
        return len(data)

    def close(self) -> None:
        """Write the summary and metadata.yaml (idempotent); a failure leaves no summary."""
        if self._closed:
            return
        self._closed, mcap = True, self._mcap
        try:
            info = self._information(mcap)
            mcap.close({'rosbag2': {'serialized_metadata': _yaml(info).strip()}})
            write_text_atomically(self.path / 'metadata.yaml',
                                  _yaml({'rosbag2_bagfile_information': info}))
        except OSError as exc:
            mcap.abort()
            if is_disk_error(exc):      # the caller says what it kept (npts_ros.atomic)
                exc.filename = exc.filename or str(self.path)
                raise
            msg = f'cannot finish bag {self.path}: {one_line(str(exc))}'
            raise BagFormatError(msg) from exc
        except Exception as exc:
            mcap.abort()
            msg = f'cannot finish bag {self.path}: {one_line(str(exc))}'
            raise BagFormatError(msg) from exc
        except BaseException:
            mcap.abort()
            raise

    def abort(self) -> None:
        """Stop writing (idempotent): the ``.mcap`` stays without its summary and the folder
        without ``metadata.yaml``, a bag that says it is unfinished (the reader salvages the
        records in it, as after a kill)."""
        if not self._closed:
            self._closed = True
            self._mcap.abort()

    def _information(self, mcap: McapBulkWriter) -> dict[str, object]:
        """``rosbag2_bagfile_information``, as rosbags' Writer writes it."""
        start, end = mcap.time_range
        duration = max(0, end - start)
        counts = mcap.message_counts
        name = mcap.path.name
        return {
            'version': FORMAT_VERSION,
            'storage_identifier': 'mcap',
            'relative_file_paths': [name],
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': sum(counts.values()),
            'topics_with_message_count': [
                {'topic_metadata': {'name': topic, 'type': msgtype,
                                    'serialization_format': 'cdr',
                                    'offered_qos_profiles': dump_qos_v9(qos),
                                    'type_description_hash': digest},
                 'message_count': counts[cid]}
                for topic, (cid, msgtype, digest, qos) in self._topics.items()],
            'compression_format': '',
            'compression_mode': '',
            'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration},
                       'message_count': sum(counts.values())}],
            'custom_data': dict(self._custom) or None,
            'ros_distro': 'rosbags',
        }
