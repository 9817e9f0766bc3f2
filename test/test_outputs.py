"""Where the offline tools write: never through a symbolic link, never over a file unasked.

Each case is the tool run as a user runs it (``python -m npts_ros ...``); the truth is the
file system afterwards: the link's target untouched (or still missing), nothing written in
OUT, one line on stderr and exit status 2.
"""

from __future__ import annotations

import json
import os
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
