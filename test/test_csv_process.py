"""Tests of npts_ros.offline.csv_process: predicted.csv written by a child process.

Truth: the in-process writer (:class:`npts_ros.report.csv.PredictedCsvWriter`) fed the same
rows, byte for byte, and the replay's own CSV with the child path forced on and off.
"""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest
from replay_bags import road, write_road_bag

import npts_ros.offline.session as session
from npts_ros.errors import InputError, OutputError
from npts_ros.offline import replay_offline
from npts_ros.offline.csv_process import CsvWriterProcess, fork_available
from npts_ros.report import partial_reason, read_predicted_csv
from npts_ros.report.csv import PredictedCsvWriter

pytestmark = pytest.mark.skipif(not fork_available(), reason='no fork on this platform')
T0 = 1_700_000_000 * 10 ** 9


def blocks(count: int = 5, rows: int = 1000, seed: int = 0):
    rng = np.random.default_rng(seed)
    for k in range(count):
        stamps = T0 + (k * rows + np.arange(rows, dtype=np.int64)) * 2_500_000
        yield stamps, rng.normal(size=(rows, 3)), rng.normal(size=(rows, 3)) * 1e-3, \
            rng.normal(size=(rows, 1))


def test_the_child_writes_the_bytes_the_writer_writes(tmp_path):
    ours = CsvWriterProcess(tmp_path / 'child.csv', extra_columns=('extra',))
    theirs = PredictedCsvWriter(tmp_path / 'plain.csv', extra_columns=('extra',))
    for stamps, floor, outputs, extra in blocks():
        assert ours.write(stamps, floor, outputs, extra) == theirs.write(stamps, floor,
                                                                         outputs, extra)
    ours.mark_partial('interrupted by SIGINT after 5000 samples')
    theirs.mark_partial('interrupted by SIGINT after 5000 samples')
    ours.close()
    ours.close()                                  # idempotent
    theirs.close()
    assert (tmp_path / 'child.csv').read_bytes() == (tmp_path / 'plain.csv').read_bytes()
    assert ours.rows == 5000
    with pytest.raises(InputError, match='closed'):
        ours.write(*next(blocks())[:3])


def test_an_existing_file_is_refused_at_once(tmp_path):
    (tmp_path / 'p.csv').write_text('keep me')
    with pytest.raises(OutputError, match='already exists'):
        CsvWriterProcess(tmp_path / 'p.csv')
    assert (tmp_path / 'p.csv').read_text() == 'keep me'


def test_a_failure_in_the_child_is_reported_at_close(tmp_path):
    writer = CsvWriterProcess(tmp_path / 'p.csv')
    stamps, floor, outputs, _ = next(blocks())
    writer.write(stamps, floor, outputs)
    writer.write(-stamps, floor, outputs)         # the writer refuses negative stamps
    writer.write(stamps, floor, outputs)          # after the failure: nothing more is sent
    with pytest.raises(OutputError, match='stamps >= 0'):
        writer.close()
    assert len(read_predicted_csv(tmp_path / 'p.csv')['time_s']) == 1000


def test_the_child_survives_stop_signals_and_keeps_its_rows_when_the_parent_vanishes(tmp_path):
    writer = CsvWriterProcess(tmp_path / 'p.csv')
    for stamps, floor, outputs, _ in blocks(3):
        writer.write(stamps, floor, outputs)
    child = writer._process
    assert child is not None
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):   # as Ctrl-C's group signal
        os.kill(child.pid, signum)
    time.sleep(0.2)
    assert child.is_alive()
    writer._conn.close()                          # what the parent's death does to the pipe
    child.join(10)
    assert child.exitcode == 0
    assert len(read_predicted_csv(tmp_path / 'p.csv')['time_s']) == 3000


def test_a_replay_writes_the_same_csv_with_and_without_the_child(tmp_path, monkeypatch):
    bag = write_road_bag(tmp_path / 'bag', road(4000, fs=400.0, seed=3), measured=False)
    monkeypatch.setattr(session, 'PARALLEL_MIN_ROWS', 10 ** 12)
    replay_offline(bag, tmp_path / 'plain', plots=False, chunk_size=700)
    monkeypatch.setattr(session, 'PARALLEL_MIN_ROWS', 0)
    replay_offline(bag, tmp_path / 'child', plots=False, chunk_size=700)
    plain = (tmp_path / 'plain' / 'predicted.csv').read_bytes()
    assert (tmp_path / 'child' / 'predicted.csv').read_bytes() == plain
    assert partial_reason(tmp_path / 'child' / 'predicted.csv') is None
