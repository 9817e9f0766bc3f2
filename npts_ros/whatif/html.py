"""
``whatif.html``: one self-contained page comparing the variants.

Sections: what was compared (bags, baseline, deflection limit), the optimum when asked
(values, objective against the baseline, gain, flat ranges, bounds hit), the table of every
variant and bag sorted by gain (the neonate a_w change against the baseline, the largest
reduction first), then the figures: the neonate PSDs of the variants overlaid (per bag, the
first :data:`MAX_BAG_FIGURES`), the model's neonate heave transmissibility ``|H|`` per
variant, and the neonate a_w against each varied parameter. Units everywhere (SI), every
text HTML-escaped, images as base64 PNG ``data:`` URIs, no script and no link outside the
file. Every number of the table sits in an element with ``data-key``
(``row.<i>.<column>``, columns of :mod:`npts_ros.whatif.table`) and ``data-value`` (its
full value), shown with 4 significant digits.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from npts_ros.atomic import write_atomically
from npts_ros.whatif.optimisation import Optimum
from npts_ros.whatif.variants import BASELINE, Variant

WHATIF_HTML = 'whatif.html'
#: Bags whose PSD figure is drawn (the table has them all).
MAX_BAG_FIGURES = 4
#: Variants drawn in one figure (the baseline, the optimum and the best of the others).
MAX_CURVES = 12
_CSS = """
body{font-family:sans-serif;margin:1.5em auto;max-width:1200px;color:#222;line-height:1.35}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:1.6em}
table{border-collapse:collapse;margin:.5em 0;font-size:.85em}
td,th{border:1px solid #ccc;padding:.2em .45em;text-align:left;vertical-align:top}
th{background:#f2f2f2}td.num{text-align:right;font-variant-numeric:tabular-nums}
.better{background:#d8f0d8}.worse{background:#f6cccc}.note{color:#555;font-size:.9em}
.warn{color:#8a4b00}img{max-width:100%;border:1px solid #ddd;margin:.4em 0}
"""
#: Table columns shown: (column, heading with unit).
SHOWN = (('bag', 'bag'), ('variant', 'variant'),
         ('neonate_a_w_m_s2', 'neonate a_w (m/s²)'),
         ('neonate_a_w_change_pct', 'a_w change (%)'),
         ('neonate_vdv_m_s1_75', 'neonate VDV (m/s^1.75)'),
         ('neonate_vdv_change_pct', 'VDV change (%)'),
         ('neonate_mtvv_m_s2', 'neonate MTVV (m/s²)'),
         ('npts_a_w_m_s2', 'NPTS a_w (m/s²)'),
         ('peak_transmissibility', 'peak |H| neonate/floor (1)'),
         ('peak_transmissibility_hz', 'at (Hz)'),
         ('model_k_n_m', 'k (N/m)'), ('model_c_n_s_m', 'c (N s/m)'),
         ('model_m_kg', 'm (kg)'), ('mattress_damping_ratio', 'mattress ζ (1)'),
         ('static_deflection_mm', 'static deflection (mm)'),
         ('status', 'status'), ('reason', 'reason'))


def _e(text: object) -> str:
    return html.escape(str(text), quote=True)


def _fmt(value: object) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return '—'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


def _cell(key: str, value: object) -> str:
    full = 'null' if value is None else repr(value) if isinstance(value, float) else str(value)
    css = 'num' if isinstance(value, float) else ''
    if key.endswith('a_w_change_pct') and isinstance(value, float):
        css += ' better' if value < 0 else ' worse' if value > 0 else ''
    return (f'<td class="{css.strip()}" data-key="{_e(key)}" data-value="{_e(full)}">'
            f'{_e(_fmt(value))}</td>')


def sorted_rows(rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """Rows by gain: the largest neonate a_w reduction first, failed rows last."""
    def key(row: Mapping[str, Any]) -> tuple[int, float, str, str]:
        change = row.get('neonate_a_w_change_pct')
        ok = isinstance(change, float) and math.isfinite(change)
        return (0 if ok else 1, change if ok else 0.0, str(row['bag']), str(row['variant']))
    return sorted(rows, key=key)


def _table(rows: Sequence[Mapping[str, Any]]) -> str:
    head = ''.join(f'<th>{_e(h)}</th>' for _, h in SHOWN)
    body = []
    for i, row in enumerate(sorted_rows(rows)):
        body.append('<tr>' + ''.join(_cell(f'row.{i}.{c}', row.get(c)) for c, _ in SHOWN)
                    + '</tr>')
    return f'<table id="variants"><tr>{head}</tr>{"".join(body)}</table>'


def _optimum(optimum: Optimum) -> str:
    spec, unit = optimum.spec, optimum.unit
    lines = [f'<tr><th>objective</th><td>minimise {_e(spec.objective)} ({_e(unit)}) over '
             f'{_e(", ".join(spec.over))}, static deflection ≤ {spec.max_deflection_mm:g} mm'
             '</td></tr>']
    for name, value in optimum.values.items():
        low, high = optimum.searched_bounds[name]
        flat_low, flat_high = optimum.flat[name]
        where = optimum.on_bound.get(name, 'inside the bounds')
        lines.append(
            f'<tr><th>{_e(name)} ({_e(_unit(name))})</th><td><span '
            f'data-key="optimum.{_e(name)}" data-value="{value!r}">{_fmt(value)}</span> '
            f'(searched {low:.6g} to {high:.6g}; '
            f'{_e(where)}); within 1 % of the optimum from '
            f'<span data-key="optimum.flat.{_e(name)}.low" data-value="{flat_low!r}">'
            f'{_fmt(flat_low)}</span> to <span data-key="optimum.flat.{_e(name)}.high" '
            f'data-value="{flat_high!r}">{_fmt(flat_high)}</span></td></tr>')
    lines.append(f'<tr><th>{_e(spec.objective)} ({_e(unit)})</th><td><span '
                 f'data-key="optimum.objective" data-value="{optimum.objective_value!r}">'
                 f'{_fmt(optimum.objective_value)}</span> against the baseline\'s <span '
                 f'data-key="optimum.baseline" data-value="{optimum.baseline_value!r}">'
                 f'{_fmt(optimum.baseline_value)}</span>: <span data-key="optimum.gain_pct" '
                 f'data-value="{optimum.gain_pct!r}">{_fmt(optimum.gain_pct)}</span> % less '
                 f'({optimum.evaluations} evaluations)</td></tr>')
    return f'<h2>Optimum</h2><table id="optimum">{"".join(lines)}</table>'


def _png(fig: Any) -> str:
    buffer = io.BytesIO()
    fig.savefig(buffer, format='png')
    return base64.b64encode(buffer.getvalue()).decode('ascii')


def _img(key: str, alt: str, data: str, caption: str) -> str:
    return (f'<figure><img alt="{_e(alt)}" data-figure="{_e(key)}" '
            f'src="data:image/png;base64,{data}"><figcaption class="note">{_e(caption)}'
            '</figcaption></figure>')


def _shown_variants(rows: Sequence[Mapping[str, Any]], variants: Sequence[Variant]
                    ) -> list[str]:
    """Baseline, optimum, then the best others: at most :data:`MAX_CURVES` names."""
    names = [v.name for v in variants]
    best = [str(r['variant']) for r in sorted_rows(rows) if r['status'] != 'failed']
    chosen = [n for n in (BASELINE, 'optimum') if n in names]
    for name in best:
        if len(chosen) >= MAX_CURVES:
            break
        if name not in chosen:
            chosen.append(name)
    return chosen


def _figures(rows: Sequence[Mapping[str, Any]], records: Mapping[tuple[str, str], Any],
             variants: Sequence[Variant]) -> str:
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure

    shown = _shown_variants(rows, variants)
    bags = list(dict.fromkeys(str(r['bag']) for r in rows))
    parts = []
    for i, bag in enumerate(bags[:MAX_BAG_FIGURES]):
        fig = Figure(figsize=(9.0, 4.2), dpi=90)
        ax = fig.add_subplot(1, 1, 1)
        drawn = 0
        for name in shown:
            record = records.get((bag, name))
            if record and record.get('neonate_psd'):
                ax.semilogy(record['psd_f_hz'], record['neonate_psd'], label=name,
                            lw=2.0 if name == BASELINE else 1.0)
                drawn += 1
        if not drawn:
            continue
        ax.set_xlim(0, min(40.0, max(record['psd_f_hz']) if record else 40.0))
        ax.set_xlabel('frequency (Hz)')
        ax.set_ylabel('neonate vertical PSD ((m/s²)²/Hz)')
        ax.set_title(f'Neonate PSD per variant: {bag}', fontsize='medium')
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize='x-small', ncol=2)
        fig.tight_layout()
        parts.append(_img(f'psd-{i}', f'neonate PSD per variant, {bag}', _png(fig),
                          'Welch PSD of the predicted neonate vertical acceleration on this '
                          "bag (the replay's settings), (m/s²)²/Hz against Hz."))
    fig = Figure(figsize=(9.0, 4.2), dpi=90)
    ax = fig.add_subplot(1, 1, 1)
    for name in shown:
        record = next((records[b, name] for b in bags if (b, name) in records), None)
        if record:
            ax.loglog(record['transmissibility_f_hz'], record['neonate_transmissibility'],
                      label=name, lw=2.0 if name == BASELINE else 1.0)
    ax.set_xlabel('frequency (Hz)')
    ax.set_ylabel('|H| neonate / floor vertical (1)')
    ax.set_title("Model's neonate heave transmissibility per variant", fontsize='medium')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize='x-small', ncol=2)
    fig.tight_layout()
    parts.append(_img('transmissibility', 'neonate transmissibility per variant', _png(fig),
                      'Magnitude of the frequency response of the linear model (paper Eq. 31) '
                      'from floor vertical to neonate vertical acceleration, dimensionless.'))
    varied = sorted({k for v in variants if v.source == 'vary' for k in v.changes})
    for name in varied:
        points = [(float(r[_column(name)]), float(r['neonate_a_w_m_s2']), str(r['bag']))
                  for r in rows if r['status'] != 'failed' and _column(name) in r
                  and isinstance(r.get('neonate_a_w_m_s2'), float)
                  and isinstance(r.get(_column(name)), float)]
        if not points:
            continue
        fig = Figure(figsize=(6.5, 3.8), dpi=90)
        ax = fig.add_subplot(1, 1, 1)
        for bag in bags:
            mine = sorted((x, y) for x, y, b in points if b == bag)
            ax.plot([x for x, _ in mine], [y for _, y in mine], 'o', ms=4, label=bag)
        unit = _unit(name)
        ax.set_xlabel(f'{name} ({unit})')
        ax.set_ylabel('neonate a_w (m/s²)')
        ax.set_title(f'Neonate a_w against {name}', fontsize='medium')
        ax.grid(True, alpha=0.3)
        if len(bags) <= 8:
            ax.legend(fontsize='x-small')
        fig.tight_layout()
        parts.append(_img(f'aw-{name}', f'neonate a_w against {name}', _png(fig),
                          f'Each dot a variant on a bag (the other varied settings at each of '
                          f'their values); x: {name} in {unit}, y: neonate a_w in m/s².'))
    return '<h2>Figures</h2>' + ''.join(parts)


def _column(name: str) -> str:
    from npts_ros.whatif.table import model_column
    symbol = name.removeprefix('model.')
    try:
        return model_column(symbol)
    except KeyError:
        return name


def _unit(name: str) -> str:
    from npts_ros.physics.params import PARAMETER_INFO
    return PARAMETER_INFO.get(name.removeprefix('model.'), ('',))[0] or '-'


def render_whatif(rows: Sequence[Mapping[str, Any]], records: Mapping[tuple[str, str], Any],
                  variants: Sequence[Variant], *, optimum: Optimum | None,
                  warnings: Sequence[str], deflection_limit_mm: float) -> str:
    """The page (module docstring)."""
    bags = list(dict.fromkeys(str(r['bag']) for r in rows))
    baseline = next(v for v in variants if v.name == BASELINE)
    described = ''.join(
        f'<tr><td>{_e(v.name)}</td><td>{_e(v.source)}</td><td>'
        f'{_e(json.dumps(dict(v.changes), sort_keys=True, default=str))}</td></tr>'
        for v in variants)
    parts = [
        f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>What-if: '
        f'{len(variants)} variants on {len(bags)} bags</title><style>{_CSS}</style></head>'
        '<body><h1>Mitigation what-if</h1>',
        f'<p>{len(variants)} variants of the model on the recorded floor motion of '
        f'{len(bags)} bag(s): {_e(", ".join(bags))}. Baseline: {_e(baseline.source)} '
        f'({_e(baseline.settings.source)}). Each variant\'s figures are those a replay with '
        'its params file gives (ISO 2631-1 Wk, vertical; a_w and MTVV in m/s², VDV in '
        'm/s^1.75). A variant is flagged when the mattress\'s static deflection under the '
        f'neonate, m g / k, exceeds {deflection_limit_mm:g} mm (beyond the linear model).</p>',
    ]
    if warnings:
        parts.append('<h2>Warnings</h2><ul>' + ''.join(f'<li class="warn">{_e(w)}</li>'
                                                        for w in warnings) + '</ul>')
    if optimum is not None:
        parts.append(_optimum(optimum))
    parts.append('<h2>Variants by gain</h2><p class="note">Sorted by the change of the '
                 'neonate a_w against the baseline on the same bag (negative: less '
                 'exposure).</p>' + _table(rows))
    parts.append(_figures(rows, records, variants))
    parts.append('<h2>Variants</h2><table><tr><th>name</th><th>source</th><th>changes '
                 '(SI)</th></tr>' + described + '</table></body></html>')
    return '\n'.join(parts)


def write_whatif_html(out: Path, rows: Sequence[Mapping[str, Any]],
                      records: Mapping[tuple[str, str], Any], variants: Sequence[Variant], *,
                      optimum: Optimum | None, warnings: Sequence[str],
                      deflection_limit_mm: float) -> Path:
    """Write ``out/whatif.html``; returns its path."""
    text = render_whatif(rows, records, variants, optimum=optimum, warnings=warnings,
                         deflection_limit_mm=deflection_limit_mm)
    return write_atomically(out / WHATIF_HTML, lambda path: path.write_text(text,
                                                                        encoding='utf-8'))
