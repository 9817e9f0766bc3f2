"""
A bag's IMUs as fit input: floor inputs and measured targets on one uniform time grid.

:func:`read_fit_data` reads the floor IMU (``floor/imu``) and the measured IMUs
(``npts/imu`` for the ``npts`` and ``pitch`` targets, ``neonate/imu`` for ``neonate``),
brings them onto one uniform time grid at the floor IMU's rate (linear interpolation in
time; each topic's sample times are its header stamps unless the reader finds them
unusable, then the bag receive times, as ``replay`` decides; ``time_source`` forces
either), rotates each into the vehicle frame and removes gravity exactly as the estimator
does (:func:`npts_ros.imu.floor_inputs`). The result feeds
:func:`npts_ros.fit.spectra.measured_spectra`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from npts_ros.bag.errors import BagTopicError
from npts_ros.bag.reader import open_bag
from npts_ros.errors import InputError
from npts_ros.imu import estimate_mounting, floor_inputs, mounting_rotation
from npts_ros.imu.samples import NS_PER_S
from npts_ros.imu.mounting import gravity_tilt_deg
from npts_ros.imu.stamps import SampleClock, analyse_stamps, choose_time_source
from npts_ros.msgs.topics import NEONATE_IMU_TOPIC, NPTS_IMU_TOPIC

@dataclasses.dataclass(frozen=True)
class FitData:
    """
    A bag's IMU data on one uniform time grid, ready for :func:`npts_ros.fit.measured_spectra`.

    ``floor_inputs`` (n, 3) and ``measured`` (target -> (n,)) are in the units
    :func:`~npts_ros.fit.measured_spectra` documents; ``fs`` in Hz; ``topics`` maps
    ``floor`` and each measured IMU role to its stored topic name; ``time_sources`` gives
    ``'header'`` or ``'bag'`` per topic; ``span_s`` is ``(start, end)`` of the common span
    in the topics' clock, s; ``mounting`` per topic the rotation used and how it was found;
    ``warnings`` what the user should check (gravity far from +z after the mounting).
    """

    floor_inputs: NDArray[np.float64]
    measured: dict[str, NDArray[np.float64]]
    fs: float
    topics: dict[str, str]
    time_sources: dict[str, str]
    span_s: tuple[float, float]
    mounting: dict[str, dict[str, object]]
    warnings: tuple[str, ...]


def read_fit_data(bag_path: str | Path, *, targets: Sequence[str],
                  floor_topic: str | None = None, npts_topic: str = NPTS_IMU_TOPIC,
                  neonate_topic: str = NEONATE_IMU_TOPIC,
                  mounting: str | tuple[float, float, float] = (0.0, 0.0, 0.0),
                  time_source: str = 'auto', tilt_warning_deg: float) -> FitData:
    """
    Read the floor IMU and the IMUs the targets need, resampled onto the floor IMU's rate.

    :param mounting: ``'auto'`` or ``(roll, pitch, yaw)`` in radians for every IMU (see
        :func:`npts_ros.imu.mounting_rotation`).
    :param time_source: ``'auto'``, ``'header'`` or ``'bag'``.
    :param tilt_warning_deg: warn when gravity is further than this from the vehicle's +z
        after the mounting, deg.

    :raises BagTopicError: a needed topic is missing (the message lists the bag's topics).
    :raises InputError: a gap in a topic, too little overlap between topics, or a sample
        rate that cannot be found.
    """
    roles: dict[str, str] = {}
    needed: dict[str, list[str]] = {}
    for target in targets:
        role = 'neonate' if target == 'neonate' else 'npts'
        needed.setdefault(role, []).append(target)
    with open_bag(bag_path) as bag:
        roles['floor'] = bag.find_imu_topic(floor_topic)
        for role, topic in (('npts', npts_topic), ('neonate', neonate_topic)):
            if role not in needed:
                continue
            if bag.summary.topic(topic) is None:
                raise BagTopicError(
                    f'bag {bag_path} has no topic {topic!r}, needed by target(s) '
                    f'{", ".join(needed[role])}; it has: {bag.summary.topic_list()}; choose '
                    f'--targets the bag supports or name the topic (--{role}-topic)')
            roles[role] = bag.resolve_imu_topic(topic)
        arrays = bag.read_imu_topics(list(dict.fromkeys(roles.values())))

    times, sources = {}, {}
    for role, topic in roles.items():
        data = arrays[topic]
        source = (choose_time_source(data.header_stamp_ns, data.receive_time_ns)[0]
                  if time_source == 'auto' else time_source)
        times[role] = _check_times(arrays[topic].time_ns(source), topic)
        sources[topic] = source
    fs = _sample_rate_hz(times['floor'])
    first = max(int(t[0]) for t in times.values())
    last = min(int(t[-1]) for t in times.values())
    if last <= first:
        raise InputError(f'topics {", ".join(roles.values())} in bag {bag_path} do not '
                         'overlap in time')
    # One grid point per floor sample period in the common span, rounded: stamp quantisation,
    # jitter or a rate estimate a hair low must not drop the last sample (np.interp holds the
    # end values for what the grid may overhang, less than half a period).
    grid = np.arange(round((last - first) / NS_PER_S * fs) + 1) / fs

    series, mounts, warnings = {}, {}, []
    for role, topic in roles.items():
        imu = arrays[topic]
        t = (times[role] - first) / NS_PER_S
        force = _interp(grid, t, imu.linear_acceleration)
        rate = _interp(grid, t, imu.angular_velocity)
        if mounting == 'auto':
            estimate = estimate_mounting(imu.linear_acceleration)
            rotation = estimate.rotation
            mounts[topic] = {'mode': 'auto', 'summary': estimate.summary()}
        else:
            rotation = mounting_rotation(*mounting)
            mounts[topic] = {'mode': 'given', 'roll_pitch_yaw_rad': list(mounting)}
        mounts[topic]['rotation'] = rotation.tolist()
        tilt = _tilt_of(rotation, imu.linear_acceleration)
        mounts[topic]['gravity_from_up_deg'] = tilt
        if tilt > tilt_warning_deg:
            warnings.append(f'gravity is {tilt:.1f} deg from +z of the vehicle frame for '
                            f'{topic} after the mounting, so its vertical channel is wrong; '
                            'pass --mounting auto or ROLL,PITCH,YAW')
        series[role] = floor_inputs(force, rate, rotation=rotation, fs=fs)
    measured = {}
    for target in targets:
        role = 'neonate' if target == 'neonate' else 'npts'
        column = 1 if target == 'pitch' else 0      # [z acc, pitch rate, x acc]
        measured[target] = series[role][:, column]
    return FitData(floor_inputs=series['floor'], measured=measured, fs=fs,
                   topics={role: topic for role, topic in roles.items()},
                   time_sources=sources, span_s=(first / NS_PER_S, last / NS_PER_S),
                   mounting=mounts, warnings=tuple(warnings))


def _sample_rate_hz(stamp_ns: NDArray[np.int64]) -> float:
    """Long-run sample rate of the stamps, Hz (:func:`npts_ros.imu.stamps.analyse_stamps`)."""
    return analyse_stamps(stamp_ns).rate_hz


def _check_times(t_ns: NDArray[np.int64], topic: str) -> NDArray[np.int64]:
    if len(t_ns) < 2:
        raise InputError(f'topic {topic} has {len(t_ns)} samples; need many more to fit')
    steps = np.diff(t_ns)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise InputError(f'topic {topic}: sample times do not increase at sample {i + 1} '
                         f'({t_ns[i + 1] / NS_PER_S:.6f} s after {t_ns[i] / NS_PER_S:.6f} s)')
    clock = SampleClock()
    report = clock.update_many(t_ns)
    restarts = np.flatnonzero(report.kind != 'ok')
    if len(restarts):
        i = int(restarts[0])
        found = clock.summary()
        raise InputError(f'topic {topic}: {len(restarts)} gap(s) or rate change(s) in the '
                         f'samples, the first {report.dt_s[i]:.3f} s long at '
                         f'{t_ns[i] / NS_PER_S:.3f} s ({found.gap_time_s:.3f} s of gaps in '
                         'all); a spectral fit needs contiguous data at one rate: cut the '
                         'bag there')
    return t_ns


def _tilt_of(rotation: NDArray[np.float64], forces: NDArray[np.float64]) -> float:
    """Angle between the mean specific force after the mounting and the vehicle's +z, deg."""
    return gravity_tilt_deg(rotation @ np.mean(forces, axis=0))


def _interp(grid: NDArray[np.float64], t: NDArray[np.float64],
            values: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.column_stack([np.interp(grid, t, values[:, k]) for k in range(values.shape[1])])
