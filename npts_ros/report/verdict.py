"""
The verdict box that opens ``report.html``: the answer first, for the clinician.

:func:`verdict_section` shows, from the metrics document alone: the neonate's predicted
ISO 2631-1 figures (Wk, vertical: a_w and MTVV in m/s^2, VDV in m/s^1.75), the Annex B zone
for the exposure judged (the transport as recorded, or a stated daily total, then both), a
sentence a clinician can repeat (:func:`verdict_sentence`), what the figures are (a model
prediction and an exposure index; the model, where its parameters come from, its surge
moment), and beside them the warnings that change the reading (:func:`reading_warnings`:
sample rate, mounting, gaps, synthetic data, a model validation that says the model does
not fit, an exposure outside Figure B.1, shocks the r.m.s. method underestimates). Every
figure carries its metrics.json key (:func:`npts_ros.report.cells.cell`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from npts_ros.report.cells import cell, escape
from npts_ros.vibration.display import bounds_text, duration_text, figure_text

_ORDER = {'below': 0, 'caution': 1, 'above': 2}
_PHRASE = {'below': 'below', 'caution': 'within', 'above': 'above', None: 'not judged against'}
_SOURCES = {'paper': "the paper's (Tables I and III)", 'fitted': 'fitted to measurements (fit)',
            'assumed': 'assumed: given in a params file, neither the paper\'s nor fitted'}


def worst_zone(guidance: Mapping[str, Any]) -> str | None:
    """The worse of the r.m.s. and VDV zones ('below' < 'caution' < 'above'), or None."""
    zones = [z for z in (guidance.get('rms_zone'), guidance.get('vdv_zone')) if z in _ORDER]
    return max(zones, key=_ORDER.__getitem__) if zones else None


def _judged(guidance: Mapping[str, Any]) -> str:
    zone = worst_zone(guidance)
    return (f'{_PHRASE[zone]} the ISO 2631-1 health guidance caution zone for '
            f'{duration_text(float(guidance["exposure_s"]))}')


def verdict_sentence(doc: Mapping[str, Any]) -> str:
    """One sentence a clinician can repeat: the neonate's zone for the exposure judged."""
    exposure = doc['exposure_indices']
    neonate = exposure.get('neonate')
    if not neonate:
        return 'No neonate figures: too few predictions to judge the transport.'
    record = duration_text(float(exposure.get('record_s') or doc['duration_s']))
    figures = (f'a_w {figure_text(doc["neonate"]["a_w"], "m/s²")}, VDV '
               f'{figure_text(doc["neonate"]["vdv"], "m/s^1.75")}')
    tail = ('. These are model predictions and exposure indices for comparison, not a '
            'health verdict.')
    if exposure.get('basis') != 'stated':
        return (f'Over the {record} recorded, the vibration the model predicts for the neonate '
                f'({figures}) was {_judged(neonate)}{tail}')
    hours = duration_text(float(exposure['exposure_s']))
    sentence = (f'For a stated daily exposure of {hours}, the vibration the model predicts '
                f'for the neonate (a_w {figure_text(doc["neonate"]["a_w"], "m/s²")}, '
                f'VDV({hours}) {figure_text(neonate.get("vdv_daily"), "m/s^1.75")}, '
                f'extrapolated from the {record} recorded) is {_judged(neonate)}')
    recorded = (exposure.get('as_recorded') or {}).get('neonate')
    if recorded:
        sentence += f'; the transport as recorded ({figures}) was {_judged(recorded)}'
    return sentence + tail


def reading_warnings(doc: Mapping[str, Any]) -> list[str]:
    """The warnings that change how the verdict reads, most important first (plain text)."""
    out: list[str] = []
    synthetic = doc['input'].get('synthetic') or {}
    if synthetic:
        out.append('Synthetic data: this bag says its IMUs are synthetic ('
                   f'{synthetic.get("synthetic_note", "written by npts_ros synth")}). Its '
                   '"measured" IMUs are the model plus noise, so their agreement with the '
                   'prediction is no evidence that the model fits a real vehicle.')
    if not doc.get('complete', True):
        out.append('Partial report: it covers only part of the bag.')
    validation = doc.get('validation') or {}
    for channel, entry in (validation.get('channels') or {}).items():
        for band in entry.get('bands', ()):
            if band.get('warned'):
                lo, hi = band['band_hz']
                out.append(f'Model validation: the measured {channel} IMU departs from the '
                           f'model by {figure_text(band.get("median_error_db"), "dB")} in '
                           f'{lo:g}-{hi:g} Hz for {duration_text(band["longest_mismatch_s"])}:'
                           ' the model may not fit this vehicle; consider fit.')
    neonate = doc['exposure_indices'].get('neonate') or {}
    if neonate and not neonate.get('within_figure_range', True):
        out.append(f'The exposure judged ({duration_text(float(neonate["exposure_s"]))}) '
                   'is outside Figure B.1 (10 min to 24 h): its zone extrapolates Eq. B.1 '
                   'and ISO 2631-1 asks for extreme caution with short exposures.')
    if neonate and not neonate.get('basic_method_adequate', True):
        out.append('Shocks: ISO 2631-1 6.3 says the r.m.s. method may underestimate this '
                   'motion (crest factor or MTVV / VDV ratios over their limits): read the '
                   'VDV and MTVV.')
    stage = doc.get('input_stage') or {}
    if stage.get('gaps') or stage.get('missed'):
        out.append(f'Gaps in the floor IMU: {stage.get("gaps", 0)} gaps '
                   f'({figure_text(stage.get("gap_time_s"), "s")}), {stage.get("missed", 0)} '
                   'samples missed.')
    if doc['mounting'].get('mode') == 'auto':
        out.append(f'Mounting estimated from gravity ({doc["mounting"].get("summary", "")}).')
    out.extend(str(w) for w in doc.get('warnings', ()))
    return out


def _row(label: str, key: str, value: object, unit: str, zone_key: str | None,
         zone: object) -> str:
    zone_cell = (cell(zone_key, zone, f'zone {zone}') if zone_key
                 else '<td class="note">(no zone: MTVV has none in Annex B)</td>')
    return (f'<tr><th>{escape(label)}</th>{cell(key, value, "num big")}'
            f'<td>{escape(unit)}</td>{zone_cell}</tr>')


def verdict_section(doc: Mapping[str, Any]) -> str:
    """The verdict box (module docstring) as HTML."""
    exposure = doc['exposure_indices']
    guidance = exposure.get('neonate') or {}
    neonate = doc['neonate']
    hours = duration_text(float(exposure['exposure_s']))
    record = duration_text(float(exposure.get('record_s') or doc['duration_s']))
    extrapolated = bool(guidance.get('extrapolated', exposure.get('extrapolated')))
    vdv_label = (f'VDV({hours}), extrapolated from the {record} recorded' if extrapolated
                 else f'VDV over the {record} recorded')
    vdv_key = 'exposure_indices.neonate.vdv_daily' if extrapolated else 'neonate.vdv'
    vdv_value = guidance.get('vdv_daily') if extrapolated else neonate.get('vdv')
    rows = [
        _row('a_w (Wk, vertical)', 'neonate.a_w', neonate.get('a_w'), 'm/s²',
             'exposure_indices.neonate.rms_zone', guidance.get('rms_zone')),
        _row(vdv_label, vdv_key, vdv_value, 'm/s^1.75',
             'exposure_indices.neonate.vdv_zone', guidance.get('vdv_zone')),
    ]
    if extrapolated:
        rows.append(f'<tr><th>VDV over the {escape(record)} recorded</th>'
                    f'{cell("neonate.vdv", neonate.get("vdv"), "num big")}<td>m/s^1.75</td>'
                    f'<td class="note">measured span, no extrapolation</td></tr>')
    rows.append(_row('MTVV (1 s running r.m.s. max)', 'neonate.mtvv', neonate.get('mtvv'),
                     'm/s²', None, None))
    basis = ('a stated daily exposure (--exposure / metrics.exposure_s)'
             if exposure.get('basis') == 'stated' else
             'the transport as recorded (no --exposure given: its own duration)')
    recorded = (exposure.get('as_recorded') or {}).get('neonate')
    both = ''
    if recorded:
        zones = [cell(f'exposure_indices.as_recorded.neonate.{k}', recorded[k],
                      f'zone {recorded[k]}', 'span') for k in ('rms_zone', 'vdv_zone')]
        both = (f'<p>As recorded ({escape(record)}): a_w {zones[0]}, VDV {zones[1]} '
                f'(caution zone a_w {escape(bounds_text(recorded["rms_bounds"], "m/s²"))}).'
                '</p>')
    model = doc['model']
    source = str(model.get('parameters_source', 'paper'))
    source_cell = cell('model.parameters_source', source, 'src', 'span')
    surge_cell = cell('model.surge_moment', model.get('surge_moment', 'paper'), 'src', 'span')
    given = (f' ({escape(model["parameters_file"])})' if model.get('parameters_file') else '')
    model_line = (
        f'<p class="what"><b>Model prediction (exposure index)</b>: '
        f'{escape(model.get("kind", "linear NPTS model"))}, driven by the floor IMU '
        f'{escape(doc["input"]["floor_topic"])}; parameters {source_cell}: '
        f'{escape(_SOURCES.get(source, source))}{given}; surge moment {surge_cell}.</p>')
    warnings = reading_warnings(doc)
    items = ''.join(f'<li>{escape(w)}</li>' for w in warnings) or (
        '<li class="ok">none: nothing found that changes this reading</li>')
    zone = worst_zone(guidance) or 'unknown'
    return (
        f'<section id="verdict" class="verdict zone-{escape(zone)}">'
        f'<div class="figs"><h2>Neonate: {escape(_PHRASE.get(zone, zone))} the caution zone '
        f'for {escape(hours)}</h2>'
        f'<p class="say" id="verdict-sentence">{escape(verdict_sentence(doc))}</p>'
        f'<table>{"".join(rows)}</table>'
        f'<p class="note">Judged for {escape(basis)}: caution zone (ISO 2631-1 Annex B, '
        f'Figure B.1) a_w {escape(bounds_text(guidance.get("rms_bounds"), "m/s²"))}, VDV '
        f'{escape(bounds_text(guidance.get("vdv_bounds"), "m/s^1.75"))}.</p>{both}'
        f'{model_line}</div>'
        f'<div class="warns"><h3>Warnings that change the reading</h3>'
        f'<ul id="verdict-warnings">{items}</ul></div></section>')
