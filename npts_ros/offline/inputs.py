"""
What the offline replay takes from its caller and from a bag before anything is written.

:func:`with_overrides` applies :func:`~npts_ros.offline.replay_offline`'s explicit arguments
to the settings; :func:`time_source_of` is the input stage's time-source rule applied to the
bag summary's first messages (so the output bag is stamped as the estimator will decide);
:func:`check_rate` refuses, in one line, a rate the model cannot use.
"""

from __future__ import annotations

import math
from pathlib import Path

from npts_ros.bag.summary import TopicStamps
from npts_ros.config import Settings
from npts_ros.errors import BagError, ParameterError
from npts_ros.estimator import rate_problem
from npts_ros.physics.params import NptsParameters

#: ``mounting`` of :func:`~npts_ros.offline.replay_offline`: ``'auto'`` or (roll, pitch,
#: yaw), rad.
Mounting = str | tuple[float, float, float]


def with_overrides(settings: Settings, *, params: NptsParameters | None,
                    mounting: Mounting | None, time_source: str | None) -> Settings:
    """``settings`` with the explicit arguments of :func:`replay_offline` applied."""
    overrides: dict[str, object] = {}
    if params is not None:
        overrides.update({f'model.{k}': v for k, v in params.as_dict().items()})
    if isinstance(mounting, str):
        if mounting != 'auto':
            msg = f"mounting must be 'auto' or (roll, pitch, yaw) radians, got {mounting!r}"
            raise ParameterError(msg)
        overrides['mounting.mode'] = 'auto'
    elif mounting is not None:
        overrides.update({'mounting.mode': 'fixed', 'mounting.roll_rad': mounting[0],
                          'mounting.pitch_rad': mounting[1], 'mounting.yaw_rad': mounting[2]})
    if time_source is not None:
        overrides['input.stamp_source'] = 'receive' if time_source == 'bag' else time_source
    return settings.replace(overrides) if overrides else settings


def time_source_of(requested: str, stamps: TopicStamps | None, topic: str,
                 bag: Path) -> tuple[str, list[str]]:
    """
    The sample times the estimator will use (its own rule, on the same first messages),
    with the note the choice deserves.

    :raises BagError: header stamps forced but all zero.
    """
    notes: list[str] = []
    if stamps is None:
        return ('header' if requested == 'auto' else requested), notes
    if requested == 'header' and stamps.header_stamps_zero:
        msg = (f'header stamps of {topic} in bag {bag} are all zero: use --time-source '
               'receive (or auto)')
        raise BagError(msg)
    source = stamps.time_source if requested == 'auto' else requested
    if source == 'receive' and requested == 'auto':
        notes.append(f'{topic}: sample times: {stamps.time_source_reason}')
    elif source == 'header' and math.isfinite(stamps.header_minus_bag_s) \
            and abs(stamps.header_minus_bag_s) > 1.0:
        notes.append(f'header stamps of {topic} run on another clock than the bag receive times '
                     f'(median header - bag = {stamps.header_minus_bag_s:.3f} s, e.g. '
                     'simulation time): sample times are the header stamps')
    return source, notes


def check_rate(stamps: TopicStamps | None, source: str, topic: str, bag: Path,
                params: NptsParameters) -> None:
    """Refuse, in one line and before anything is written, a rate the model cannot use."""
    if stamps is None or not math.isfinite(stamps.rate_hz):
        return
    problem = rate_problem(stamps.rate_hz, params)
    if problem is not None:
        times = ('header stamps' if source == 'header'
                 else f'bag receive times; {stamps.time_source_reason}')
        msg = f'cannot replay {topic} of bag {bag} ({times}): {problem}; nothing written'
        raise BagError(msg)
