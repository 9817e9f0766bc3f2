"""Tests of npts_ros.offline.output_worker: predicted.csv and the time figures in a child.

Truth: the in-process writer (:class:`npts_ros.report.csv.PredictedCsvWriter`) fed the same
rows, byte for byte; the time figures drawn in the test process from the same rows' state;
the replay's outputs with the child forced on and off.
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
from npts_ros.offline.output_worker import OutputWorker, fork_available
from npts_ros.offline.report import TIME_FIGURES, replay_time_figures
from npts_ros.report import partial_reason, read_predicted_csv
from npts_ros.report.csv import PredictedCsvWriter
from npts_ros.report.timeseries import TimeRecord

pytestmark = pytest.mark.skipif(not fork_available(), reason='no fork on this platform')
T0 = 1_700_000_000 * 10 ** 9


def blocks(count: int = 5, rows: int = 1000, seed: int = 0):
    rng = np.random.default_rng(seed)
    for k in range(count):
        stamps = T0 + (k * rows + np.arange(rows, dtype=np.int64)) * 2_500_000
        yield stamps, rng.normal(size=(rows, 3)), rng.normal(size=(rows, 3)) * 1e-3


def test_the_child_writes_the_bytes_the_writer_writes(tmp_path):
    ours = OutputWorker(tmp_path / 'child.csv')
    theirs = PredictedCsvWriter(tmp_path / 'plain.csv')
    for stamps, floor, outputs in blocks():
        assert ours.write(stamps, floor, outputs) == theirs.write(stamps, floor, outputs)
    ours.mark_partial('interrupted by SIGINT after 5000 samples')
    theirs.mark_partial('interrupted by SIGINT after 5000 samples')
    ours.close()
    ours.close()                                  # idempotent
    theirs.close()
    assert (tmp_path / 'child.csv').read_bytes() == (tmp_path / 'plain.csv').read_bytes()
    assert ours.rows == 5000
    with pytest.raises(InputError, match='closed'):
        ours.write(*next(blocks()))
    ours.stop()
    ours.stop()


def test_a_worker_without_figures_writes_the_same_file_and_draws_nothing(tmp_path):
    ours = OutputWorker(tmp_path / 'child.csv', figures=False)
    theirs = PredictedCsvWriter(tmp_path / 'plain.csv')
    for stamps, floor, outputs in blocks(3):
        ours.write(stamps, floor, outputs)
        theirs.write(stamps, floor, outputs)
    ours.close()
    theirs.close()
    ours.draw_figures(None, ('time',))       # not sent: nothing to wait for
    assert ours.figures() is None
    ours.stop()
    assert (tmp_path / 'child.csv').read_bytes() == (tmp_path / 'plain.csv').read_bytes()


def test_an_existing_file_is_refused_at_once(tmp_path):
    (tmp_path / 'p.csv').write_text('keep me')
    with pytest.raises(OutputError, match='already exists'):
        OutputWorker(tmp_path / 'p.csv')
    assert (tmp_path / 'p.csv').read_text() == 'keep me'


def test_a_failure_in_the_child_is_reported_at_close(tmp_path):
    worker = OutputWorker(tmp_path / 'p.csv')
    stamps, floor, outputs = next(blocks())
    worker.write(stamps, floor, outputs)
    worker.write(-stamps, floor, outputs)         # the writer refuses negative stamps
    worker.write(stamps, floor, outputs)          # after the failure: nothing more is written
    with pytest.raises(OutputError, match='stamps >= 0'):
        worker.close()
    assert len(read_predicted_csv(tmp_path / 'p.csv')['time_s']) == 1000
    worker.stop()


def test_the_child_survives_stop_signals_and_keeps_its_rows_when_the_parent_vanishes(tmp_path):
    worker = OutputWorker(tmp_path / 'p.csv')
    for stamps, floor, outputs in blocks(3):
        worker.write(stamps, floor, outputs)
    child = worker._process
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):   # as Ctrl-C's group signal
        os.kill(child.pid, signum)
    time.sleep(0.2)
    assert child.is_alive()
    worker._conn.close()                          # what the parent's death does to the pipe
    child.join(10)
    assert child.exitcode == 0
    assert len(read_predicted_csv(tmp_path / 'p.csv')['time_s']) == 3000


def test_time_figures_drawn_by_the_child_are_the_callers(tmp_path):
    bag = write_road_bag(tmp_path / 'bag', road(2000, fs=400.0, seed=2), measured=False)
    result = replay_offline(bag, tmp_path / 'o', plots=False)
    csv = read_predicted_csv(tmp_path / 'o' / 'predicted.csv')
    stamps = np.round((csv['time_s'] - csv['time_s'][0]) * 1e9).astype(np.int64) + T0
    floor = np.column_stack([csv['floor_z_acc'], csv['floor_pitch_rate'], csv['floor_x_acc']])
    outputs = np.column_stack([csv['npts_z_acc'], csv['npts_pitch_acc'], csv['neonate_z_acc']])
    worker = OutputWorker(tmp_path / 'w.csv')
    worker.keep_record(400.0, 1.0)
    worker.write(stamps[:700], floor[:700], outputs[:700])
    worker.write(stamps[700:], floor[700:], outputs[700:])
    worker.close()
    worker.draw_figures(result.metrics, TIME_FIGURES, (_pid_and_sum, (np.arange(10.0),),
                                                       {'scale': 2.0}))
    done = worker.figures()
    worker.stop()
    assert done is not None
    theirs, (pid, total) = done
    assert pid not in (os.getpid(), None) and total == 90.0       # the job ran in a fork
    record = TimeRecord(400.0, tau_s=1.0)
    record.push(stamps, floor, outputs)
    ours = replay_time_figures(result.metrics, record)
    assert theirs is not None and len(theirs) == len(ours) == 3
    for a, b in zip(theirs, ours, strict=True):
        assert (a.key, a.title, a.caption) == (b.key, b.title, b.caption)
        assert a.png == b.png


@pytest.mark.parametrize('plots', [False, True])
def test_a_replay_writes_the_same_outputs_with_and_without_the_child(tmp_path, monkeypatch,
                                                                     plots):
    bag = write_road_bag(tmp_path / 'bag', road(4000, fs=400.0, seed=3), measured=True)
    monkeypatch.setattr(session, 'PARALLEL_MIN_ROWS', 10 ** 12)
    alone = replay_offline(bag, tmp_path / 'alone', plots=plots, chunk_size=700)
    monkeypatch.setattr(session, 'PARALLEL_MIN_ROWS', 0)
    forked = replay_offline(bag, tmp_path / 'forked', plots=plots, chunk_size=700)
    assert [p.name for p in forked.paths] == [p.name for p in alone.paths]
    names = ['predicted.csv'] + (['report.html', 'psd_neonate_vertical.png'] if plots else [])
    for name in names:
        got = (tmp_path / 'forked' / name).read_bytes()
        want = (tmp_path / 'alone' / name).read_bytes()
        if name == 'report.html':       # the output folder is named in the report
            got = got.replace(b'forked', b'alone')
        assert got == want, name
    assert partial_reason(tmp_path / 'forked' / 'predicted.csv') is None


def _pid_and_sum(values, *, scale):
    return os.getpid(), float(np.sum(values)) * scale


def _fails():
    raise RuntimeError('no')


def test_a_failing_job_beside_the_figures_is_none_and_the_figures_still_come(tmp_path):
    # the caller then does the job itself (the replay draws its PSD plots)
    bag = write_road_bag(tmp_path / 'bag', road(2000, fs=400.0, seed=2), measured=False)
    metrics = replay_offline(bag, tmp_path / 'o', plots=False).metrics
    stamps = T0 + np.arange(100, dtype=np.int64) * 2_500_000
    worker = OutputWorker(tmp_path / 'w.csv')
    worker.keep_record(400.0, 1.0)
    worker.write(stamps, np.zeros((100, 3)), np.zeros((100, 3)))
    worker.close()
    worker.draw_figures(metrics, ('time',), (_fails, (), {}))
    done = worker.figures()
    assert done is not None
    figures, job = done
    assert [f.key for f in figures] == ['time'] and job is None
    worker.stop()
    worker.stop()
    assert worker.figures() is None


def test_a_process_that_never_stops_its_worker_still_exits_with_the_rows_written(tmp_path):
    # An error the replay did not expect skips stop(): at exit, multiprocessing would SIGTERM
    # the child (it ignores that) and wait for it forever; the worker ends it first.
    import subprocess
    import sys
    script = (
        'import numpy as np, sys\n'
        'from npts_ros.offline.output_worker import OutputWorker\n'
        f'worker = OutputWorker({str(tmp_path / "w.csv")!r})\n'
        'worker.write(np.arange(50, dtype=np.int64), np.zeros((50, 3)), np.zeros((50, 3)))\n'
        'raise RuntimeError("a bug")\n')
    done = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 1 and 'RuntimeError: a bug' in done.stderr
    assert len(read_predicted_csv(tmp_path / 'w.csv')['time_s']) == 50


def test_a_message_that_cannot_be_sent_fails_at_once_instead_of_waiting_for_the_timeout(
        tmp_path):
    worker = OutputWorker(tmp_path / 'w.csv')
    worker.write(np.arange(5, dtype=np.int64), np.zeros((5, 3)), np.zeros((5, 3)))
    worker.close()
    started = time.monotonic()
    worker.draw_figures(None, (), (lambda: None, (), {}))      # a lambda does not pickle
    assert worker.figures() is None                           # the caller draws, at once
    assert time.monotonic() - started < 30.0
    worker.stop()
    assert len(read_predicted_csv(tmp_path / 'w.csv')['time_s']) == 5
