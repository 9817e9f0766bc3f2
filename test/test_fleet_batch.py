"""
``batch`` end to end (npts_ros.fleet.batch): an archive of synthetic transports on a local
Dask cluster and on a separately started ``dask scheduler`` + ``dask worker``; every row
against a single ``replay`` of the same bag, the failure rows' reasons, resumption.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fleet_archive import LONG, ROADS, synth
from npts_ros.cli import main
from npts_ros.fleet.row import COLUMNS, lookup
from npts_ros.fleet.table import read_table

pytestmark = pytest.mark.slow

EXPECTED = {*ROADS, LONG[0], 'vanB/bare.mcap', 'vanB/truncated.mcap', 'vanB/unreadable.db3'}


def replay_alone(bag: Path, out: Path) -> tuple[int, dict, str]:
    """``python -m npts_ros replay BAG -o OUT`` (in-process): status, metrics.json, stderr."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        status = main(['replay', str(bag), '-o', str(out), '--quiet', '--no-plots'])
    metrics = (json.loads((out / 'metrics.json').read_text())
               if (out / 'metrics.json').exists() else {})
    return status, metrics, err.getvalue()


def same(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        if a is None or b is None:
            return a is None and b is None
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    return a == b


def batch(*args: object) -> tuple[int, str]:
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(io.StringIO()):
        status = main(['batch', *map(str, args), '--quiet'])
    return status, printed.getvalue()


def test_every_bag_is_found_once_with_its_relative_name(fleet_batch):
    archive, out, rows, _ = fleet_batch
    assert set(rows) == EXPECTED                        # notes.txt is no bag
    for name, row in rows.items():
        assert Path(row['bag']) == archive / name
        assert (out / 'bags' / name / 'record.json').is_file()


def test_rows_equal_a_single_replay_of_the_same_bag(fleet_batch, tmp_path):
    archive, _, rows, _ = fleet_batch
    checked = 0
    for name, row in rows.items():
        status, metrics, stderr = replay_alone(archive / name, tmp_path / name)
        if row['status'] == 'failed':
            assert status == 2 and not metrics
            continue
        assert metrics, name
        for column in COLUMNS:
            if isinstance(column.source, str):
                expected = lookup(metrics, column.source)
                assert same(row[column.name], expected), (name, column.name)
                checked += expected is not None
        assert row['refused_samples'] == sum(metrics['health']['bad'].values())
        assert row['warnings'] == len(metrics['warnings'])
    assert checked > 150


def test_failed_and_partial_rows_carry_the_replays_own_reason(fleet_batch, tmp_path):
    archive, out, rows, printed = fleet_batch
    for name in ('vanB/truncated.mcap', 'vanB/unreadable.db3'):
        status, _, stderr = replay_alone(archive / name, tmp_path / name)
        assert status == 2
        assert stderr.count('\n') == 1
        # the same line, but for the output folder the report went to
        expected = stderr.removeprefix('npts_ros replay: error: ').strip()
        assert rows[name]['reason'] == expected.replace(str(tmp_path / name),
                                                        str(out / 'bags' / name))
        assert f'{name}: {rows[name]["reason"]}' in printed
    assert rows['vanB/unreadable.db3']['status'] == 'failed'
    assert rows['vanB/unreadable.db3']['duration_s'] is None
    truncated = rows['vanB/truncated.mcap']
    assert truncated['status'] == 'partial' and 'damaged' in truncated['reason']
    assert truncated['complete'] is False and truncated['duration_s'] > 0
    # the truncated file holds 60 % of the bytes of the bare copy it was cut from
    ratio = truncated['duration_s'] / rows['vanB/bare.mcap']['duration_s']
    assert 0.3 < ratio < 0.9
    for name in (*ROADS, LONG[0]):
        assert rows[name]['status'] == 'ok' and rows[name]['reason'] is None
    # the long bag's replay wrote predicted.csv from its own output process, in a worker
    assert rows[LONG[0]]['samples'] >= 50_000


def test_csv_matches_parquet_and_metadata_joins(fleet_batch):
    _, out, rows, _ = fleet_batch
    with (out / 'transports.csv').open(newline='') as stream:
        listed = {r['name']: r for r in csv.DictReader(stream)}
    assert set(listed) == set(rows)
    for name, row in rows.items():
        for key, value in row.items():
            text = listed[name][key]
            if value is None:
                assert text == ''
            elif isinstance(value, float):
                assert float(text) == value
            elif isinstance(value, bool):
                assert text == str(value)
            else:
                assert text == str(value)
    assert rows['vanA/2026-01/c70']['meta_vehicle'] == 'A'
    assert rows['vanB/d40']['meta_route'] == 'urban'


def test_fleet_report_groups_and_links_the_worst(fleet_batch):
    _, out, rows, _ = fleet_batch
    page = (out / 'fleet.html').read_text()
    good = [r for r in rows.values() if r['status'] != 'failed']
    worst = max(good, key=lambda r: r['neonate_vdv_m_s1_75'])
    assert f'href="bags/{worst["name"]}/report.html"' in page
    assert (out / 'bags' / worst['name'] / 'report.html').is_file()
    vans = [r['neonate_a_w_m_s2'] for r in good if r['meta_vehicle'] == 'B']
    key = 'groups.vehicle.B.neonate_a_w_m_s2.max'
    assert f'data-key="{key}" data-value="{max(vans)!r}"' in page
    assert 'data-key="groups.vehicle.B.count" data-value="%d"' % len(vans) in page
    assert 'data-figure="distribution"' in page
    assert 'vanB/unreadable.db3' in page and 'cannot read bag' in page


def test_resumes_skips_current_bags_and_redoes_changed_ones(tmp_path):
    archive = tmp_path / 'archive'
    for name in ('vanA/2026-01/b50', 'vanB/d40'):
        road, speed, rate, seed, measured = ROADS[name]
        synth(archive / name, road, speed, rate, seed, measured)
    (archive / 'broken.mcap').write_bytes(b'no bag')
    out = tmp_path / 'out'
    assert batch(archive, '-o', out, '--workers', '1', '--no-plots')[0] == 0
    first = {r['name']: r for r in read_table(out / 'transports.parquet')}
    assert not any(r['reused'] for r in first.values())

    status, printed = batch(archive, '-o', out, '--workers', '1', '--no-plots')
    again = {r['name']: r for r in read_table(out / 'transports.parquet')}
    assert status == 0 and '1 replayed, 2 reused' in printed
    assert again['vanA/2026-01/b50']['reused'] and again['vanB/d40']['reused']
    assert not again['broken.mcap']['reused']         # a failed bag is always tried again
    for name in ('vanA/2026-01/b50', 'vanB/d40'):
        for key in ('neonate_a_w_m_s2', 'neonate_vdv_m_s1_75', 'samples'):
            assert again[name][key] == first[name][key]

    # a modified bag: written again (other seed) in place -> redone, the other kept
    time.sleep(0.01)
    shutil.rmtree(archive / 'vanB/d40')
    synth(archive / 'vanB/d40', 'D', 40.0, 200.0, 99, True)
    batch(archive, '-o', out, '--workers', '1', '--no-plots')
    third = {r['name']: r for r in read_table(out / 'transports.parquet')}
    assert third['vanA/2026-01/b50']['reused'] and not third['vanB/d40']['reused']
    assert third['vanB/d40']['file_digest'] != first['vanB/d40']['file_digest']
    assert third['vanB/d40']['neonate_a_w_m_s2'] != first['vanB/d40']['neonate_a_w_m_s2']

    # modified params: every bag redone, with the new setting's consequences
    params = tmp_path / 'params.yaml'
    params.write_text('estimator:\n  ros__parameters:\n    metrics:\n      exposure_s: 3600.0\n')
    batch(archive, '-o', out, '--workers', '1', '--no-plots', '--params', params)
    fourth = {r['name']: r for r in read_table(out / 'transports.parquet')}
    assert not any(r['reused'] for r in fourth.values())
    assert fourth['vanB/d40']['settings_digest'] != third['vanB/d40']['settings_digest']
    assert fourth['vanB/d40']['exposure_s'] == 3600.0
    # VDV scaled to the stated exposure: VDV_T = VDV (T / t) ** 0.25 (ISO 2631-1 Annex B)
    row = fourth['vanB/d40']
    # (the default judges each transport as recorded: VDV(t) itself, not extrapolated)
    before = third['vanB/d40']
    assert before['exposure_basis'] == 'as_recorded' and not before['vdv_extrapolated']
    assert before['neonate_vdv_daily_m_s1_75'] == before['neonate_vdv_m_s1_75']
    assert row['exposure_basis'] == 'stated' and row['vdv_extrapolated']
    ratio = row['neonate_vdv_daily_m_s1_75'] / before['neonate_vdv_daily_m_s1_75']
    # (an as-recorded row's exposure_s is the span its figures cover, the neonate's t)
    assert before['exposure_s'] == pytest.approx(before['duration_s'], rel=0.01)
    assert ratio == pytest.approx((3600.0 / before['exposure_s']) ** 0.25, rel=1e-9)


def test_two_archives_with_the_same_file_names_stay_apart(tmp_path):
    for label, seed in (('site1', 7), ('site2', 8)):
        synth(tmp_path / label / 'road', 'B', 50.0, 200.0, seed, False)
    out = tmp_path / 'out'
    status, _ = batch(tmp_path / 'site1', tmp_path / 'site2', '-o', out, '--workers', '1',
                      '--no-plots')
    assert status == 0
    rows = {r['name']: r for r in read_table(out / 'transports.parquet')}
    assert set(rows) == {'site1/road', 'site2/road'}
    assert rows['site1/road']['neonate_a_w_m_s2'] != rows['site2/road']['neonate_a_w_m_s2']
    for name in rows:
        assert (out / 'bags' / name / 'metrics.json').is_file()


def _dask_command(*args: str) -> list[str]:
    dask = Path(sys.executable).with_name('dask')
    return [str(dask), *args] if dask.exists() else [sys.executable, '-m', 'dask', *args]


def test_runs_on_a_separately_started_dask_scheduler_and_worker(fleet_batch, tmp_path):
    archive, _, rows, _ = fleet_batch
    env = dict(os.environ, OMP_NUM_THREADS='1', OPENBLAS_NUM_THREADS='1', MKL_NUM_THREADS='1')
    scheduler_file = tmp_path / 'scheduler.json'
    started = []
    try:
        started.append(subprocess.Popen(
            _dask_command('scheduler', '--host', '127.0.0.1', '--port', '0', '--no-dashboard',
                          '--scheduler-file', str(scheduler_file)),
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        for _ in range(600):
            if scheduler_file.exists() and scheduler_file.stat().st_size:
                break
            assert started[0].poll() is None, 'dask scheduler exited'
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())['address']
        assert address.startswith('tcp://127.0.0.1:')
        started.append(subprocess.Popen(
            _dask_command('worker', address, '--nworkers', '1', '--nthreads', '1',
                          '--no-dashboard', '--host', '127.0.0.1'),
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        out = tmp_path / 'out'
        chosen = archive / 'vanB'
        status, printed = batch(chosen, '-o', out, '--scheduler', address, '--no-plots')
        assert status == 0, printed
        assert '1 workers' in printed
        remote = {r['name']: r for r in read_table(out / 'transports.parquet')}
        assert set(remote) == {n.removeprefix('vanB/') for n in EXPECTED if n.startswith('vanB/')}
        for name, row in remote.items():
            local = rows[f'vanB/{name}']
            assert row['status'] == local['status']
            for column in COLUMNS:
                if isinstance(column.source, str):
                    assert same(row[column.name], local[column.name]), (name, column.name)
    finally:
        for process in reversed(started):
            process.terminate()
        for process in reversed(started):
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def test_unreachable_scheduler_and_bad_options_are_one_line_errors(tmp_path):
    road = synth(tmp_path / 'a' / 'road', 'B', 50.0, 200.0, 1, False)
    cases = [
        (['batch', str(tmp_path / 'missing'), '-o', str(tmp_path / 'o')], 'does not exist'),
        (['batch', str(road), '-o', str(tmp_path / 'o'), '--fit-by', 'vehicle'],
         'need --metadata'),
        (['batch', str(road), '-o', str(tmp_path / 'o'), '--workers', '0'], 'at least 1'),
        (['batch', str(road), '-o', str(tmp_path / 'o'), '--scheduler',
          'tcp://127.0.0.1:9'], 'cannot reach the dask scheduler'),
    ]
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    for args, expected in cases:
        done = subprocess.run([sys.executable, '-m', 'npts_ros', *args], capture_output=True,
                              text=True, env=env, timeout=120)
        assert done.returncode == 2, (args, done.stderr)
        assert done.stderr.count('\n') == 1 and expected in done.stderr, done.stderr
        assert 'Traceback' not in done.stderr


def test_ctrl_c_keeps_the_finished_bags_and_the_next_run_goes_on(fleet_batch, tmp_path):
    import signal
    archive, _, rows, _ = fleet_batch
    out = tmp_path / 'out'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    process = subprocess.Popen(
        [sys.executable, '-m', 'npts_ros', 'batch', str(archive), '-o', str(out),
         '--workers', '1', '--no-plots', '--quiet'], stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
    try:
        while not list((out / 'bags').rglob('record.json')):
            assert process.poll() is None, process.communicate()
            time.sleep(0.05)
        os.killpg(process.pid, signal.SIGINT)      # Ctrl-C: the whole process group
        _, stderr = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130
    assert stderr.strip() == 'npts_ros batch: interrupted'   # workers stay quiet
    kept = {str(p.parent.relative_to(out / 'bags')) for p in (out / 'bags').rglob('record.json')
            if json.loads(p.read_text())['status'] != 'failed'}
    done = {r['name'] for r in read_table(out / 'transports.parquet')}   # gathered rows
    assert 1 <= len(kept) < len(rows) - 1 and done - {'vanB/unreadable.db3'} <= kept
    status, _ = batch(archive, '-o', out, '--workers', '1', '--no-plots')
    assert status == 0
    final = {r['name']: r for r in read_table(out / 'transports.parquet')}
    assert set(final) == set(rows)
    # every bag finished before the stop is kept, every other one replayed
    assert {n for n, r in final.items() if r['reused']} == kept
