"""
The HTML pieces every page of the package (``report.html``, ``fleet.html``) writes a figure
with: escaping, the one rounding rule (:mod:`npts_ros.vibration.display`: 4 significant
digits), and a cell carrying its metrics.json key and full-precision value
(``data-key``/``data-value``), so a reader or a test can check the page against the JSON.
"""

from __future__ import annotations

import html
import math

from npts_ros.vibration.display import FIGURE_DIGITS


def escape(text: object) -> str:
    """``text`` escaped for HTML text and attribute values."""
    return html.escape(str(text), quote=True)


def fmt(value: object) -> str:
    """A value as shown: '—' for none/NaN, yes/no for booleans, floats to 4 digits."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return '—'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        return f'{value:.{FIGURE_DIGITS}g}'
    return str(value)


def cell(key: str, value: object, css: str = 'num', tag: str = 'td') -> str:
    """An element (``td`` or ``span``) holding one figure, with its key and full value."""
    full = 'null' if value is None else repr(value) if isinstance(value, float) else str(value)
    return (f'<{tag} class="{escape(css)}" data-key="{escape(key)}" '
            f'data-value="{escape(full)}">{escape(fmt(value))}</{tag}>')
