"""
The fleet table: ``transports.parquet`` and ``transports.csv``, one row per bag.

Columns are :data:`npts_ros.fleet.row.COLUMNS` in order, then the user's metadata columns
(:mod:`npts_ros.fleet.metadata`, prefixed ``meta_``) if given. The Parquet file carries each
column's unit and meaning in its field metadata (``unit``, ``meaning``) and the table's
provenance in the schema metadata; the CSV header has the names only (units are in the names:
``_m_s2`` is m/s^2, ``_m_s1_75`` m/s^1.75, ``_hz`` Hz, ``_s`` s, ``_deg`` degrees, ``_db``
dB). Missing values are empty in the CSV and null in Parquet. Both files are written through
a temporary file and renamed (:mod:`npts_ros.atomic`), so a reader never sees half a table.

A text cell of the CSV that a spreadsheet would run as a formula (it starts with ``=``,
``+``, ``-``, ``@``, a tab or a carriage return: a metadata cell ``=HYPERLINK(...)``) is
written with a leading ``'`` (OWASP's advice against CSV injection), so it shows as the text
it is; numbers are never changed, and the Parquet file keeps every value as given.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from npts_ros.atomic import write_atomically
from npts_ros.fleet.row import COLUMNS

PARQUET = 'transports.parquet'
CSV = 'transports.csv'
_ARROW_KIND = {'str': 'string', 'float': 'float64', 'int': 'int64', 'bool': 'bool'}


def write_tables(out: Path, rows: Sequence[Mapping[str, Any]], *,
                 metadata_columns: Sequence[str] = (),
                 provenance: Mapping[str, object] | None = None) -> tuple[Path, Path]:
    """Write both files in ``out``; returns their paths (parquet, csv)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    fields = [pa.field(c.name, _ARROW_KIND[c.kind],
                       metadata={'unit': c.unit, 'meaning': c.meaning}) for c in COLUMNS]
    fields += [pa.field(name, 'string', metadata={'unit': '', 'meaning': 'user metadata'})
               for name in metadata_columns]
    schema = pa.schema(fields, metadata={'npts_ros.fleet': json.dumps(provenance or {})})
    names = [f.name for f in fields]
    kinds = {c.name: c.kind for c in COLUMNS}
    data = {name: [_value(row.get(name), kinds.get(name, 'str')) for row in rows]
            for name in names}
    table = pa.table(data, schema=schema)
    parquet = write_atomically(out / PARQUET, lambda path: pq.write_table(table, path))

    def write_csv(path: Path) -> None:
        with path.open('w', newline='', encoding='utf-8') as stream:
            writer = csv.writer(stream)
            writer.writerow(names)
            for i in range(len(rows)):
                writer.writerow(_csv(data[name][i]) for name in names)
    return parquet, write_atomically(out / CSV, write_csv)


def read_table(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The rows of a ``transports.parquet`` (as dicts)."""
    import pyarrow.parquet as pq
    return pq.read_table(path).to_pylist()


def _value(value: Any, kind: str) -> Any:
    if value is None:
        return None
    if kind == 'float':
        value = float(value)
        return value if math.isfinite(value) else None
    if kind == 'int':
        return int(value)
    if kind == 'bool':
        return bool(value)
    return str(value)


def _csv(value: Any) -> str:
    if value is None:
        return ''
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return spreadsheet_safe(value)
    return str(value)


#: First characters that make a spreadsheet read a cell as a formula.
FORMULA_STARTS = ('=', '+', '-', '@', '\t', '\r')


def spreadsheet_safe(text: str) -> str:
    """``text`` with a leading ``'`` if a spreadsheet would run it as a formula."""
    return "'" + text if text.startswith(FORMULA_STARTS) else text
