"""Odd archives for ``batch`` (issue 25 item 6): FIFOs and link loops named like bags, the
output inside the archive, copies of one bag, metadata a spreadsheet or mathtext would run,
two fit groups with one file name, and records or metrics that cannot be trusted."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import shutil
import types
from pathlib import Path

import pytest

from fleet_archive import synth
from npts_ros.cli import main
from npts_ros.fleet.row import COLUMNS, failed_row
from npts_ros.fleet.table import read_table, write_tables
from npts_ros.fleet.task import RECORD, BagJob, reusable_row, write_record


def batch(*args: object) -> tuple[int, str, str]:
    printed, errors = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(errors):
        status = main(['batch', *map(str, args), '--quiet'])
    return status, printed.getvalue(), errors.getvalue()


def test_csv_cells_a_spreadsheet_would_run_are_text_numbers_untouched(tmp_path):
    cells = ['=HYPERLINK("http://evil","x")', '+1+2', '-cmd', '@SUM(A1)', '\tx', '\rx',
             'plain', 'a=b']
    rows = [{**failed_row(name=f'b{i}', status='ok', reused=False), 'meta_note': cell,
             'neonate_a_w_m_s2': -0.5} for i, cell in enumerate(cells)]
    write_tables(tmp_path, rows, metadata_columns=['meta_note'])
    with (tmp_path / 'transports.csv').open(newline='', encoding='utf-8') as stream:
        read = list(csv.DictReader(stream))
    # OWASP CSV injection: a leading quote makes the cell text (= + - @ tab CR)
    assert [r['meta_note'] for r in read] == ["'" + c for c in cells[:6]] + cells[6:]
    assert {r['neonate_a_w_m_s2'] for r in read} == {'-0.5'}       # a number stays a number
    # the Parquet table keeps the user's text as given
    assert [r['meta_note'] for r in read_table(tmp_path / 'transports.parquet')] == cells


def _rows_for_report(values: list[str]) -> list[dict]:
    rows = []
    for i, value in enumerate(values):
        row = failed_row(name=f'bag{i}', status='ok', reused=False)
        row.update(neonate_a_w_m_s2=0.3 + 0.1 * i, neonate_vdv_m_s1_75=1.0 + i,
                   meta_vehicle=value)
        rows.append(row)
    return rows


def test_fleet_report_draws_user_dollar_signs_as_text(tmp_path):
    from npts_ros.fleet.report import FLEET_HTML, write_fleet_report
    (tmp_path / FLEET_HTML).write_text('stale')
    values = ['$$', r'$\alpha$ van', '$x^', 'plain']      # mathtext would fail on the first
    path = write_fleet_report(tmp_path, _rows_for_report(values),
                              metadata_columns=['vehicle'], run={'plots': False})
    text = path.read_text(encoding='utf-8')
    assert text != 'stale' and 'data-figure="distribution"' in text
    for value in values:
        assert f'<td>{value.replace("<", "&lt;")}</td>' in text
    assert not [p for p in tmp_path.iterdir() if p.name.endswith('.tmp')]


def test_two_fit_groups_that_clean_to_one_file_name_keep_both():
    from npts_ros.fleet.batch import fit_file_stems
    fits = [types.SimpleNamespace(group=g) for g in
            (None, 'vehicle=a/b', 'vehicle=a_b', 'vehicle=a b', 'vehicle=A_B')]
    stems = fit_file_stems(fits)
    assert stems[0] == 'all' and stems[1] == 'vehicle=a_b'
    assert len({s.lower() for s in stems}) == len(stems)         # case-insensitive too
    assert all(s.startswith('vehicle=a_b') or s.startswith('vehicle=A_B') for s in stems[1:])


def _kept_bag(out: Path) -> BagJob:
    """A bag folder as a finished replay leaves it, with its record."""
    out.mkdir(parents=True)
    (out / 'metrics.json').write_text(json.dumps({'complete': True, 'samples': 800}))
    (out / 'predicted.csv').write_text('t,a\n0,1\n1,2\n')
    (out / 'bag').mkdir()
    (out / 'bag' / 'metadata.yaml').write_text('m')
    job = BagJob(bag='archive/b', name='b', out=str(out), settings=None, imu_topic=None,
                 plots=False, chunk_size=10, file_digest='f', settings_digest='s',
                 model_digest='m')
    row = failed_row(**job.given(), status='ok', reason=None, reused=False)
    row.update(complete=True, samples=800, duration_s=4.0, wall_s=1.0)
    write_record(out, job, row)
    return job


def _edit_record(out: Path, edit) -> None:
    record = json.loads((out / RECORD).read_text())
    edit(record)
    (out / RECORD).write_text(json.dumps(record))


@pytest.mark.parametrize('damage', [
    'samples-as-text', 'complete-as-text', 'row-a-list', 'sizes-a-number', 'schema-only',
    'metrics-truncated', 'metrics-says-incomplete', 'csv-truncated', 'bag-file-removed'])
def test_a_record_or_output_that_cannot_be_trusted_is_redone_never_a_traceback(tmp_path,
                                                                               damage):
    out = tmp_path / 'b'
    job = _kept_bag(out)
    assert reusable_row(job)['samples'] == 800                  # sound: reused
    if damage == 'samples-as-text':
        _edit_record(out, lambda r: r['row'].update(samples='800'))
    elif damage == 'complete-as-text':
        _edit_record(out, lambda r: r['row'].update(complete='yes'))
    elif damage == 'row-a-list':
        _edit_record(out, lambda r: r.update(row=[1, 2]))
    elif damage == 'sizes-a-number':
        _edit_record(out, lambda r: r.update(sizes=5, outputs=5))
    elif damage == 'schema-only':
        (out / RECORD).write_text(json.dumps({'schema': 'npts_ros.fleet.record/1',
                                              'file_digest': 'f', 'settings_digest': 's',
                                              'status': 'ok'}))
    elif damage == 'metrics-truncated':
        text = (out / 'metrics.json').read_text()
        (out / 'metrics.json').write_text(text[:len(text) // 2])
    elif damage == 'metrics-says-incomplete':
        (out / 'metrics.json').write_text(json.dumps({'complete': False, 'samples': 800}))
    elif damage == 'csv-truncated':
        text = (out / 'predicted.csv').read_text()
        (out / 'predicted.csv').write_text(text[:-4])
    else:
        (out / 'bag' / 'metadata.yaml').unlink()
    assert reusable_row(job) is None


@pytest.mark.slow
def test_batch_over_an_odd_archive_with_its_output_inside(tmp_path):
    archive = tmp_path / 'archive'
    synth(archive / 'van' / 'drive', 'B', 50.0, 200.0, 1, False)
    shutil.copytree(archive / 'van' / 'drive', archive / 'van' / 'drive-copy')   # same bytes
    os.mkfifo(archive / 'van' / 'live.mcap')
    (archive / 'loop.mcap').symlink_to('loop.mcap')
    metadata = tmp_path / 'meta.csv'
    metadata.write_text('bag,vehicle\nvan/drive,$$ van\nvan/drive-copy,=HYPERLINK("x")\n')
    runs = []
    for _ in range(2):                               # -o is the archive itself, twice
        status, printed, errors = batch(archive, '-o', archive, '--workers', '1',
                                        '--no-plots', '--metadata', metadata)
        assert status == 0, printed + errors
        assert 'Traceback' not in errors
        runs.append(({r['name']: r for r in read_table(archive / 'transports.parquet')},
                     printed))
    (first, printed), (second, again) = runs
    names = {'van/drive', 'van/drive-copy', 'van/live.mcap', 'loop.mcap'}
    assert set(first) == names and set(second) == names    # its own outputs never found
    assert first['van/drive']['status'] == 'ok' and not first['van/drive']['reused']
    assert second['van/drive']['reused']
    copy = first['van/drive-copy']
    assert copy['status'] == 'duplicate' and 'van/drive' in copy['reason']
    assert copy['neonate_a_w_m_s2'] is None                 # counted once
    assert not (archive / 'bags' / 'van' / 'drive-copy').exists()
    assert 'FIFO' in first['van/live.mcap']['reason']
    assert first['van/live.mcap']['status'] == 'failed'
    assert 'loops' in first['loop.mcap']['reason']
    assert '1 duplicate (counted once)' in printed and '1 replayed' in printed
    assert '0 replayed, 1 reused' in again
    html = (archive / 'fleet.html').read_text(encoding='utf-8')
    assert 'data-key="run.duplicate" data-value="1"' in html
    assert 'the same bytes as van/drive' in html and '$$ van' in html
    with (archive / 'transports.csv').open(newline='', encoding='utf-8') as stream:
        cells = {r['name']: r['meta_vehicle'] for r in csv.DictReader(stream)}
    assert cells['van/drive-copy'] == '\'=HYPERLINK("x")'

    # a record edited to wrong types: that bag is redone, the batch goes on
    record = archive / 'bags' / 'van' / 'drive' / RECORD
    document = json.loads(record.read_text())
    document['row']['samples'] = 'lots'
    document['outputs'] = 7
    record.write_text(json.dumps(document))
    status, printed, errors = batch(archive, '-o', archive, '--workers', '1', '--no-plots')
    assert status == 0 and '1 replayed, 0 reused' in printed, printed + errors
    # a truncated metrics.json: redone, not reused as ok
    metrics = archive / 'bags' / 'van' / 'drive' / 'metrics.json'
    metrics.write_text(metrics.read_text()[:100])
    status, printed, errors = batch(archive, '-o', archive, '--workers', '1', '--no-plots')
    assert status == 0 and '1 replayed, 0 reused' in printed, printed + errors
    assert json.loads(metrics.read_text())['complete'] is True
