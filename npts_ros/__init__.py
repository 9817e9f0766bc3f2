"""npts_ros: vibration of a neonate in a transport incubator, estimated from a floor IMU.

The numerical core (``params``, ``model``, ``stepper``, ``nonlinear``, ``imu``, ``psd``,
``iso2631``, ``estimator``, ``fit``) imports only numpy, scipy and the standard library, and
so do ``msgs`` (topic names, the numpy CDR codec) and ``sim``; ``bag`` adds rosbags/mcap; only
``node`` and the live replay's player import rclpy.
"""

__version__ = '0.1.0'
