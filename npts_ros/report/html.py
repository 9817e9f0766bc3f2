"""
``report.html``: one self-contained page of a replay's ``metrics.json`` and its figures.

:func:`render_report` turns the metrics document (plain JSON values,
:meth:`~npts_ros.report.metrics.ReplayMetrics.to_json`) and PNG figures into a single HTML
file: inline CSS, images as base64 ``data:`` URIs, no script, no link to anything outside
the file, so it opens offline and can be mailed as is. Sections: the verdict box
(:mod:`npts_ros.report.verdict`: the neonate's figures, the zone for the exposure judged, a
sentence to repeat, what the figures are, the warnings that change the reading), the
ISO 2631-1 table per channel (a_w, MTVV, VDV, crest factor; the 6.3 checks as ratios and
yes/no; the Annex B caution zones, labelled as exposure indices for the neonate, every
extrapolated VDV labelled so), the model validation, the figures, the discrete events, what
was analysed (bag, topics, duration, rate; the data-quality tables collapsed), the settings
and model parameters (the settings collapsed), warnings and notes.

Every number shown sits in an element with ``data-key`` (its path in metrics.json, dots
between keys, or a derived name such as ``iso.neonate.mtvv_ratio``) and ``data-value`` (the
full-precision value, ``repr``), and is displayed with 4 significant digits, so a reader
(or a test) can check the page against the JSON. Units: SI, as in metrics.json ``units``.
"""

from __future__ import annotations

import base64
import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from npts_ros.atomic import write_text_atomically
from npts_ros.physics.params import ASSUMED_SYMBOLS
from npts_ros.report.cells import cell, escape, fmt
from npts_ros.report.verdict import verdict_section
from npts_ros.vibration.display import bounds_text, duration_text
from npts_ros.vibration.guidance import CREST_FACTOR_LIMIT, MTVV_RATIO_LIMIT, VDV_RATIO_LIMIT

#: File name in the output folder.
REPORT_HTML = 'report.html'
CHANNELS = ('floor', 'npts', 'neonate')
_CHANNEL_TITLES = {'floor': 'floor (input)', 'npts': 'NPTS (incubator)',
                   'neonate': 'neonate'}

_CSS = """
body{font-family:sans-serif;margin:1.5em auto;max-width:1100px;color:#222;line-height:1.35}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:1.6em}
table{border-collapse:collapse;margin:.5em 0;font-size:.9em}
td,th{border:1px solid #ccc;padding:.2em .5em;text-align:left;vertical-align:top}
th{background:#f2f2f2}td.num{text-align:right;font-variant-numeric:tabular-nums}
.below{background:#d8f0d8}.caution{background:#fbe8b8}.above{background:#f6cccc}
.exceeds{background:#f6cccc;font-weight:bold}.note{color:#555;font-size:.9em}
.warn{color:#8a4b00}img{max-width:100%;border:1px solid #ddd;margin:.4em 0}
figure{margin:1em 0}figcaption{font-size:.9em;color:#444}
.verdict{display:flex;gap:1.2em;border:3px solid #888;border-radius:6px;padding:.6em 1em;
margin:.6em 0}.verdict h2{margin-top:0;border:none}.verdict .figs{flex:1 1 58%}
.verdict .warns{flex:1 1 42%;font-size:.88em;color:#8a4b00}.verdict .warns h3{margin:.2em 0}
.verdict ul{padding-left:1.1em;margin:.2em 0}.verdict .say{font-size:1.05em;margin:.3em 0}
.verdict td.big{font-size:1.2em;font-weight:bold}.zone-below{border-color:#4a9a4a}
.zone-caution{border-color:#d9a400}.zone-above{border-color:#c03030}
.zone.below{background:#d8f0d8}.zone.caution{background:#fbe8b8}.zone.above{background:#f6cccc}
.verdict .ok{color:#2d6b2d}details{margin:.8em 0}summary{cursor:pointer;font-weight:bold}
"""


@dataclasses.dataclass(frozen=True)
class Figure:
    """A PNG figure of the report: ``key`` (its id), title, caption and the PNG bytes."""

    key: str
    title: str
    caption: str
    png: bytes


_e = escape
_fmt = fmt


def _num(key: str, value: object, css: str = 'num') -> str:
    """A table cell holding one figure, with its key and full value."""
    return cell(key, value, css)


def _rows(prefix: str, values: Mapping[str, Any], units: Mapping[str, Any]) -> str:
    """Two-column rows of the scalar entries of ``values`` (nested mappings flattened)."""
    out = []
    for name, value in values.items():
        if isinstance(value, Mapping):
            out.append(_rows(f'{prefix}.{name}', value, units))
            continue
        if isinstance(value, list):
            value = ', '.join(_fmt(v) for v in value)
        unit = units.get(name)
        label = f'{name} ({unit})' if isinstance(unit, str) else name
        out.append(f'<tr><th>{_e(label)}</th>{_num(f"{prefix}.{name}", value)}</tr>')
    return ''.join(out)


def _table(body: str, head: Sequence[str] = ()) -> str:
    header = ''.join(f'<th>{_e(h)}</th>' for h in head)
    return f'<table>{f"<tr>{header}</tr>" if head else ""}{body}</table>'


def _ratio(a: object, b: object) -> float | None:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and b:
        return float(a) / float(b)
    return None


def _analysed(doc: Mapping[str, Any]) -> str:
    given = doc['input']
    units = doc.get('units', {})
    rows = [
        ('bag', 'input.bag', given['bag']), ('storage', 'input.storage', given['storage']),
        ('floor IMU topic', 'input.floor_topic', given['floor_topic']),
        ('measured topics', 'input.measured_topics',
         ', '.join(f'{k}: {v}' for k, v in given['measured_topics'].items()) or 'none'),
        ('duration (s)', 'duration_s', doc['duration_s']),
        ('sample rate (Hz)', 'sample_rate_hz', doc['sample_rate_hz']),
        ('predictions', 'samples', doc['samples']),
        ('samples skipped', 'skipped_samples', doc['skipped_samples']),
        ('implausible samples', 'implausible_samples', doc['implausible_samples']),
        ('sample times', 'time_source.used', doc['time_source']['used']),
        ('mounting', 'mounting.mode', doc['mounting']['mode']),
        ('gravity from up after mounting (deg)', 'mounting.gravity_from_up_deg',
         doc['mounting']['gravity_from_up_deg']),
        ('report complete', 'complete', doc['complete']),
    ]
    body = ''.join(f'<tr><th>{_e(label)}</th>{_num(key, value)}</tr>'
                   for label, key, value in rows)
    health = {k: v for k, v in doc['health'].items() if k != 'stamps'}
    return (f'<h2 id="analysed">What was analysed</h2>{_table(body)}'
            '<details id="data-quality"><summary>Data quality: the input stage (sample '
            'clock) and the input health</summary>'
            '<h3>The input stage (sample clock)</h3>'
            f'{_table(_rows("input_stage", doc["input_stage"], units))}'
            f'<h3>Input health</h3>{_table(_rows("health", health, units))}</details>')


def _iso(doc: Mapping[str, Any]) -> str:
    exposure = doc['exposure_indices']
    record = duration_text(float(exposure.get('record_s') or doc['duration_s']))
    hours = duration_text(float(exposure['exposure_s']))
    extrapolated = bool(exposure.get('extrapolated', True))
    vdv_head = (f'VDV({hours}) extrapolated from {record} (m/s^1.75)' if extrapolated
                else f'VDV as recorded, {record} (m/s^1.75)')
    head = ('channel', 'a_w (m/s²)', 'MTVV (m/s²)', 'VDV (m/s^1.75)', 'crest factor',
            'peak (m/s²)', 'PSD peak (Hz)', 'MTVV/a_w', 'VDV/(a_w T^¼)',
            f'CF > {CREST_FACTOR_LIMIT:g}', f'MTVV/a_w > {MTVV_RATIO_LIMIT:g}',
            f'VDV/(a_w T^¼) > {VDV_RATIO_LIMIT:g}', f'a_w zone ({hours})', vdv_head,
            'VDV zone')
    body = []
    for channel in CHANNELS:
        m = doc[channel]
        g = exposure.get(channel) or {}
        a_w, duration = m.get('a_w'), m.get('duration_s')
        scaled = (a_w * duration ** 0.25 if isinstance(a_w, float) and duration else None)
        mtvv_ratio, vdv_ratio = _ratio(m.get('mtvv'), a_w), _ratio(m.get('vdv'), scaled)
        crest = m.get('crest_factor')
        cells = [_num(f'{channel}.{k}', m.get(k))
                 for k in ('a_w', 'mtvv', 'vdv', 'crest_factor', 'peak', 'psd_peak_hz')]
        cells += [_num(f'iso.{channel}.mtvv_ratio', mtvv_ratio),
                  _num(f'iso.{channel}.vdv_ratio', vdv_ratio)]
        for name, value, limit in (('crest_factor_over', crest, CREST_FACTOR_LIMIT),
                                   ('mtvv_ratio_over', mtvv_ratio, MTVV_RATIO_LIMIT),
                                   ('vdv_ratio_over', vdv_ratio, VDV_RATIO_LIMIT)):
            over = None if not isinstance(value, (int, float)) else bool(value > limit)
            cells.append(_num(f'iso.{channel}.{name}', over, 'exceeds' if over else ''))
        rms_zone, vdv_zone = g.get('rms_zone'), g.get('vdv_zone')
        cells += [_num(f'exposure_indices.{channel}.rms_zone', rms_zone, str(rms_zone)),
                  _num(f'exposure_indices.{channel}.vdv_daily', g.get('vdv_daily')),
                  _num(f'exposure_indices.{channel}.vdv_zone', vdv_zone, str(vdv_zone))]
        title = _CHANNEL_TITLES[channel] + (' — exposure index' if channel == 'neonate' else '')
        body.append(f'<tr><th>{_e(title)}</th>{"".join(cells)}</tr>')
    neonate = exposure.get('neonate') or {}
    basis = ('the stated daily exposure' if exposure.get('basis') == 'stated'
             else 'the transport as recorded (no --exposure given)')
    return (
        '<h2 id="iso">ISO 2631-1 figures (Wk, vertical)</h2>'
        f'{_table("".join(body), head)}'
        '<p class="note">Checks of ISO 2631-1 6.3: where one says yes (highlighted) the '
        'basic r.m.s. method may underestimate shocks; MTVV and VDV should be used. T is the '
        f'duration the figures cover ({_e(record)}). Caution zone (Annex B, Figure B.1) for '
        f'{_e(basis)}, {_e(hours)}: a_w {_e(bounds_text(neonate.get("rms_bounds"), "m/s²"))}'
        f', VDV {_e(bounds_text(neonate.get("vdv_bounds"), "m/s^1.75"))}.'
        + (f' VDV({_e(hours)}) = VDV (T_exposure / T)^¼ is extrapolated from the {_e(record)}'
           ' recorded (taken as representative), not measured.' if extrapolated else '')
        + f'</p><p class="note"><b>Exposure index for the neonate:</b> {_e(exposure["note"])}'
        '</p>')


def _clock_offsets(found: Mapping[str, Any]) -> str:
    """Each measured IMU's clock offset against the floor IMU's (``clock_offsets``)."""
    clocks = found.get('clock_offsets') or {}
    if not clocks:
        return ''
    head = ('measured IMU', 'setting', 'estimated offset (s)', 'standard error (s)',
            'applied (s)', 'refused stamps', 'warning')
    body = []
    for source, clock in clocks.items():
        est = clock['estimate'] or {}
        key = f'validation.clock_offsets.{source}'
        refused = ', '.join(f'{n} {r}' for r, n in clock['refused'].items()) or 'none'
        body.append(f'<tr><th>{_e(found["topics"].get(source, source))}</th>'
                    f'<td>{_e(str(clock["setting"]))}</td>'
                    f'{_num(f"{key}.estimate.offset_s", est.get("offset_s"))}'
                    f'{_num(f"{key}.estimate.std_s", est.get("std_s"))}'
                    f'{_num(f"{key}.applied_s", clock["applied_s"])}'
                    f'<td>{_e(refused)}</td>'
                    f'<td class="{"warn" if clock["warning"] else ""}">'
                    f'{_e(clock["warning"] or "")}</td></tr>')
    return (f'<h3>Clock offsets against the floor IMU</h3>{_table("".join(body), head)}'
            f'<p class="note">{_e(next(iter(clocks.values()))["note"])}; a WARN beyond '
            f'{_e(_fmt(found.get("offset_warn_s", 0.0) * 1e3))} ms left uncompensated.</p>')


def _validation(doc: Mapping[str, Any]) -> str:
    """The model validation (metrics.json ``validation``): a row per channel and band."""
    found = doc.get('validation')
    if not found:
        return ''
    head = ('channel', 'band (Hz)', 'error now (dB)', 'median error (dB)', 'coherence now',
            'median coherence', 'judged (fraction)', 'mismatched (s)', 'longest mismatch (s)',
            'warned')
    body = []
    for channel, entry in found['channels'].items():
        for i, band in enumerate(entry['bands']):
            key = f'validation.channels.{channel}.bands.{i}'
            cells = [_num(f'{key}.{k}', band[k]) for k in (
                'error_db', 'median_error_db', 'coherence', 'median_coherence',
                'judged_fraction', 'mismatch_s', 'longest_mismatch_s')]
            cells.append(_num(f'{key}.warned', band['warned'],
                              'num exceeds' if band['warned'] else 'num'))
            lo, hi = band['band_hz']
            body.append(f'<tr><th>{_e(channel)} ({_e(entry["unit"])})</th>'
                        f'<td>{_e(_fmt(lo))}-{_e(_fmt(hi))}</td>{"".join(cells)}</tr>')
    warnings = ''.join(f'<li class="warn">at {_e(_fmt(w["time_s"]))} s: {_e(w["text"])}</li>'
                       for w in found['warnings'])
    return ('<h2 id="validation">Model validation: measured against the open-loop model</h2>'
            f'{_table("".join(body), head)}{_clock_offsets(found)}'
            f'<ul>{warnings or "<li>the model fits: no band mismatched for long</li>"}</ul>'
            f'<p class="note">{_e(found["note"])}. Thresholds: '
            f'{_e(_fmt(found["db_threshold"]))} dB, coherence '
            f'{_e(_fmt(found["coherence_min"]))}, for {_e(_fmt(found["warn_after_s"]))} s. '
            'The NPTS IMU shows errors of the stretcher interface (K1, K2, C1, C2); a wrong '
            'mattress (k, c) only shows on a neonate / manikin IMU.</p>')


def _figures(figures: Sequence[Figure]) -> str:
    out = ['<h2 id="figures">Figures</h2>']
    for fig in figures:
        data = base64.b64encode(fig.png).decode('ascii')
        out.append(f'<figure id="fig-{_e(fig.key)}"><h3>{_e(fig.title)}</h3>'
                   f'<img alt="{_e(fig.title)}" data-figure="{_e(fig.key)}" '
                   f'src="data:image/png;base64,{data}">'
                   f'<figcaption>{_e(fig.caption)}</figcaption></figure>')
    return ''.join(out)


def _events(doc: Mapping[str, Any]) -> str:
    found = doc.get('discrete_events')
    if not found:
        return '<h2 id="events">Events</h2><p>No event search in this report.</p>'
    head = ('#', 'kind', 'channel', 'time from start (s)', 'peak time (s)', 'peak (m/s²)',
            'threshold (m/s²)', 'duration (s)')
    body = []
    for i, event in enumerate(found['events']):
        cells = [_num(f'discrete_events.events.{i}.{k}', event[k])
                 for k in ('kind', 'channel', 'time_s', 'peak_time_s', 'peak', 'threshold',
                           'duration_s')]
        body.append(f'<tr><td>{i + 1}</td>{"".join(cells)}</tr>')
    settings = ', '.join(f'{k} {_fmt(v)}' for k, v in found['settings'].items())
    total = (f'<p><span data-key="discrete_events.total" data-value="{found["total"]}">'
             f'{found["total"]}</span> events found; the latest {len(found["events"])} '
             f'listed.</p>')
    table = _table(''.join(body), head) if body else '<p>No shock or transient found.</p>'
    return (f'<h2 id="events">Events: shocks and transients</h2>{total}{table}'
            f'<p class="note">{_e(found["note"])}. Settings: {_e(settings)}.</p>')


def _settings(doc: Mapping[str, Any]) -> str:
    units = doc.get('units', {})
    params = _rows('parameters', doc['parameters'], units.get('parameters', {}))
    model = _rows('model', doc['model'], units)
    settings = _rows('settings', doc['settings'], {})
    assumed = [name for name in ASSUMED_SYMBOLS if name in doc['parameters']]
    note = (f'<p class="note">{_e(", ".join(assumed))}: ASSUMED values of the 3-D model '
            f'kinds (no published values; docs/model3d.md), not used by the pitch model '
            f'of this run.</p>' if assumed else '')
    return (f'<h2 id="settings">Model parameters and settings</h2>'
            f'<h3>Model parameters (SI)</h3>{_table(params)}{note}'
            f'<h3>Model</h3>{_table(model)}'
            '<details id="settings-used"><summary>Settings used (params-file names)</summary>'
            f'{_table(settings)}</details>')


def _notes(doc: Mapping[str, Any]) -> str:
    warnings = ''.join(f'<li class="warn">{_e(w)}</li>' for w in doc.get('warnings', ()))
    notes = ''.join(f'<li>{_e(n)}</li>' for n in doc.get('events', ()))
    return (f'<h2 id="notes">Warnings and estimator notes</h2>'
            f'<ul>{warnings or "<li>no warning</li>"}</ul><ul>{notes}</ul>')


def render_report(document: Mapping[str, Any], figures: Sequence[Figure], *,
                  title: str = 'NPTS neonatal transport vibration report') -> str:
    """The whole page (module docstring) as a string."""
    bag = Path(str(document['input']['bag'])).name
    duration = duration_text(float(document['duration_s']))
    complete = '' if document.get('complete', True) else (
        '<p class="warn"><b>Partial report:</b> it covers only part of the bag (see the '
        'warnings).</p>')
    parts = [
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">',
        f'<title>{_e(title)}: {_e(bag)}</title><style>{_CSS}</style></head><body>',
        f'<h1>{_e(title)}</h1><p>Bag <b>{_e(bag)}</b>, floor IMU '
        f'{_e(document["input"]["floor_topic"])}, {_e(duration)} recorded; schema '
        f'{_e(document["schema"])}.</p>',
        complete, verdict_section(document), _iso(document), _validation(document),
        _figures(figures), _events(document), _analysed(document), _settings(document),
        _notes(document), '</body></html>',
    ]
    return '\n'.join(parts) + '\n'


def write_report(path: str | Path, document: Mapping[str, Any],
                 figures: Sequence[Figure]) -> Path:
    """Write :func:`render_report` to ``path`` (UTF-8, atomically); returns the path."""
    return write_text_atomically(path, render_report(document, figures))
