"""
``metrics.json``: the offline report's document, written as strict JSON.

:func:`write_json` writes a document with NaN/inf as ``null`` (strict JSON), through a
temporary file so a reader never sees half a file; :func:`json_ready` converts numpy values.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np


def json_ready(value: object) -> object:
    """``value`` with numpy scalars/arrays as Python ones, tuples as lists, NaN/inf as None."""
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.generic):
        return json_ready(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def write_json(path: str | os.PathLike[str], document: Mapping[str, object]) -> Path:
    """Write ``document`` as indented JSON (strict: no NaN), via a temporary file."""
    path = Path(path)
    text = json.dumps(json_ready(document), indent=2, allow_nan=False)
    temporary = path.with_name(path.name + '.tmp')
    temporary.write_text(text + '\n', encoding='utf-8')
    temporary.replace(path)
    return path
