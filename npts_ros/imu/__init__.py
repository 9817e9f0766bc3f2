"""
The input stage: raw floor IMU rows to the model's inputs, one code path for node and tools.

In the order the data flow (every module ROS-free; rclpy messages and rosbags dataclasses
enter through :func:`imu_sample_from_msg` or the numpy CDR decoder as arrays):

1. :mod:`~npts_ros.imu.stage` (:class:`SampleGate`): the sample time (header stamp,
   reception time, or auto: decided once from the first samples and stated), the guards
   of :mod:`~npts_ros.imu.guards` (non-finite, unstamped, all-zero, clipped and implausible
   samples are refused and counted under one reason each), exact repeats dropped.
2. :mod:`~npts_ros.imu.stamps` (:class:`SampleClock`): the long-run sample period, the
   least-squares slope of stamps against sample count within each run, robust to jitter,
   coarse clock quanta, bursts, drops and float-rounded stamps; gaps, backward steps and
   rate changes found and classified. :func:`analyse_stamps` is its batch twin, the one
   rate estimate of the code base.
3. :mod:`~npts_ros.imu.mounting`: sensor frame -> vehicle frame (REP 103: x forward,
   y left, z up), given or found from gravity (:func:`estimate_mounting`), and the gravity
   direction check (:func:`gravity_tilt_deg`).
4. :mod:`~npts_ros.imu.inputs`: the lever arm of an IMU away from the reference point
   (:class:`LeverArm`; the pitch lever of the vertical input is taken exactly by the
   model), gravity removal (:mod:`~npts_ros.imu.gravity`) and the model's inputs
   ``u = [z'', theta', x'']`` (:class:`FloorInputStream`, batch twin :func:`floor_inputs`).

:class:`~npts_ros.estimator.Estimator` chains them, live and offline alike. Stamps are integer
nanoseconds (:data:`NS_PER_S`), as in ``builtin_interfaces/msg/Time`` and rosbag2, so
differences are exact even at epoch times. This package imports neither rclpy nor any
message package.
"""

from npts_ros.imu.gravity import (
    GRAVITY_CUTOFF_HZ,
    GravityRemover,
    STANDARD_GRAVITY_MPS2,
    remove_gravity,
)
from npts_ros.imu.guards import (
    MAX_ANGULAR_VELOCITY_RAD_S,
    MAX_FRAME_ID_LENGTH,
    MAX_SPECIFIC_FORCE_M_S2,
    REASONS,
    count_clipped,
    sample_problems,
)
from npts_ros.imu.inputs import (
    FloorInputStream,
    LeverArm,
    floor_inputs,
    model_inputs,
)
from npts_ros.imu.mounting import (
    MountingEstimate,
    estimate_mounting,
    gravity_tilt_deg,
    mounting_rotation,
)
from npts_ros.imu.samples import (
    ImuArrays,
    ImuSample,
    NS_PER_S,
    imu_arrays_from_msgs,
    imu_sample_from_msg,
)
from npts_ros.imu.stage import (
    DECIDE_SAMPLES,
    GatedSamples,
    SampleGate,
)
from npts_ros.imu.stamps import (
    STAMP_KINDS,
    SampleClock,
    StampCheck,
    StampReport,
    StampSummary,
    analyse_stamps,
    choose_time_source,
    stamp_quantum_ns,
)

__all__ = [
    'DECIDE_SAMPLES',
    'FloorInputStream',
    'GRAVITY_CUTOFF_HZ',
    'GatedSamples',
    'GravityRemover',
    'ImuArrays',
    'ImuSample',
    'LeverArm',
    'MAX_ANGULAR_VELOCITY_RAD_S',
    'MAX_FRAME_ID_LENGTH',
    'MAX_SPECIFIC_FORCE_M_S2',
    'MountingEstimate',
    'NS_PER_S',
    'REASONS',
    'STAMP_KINDS',
    'STANDARD_GRAVITY_MPS2',
    'SampleClock',
    'SampleGate',
    'StampCheck',
    'StampReport',
    'StampSummary',
    'analyse_stamps',
    'choose_time_source',
    'count_clipped',
    'estimate_mounting',
    'floor_inputs',
    'gravity_tilt_deg',
    'imu_arrays_from_msgs',
    'imu_sample_from_msg',
    'model_inputs',
    'mounting_rotation',
    'remove_gravity',
    'sample_problems',
    'stamp_quantum_ns',
]
