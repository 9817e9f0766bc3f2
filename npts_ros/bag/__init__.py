"""Bag input and output through rosbags: read IMU arrays and raw messages, write rosbag2 (mcap).

:mod:`npts_ros.bag.sources` opens rosbag2 (mcap, sqlite3) and ROS 1 bags, damaged ones
included; :mod:`npts_ros.bag.summary` says what a bag holds; :mod:`npts_ros.bag.reader`
decodes IMU topics in chunks into :class:`~npts_ros.imu.samples.ImuArrays`;
:mod:`npts_ros.bag.writer` records the estimator's topics with their QoS. Messages are
encoded and decoded by :mod:`npts_ros.msgs.cdr`, topic and type names are in
:mod:`npts_ros.msgs.topics`. Errors are :class:`~npts_ros.errors.BagError` subclasses with
one-line messages (:mod:`npts_ros.bag.errors`).
"""

from npts_ros.bag.errors import (
    BagDamagedError,
    BagEmptyError,
    BagError,
    BagFormatError,
    BagNotFoundError,
    BagTopicError,
)
from npts_ros.bag.reader import (
    BagReader,
    RawMessage,
    decode_imu_messages,
    open_bag,
    read_imu,
)
from npts_ros.bag.summary import BagSummary, TopicStamps, TopicSummary
from npts_ros.bag.writer import (
    RELIABLE_QOS,
    SENSOR_DATA_QOS,
    BagWriter,
    diagnostic_array,
    float64_multi_array,
)

__all__ = [
    'RELIABLE_QOS',
    'SENSOR_DATA_QOS',
    'BagDamagedError',
    'BagEmptyError',
    'BagError',
    'BagFormatError',
    'BagNotFoundError',
    'BagReader',
    'BagSummary',
    'BagTopicError',
    'BagWriter',
    'RawMessage',
    'TopicStamps',
    'TopicSummary',
    'decode_imu_messages',
    'diagnostic_array',
    'float64_multi_array',
    'open_bag',
    'read_imu',
]
