"""
From floor IMU messages to the model's inputs: samples, mounting, gravity, sample period.

The live node and the offline replay both go through this module, so they cannot diverge:

1. :func:`imu_sample_from_msg` turns a ``sensor_msgs/msg/Imu`` into an :class:`ImuSample`. It
   reads fields by name only, so rclpy messages and rosbags dataclasses (ROS 2 and ROS 1 bags)
   give the same sample; :func:`sample_problem` says why a sample cannot be used.
2. :func:`mounting_rotation` (or :func:`estimate_mounting` for ``--mounting auto``) gives the
   rotation from the sensor frame into the vehicle frame of REP 103 (x forward, y left, z up).
3. :class:`GravityRemover` subtracts the slowly tracked static part of the specific force
   (gravity plus any mounting tilt, REP 145 specific force includes gravity): that part is
   not floor motion (MODEL.md, "Stepping it in real time").
4. :class:`PeriodEstimator` finds the sample period from header stamps robustly and
   classifies every stamp (duplicate, backwards, gap).
5. :func:`model_inputs` orders the vehicle-frame quantities as the model's inputs
   ``u = [z'', theta', x'']`` (MODEL.md, "Driving it from a floor IMU"), in REP 103 axes; the
   model converts to the paper's SAE axes itself. :class:`FloorInputStream` chains 2, 3 and 5.

Every streaming class has a batch twin giving the same numbers: :class:`GravityRemover` and
:func:`remove_gravity`, :class:`PeriodEstimator` and :func:`check_stamps`,
:class:`FloorInputStream` and :func:`floor_inputs`. Stamps are integer nanoseconds, as in
``builtin_interfaces/msg/Time`` and rosbag2, so differences are exact even at epoch times.
This package imports neither rclpy nor any message package.
"""

from npts_ros.imu.gravity import (
    GRAVITY_CUTOFF_HZ,
    STANDARD_GRAVITY_MPS2,
    GravityRemover,
    remove_gravity,
)
from npts_ros.imu.inputs import (
    MODEL_INPUT_NAMES,
    FloorInputStream,
    floor_inputs,
    model_inputs,
)
from npts_ros.imu.mounting import (
    MountingEstimate,
    estimate_mounting,
    mounting_rotation,
)
from npts_ros.imu.samples import (
    ImuArrays,
    ImuSample,
    imu_arrays_from_msgs,
    imu_sample_from_msg,
    sample_problem,
)
from npts_ros.imu.stamps import (
    PeriodEstimator,
    StampCheck,
    StampReport,
    check_stamps,
)

__all__ = [
    'FloorInputStream',
    'GRAVITY_CUTOFF_HZ',
    'GravityRemover',
    'ImuArrays',
    'ImuSample',
    'MODEL_INPUT_NAMES',
    'MountingEstimate',
    'PeriodEstimator',
    'STANDARD_GRAVITY_MPS2',
    'StampCheck',
    'StampReport',
    'check_stamps',
    'estimate_mounting',
    'floor_inputs',
    'imu_arrays_from_msgs',
    'imu_sample_from_msg',
    'model_inputs',
    'mounting_rotation',
    'remove_gravity',
    'sample_problem',
]
