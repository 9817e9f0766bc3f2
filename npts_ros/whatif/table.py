"""
``whatif.csv`` and ``whatif.parquet``: one row per variant and bag.

Columns (:data:`COLUMNS`, units in the names as in ``transports.csv``: ``_m_s2`` m/s^2,
``_m_s1_75`` m/s^1.75, ``_hz`` Hz, ``_mm`` mm, ``_pct`` %, ``_s`` s; model parameters
``model_<symbol>`` in their SI unit, :data:`~npts_ros.physics.params.PARAMETER_INFO`): the
bag, the variant and what it changes, its model parameters, the neonate's and the NPTS's
ISO 2631-1 Wk a_w, VDV and MTVV (vertical: the pitch-plane model has one translational axis
per body), their change against the baseline on the same bag in % (negative: less
exposure), the peak of the model's neonate heave transmissibility and its frequency, the
neonate PSD peak, the static deflection and whether it exceeds the limit, and the row's
status (``ok``; ``partial``: a damaged bag, the figures of what was read before the damage,
as ``replay``; ``failed``) with the reason. The Parquet file (written when pyarrow is
installed) carries each column's unit and meaning in its field metadata. Both are written
through a temporary file and renamed (:func:`npts_ros.atomic.write_atomically`).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from npts_ros.atomic import write_atomically
from npts_ros.fleet.table import spreadsheet_safe
from npts_ros.physics.params import PARAMETER_INFO
from npts_ros.whatif.evaluation import VariantFigures
from npts_ros.whatif.variants import Variant

CSV_NAME = 'whatif.csv'
PARQUET_NAME = 'whatif.parquet'
_UNIT_SUFFIX = {'N/m': 'n_m', 'N s/m': 'n_s_m', 'kg': 'kg', 'kg m^2': 'kg_m2', 'm': 'm'}


@dataclasses.dataclass(frozen=True)
class Column:
    """A column: name, kind (str, float, bool), unit and meaning."""

    name: str
    kind: str
    unit: str
    meaning: str


def model_column(symbol: str) -> str:
    """The column of model parameter ``symbol`` (``model_k_n_m``: its SI unit in the name)."""
    unit = PARAMETER_INFO[symbol][0]
    suffix = _UNIT_SUFFIX.get(unit) or re.sub(r'[^a-z0-9]+', '_', unit.lower()).strip('_')
    return f'model_{symbol}_{suffix}' if suffix else f'model_{symbol}'


COLUMNS: tuple[Column, ...] = (
    Column('bag', 'str', '', 'bag name (its path relative to its archive)'),
    Column('variant', 'str', '', 'variant name (baseline, k=4000 ..., a params file, optimum)'),
    Column('source', 'str', '', 'where the variant comes from: baseline, vary, optimum, a file'),
    Column('changes', 'str', '', 'the settings it changes from the baseline (JSON)'),
    *(Column(model_column(s), 'float', unit, meaning)
      for s, (unit, meaning) in PARAMETER_INFO.items()),
    Column('surge_moment', 'str', '', 'model.surge_moment'),
    Column('neonate_a_w_m_s2', 'float', 'm/s^2', 'neonate vertical ISO 2631-1 Wk a_w'),
    Column('neonate_vdv_m_s1_75', 'float', 'm/s^1.75', 'neonate vertical VDV (Wk)'),
    Column('neonate_mtvv_m_s2', 'float', 'm/s^2', 'neonate vertical MTVV (Wk, 1 s)'),
    Column('npts_a_w_m_s2', 'float', 'm/s^2', 'NPTS vertical ISO 2631-1 Wk a_w'),
    Column('npts_vdv_m_s1_75', 'float', 'm/s^1.75', 'NPTS vertical VDV (Wk)'),
    Column('npts_mtvv_m_s2', 'float', 'm/s^2', 'NPTS vertical MTVV (Wk, 1 s)'),
    Column('floor_a_w_m_s2', 'float', 'm/s^2', 'floor vertical Wk a_w (the same for all)'),
    Column('neonate_a_w_change_pct', 'float', '%', 'neonate a_w against the baseline'),
    Column('neonate_vdv_change_pct', 'float', '%', 'neonate VDV against the baseline'),
    Column('neonate_mtvv_change_pct', 'float', '%', 'neonate MTVV against the baseline'),
    Column('npts_a_w_change_pct', 'float', '%', 'NPTS a_w against the baseline'),
    Column('peak_transmissibility', 'float', '1',
           "peak of the model's neonate heave per floor heave |H|"),
    Column('peak_transmissibility_hz', 'float', 'Hz', 'its frequency'),
    Column('neonate_psd_peak_hz', 'float', 'Hz', 'neonate PSD peak on this bag'),
    Column('static_deflection_mm', 'float', 'mm', 'mattress deflection under the neonate m g/k'),
    Column('deflection_over_limit', 'bool', '', 'static deflection above the stated limit'),
    Column('mattress_damping_ratio', 'float', '1',
           'c / (2 sqrt(k m)): the mattress on a rigid NPTS; above 1 over-damped'),
    Column('duration_s', 'float', 's', 'time the figures cover'),
    Column('sample_rate_hz', 'float', 'Hz', 'floor IMU rate in use'),
    Column('status', 'str', '', 'ok, partial (a damaged bag: what was read) or failed'),
    Column('reason', 'str', '', 'why it failed'),
)
NAMES = tuple(c.name for c in COLUMNS)


def _finite(value: Any) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def figures_record(figures: VariantFigures, *, duration_s: float, fs_hz: float,
                   floor_a_w: float) -> dict[str, Any]:
    """The figures as a JSON document (the resumable cache and the table's source)."""
    return {
        'neonate': figures.neonate.as_dict(), 'npts': figures.npts.as_dict(),
        'floor_a_w_m_s2': _finite(floor_a_w),
        'neonate_psd_peak_hz': _finite(figures.neonate_psd_peak_hz),
        'psd_f_hz': None if figures.psd_f_hz is None else figures.psd_f_hz.tolist(),
        'neonate_psd': None if figures.neonate_psd is None else figures.neonate_psd.tolist(),
        'transmissibility_f_hz': figures.transmissibility_f_hz[::10].tolist(),
        'neonate_transmissibility': figures.neonate_transmissibility[::10].tolist(),
        'peak_transmissibility': figures.peak_transmissibility,
        'peak_transmissibility_hz': figures.peak_transmissibility_hz,
        'static_deflection_mm': figures.static_deflection_mm,
        'duration_s': duration_s, 'sample_rate_hz': _finite(fs_hz),
    }


def _change(value: Any, base: Any) -> float | None:
    value, base = _finite(value), _finite(base)
    if value is None or base is None or base == 0:
        return None
    return 100.0 * (value / base - 1.0)


def table_row(bag: str, variant: Variant, record: Mapping[str, Any] | None,
              baseline: Mapping[str, Any] | None, *, reason: str = '',
              deflection_limit_mm: float) -> dict[str, Any]:
    """One row (:data:`COLUMNS`) of a variant on a bag; ``record`` None: it failed."""
    p = variant.params
    row: dict[str, Any] = dict.fromkeys(NAMES)
    row.update({'bag': bag, 'variant': variant.name, 'source': variant.source,
                'changes': json.dumps(dict(variant.changes), sort_keys=True, default=str),
                'surge_moment': variant.settings.values()['model.surge_moment']})
    row.update({model_column(s): v for s, v in p.as_dict().items()})
    row['mattress_damping_ratio'] = p.c / (2.0 * math.sqrt(p.k * p.m))
    if record is None:
        row.update(status='failed', reason=reason)
        return row
    n, b = record['neonate'], record['npts']
    row.update({
        'neonate_a_w_m_s2': n['a_w'], 'neonate_vdv_m_s1_75': n['vdv'],
        'neonate_mtvv_m_s2': n['mtvv'], 'npts_a_w_m_s2': b['a_w'],
        'npts_vdv_m_s1_75': b['vdv'], 'npts_mtvv_m_s2': b['mtvv'],
        'floor_a_w_m_s2': record['floor_a_w_m_s2'],
        'peak_transmissibility': record['peak_transmissibility'],
        'peak_transmissibility_hz': record['peak_transmissibility_hz'],
        'neonate_psd_peak_hz': record['neonate_psd_peak_hz'],
        'static_deflection_mm': record['static_deflection_mm'],
        'deflection_over_limit': record['static_deflection_mm'] > deflection_limit_mm,
        'duration_s': record['duration_s'], 'sample_rate_hz': record['sample_rate_hz'],
        'status': 'partial' if record.get('partial') else 'ok',
        'reason': record.get('partial') or reason})
    if baseline is not None:
        bn = baseline['neonate']
        row.update({'neonate_a_w_change_pct': _change(n['a_w'], bn['a_w']),
                    'neonate_vdv_change_pct': _change(n['vdv'], bn['vdv']),
                    'neonate_mtvv_change_pct': _change(n['mtvv'], bn['mtvv']),
                    'npts_a_w_change_pct': _change(b['a_w'], baseline['npts']['a_w'])})
    return row


def _csv_text(value: Any) -> str:
    if value is None:
        return ''
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ''
    if isinstance(value, str):
        return spreadsheet_safe(value)    # a variant's or bag's name is the user's text
    return str(value)


def write_tables(out: Path, rows: Sequence[Mapping[str, Any]], *,
                 provenance: Mapping[str, object]) -> list[Path]:
    """``whatif.csv`` and, with pyarrow, ``whatif.parquet``; returns the paths written."""
    def write_csv(path: Path) -> None:
        with path.open('w', newline='', encoding='utf-8') as stream:
            writer = csv.writer(stream)
            writer.writerow(NAMES)
            for row in rows:
                writer.writerow(_csv_text(row.get(name)) for name in NAMES)
    paths = [write_atomically(out / CSV_NAME, write_csv)]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return paths
    kinds = {'str': 'string', 'float': 'float64', 'bool': 'bool'}
    schema = pa.schema([pa.field(c.name, kinds[c.kind],
                                 metadata={'unit': c.unit, 'meaning': c.meaning})
                        for c in COLUMNS],
                       metadata={'npts_ros.whatif': json.dumps(provenance, default=str)})
    data = {c.name: [(_finite(r.get(c.name)) if c.kind == 'float' else r.get(c.name))
                     for r in rows] for c in COLUMNS}
    table = pa.table(data, schema=schema)
    paths.append(write_atomically(out / PARQUET_NAME, lambda path: pq.write_table(table, path)))
    return paths


def read_csv(path: str | Path) -> list[dict[str, str]]:
    """The rows of a ``whatif.csv`` (strings)."""
    with Path(path).open(newline='', encoding='utf-8') as stream:
        return list(csv.DictReader(stream))
