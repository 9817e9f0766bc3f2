"""Bag input and output through rosbags: read IMU arrays and raw messages, write rosbag2 (mcap).

The reader opens rosbag2 (mcap, sqlite3) and ROS 1 bags and decodes IMU topics in chunks (see
:mod:`npts_ros.bag.reader`); the writer records the estimator's topics with their QoS (see
:mod:`npts_ros.bag.writer`). Errors are :class:`~npts_ros.errors.BagError` subclasses with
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
    FLOOR_IMU_TOPIC,
    IMU_TYPE,
    MEASURED_IMU_TOPICS,
    BagReader,
    BagSummary,
    ImuArrays,
    RawMessage,
    StampCheck,
    TopicSummary,
    decode_imu_cdr,
    decode_imu_messages,
    open_bag,
    read_imu,
)
from npts_ros.bag.writer import (
    RELIABLE_QOS,
    SENSOR_DATA_QOS,
    BagWriter,
    accel_stamped_cdr,
    clock_cdr,
    diagnostic_array,
    float64_multi_array,
    imu_cdr,
)

__all__ = [
    'FLOOR_IMU_TOPIC',
    'IMU_TYPE',
    'MEASURED_IMU_TOPICS',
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
    'ImuArrays',
    'RawMessage',
    'StampCheck',
    'TopicSummary',
    'accel_stamped_cdr',
    'clock_cdr',
    'decode_imu_cdr',
    'decode_imu_messages',
    'diagnostic_array',
    'float64_multi_array',
    'imu_cdr',
    'open_bag',
    'read_imu',
]
