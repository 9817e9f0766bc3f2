"""
One bag's row of the fleet table, taken from the ``metrics.json`` its replay wrote.

:data:`COLUMNS` is the table's schema: name (with its unit as a suffix where it has one),
unit, kind and where the value comes from in ``metrics.json`` (a dotted path), so every
figure in a row is the replay's own number for that bag, read back from the file the replay
wrote. :func:`row_from_metrics` builds a row from a metrics document, :func:`failed_row` the
row of a bag whose replay wrote nothing.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any, Literal

Kind = Literal['str', 'float', 'int', 'bool']
Getter = Callable[[Mapping[str, Any]], Any]


@dataclasses.dataclass(frozen=True)
class Column:
    """A column: ``name``, ``unit`` ('' for none, '1' dimensionless), ``kind``, and
    ``source``, the dotted metrics.json path of its value (None: set by the batch)."""

    name: str
    unit: str
    kind: Kind
    source: str | Getter | None = None
    meaning: str = ''


def _refused(doc: Mapping[str, Any]) -> int:
    return int(sum((doc.get('health') or {}).get('bad', {}).values()))


def _channel_columns(channel: str, title: str) -> list[Column]:
    return [
        Column(f'{channel}_a_w_m_s2', 'm/s^2', 'float', f'{channel}.a_w',
               f'{title}: ISO 2631-1 Wk weighted r.m.s. a_w'),
        Column(f'{channel}_mtvv_m_s2', 'm/s^2', 'float', f'{channel}.mtvv',
               f'{title}: maximum transient vibration value (1 s)'),
        Column(f'{channel}_vdv_m_s1_75', 'm/s^1.75', 'float', f'{channel}.vdv',
               f'{title}: vibration dose value'),
        Column(f'{channel}_crest_factor', '1', 'float', f'{channel}.crest_factor',
               f'{title}: crest factor'),
        Column(f'{channel}_peak_m_s2', 'm/s^2', 'float', f'{channel}.peak',
               f'{title}: peak |weighted acceleration|'),
        Column(f'{channel}_psd_peak_hz', 'Hz', 'float', f'{channel}.psd_peak_hz',
               f'{title}: frequency of the PSD maximum'),
        Column(f'{channel}_rms_zone', '', 'str', f'exposure_indices.{channel}.rms_zone',
               f'{title}: a_w against the Annex B caution zone for exposure_s'),
        Column(f'{channel}_vdv_daily_m_s1_75', 'm/s^1.75', 'float',
               f'exposure_indices.{channel}.vdv_daily',
               f'{title}: VDV at exposure_s (extrapolated from duration_s when '
               'vdv_extrapolated)'),
        Column(f'{channel}_vdv_zone', '', 'str', f'exposure_indices.{channel}.vdv_zone',
               f'{title}: VDV at exposure_s against the Annex B caution zone'),
    ]


#: The table's columns, in order.
COLUMNS: tuple[Column, ...] = (
    Column('name', '', 'str', None, 'bag name: its path relative to the archive'),
    Column('bag', '', 'str', None, 'bag path as given'),
    Column('status', '', 'str', None, 'ok, partial (report of part of the bag), failed, or '
           'duplicate (the same bytes as the bag its reason names: counted once)'),
    Column('reason', '', 'str', None, 'why a bag failed or is partial (one line)'),
    Column('reused', '', 'bool', None, 'outputs of an earlier run kept (digests matched)'),
    Column('storage', '', 'str', 'input.storage', 'mcap, sqlite3 or rosbag1'),
    Column('floor_topic', '', 'str', 'input.floor_topic', 'floor IMU topic used'),
    Column('duration_s', 's', 'float', 'duration_s', 'time covered by the predictions'),
    Column('sample_rate_hz', 'Hz', 'float', 'sample_rate_hz', 'floor IMU rate used'),
    Column('samples', 'count', 'int', 'samples', 'predictions made'),
    Column('skipped_samples', 'count', 'int', 'skipped_samples',
           'samples the input stage skipped'),
    Column('refused_samples', 'count', 'int', _refused, 'samples refused by the input guards'),
    Column('implausible_samples', 'count', 'int', 'implausible_samples',
           'samples refused as physically implausible'),
    Column('complete', '', 'bool', 'complete', 'the report covers the whole bag'),
    Column('time_source', '', 'str', 'time_source.used', 'sample times used'),
    Column('jitter_s', 's', 'float', 'input_stage.jitter_s', 'sample time jitter'),
    Column('missed_samples', 'count', 'int', 'input_stage.missed', 'samples missing (drops)'),
    Column('gaps', 'count', 'int', 'input_stage.gaps', 'gaps in the sample times'),
    Column('gap_time_s', 's', 'float', 'input_stage.gap_time_s', 'time lost in gaps'),
    Column('rate_changes', 'count', 'int', 'input_stage.rate_changes', 'sample rate changes'),
    Column('state_restarts', 'count', 'int', 'health.state_restarts',
           'model state restarts (after gaps)'),
    Column('tilt_deg', 'deg', 'float', 'mounting.gravity_from_up_deg',
           'gravity from the vehicle up axis after the mounting'),
    Column('exposure_s', 's', 'float', 'exposure_indices.exposure_s',
           'exposure the caution zones judge: the stated daily total, or the record\'s own '
           'duration (exposure_basis)'),
    Column('exposure_basis', '', 'str', 'exposure_indices.basis',
           'as_recorded (no exposure stated: the transport as recorded) or stated'),
    Column('vdv_extrapolated', '', 'bool', 'exposure_indices.extrapolated',
           'the *_vdv_daily figures are extrapolated from duration_s to exposure_s'),
    *_channel_columns('floor', 'floor'),
    *_channel_columns('npts', 'NPTS'),
    *_channel_columns('neonate', 'neonate (exposure index)'),
    Column('npts_pitch_rms_rad_s2', 'rad/s^2', 'float', 'npts_pitch.rms',
           'NPTS pitch acceleration r.m.s.'),
    Column('npts_pitch_psd_peak_hz', 'Hz', 'float', 'npts_pitch.psd_peak_hz',
           'NPTS pitch: frequency of the PSD maximum'),
    Column('events', 'count', 'int', 'discrete_events.total', 'shocks and transients found'),
    Column('estimator_notes', 'count', 'int', 'events_total', 'estimator notes (rate, restarts)'),
    Column('warnings', 'count', 'int', lambda doc: len(doc.get('warnings') or ()),
           'warnings in metrics.json'),
    Column('npts_psd_rmse_db', 'dB', 'float', 'comparison.npts_z_acc.psd_rmse_db',
           'measured vs predicted NPTS vertical PSD (when npts/imu was recorded)'),
    Column('neonate_psd_rmse_db', 'dB', 'float', 'comparison.neonate_z_acc.psd_rmse_db',
           'measured vs predicted neonate PSD (when neonate/imu was recorded)'),
    Column('model_digest', '', 'str', None, 'digest of the model parameters'),
    Column('settings_digest', '', 'str', None, 'digest of every setting and output option'),
    Column('file_digest', '', 'str', None, 'digest of the bag file(s)'),
    Column('wall_s', 's', 'float', None, 'replay time of this bag (0 when reused)'),
)
COLUMN_NAMES = tuple(c.name for c in COLUMNS)


def lookup(doc: Mapping[str, Any], path: str) -> Any:
    """The value at a dotted path of a JSON document (None where a key is missing)."""
    value: Any = doc
    for key in path.split('.'):
        if not isinstance(value, Mapping) or key not in value:
            return None
        value = value[key]
    return value


def row_from_metrics(doc: Mapping[str, Any], **given: Any) -> dict[str, Any]:
    """The row of a replay's metrics document; ``given`` sets the batch's own columns."""
    row = empty_row()
    for column in COLUMNS:
        if callable(column.source):
            row[column.name] = column.source(doc)
        elif column.source is not None:
            row[column.name] = lookup(doc, column.source)
    row.update(given)
    return row


def failed_row(**given: Any) -> dict[str, Any]:
    """The row of a bag with no report: the batch's columns only, the rest empty."""
    row = empty_row()
    row.update(given)
    return row


_TYPES: dict[str, tuple[type, ...]] = {'str': (str,), 'float': (float, int), 'int': (int,),
                                       'bool': (bool,)}


def valid_row(row: Mapping[str, Any]) -> bool:
    """Whether ``row`` has exactly the table's columns, each None or of its column's kind
    (a row read back from a file: an ``int`` column holding ``'12'`` or ``True`` is not)."""
    if set(row) != set(COLUMN_NAMES):
        return False
    for column in COLUMNS:
        value = row[column.name]
        if value is None:
            continue
        if not isinstance(value, _TYPES[column.kind]):
            return False
        if column.kind in ('int', 'float') and isinstance(value, bool):
            return False
    return True


def empty_row() -> dict[str, Any]:
    """Every column, None."""
    return dict.fromkeys(COLUMN_NAMES)
