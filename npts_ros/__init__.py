"""npts_ros: vibration of a neonate in a transport incubator, estimated from a floor IMU.

The numerical core (``physics``, ``vibration``, ``imu``, ``estimator``, ``config``, ``fit``,
``sim``, ``report``, ``offline``) imports only numpy, scipy, PyYAML and the standard library
(matplotlib lazily, for plots), and so does ``msgs`` (topic names, the numpy CDR codec);
``bag`` adds rosbags/mcap; only ``node`` and the live replay's player import rclpy. The
layout and data flow: docs/architecture.md.
"""

__version__ = '0.1.0'
