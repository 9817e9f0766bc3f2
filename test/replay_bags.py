"""Bags for the replay tests: a road record, its model response, and the estimator's truth.

The floor motion is analytic tones plus noise; the measured IMUs are scipy's ``lsim`` of the
model (independent of the stepper the estimator uses); :func:`estimator_on` runs the
Estimator on a whole bag at once (not chunked), the truth a replay's CSV must equal.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.signal

from npts_ros.bag import BagReader
from npts_ros.bag.writer import BagWriter
from npts_ros.estimator import Estimator, EstimatorConfig
from npts_ros.imu import STANDARD_GRAVITY_MPS2
from npts_ros.msgs.cdr import imu_cdr
from npts_ros.physics.model import STATE_NAMES, state_space
from npts_ros.physics.params import PAPER_PARAMETERS

T0_NS = 1_700_000_000_000_000_000
FS = 400.0
IMU = 'sensor_msgs/msg/Imu'


def road(n: int, fs: float = FS, seed: int = 0) -> dict[str, np.ndarray]:
    """Floor motion (2 Hz and 9 Hz heave, pitch rate, surge, faded in) and the model's response."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    z = (0.8 * np.sin(2 * np.pi * 2.0 * t) + 0.3 * np.sin(2 * np.pi * 9.0 * t + 0.4)
         + 0.05 * rng.normal(size=n))
    pitch_rate = 0.02 * np.sin(2 * np.pi * 1.5 * t) + 0.002 * rng.normal(size=n)
    x = 0.2 * np.sin(2 * np.pi * 0.7 * t) + 0.02 * rng.normal(size=n)
    fade = np.clip(t / 2.0, 0.0, 1.0) ** 2      # start at rest: no gravity-tracker transient
    u = np.column_stack([z, pitch_rate, x]) * fade[:, np.newaxis]
    sys_ = state_space(PAPER_PARAMETERS)
    _, y, states = scipy.signal.lsim((sys_.A, sys_.B, sys_.C, sys_.D), u, t, interp=True)
    stamps = T0_NS + np.round(t * 1e9).astype(np.int64)
    return {'stamps': stamps, 't': t, 'u': u, 'y': y,
            'q2_rate': states[:, STATE_NAMES.index('npts_pitch_rate')], 'rng': rng}


def usb_burst_times(n: int, fs: float, packet: int = 10, seed: int = 1):
    """``(header, bag)`` ns of an IMU read in USB packets of ``packet`` samples, stamped on
    receipt: the header stamp of every sample of a packet is its arrival (the last sample's
    instant + 0.3-0.8 ms), the bag time that plus the recorder's 20-200 us."""
    rng = np.random.default_rng(seed)
    index = np.arange(n) // packet
    arrival = ((index * packet + packet - 1) / fs + 3e-4
               + rng.uniform(0.0, 5e-4, index[-1] + 1)[index])
    header = T0_NS + np.round(arrival * 1e9).astype(np.int64)
    bag = np.maximum.accumulate(header + rng.integers(20_000, 200_000, n))
    return header, bag


def imu_messages(stamps, accel, gyro, frame='imu'):
    return imu_cdr(stamps, accel, gyro, frame_id=frame)


def write_road_bag(path: Path, data, *, measured: bool = True, storage: str = 'mcap',
                   rotation=None, header_stamps=None, floor_topic='floor/imu') -> Path:
    """A road bag: floor/imu (+ npts/imu, neonate/imu) with gravity on the sensor's up axis."""
    n = len(data['stamps'])
    g = np.array([0.0, 0.0, STANDARD_GRAVITY_MPS2])
    floor_acc = np.column_stack([data['u'][:, 2], np.zeros(n), data['u'][:, 0]]) + g
    floor_gyro = np.column_stack([np.zeros(n), data['u'][:, 1], np.zeros(n)])
    if rotation is not None:         # sensor = R^T vehicle
        floor_acc, floor_gyro = floor_acc @ rotation, floor_gyro @ rotation
    stamps = data['stamps'] if header_stamps is None else header_stamps
    with BagWriter(path, storage=storage) as bag:
        bag.add_topic(floor_topic, IMU)
        bag.write_many(floor_topic, data['stamps'], imu_messages(stamps, floor_acc, floor_gyro))
        if measured:
            rng = data['rng']
            for topic, column in (('npts/imu', 0), ('neonate/imu', 2)):
                acc = (np.column_stack([data['u'][:, 2], np.zeros(n), data['y'][:, column]])
                       + g + 1e-4 * rng.normal(size=(n, 3)))
                gyro = np.column_stack([np.zeros(n), data['q2_rate'], np.zeros(n)])
                bag.add_topic(topic, IMU)
                bag.write_many(topic, data['stamps'] + 7, imu_messages(data['stamps'] + 7, acc,
                                                                       gyro))
    return path


def estimator_on(bag: Path, topic: str = '/floor/imu', *, mounting=np.eye(3),
                 time_source='header'):
    """The Estimator on all samples of the bag at once (not chunked): the truth for the CSV."""
    with BagReader(bag) as reader:
        imu = reader.read_imu(topic)
    est = Estimator(PAPER_PARAMETERS, EstimatorConfig(mounting=tuple(map(tuple, mounting))))
    times = imu.time_ns(time_source)
    first = est.process(times, imu.linear_acceleration, imu.angular_velocity)
    rest = est.flush()
    stamps = np.concatenate([first.stamp_ns, rest.stamp_ns])
    return stamps, np.vstack([first.floor, rest.floor]), np.vstack([first.outputs, rest.outputs])


def csv_stamps_ns(path: Path) -> np.ndarray:
    with path.open() as stream:
        next(stream)
        return np.array([int(line.split(',', 1)[0].replace('.', '')) for line in stream
                         if not line.startswith('#')])
