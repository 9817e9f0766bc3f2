"""npts_ros: vibration of a neonate in a transport incubator, estimated from a floor IMU.

The numerical core (``params``, ``model``, ``stepper``, ``nonlinear``, ``imu``, ``psd``,
``iso2631``, ``estimator``, ``fit``) imports only numpy, scipy and the standard library;
``bag`` adds rosbags/mcap; only ``node`` and the live replay import rclpy.
"""

__version__ = '0.1.0'
