"""
What the offline replay accepts from a bag: sample times, sample rate, plausible values.

* :func:`choose_time_source`: the header stamps, unless they are all zero or mostly not
  increasing (then the bag receive times, with a warning); a header clock far from the bag
  clock (simulation time) is noted, not corrected;
* :func:`check_rate`: a floor IMU too slow for the model (Nyquist below its natural
  frequencies) or for ISO 2631-1 Wk is refused in one line, before anything is written;
* :func:`drop_implausible`: samples no IMU can produce (corrupted bytes) are dropped;
* :func:`gravity_tilt_deg`: how far gravity lies from the vehicle's +z after the mounting.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from npts_ros.bag.reader import ImuArrays, StampCheck, TimeSource
from npts_ros.errors import BagError, ParameterError
from npts_ros.physics.model import modal_analysis
from npts_ros.physics.params import NptsParameters
from npts_ros.vibration import weighting_filter

#: Gravity further than this from the vehicle's +z after the mounting is warned about, deg.
TILT_WARNING_DEG = 10.0
#: Larger magnitudes are no measurement (IMU full scales are 2-32 g, 4-35 rad/s), m/s^2.
MAX_SPECIFIC_FORCE_MPS2 = 1000.0
#: ... rad/s.
MAX_ANGULAR_VELOCITY_RAD_S = 1000.0
#: ``--time-source`` choices.
TIME_SOURCES = ('auto', 'header', 'bag')

_NS_PER_S = 1_000_000_000


def choose_time_source(requested: str, stamps: StampCheck | None, topic: str,
                       bag: Path) -> tuple[TimeSource, list[str]]:
    """
    Header stamps or bag receive times, with the warning the choice deserves.

    :param requested: ``'auto'``, ``'header'`` or ``'bag'``.
    :param stamps: the reader's check of the topic's first stamps (None: no messages).
    :raises ParameterError: an unknown ``requested``.
    :raises BagError: ``'header'`` asked for but the header stamps are all zero.
    """
    if requested not in TIME_SOURCES:
        msg = f"time_source must be 'auto', 'header' or 'bag', got {requested!r}"
        raise ParameterError(msg)
    notes: list[str] = []
    forced: TimeSource | None = ('header' if requested == 'header' else
                                 'bag' if requested == 'bag' else None)
    if stamps is None:
        return forced or 'header', notes
    if forced == 'header' and stamps.header_stamps_zero:
        msg = (f'header stamps of {topic} in bag {bag} are all zero: use --time-source bag '
               '(or auto)')
        raise BagError(msg)
    source = forced or stamps.time_source
    if source == 'bag':
        if stamps.header_stamps_zero:
            notes.append(f'header stamps of {topic} are all zero (the driver did not set them): '
                         'sample times are the bag receive times, which include transport '
                         'jitter')
        elif forced is None:
            notes.append(f'{stamps.header_nonincreasing_steps} of the first '
                         f'{stamps.messages_checked} header stamps of {topic} do not increase: '
                         'sample times are the bag receive times')
    elif math.isfinite(stamps.header_minus_bag_s) and abs(stamps.header_minus_bag_s) > 1.0:
        notes.append(f'header stamps of {topic} run on another clock than the bag receive times '
                     f'(median header - bag = {stamps.header_minus_bag_s:.3f} s, e.g. '
                     'simulation time): sample times are the header stamps')
    return source, notes


def check_rate(stamps: StampCheck | None, topic: str, bag: Path, params: NptsParameters,
               source: TimeSource) -> None:
    """
    Refuse, in one line, a floor IMU too slow for the model or for ISO 2631-1 Wk.

    Below twice the model's highest natural frequency the record cannot contain the band
    where the NPTS and the neonate respond (a 10 Hz IMU, Nyquist 5 Hz, cannot show the 9 Hz
    mode); the estimator's Wk meters need the weighting's corners below 0.9 Nyquist.

    :raises BagError: the rate is too low (nothing has been written yet).
    """
    if stamps is None or not math.isfinite(stamps.rate_hz):
        return
    fs = stamps.rate_hz
    modes = modal_analysis(params).natural_frequencies_hz
    times = ('header stamps' if source == 'header' else
             'bag receive times' + ('; the header stamps are all zero'
                                    if stamps.header_stamps_zero else ''))
    problems = []
    if fs / 2.0 <= float(np.max(modes)):
        problems.append(
            f'the Nyquist frequency {fs / 2.0:.2f} Hz lies below the model\'s natural '
            f'frequencies ({np.min(modes):.2f}-{np.max(modes):.2f} Hz), so the record cannot '
            'contain the band where the stretcher and the neonate respond (e.g. the ~9 Hz '
            'mode) and a spectrum would mislead')
    try:
        weighting_filter(fs, weighting='k')
    except ParameterError as exc:
        problems.append(f'ISO 2631-1 Wk cannot be realised ({exc})')
    if problems:
        msg = (f'cannot replay {topic} of bag {bag}: its sample rate is {fs:.2f} Hz '
               f'({times}); ' + '; '.join(problems) + '; nothing written')
        raise BagError(msg)


@dataclasses.dataclass(frozen=True)
class Plausible:
    """A chunk without implausible samples, how many were dropped and the first one's index."""

    chunk: ImuArrays
    dropped: int
    first_dropped: int | None


def drop_implausible(chunk: ImuArrays) -> Plausible:
    """
    Drop samples no IMU can produce (corrupted bytes).

    Beyond :data:`MAX_SPECIFIC_FORCE_MPS2` or :data:`MAX_ANGULAR_VELOCITY_RAD_S` on any axis.
    """
    bad = ((np.abs(chunk.linear_acceleration) > MAX_SPECIFIC_FORCE_MPS2).any(axis=1)
           | (np.abs(chunk.angular_velocity) > MAX_ANGULAR_VELOCITY_RAD_S).any(axis=1))
    if not bad.any():
        return Plausible(chunk, 0, None)
    keep = np.flatnonzero(~bad)
    fields = {f.name: getattr(chunk, f.name)[keep] for f in dataclasses.fields(chunk)
              if isinstance(getattr(chunk, f.name), np.ndarray)}
    return Plausible(dataclasses.replace(chunk, **fields), int(np.count_nonzero(bad)),
                     chunk.first_index + int(np.argmax(bad)))


def implausible_warning(topic: str, first: int) -> str:
    """The warning for the first implausible sample of a topic."""
    return (f'message {first} of {topic} (and others, counted in implausible_samples) holds '
            f'values no IMU measures (|specific force| > {MAX_SPECIFIC_FORCE_MPS2:g} m/s^2 or '
            f'|angular velocity| > {MAX_ANGULAR_VELOCITY_RAD_S:g} rad/s): corrupted data, '
            'skipped')


def gravity_tilt_deg(rotation: NDArray[np.float64], forces: NDArray[np.float64]) -> float:
    """Angle between the mean specific force after the mounting and the vehicle's +z, deg."""
    mean = rotation @ np.mean(forces, axis=0)
    norm = float(np.linalg.norm(mean))
    if norm == 0.0 or not math.isfinite(norm):
        return math.nan
    return math.degrees(math.acos(max(-1.0, min(1.0, mean[2] / norm))))


def stamp_rate_hz(stamp_ns: NDArray[np.int64]) -> float:
    """Sample rate from the median positive stamp difference, Hz (NaN if none)."""
    steps = np.diff(stamp_ns)
    steps = steps[steps > 0]
    return _NS_PER_S / float(np.median(steps)) if len(steps) else math.nan
