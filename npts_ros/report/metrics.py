"""
``metrics.json`` of an offline replay: typed, frozen dataclasses written as strict JSON.

:class:`ReplayMetrics` is the whole document; every part of it is a frozen dataclass, and
:func:`json_ready` turns one into plain JSON values: fields in declaration order become the
keys, NaN and inf become ``null``, tuples lists, numpy values Python ones. Field markers
shape the JSON without untyped dicts:

* :data:`OMIT_IF_NONE`: the key is left out when the value is None (keys that only some
  reports have, e.g. ``psd.reason``); a None without the marker is written as ``null``;
* :func:`flat`: the value's keys are merged into the parent's (the ISO 2631-1 figures of a
  channel sit beside its ``psd_peak_hz``), optionally dropping some.

Parts owned by other modules (:class:`~npts_ros.estimator.Health`,
:class:`~npts_ros.vibration.wbv.WbvMetrics`, :class:`~npts_ros.vibration.guidance.HealthGuidance`,
:class:`~npts_ros.vibration.weighting.WeightingCoverage`,
:class:`~npts_ros.physics.params.NptsParameters`) are written through their own ``as_dict()``,
so their JSON form stays theirs. :func:`write_json` writes any document (also plain dicts, as
``fit`` does) through a temporary file, so a reader never sees half a file.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Literal, Protocol, TypeAlias, runtime_checkable

import numpy as np

from npts_ros.bag.summary import TopicStamps
from npts_ros.estimator import Health
from npts_ros.imu.stamps import StampSummary
from npts_ros.physics.params import PARAMETER_INFO, NptsParameters
from npts_ros.report.csv import CSV_COLUMNS, CSV_UNITS
from npts_ros.report.spectra import PsdSettings
from npts_ros.vibration.events import EventSettings, VibrationEvent
from npts_ros.vibration.guidance import HealthGuidance
from npts_ros.vibration.wbv import WbvMetrics
from npts_ros.vibration.weighting import WeightingCoverage

#: ``schema`` of the document (additions keep the version; a changed meaning bumps it).
SCHEMA = 'npts_ros.replay.metrics/1'

JsonValue: TypeAlias = 'None | bool | int | float | str | list[JsonValue] | dict[str, JsonValue]'


@dataclasses.dataclass(frozen=True)
class JsonShape:
    """How a field appears in the JSON (see the module docstring)."""

    omit_if_none: bool = False
    flatten: bool = False
    drop: tuple[str, ...] = ()


_PLAIN = JsonShape()
#: Field metadata: leave the key out when the value is None.
OMIT_IF_NONE = {'json': JsonShape(omit_if_none=True)}


def flat(*, drop: tuple[str, ...] = (), omit_if_none: bool = False) -> dict[str, JsonShape]:
    """Field metadata: merge the value's keys into the parent's, without ``drop``."""
    return {'json': JsonShape(omit_if_none=omit_if_none, flatten=True, drop=drop)}


@runtime_checkable
class SupportsAsDict(Protocol):
    """A part whose JSON form its own module defines."""

    def as_dict(self) -> Mapping[str, object]:
        """Plain dict of the part."""


def json_ready(value: object) -> JsonValue:
    """
    ``value`` as plain JSON values (module docstring); NaN/inf become None.

    :raises TypeError: a value with no JSON form.
    """
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, SupportsAsDict):
        return json_ready(value.as_dict())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _object(value)
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.generic):
        return json_ready(value.item())
    if isinstance(value, Path):
        return str(value)
    msg = f'{type(value).__name__} has no JSON form'
    raise TypeError(msg)


def _object(value: object) -> dict[str, JsonValue]:
    """A dataclass instance's fields as JSON keys, shaped by their :class:`JsonShape`."""
    if not dataclasses.is_dataclass(value) or isinstance(value, type):
        msg = f'{type(value).__name__} is not a dataclass instance'
        raise TypeError(msg)
    out: dict[str, JsonValue] = {}
    for field in dataclasses.fields(value):
        item = getattr(value, field.name)
        shape = field.metadata.get('json', _PLAIN)
        if not isinstance(shape, JsonShape):
            shape = _PLAIN
        if item is None and shape.omit_if_none:
            continue
        if not shape.flatten:
            out[field.name] = json_ready(item)
            continue
        part = json_ready(item)
        if not isinstance(part, dict):
            msg = f'{field.name}: only an object can be flattened, got {type(item).__name__}'
            raise TypeError(msg)
        out.update({k: v for k, v in part.items() if k not in shape.drop})
    return out


def write_json(path: str | os.PathLike[str], document: object) -> Path:
    """
    Write ``document`` as indented strict JSON (no NaN), via a new temporary file.

    The temporary file is created exclusively beside ``path`` and renamed onto it, so no
    symbolic link is followed and a reader sees the old file or the new one, never half.
    """
    from npts_ros.atomic import write_text_atomically

    text = json.dumps(json_ready(document), indent=2, allow_nan=False)
    return write_text_atomically(path, text + '\n')


# --- the document ----------------------------------------------------------------------

_NO_NOTE = flat(drop=('note',))


@dataclasses.dataclass(frozen=True)
class ChannelMetrics:
    """
    A predicted channel (``floor``, ``npts``, ``neonate``): ISO 2631-1 Wk figures and PSD peak.

    ``iso`` is flattened (``a_w``, ``mtvv``, ``vdv``, ``crest_factor``, ``peak``, ``rms``, ...
    without its note); ``psd_peak_hz`` is None when no spectrum is given.
    """

    iso: WbvMetrics = dataclasses.field(metadata=_NO_NOTE)
    psd_peak_hz: float | None


@dataclasses.dataclass(frozen=True)
class PitchMetrics:
    """Predicted NPTS pitch acceleration: r.m.s. and peak, rad/s^2, and PSD peak, Hz."""

    rms: float | None
    peak: float | None
    psd_peak_hz: float | None


@dataclasses.dataclass(frozen=True)
class PredictedPsd:
    """
    The whole-record PSD of the predictions, or why there is none.

    ``note`` says why the paper's segment length was not used; ``reason`` why no spectrum is
    shown; ``settings`` (flattened) how it was estimated.
    """

    shown: bool
    channels: tuple[str, ...]
    units: tuple[str, ...]
    note: str | None = dataclasses.field(default=None, metadata=OMIT_IF_NONE)
    reason: str | None = dataclasses.field(default=None, metadata=OMIT_IF_NONE)
    settings: PsdSettings | None = dataclasses.field(default=None,
                                                     metadata=flat(omit_if_none=True))


@dataclasses.dataclass(frozen=True)
class MeasuredChannel:
    """
    A measured IMU (``npts/imu``, ``neonate/imu``): its vertical channel's figures.

    ``iso`` flattened as for :class:`ChannelMetrics`; ``time_rmse`` predicted minus measured,
    m/s^2; ``psd`` the measured PSD's settings (absent when none could be estimated);
    ``pitch_psd_peak_hz`` (``npts`` only) the peak of the gyro's pitch acceleration PSD.
    """

    topic: str
    samples: int
    sample_rate_hz: float
    mounting: str
    channel: str
    iso: WbvMetrics = dataclasses.field(metadata=_NO_NOTE)
    time_rmse: float | None
    psd_peak_hz: float | None
    psd: PsdSettings | None = dataclasses.field(default=None, metadata=OMIT_IF_NONE)
    pitch_psd_peak_hz: float | None = dataclasses.field(default=None, metadata=OMIT_IF_NONE)


@dataclasses.dataclass(frozen=True)
class MeasuredTooShort:
    """A measured IMU topic with too few increasing stamps to analyse."""

    topic: str
    samples: int
    note: str


@dataclasses.dataclass(frozen=True)
class VerticalComparison:
    """Measured vs predicted vertical acceleration: PSD distance, dB, and time r.m.s., m/s^2."""

    measured_topic: str
    psd_rmse_db: float
    time_rmse: float | None


@dataclasses.dataclass(frozen=True)
class PitchComparison:
    """Measured (from the gyro) vs predicted pitch acceleration PSD distance, dB."""

    measured_topic: str
    measured_from: str
    psd_rmse_db: float


@dataclasses.dataclass(frozen=True)
class Comparison:
    """``band_hz`` of the PSD distances, then one entry per compared channel (flattened)."""

    band_hz: tuple[float, float]
    entries: Mapping[str, VerticalComparison | PitchComparison] = dataclasses.field(
        metadata=flat())


@dataclasses.dataclass(frozen=True)
class ExposureIndices:
    """
    ISO 2631-1 Annex B caution zones per channel (flattened), labelled exposure indices.

    ``exposure_s`` the exposure the channels are judged for, s: the stated daily total
    (``basis`` ``'stated'``, ``--exposure`` / ``metrics.exposure_s``) or the record's own
    duration (``'as_recorded'``, the default); ``record_s`` the record's duration, s;
    ``extrapolated`` True when the VDV(T) figures are extrapolated from ``record_s`` to
    ``exposure_s``; ``as_recorded`` the zones for the transport as recorded, per channel,
    when a stated exposure differs from it (both are shown).
    """

    note: str
    exposure_s: float
    channels: Mapping[str, HealthGuidance] = dataclasses.field(metadata=flat())
    basis: Literal['as_recorded', 'stated'] = 'stated'
    record_s: float = math.nan
    extrapolated: bool = True
    as_recorded: Mapping[str, HealthGuidance] | None = dataclasses.field(
        default=None, metadata=OMIT_IF_NONE)


@dataclasses.dataclass(frozen=True)
class DiscreteEvents:
    """
    Shocks and transients (:mod:`npts_ros.vibration.events`) in the predicted channels.

    ``time_s``/``peak_time_s`` of each event count from the first prediction (the CSV's
    ``time_from_start_s``); ``total`` events found, ``events`` the latest kept (at most
    ``kept_max``); ``settings`` how they were found.
    """

    note: str
    channels: tuple[str, ...]
    settings: EventSettings
    total: int
    kept_max: int
    events: tuple[VibrationEvent, ...]


@dataclasses.dataclass(frozen=True)
class MountingInfo:
    """
    The floor IMU's mounting: ``'given'`` angles or ``'auto'`` (from gravity, with its fit).

    Angles in rad; ``rotation`` vehicle_from_sensor; ``gravity_from_up_deg`` the mean specific
    force's angle from the vehicle's +z after the mounting; ``position_m`` the IMU's position
    relative to the model's reference point (REP 103, m); ``applies_to`` the topics.
    """

    mode: Literal['given', 'auto']
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    estimated_from_samples: int | None = dataclasses.field(default=None, metadata=OMIT_IF_NONE)
    gravity_mps2: float | None = dataclasses.field(default=None, metadata=OMIT_IF_NONE)
    residual_rms_mps2: float | None = dataclasses.field(default=None, metadata=OMIT_IF_NONE)
    summary: str | None = dataclasses.field(default=None, metadata=OMIT_IF_NONE)
    rotation: tuple[tuple[float, float, float], ...] = ()
    gravity_from_up_deg: float = math.nan
    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    applies_to: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class TimeSourceInfo:
    """Sample times asked for and used (``'header'`` or ``'receive'``), and the stamp check."""

    requested: str
    used: str
    stamp_check: TopicStamps | None


@dataclasses.dataclass(frozen=True)
class ModelInfo:
    """
    The model's natural frequencies, Hz, and the estimator settings that shape the output.

    ``kind`` names the model; ``parameters_source`` where its parameters come from
    (``'paper'``: the paper's Tables I and III, ``'fitted'``: a params file ``fit`` wrote,
    ``'assumed'``: other values given, neither; :func:`~npts_ros.config.provenance.
    parameters_source`); ``parameters_file`` the params file (None: none given);
    ``surge_moment`` the surge moment in use (``model.surge_moment``).
    """

    natural_frequencies_hz: tuple[float, ...]
    gravity_cutoff_hz: float
    hold: str
    kind: str = 'linear 3-DOF pitch-plane NPTS model (paper Eqs. 1-3)'
    parameters_source: str = 'paper'
    parameters_file: str | None = None
    surge_moment: str = 'paper'


@dataclasses.dataclass(frozen=True)
class InputInfo:
    """
    The bag read: path, storage, floor topic and its counts, measured topics, damage.

    ``synthetic`` the bag's own statement that its IMUs are synthetic (the
    ``npts_ros.synthetic*`` entries of its rosbag2 ``custom_data``, which ``synth`` writes;
    :data:`~npts_ros.bag.summary.SYNTHETIC_KEY`); empty for a recorded bag.
    """

    bag: str
    storage: str
    ros_distro: str | None
    floor_topic: str
    floor_messages: int
    floor_samples_read: int
    measured_topics: Mapping[str, str]
    damage: str | None
    notes: tuple[str, ...]
    synthetic: Mapping[str, str] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class OutputInfo:
    """The files of the output folder (names relative to it) and the messages in its bag."""

    predicted_csv: str
    csv_columns: tuple[str, ...]
    bag: str
    bag_topics: Mapping[str, int]
    bag_note: str
    plots: tuple[str, ...]


#: The ``units`` map of the document.
UNITS: Mapping[str, str | Mapping[str, str]] = {
    'sample_rate_hz': 'Hz', 'samples': 'count', 'skipped_samples': 'count',
    'duration_s': 's', 'a_w': 'm/s^2 (ISO 2631-1 Wk weighted r.m.s.)',
    'mtvv': 'm/s^2', 'vdv': 'm/s^1.75', 'crest_factor': '1', 'peak': 'm/s^2',
    'rms': 'm/s^2 (unweighted; npts_pitch: rad/s^2)', 'psd_peak_hz': 'Hz',
    'psd_rmse_db': 'dB (10 log10 of the PSD)', 'time_rmse': 'm/s^2',
    'psd': '(m/s^2)^2/Hz, pitch (rad/s^2)^2/Hz', 'resolution_hz': 'Hz',
    'exposure_s': 's', 'record_s': 's', 'rms_bounds': 'm/s^2', 'vdv_daily': 'm/s^1.75',
    'vdv_bounds': 'm/s^1.75', 'roll_rad': 'rad', 'pitch_rad': 'rad', 'yaw_rad': 'rad',
    'gravity_from_up_deg': 'deg', 'header_minus_bag_s': 's', 'time_s': 's',
    'peak_time_s': 's', 'threshold': 'm/s^2',
    'validation': 'error_db dB (10 log10 measured / predicted band power), coherence 1, '
                  'mismatch_s and longest_mismatch_s s, band_hz Hz',
    'parameters': {name: unit for name, (unit, _) in PARAMETER_INFO.items()},
    'csv': dict(zip(CSV_COLUMNS, CSV_UNITS, strict=True)),
}


@dataclasses.dataclass(frozen=True, kw_only=True)
class ReplayMetrics:
    """
    ``metrics.json``: what an offline replay found, in the order the file lists it.

    ``sample_rate_hz`` the long-run rate the model was stepped at, Hz; ``samples``
    predictions; ``input_stage`` what the sample clock found (rate, jitter, stamp quantum,
    bursts, drops, gaps, rate changes); ``settings`` every setting used (params-file names);
    ``skipped_samples`` floor samples without a prediction (bad, duplicate, implausible);
    ``duration_s`` first to last prediction, s; ``measured`` and ``comparison`` only when the
    bag has measured IMUs; ``validation`` the model validation of the NPTS / neonate IMUs
    (:mod:`npts_ros.estimation.validation`) when the bag has them; ``events`` the estimator's
    notes (time source, mounting, rate changes), ``discrete_events`` the shocks and transients
    found; ``complete`` False when the report covers only part of the bag (stopped, damaged,
    failed); ``interrupted_by`` the stop signal (``'SIGTERM'``) of an interrupted run.
    """

    schema: str = SCHEMA
    sample_rate_hz: float
    samples: int
    skipped_samples: int
    implausible_samples: int
    duration_s: float
    parameters: NptsParameters
    floor: ChannelMetrics
    npts: ChannelMetrics
    neonate: ChannelMetrics
    npts_pitch: PitchMetrics
    psd: PredictedPsd
    measured: Mapping[str, MeasuredChannel | MeasuredTooShort] | None = dataclasses.field(
        default=None, metadata=OMIT_IF_NONE)
    comparison: Comparison | None = dataclasses.field(default=None, metadata=OMIT_IF_NONE)
    estimation: Mapping[str, JsonValue] | None = dataclasses.field(
        default=None, metadata=OMIT_IF_NONE)
    validation: Mapping[str, JsonValue] | None = dataclasses.field(
        default=None, metadata=OMIT_IF_NONE)
    exposure_indices: ExposureIndices
    health: Health
    events: tuple[str, ...]
    events_total: int
    discrete_events: DiscreteEvents | None = dataclasses.field(default=None,
                                                               metadata=OMIT_IF_NONE)
    mounting: MountingInfo
    time_source: TimeSourceInfo
    input_stage: StampSummary
    settings: Mapping[str, bool | int | float | str]
    iso_weighting: WeightingCoverage | None
    model: ModelInfo
    input: InputInfo
    output: OutputInfo
    complete: bool
    interrupted: bool
    interrupted_by: str | None = None
    warnings: tuple[str, ...]
    units: Mapping[str, str | Mapping[str, str]] = dataclasses.field(
        default_factory=lambda: UNITS)

    def to_json(self) -> dict[str, JsonValue]:
        """The document as plain JSON values (what :func:`write_json` writes)."""
        return _object(self)
