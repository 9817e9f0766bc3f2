"""Where the offline tools write: never through a symbolic link, never over a file unasked.

Each case is the tool run as a user runs it (``python -m npts_ros ...``); the truth is the
file system afterwards: the link's target untouched (or still missing), nothing written in
OUT, one line on stderr and exit status 2.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest
from replay_bags import road, write_road_bag

from npts_ros.bag import BagReader
from npts_ros.errors import OutputError
from npts_ros.report import PredictedCsvWriter, write_json


def run(*args: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'npts_ros', *map(str, args)],
                          capture_output=True, text=True, timeout=120)


def one_line(result: subprocess.CompletedProcess[str], *fragments: str) -> str:
    assert result.returncode == 2, result.stderr
    assert 'Traceback' not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return write_road_bag(tmp_path_factory.mktemp('in') / 'road', road(2000), measured=False)


@pytest.mark.parametrize('name', ['predicted.csv', 'metrics.json', 'bag',
                                  'psd_neonate_vertical.png'])
def test_replay_refuses_a_dangling_link_among_its_outputs(tmp_path, bag, name):
    out, outside = tmp_path / 'out', tmp_path / 'elsewhere' / name
    out.mkdir()
    (tmp_path / 'elsewhere').mkdir()
    (out / name).symlink_to(outside)
    one_line(run('replay', bag, '-o', out), str(out / name), 'symbolic link')
    assert not outside.exists()                        # nothing written outside OUT
    assert sorted(p.name for p in out.iterdir()) == [name]


def test_replay_overwrite_never_removes_through_a_link(tmp_path, bag):
    out, kept = tmp_path / 'out', tmp_path / 'kept'
    kept.mkdir()
    (kept / 'data.mcap').write_bytes(b'precious')
    assert run('replay', bag, '-o', out, '--no-plots').returncode == 0
    (out / 'bag.real').mkdir()
    os.replace(out / 'bag', out / 'bag.real' / 'bag')
    (out / 'bag').symlink_to(kept)
    one_line(run('replay', bag, '-o', out, '--overwrite'), 'symbolic link', str(kept))
    assert (kept / 'data.mcap').read_bytes() == b'precious'
    assert json.loads((out / 'metrics.json').read_text())['complete'] is True   # untouched


def test_replay_refuses_a_dangling_output_folder_link(tmp_path, bag):
    out = tmp_path / 'out'
    out.symlink_to(tmp_path / 'missing')
    one_line(run('replay', bag, '-o', out), 'does not exist')
    assert not (tmp_path / 'missing').exists()


def test_replay_writes_into_an_output_folder_that_is_a_link(tmp_path, bag):
    (tmp_path / 'real').mkdir()
    (tmp_path / 'out').symlink_to(tmp_path / 'real')
    result = run('replay', bag, '-o', tmp_path / 'out', '--no-plots')
    assert result.returncode == 0, result.stderr
    assert (tmp_path / 'real' / 'metrics.json').is_file()


def test_csv_and_json_writers_do_not_follow_links(tmp_path):
    outside = tmp_path / 'outside.txt'
    outside.write_text('keep')
    (tmp_path / 'a.csv').symlink_to(outside)
    with pytest.raises(OutputError, match='already exists'):
        PredictedCsvWriter(tmp_path / 'a.csv')
    (tmp_path / 'dangling.csv').symlink_to(tmp_path / 'nowhere.csv')
    with pytest.raises(OutputError):
        PredictedCsvWriter(tmp_path / 'dangling.csv')
    assert not (tmp_path / 'nowhere.csv').exists()
    (tmp_path / 'm.json').symlink_to(outside)
    write_json(tmp_path / 'm.json', {'a': 1})          # replaces the link, not its target
    assert outside.read_text() == 'keep'
    assert not (tmp_path / 'm.json').is_symlink()
    assert json.loads((tmp_path / 'm.json').read_text()) == {'a': 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ['a.csv', 'dangling.csv', 'm.json',
                                                          'outside.txt']


# --- synth ----------------------------------------------------------------------------------

def test_synth_replaces_an_earlier_bag_only_with_overwrite(tmp_path):
    out = tmp_path / 'road'
    assert run('synth', '-o', out, '--duration', '2', '--rate', '200').returncode == 0
    one_line(run('synth', '-o', out, '--duration', '3', '--rate', '200'), str(out),
             '--overwrite')
    result = run('synth', '-o', out, '--duration', '3', '--rate', '200', '--overwrite')
    assert result.returncode == 0, result.stderr
    with BagReader(out) as reader:
        assert reader.topic('floor/imu').message_count == 600


def test_synth_overwrite_never_removes_what_is_not_a_bag(tmp_path):
    (tmp_path / 'notes.txt').write_text('mine')
    one_line(run('synth', '-o', tmp_path, '--duration', '1', '--overwrite'), 'not a bag folder')
    assert (tmp_path / 'notes.txt').read_text() == 'mine'


def test_synth_refuses_a_link(tmp_path):
    (tmp_path / 'bag').symlink_to(tmp_path / 'elsewhere')
    one_line(run('synth', '-o', tmp_path / 'bag', '--duration', '1'), 'symbolic link')
    assert not (tmp_path / 'elsewhere').exists()


def test_synth_out_of_memory_is_one_line_and_leaves_no_bag(tmp_path, monkeypatch, capsys):
    from npts_ros import cli
    from npts_ros.tools import synth

    calls = []

    def imu_cdr(*args, **kwargs):
        calls.append(1)
        if len(calls) > 1:
            raise MemoryError
        return real(*args, **kwargs)

    real = synth.imu_cdr
    monkeypatch.setattr(synth, 'imu_cdr', imu_cdr)
    monkeypatch.setattr(synth, 'WRITE_BLOCK', 100)
    code = cli.main(['synth', '-o', str(tmp_path / 'bag'), '--duration', '2', '--rate', '200'])
    err = capsys.readouterr().err
    assert code == 2 and len(calls) == 2
    (line,) = err.strip().splitlines()
    assert line.startswith('npts_ros synth: error: out of memory synthesising 400 samples')
    assert not (tmp_path / 'bag').exists()             # the half-written bag was removed


# --- a full or read-only disk (issue 25 item 7): every output atomic, one line, nothing
# claiming to be complete. The faults are injected where the bytes go (no disk is filled).

def _enospc(path: object = None) -> OSError:
    import errno
    return OSError(errno.ENOSPC, 'No space left on device')


def _replay_fails(tmp_path, bag, capsys, *extra: str) -> str:
    from npts_ros import cli
    code = cli.main(['replay', str(bag), '-o', str(tmp_path / 'out'), *extra])
    err = capsys.readouterr().err
    assert code == 2, err
    assert 'Traceback' not in err
    (line,) = err.strip().splitlines()
    return line


def _no_temporary_files(folder) -> None:
    left = [p for p in folder.rglob('*') if p.name.endswith('.tmp')]
    assert not left, left


def test_report_html_cut_by_a_full_disk_leaves_neither_it_nor_a_complete_metrics(
        tmp_path, bag, monkeypatch, capsys):
    from npts_ros.atomic import write_atomically
    from npts_ros.report import html

    def half_then_full(path, text):
        def write(temporary):
            temporary.write_text(text[:len(text) // 2], encoding='utf-8')
            raise _enospc()
        return write_atomically(path, write)
    monkeypatch.setattr(html, 'write_text_atomically', half_then_full)
    line = _replay_fails(tmp_path, bag, capsys)
    out = tmp_path / 'out'
    assert line.startswith('npts_ros replay: error: cannot write ')
    assert f'{out / "report.html"}: the disk is full (ENOSPC)' in line
    assert 'kept in' in line and 'predicted.csv' in line
    assert not (out / 'report.html').exists()           # never a cut report under its name
    assert not (out / 'metrics.json').exists()          # nothing vouches for the report
    _no_temporary_files(out)
    from npts_ros.report import read_predicted_csv
    assert len(read_predicted_csv(out / 'predicted.csv')['time_s']) == 2000   # whole


def test_predicted_csv_on_a_full_disk_is_one_line_and_no_csv(tmp_path, bag, monkeypatch,
                                                              capsys):
    from npts_ros.report import csv as csv_module

    class FillingFile:
        """The file's own write() failing once the disk is full (a few rows in)."""

        def __init__(self, file):
            self.file, self.writes = file, 0

        def write(self, text):
            self.writes += 1
            if self.writes > 2:
                self.file.write(text[:100])
                raise _enospc()
            return self.file.write(text)

        def __getattr__(self, name):
            return getattr(self.file, name)

    real = csv_module.PredictedCsvWriter.__init__

    def init(self, *args, **kwargs):
        real(self, *args, **kwargs)
        self._file = FillingFile(self._file)
    monkeypatch.setattr(csv_module.PredictedCsvWriter, '__init__', init)
    line = _replay_fails(tmp_path, bag, capsys, '--chunk-size', '500', '--no-plots')
    out = tmp_path / 'out'
    assert f'cannot write {out / "predicted.csv"}: the disk is full (ENOSPC)' in line
    assert not (out / 'predicted.csv').exists() and not (out / 'metrics.json').exists()
    assert not (out / 'bag' / 'metadata.yaml').exists()
    _no_temporary_files(out)


def test_output_bag_on_a_full_disk_is_one_line_and_no_bag(tmp_path, bag, monkeypatch, capsys):
    from npts_ros.bag import mcap_bulk

    def summary(self, metadata):
        self._file.write(b'\0' * 64)
        raise _enospc()
    monkeypatch.setattr(mcap_bulk.McapBulkWriter, '_write_summary', summary)
    line = _replay_fails(tmp_path, bag, capsys, '--no-plots')
    out = tmp_path / 'out'
    assert f'cannot write {out / "bag"}: the disk is full (ENOSPC)' in line
    assert 'bag (unfinished: no metadata.yaml)' in line
    # the bag says it is unfinished (no metadata.yaml, as after a kill); nothing vouches
    assert not (out / 'bag' / 'metadata.yaml').exists() and not (out / 'metrics.json').exists()
    _no_temporary_files(out)


def _read_only_below(monkeypatch, root) -> None:
    """Every folder created below ``root`` fails as on a read-only file system (root
    ignores permission bits, so a chmod'ed folder would not stop this test's writes)."""
    import errno
    import pathlib
    real = pathlib.Path.mkdir

    def mkdir(self, *args, **kwargs):
        if str(self).startswith(str(root)):
            raise OSError(errno.EROFS, 'Read-only file system', str(self))
        return real(self, *args, **kwargs)
    monkeypatch.setattr(pathlib.Path, 'mkdir', mkdir)


def test_a_read_only_output_is_one_line_for_replay_and_batch(tmp_path, bag, monkeypatch,
                                                              capsys):
    from npts_ros import cli
    _read_only_below(monkeypatch, tmp_path / 'out')
    line = _replay_fails(tmp_path, bag, capsys)
    assert f'cannot write {tmp_path / "out"}: the file system is read-only (EROFS)' in line
    code = cli.main(['batch', str(bag), '-o', str(tmp_path / 'out'), '--quiet'])
    err = capsys.readouterr().err
    assert code == 2 and 'Traceback' not in err, err
    (line,) = err.strip().splitlines()
    assert line.startswith('npts_ros batch: error: cannot write ')
    assert 'read-only (EROFS)' in line and str(tmp_path / 'out') in line
    assert not (tmp_path / 'out').exists()


def test_tables_and_json_on_a_full_disk_keep_the_earlier_files_whole(tmp_path, monkeypatch):
    import pyarrow.parquet as pq

    from npts_ros.fleet.row import failed_row
    from npts_ros.fleet.table import write_tables
    rows = [failed_row(name='a', status='ok', reused=False)]
    write_tables(tmp_path, rows)
    before = {n: (tmp_path / n).read_bytes() for n in ('transports.parquet', 'transports.csv')}
    write_json(tmp_path / 'metrics.json', {'complete': True})

    def full(table, where, **kwargs):
        with open(where, 'wb') as stream:
            stream.write(b'PAR1')
        raise _enospc()
    monkeypatch.setattr(pq, 'write_table', full)
    with pytest.raises(OSError) as info:
        write_tables(tmp_path, rows + rows)
    assert info.value.filename == str(tmp_path / 'transports.parquet')
    assert {n: (tmp_path / n).read_bytes() for n in before} == before
    monkeypatch.setattr(json, 'dumps', lambda *a, **k: 'x' * 10)
    monkeypatch.setattr(os, 'replace', lambda *a: (_ for _ in ()).throw(_enospc()))
    with pytest.raises(OSError):
        write_json(tmp_path / 'metrics.json', {'complete': False})
    monkeypatch.undo()
    assert json.loads((tmp_path / 'metrics.json').read_text()) == {'complete': True}
    _no_temporary_files(tmp_path)


def test_replay_on_a_real_full_tmpfs_if_this_machine_lets_us_mount_one(tmp_path, bag):
    mount = tmp_path / 'small'
    mount.mkdir()
    made = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=256k', 'tmpfs', str(mount)],
                          capture_output=True, text=True)
    if made.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {made.stderr.strip()}')
    try:
        result = run('replay', bag, '-o', mount / 'out')
        line = one_line(result, 'the disk is full (ENOSPC)', 'no metrics.json')
        assert str(mount / 'out') in line
        assert not (mount / 'out' / 'metrics.json').exists()
        assert not (mount / 'out' / 'report.html').exists()
        _no_temporary_files(mount)
        shutil.rmtree(mount / 'out')
        line = one_line(run('synth', '-o', mount / 's', '--duration', '10'),
                        f'cannot write {mount / "s"}: the disk is full (ENOSPC)')
        assert not (mount / 's').exists()                   # synth removed its half bag
    finally:
        subprocess.run(['umount', str(mount)], check=False)
