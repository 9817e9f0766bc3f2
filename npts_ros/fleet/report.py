"""
``fleet.html``: the archive at a glance, in the replay report's style (:mod:`npts_ros.report.
html`: inline CSS, the figure as a base64 PNG, no script, every number in a ``data-key`` /
``data-value`` cell).

Sections: the run (bags found, ok / partial / failed, reused, settings digest, exposure);
the distribution of the neonate's a_w (m/s^2) and VDV (m/s^1.75) across transports, overall
and per value of every metadata column (figure, and a table of count, median, 90th
percentile and maximum); the worst transports by neonate VDV, linked to their own reports
(``bags/<name>/report.html``, or ``metrics.json`` when plots were off); the bags that failed,
are partial or duplicate another (the same bytes, counted once), with their reasons; and,
after ``--fit``, the joint fit(s) with every bag's
residuals, the flagged ones highlighted.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np

from npts_ros.atomic import write_text_atomically
from npts_ros.fleet.jointfit import JointFit
from npts_ros.fleet.metadata import PREFIX
from npts_ros.report.html import _CSS, REPORT_HTML, _e, _fmt, _num, _table
from npts_ros.vibration.display import duration_text

FLEET_HTML = 'fleet.html'
#: The distribution's two figures: column, label with unit.
SHOWN = (('neonate_a_w_m_s2', 'neonate a_w (m/s²)'),
         ('neonate_vdv_m_s1_75', 'neonate VDV (m/s^1.75)'))
#: Worst transports listed.
WORST = 10


def write_fleet_report(out: Path, rows: Sequence[Mapping[str, Any]], *,
                       metadata_columns: Sequence[str] = (),
                       fits: Sequence[JointFit] = (), run: Mapping[str, Any]) -> Path:
    """Write ``OUT/fleet.html`` (module docstring); returns its path."""
    good = [r for r in rows if r.get('status') in ('ok', 'partial')]
    parts = [
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">',
        f'<title>NPTS fleet report</title><style>{_CSS}</style></head><body>',
        '<h1>NPTS fleet report: neonatal transport vibration across an archive</h1>',
        _run(rows, run), _distribution(good, metadata_columns),
        _worst(good, bool(run.get('plots'))),
        _failures(rows), _fits(fits), '</body></html>']
    return write_text_atomically(out / FLEET_HTML, '\n'.join(parts) + '\n')


def _run(rows: Sequence[Mapping[str, Any]], run: Mapping[str, Any]) -> str:
    counts = {s: sum(r.get('status') == s for r in rows)
              for s in ('ok', 'partial', 'failed', 'duplicate')}
    reused = sum(bool(r.get('reused')) for r in rows)
    items = [('archives', 'run.archives', ', '.join(map(str, run.get('archives', ())))),
             ('bags found', 'run.bags', len(rows)),
             ('ok', 'run.ok', counts['ok']), ('partial', 'run.partial', counts['partial']),
             ('failed', 'run.failed', counts['failed']),
             ('duplicates (the same bytes as another bag: counted once)', 'run.duplicate',
              counts['duplicate']),
             ('reused from an earlier run', 'run.reused', reused),
             ('engine', 'run.engine', run.get('engine')),
             ('params file', 'run.params', run.get('params') or 'defaults'),
             ('settings digest', 'run.settings_digest', run.get('settings_digest'))]
    body = ''.join(f'<tr><th>{_e(label)}</th>{_num(key, value)}</tr>'
                   for label, key, value in items)
    stated = run.get('exposure_s')
    judged = (f'a stated daily exposure of {duration_text(float(stated))}: every VDV(T) is '
              "extrapolated from its transport's recorded length"
              if isinstance(stated, (int, float)) and stated > 0 else
              'each transport as recorded (no --exposure: its own duration, no extrapolation)')
    full = repr(float(stated)) if isinstance(stated, (int, float)) else 'null'
    body += (f'<tr><th>zones judged for</th><td data-key="run.exposure_s" '
             f'data-value="{_e(full)}">{_e(judged)}</td></tr>')
    return f'<h2 id="run">The run</h2>{_table(body)}'


def _values(rows: Sequence[Mapping[str, Any]], column: str) -> np.ndarray:
    found = [r.get(column) for r in rows]
    return np.array([v for v in found if isinstance(v, (int, float)) and math.isfinite(v)],
                    dtype=float)


def _groups(rows: Sequence[Mapping[str, Any]],
            metadata_columns: Sequence[str]) -> list[tuple[str, str, list[Mapping[str, Any]]]]:
    """(column, value, rows) for all bags, then every value of every metadata column."""
    groups: list[tuple[str, str, list[Mapping[str, Any]]]] = [('all', 'all', list(rows))]
    for column in metadata_columns:
        values = sorted({str(r.get(PREFIX + column) or '—') for r in rows})
        groups += [(column, v, [r for r in rows if str(r.get(PREFIX + column) or '—') == v])
                   for v in values]
    return groups


def _distribution(rows: Sequence[Mapping[str, Any]], metadata_columns: Sequence[str]) -> str:
    groups = _groups(rows, metadata_columns)
    head = ['grouping', 'value', 'transports']
    for _, label in SHOWN:
        head += [f'{label} median', f'{label} p90', f'{label} max']
    head += ['a_w above zone', 'VDV above zone']
    body = []
    for column, value, members in groups:
        cells = [f'<td>{_e(column)}</td><td>{_e(value)}</td>',
                 _num(f'groups.{column}.{value}.count', len(members))]
        for key, _ in SHOWN:
            v = _values(members, key)
            for stat, number in (('median', np.median(v) if len(v) else None),
                                 ('p90', np.percentile(v, 90) if len(v) else None),
                                 ('max', np.max(v) if len(v) else None)):
                cells.append(_num(f'groups.{column}.{value}.{key}.{stat}',
                                  None if number is None else float(number)))
        for zone in ('neonate_rms_zone', 'neonate_vdv_zone'):
            cells.append(_num(f'groups.{column}.{value}.{zone}.above',
                              sum(m.get(zone) == 'above' for m in members)))
        body.append(f'<tr>{"".join(cells)}</tr>')
    figure = _figure(groups)
    return ('<h2 id="distribution">Neonate exposure across transports</h2>'
            f'{figure}{_table("".join(body), head)}'
            '<p class="note">One value per transport (the whole bag); zones: ISO 2631-1 Annex B '
            'caution zone for the exposure judged (see the run), an exposure index for the '
            'neonate (the guidance is for seated adults). Group by any column of --metadata.'
            '</p>')


def _figure(groups: Sequence[tuple[str, str, Sequence[Mapping[str, Any]]]]) -> str:
    import base64

    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, 1.2 + 0.35 * len(groups)), dpi=100)
    for i, (key, label) in enumerate(SHOWN):
        ax = fig.add_subplot(1, 2, i + 1)
        data = [_values(members, key) for _, _, members in groups]
        positions = np.arange(len(groups))[::-1]
        shown = [(d, p) for d, p in zip(data, positions) if len(d)]
        if shown:
            ax.boxplot([d for d, _ in shown], positions=[p for _, p in shown],
                       orientation='horizontal',
                       widths=0.6, showfliers=False)
            for d, p in shown:
                ax.plot(d, np.full(len(d), p), 'o', ms=3, alpha=0.6, color='tab:blue')
        ax.set_yticks(positions, [f'{c}: {v}' if c != 'all' else 'all'
                                  for c, v, _ in groups], fontsize='small',
                      parse_math=False)       # user text: '$' is a dollar, not mathtext
        ax.set_xlabel(label)
        ax.grid(True, axis='x', alpha=0.3)
    fig.suptitle('Neonate a_w and VDV per transport, by group')
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format='png')
    data = base64.b64encode(buffer.getvalue()).decode('ascii')
    return (f'<figure id="fig-distribution"><img alt="neonate a_w and VDV by group" '
            f'data-figure="distribution" src="data:image/png;base64,{data}"><figcaption>Box: '
            'quartiles and range of the transports of each group (dots: each transport); '
            'x axes in m/s² (a_w) and m/s^1.75 (VDV).</figcaption></figure>')


def _link(row: Mapping[str, Any], plots: bool) -> str:
    folder = f'bags/{quote(str(row["name"]))}'
    target = REPORT_HTML if plots else 'metrics.json'
    return f'<a href="{_e(folder)}/{target}">{_e(row["name"])}</a>'


def _worst(rows: Sequence[Mapping[str, Any]], plots: bool) -> str:
    ranked = sorted((r for r in rows if isinstance(r.get('neonate_vdv_m_s1_75'), float)),
                    key=lambda r: -r['neonate_vdv_m_s1_75'])[:WORST]
    head = ('transport', 'status', 'duration (s)', 'neonate a_w (m/s²)',
            'neonate VDV (m/s^1.75)', 'neonate MTVV (m/s²)', 'neonate crest factor',
            'a_w zone', 'VDV zone', 'events')
    body = []
    for r in ranked:
        key = f'worst.{r["name"]}'
        cells = [f'<td>{_link(r, plots)}</td>', _num(f'{key}.status', r.get('status'))]
        cells += [_num(f'{key}.{c}', r.get(c)) for c in (
            'duration_s', 'neonate_a_w_m_s2', 'neonate_vdv_m_s1_75', 'neonate_mtvv_m_s2',
            'neonate_crest_factor')]
        cells += [_num(f'{key}.{c}', r.get(c), str(r.get(c)))
                  for c in ('neonate_rms_zone', 'neonate_vdv_zone')]
        cells.append(_num(f'{key}.events', r.get('events')))
        body.append(f'<tr>{"".join(cells)}</tr>')
    table = _table(''.join(body), head) if body else '<p>No transport was analysed.</p>'
    return (f'<h2 id="worst">The {WORST} worst transports (neonate VDV)</h2>{table}'
            '<p class="note">Each name links to that transport\'s own replay report.</p>')


def _failures(rows: Sequence[Mapping[str, Any]]) -> str:
    bad = [r for r in rows if r.get('status') != 'ok']
    if not bad:
        return '<h2 id="failures">Failed, partial and duplicate bags</h2><p>None.</p>'
    body = ''.join(f'<tr><td>{_e(r["name"])}</td>'
                   f'{_num("failures." + str(r["name"]) + ".status", r.get("status"))}'
                   f'<td>{_e(r.get("reason") or "")}</td></tr>' for r in bad)
    return (f'<h2 id="failures">Failed, partial and duplicate bags</h2>'
            f'{_table(body, ("bag", "status", "reason"))}')


def _fits(fits: Sequence[JointFit]) -> str:
    if not fits:
        return ''
    out = ['<h2 id="fit">Joint fit across bags</h2>']
    for fit in fits:
        title = 'all bags' if fit.group is None else fit.group
        params = ''.join(
            f'<tr><th>{_e(n)}</th>{_num(f"fit.{title}.start.{n}", getattr(fit.start, n))}'
            f'{_num(f"fit.{title}.fitted.{n}", getattr(fit.fitted, n))}'
            f'{_num(f"fit.{title}.ratio.{n}", getattr(fit.fitted, n) / getattr(fit.start, n))}'
            '</tr>' for n in fit.free)
        head = ['bag', 'weight', 'band (Hz)', 'used', 'flagged', 'noise level (dB)',
                'residual r.m.s. (dB)'] + [f'{t} start → fitted (dB)' for t in fit.targets]
        body = []
        for b in fit.bags:
            key = f'fit.{title}.bags.{b.name}'
            css = ' class="above"' if b.flagged else ''
            cells = [f'<td>{_e(b.name)}</td>', _num(f'{key}.weight', b.weight),
                     f'<td>{_fmt(b.band_hz[0])}–{_fmt(b.band_hz[1])}</td>',
                     _num(f'{key}.used', b.used), _num(f'{key}.flagged', b.flagged),
                     _num(f'{key}.noise_db', b.noise_db), _num(f'{key}.rms_db', b.rms_db)]
            cells += [f'<td class="num">{_fmt(b.rms_db_start.get(t))} → '
                      f'{_fmt(b.rms_db_fitted.get(t))}</td>' for t in fit.targets]
            body.append(f'<tr{css}>{"".join(cells)}</tr>')
        excluded = ''.join(f'<li>{_e(n)}: {_e(reason)}</li>' for n, reason in fit.excluded.items())
        out.append(
            f'<h3>{_e(title)}: {len(fit.bags)} bags, {len(fit.flagged)} flagged</h3>'
            f'{_table(params, ("parameter (SI)", "start", "fitted", "fitted / start"))}'
            f'{_table("".join(body), head)}'
            + (f'<p>Not in the fit:</p><ul>{excluded}</ul>' if excluded else '')
            + f'<p class="note">{_e(fit.message)} ({fit.rounds} round(s)). A flagged bag '
            'does not fit the shared parameters: its residual exceeds twice its Welch noise '
            'level; it is left out of the final fit.</p>')
    return ''.join(out)
