"""
The user's metadata table (``--metadata table.csv``): bag name -> vehicle, route, mattress...

A CSV file with a header; the column ``bag`` holds the bag names of the fleet table (the
bag's path relative to its archive, as ``transports.csv`` lists them), every other column is
a grouping (values kept as text). Rows for bags not in the archive are reported, bags without
a row get empty values. Errors name the file, the line and the value.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from npts_ros.errors import ParameterError

#: The key column.
KEY = 'bag'
#: Prefix of the metadata columns in the fleet table.
PREFIX = 'meta_'


@dataclass(frozen=True)
class Metadata:
    """``columns`` (without the key) and ``values`` (bag name -> column -> text)."""

    source: str
    columns: tuple[str, ...]
    values: Mapping[str, Mapping[str, str]]

    def of(self, name: str) -> dict[str, str | None]:
        """The metadata of bag ``name`` as table columns (``meta_<column>``)."""
        found = self.values.get(name, {})
        return {PREFIX + c: (found.get(c) or None) for c in self.columns}

    def unknown(self, names: Sequence[str]) -> list[str]:
        """Keys of the table that are not among ``names`` (bags of the archive)."""
        known = set(names)
        return [key for key in self.values if key not in known]

    def weights(self, column: str, names: Sequence[str]) -> dict[str, float]:
        """Column ``column`` as positive weights for ``names`` (1 where empty).

        :raises ParameterError: unknown column, or a value that is not a number > 0.
        """
        self.check_column(column, '--fit-weight')
        weights = {}
        for name in names:
            text = (self.values.get(name, {}).get(column) or '').strip()
            try:
                value = float(text) if text else 1.0
            except ValueError:
                value = math.nan
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f'{self.source}: bag {name}: weight column {column!r} '
                                     f'holds {text!r}, not a number > 0')
            weights[name] = value
        return weights

    def check_column(self, column: str, option: str) -> None:
        """:raises ParameterError: ``column`` is not a metadata column."""
        if column not in self.columns:
            raise ParameterError(f'{option} {column!r} is not a column of {self.source} '
                                 f'(columns: {", ".join(self.columns) or "none"})')


def read_metadata(path: str | os.PathLike[str]) -> Metadata:
    """
    Read the metadata CSV (module docstring).

    :raises ParameterError: missing or unreadable file, no ``bag`` column, a repeated bag.
    """
    path = Path(path)
    try:
        with path.open(newline='', encoding='utf-8-sig') as stream:
            reader = csv.DictReader(stream)
            header = [h.strip() for h in (reader.fieldnames or [])]
            if KEY not in header:
                raise ParameterError(f'metadata {path}: no {KEY!r} column (the bag names of '
                                     f'transports.csv); header: {", ".join(header) or "empty"}')
            reader.fieldnames = header
            columns = tuple(h for h in header if h and h != KEY)
            values: dict[str, dict[str, str]] = {}
            for row in reader:
                name = (row.get(KEY) or '').strip()
                if not name:
                    continue
                if name in values:
                    raise ParameterError(f'metadata {path} line {reader.line_num}: bag '
                                         f'{name!r} is listed twice')
                values[name] = {c: (row.get(c) or '').strip() for c in columns}
    except OSError as err:
        raise ParameterError(f'metadata {path}: cannot read it ({err.strerror})') from None
    except (UnicodeDecodeError, csv.Error) as err:
        raise ParameterError(f'metadata {path}: not a CSV table ({err})') from None
    return Metadata(source=str(path), columns=columns, values=values)
