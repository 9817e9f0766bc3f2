"""
How every view (``report.html``, ``watch``, ``fleet.html``, the node's status messages,
``replay``'s summary) writes a figure and a duration: one rounding rule.

:func:`figure_text`: 4 significant digits (``1.225``, ``38.04``, ``2.88e+04`` never: a
duration goes through :func:`duration_text`); :func:`duration_text`: seconds below 2 min,
minutes below 1 h, hours above (``60 s``, ``10 min``, ``8 h``), 3 significant digits.
"""

from __future__ import annotations

import math

#: Significant digits of every figure shown.
FIGURE_DIGITS = 4


def figure_text(value: object, unit: str = '', *, missing: str = '-') -> str:
    """``value`` with :data:`FIGURE_DIGITS` significant digits and its unit; ``missing``
    for None, NaN or text that is no number (text is returned as is)."""
    if value is None:
        return missing
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return str(value) or missing
    if not math.isfinite(number):
        return missing
    return f'{number:.{FIGURE_DIGITS}g}' + (f' {unit}' if unit else '')


def duration_text(seconds: float) -> str:
    """A duration, s, as ``'60 s'``, ``'12.5 min'`` or ``'8 h'`` (3 significant digits)."""
    if not math.isfinite(seconds):
        return '-'
    if seconds < 120.0:
        return f'{seconds:.3g} s'
    if seconds < 3600.0:
        return f'{seconds / 60.0:.3g} min'
    return f'{seconds / 3600.0:.3g} h'


def bounds_text(bounds: object, unit: str = '') -> str:
    """A (lower, upper) pair as ``'1.225-2.449 m/s^2'`` (each :func:`figure_text`)."""
    try:
        lower, upper = bounds  # type: ignore[misc]
    except (TypeError, ValueError):
        return '-'
    return f'{figure_text(lower)}-{figure_text(upper)}' + (f' {unit}' if unit else '')
