"""Tests of npts_ros.offline.forked: a call in a forked child, and its use by the replay.

Truth: the same function called in the test process; the replay's report with and without
its children.
"""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest
from replay_bags import road, write_road_bag

import npts_ros.offline.session as session
from npts_ros.offline import replay_offline
from npts_ros.offline.csv_process import fork_available
from npts_ros.offline.forked import ForkedCall

pytestmark = pytest.mark.skipif(not fork_available(), reason='no fork on this platform')


def _spectrum(x: np.ndarray) -> tuple[int, np.ndarray]:
    return os.getpid(), np.abs(np.fft.rfft(x)) ** 2


def _fails(x: np.ndarray) -> tuple[int, float]:
    if os.getpid() != PARENT:
        raise RuntimeError('only in the child')
    return os.getpid(), float(x.sum())


def _ignores_signals() -> bool:
    os.kill(os.getpid(), signal.SIGINT)     # a Ctrl-C to the group reaches the child too
    os.kill(os.getpid(), signal.SIGTERM)
    return True


PARENT = os.getpid()


def test_the_child_computes_what_the_caller_would():
    x = np.random.default_rng(0).normal(size=4096)
    call = ForkedCall(_spectrum, x)
    pid, power = call.result()
    assert pid != os.getpid()                               # it ran in the child
    np.testing.assert_array_equal(power, _spectrum(x)[1])
    call.cancel()                                           # idempotent after result


def test_a_failing_child_leaves_the_result_to_the_caller():
    x = np.arange(10.0)
    pid, total = ForkedCall(_fails, x).result()
    assert pid == os.getpid() and total == 45.0


def test_stop_signals_do_not_end_the_child():
    assert ForkedCall(_ignores_signals).result() is True


def test_cancel_ends_a_child_still_running():
    import time
    call = ForkedCall(time.sleep, 30.0)
    started = time.monotonic()
    call.cancel()
    assert time.monotonic() - started < 10.0


def test_a_long_replay_writes_the_same_report_with_its_children(tmp_path, monkeypatch):
    bag = write_road_bag(tmp_path / 'bag', road(4000, fs=400.0, seed=3), measured=True)
    monkeypatch.setattr(session, 'PARALLEL_MIN_ROWS', 10 ** 12)
    alone = replay_offline(bag, tmp_path / 'alone', chunk_size=700)
    monkeypatch.setattr(session, 'PARALLEL_MIN_ROWS', 0)
    forked = replay_offline(bag, tmp_path / 'forked', chunk_size=700)
    assert [p.name for p in forked.paths] == [p.name for p in alone.paths]
    for name in ('predicted.csv', 'report.html', 'psd_neonate_vertical.png'):
        got = (tmp_path / 'forked' / name).read_bytes()
        want = (tmp_path / 'alone' / name).read_bytes()
        if name == 'report.html':       # the output folder is named in the report
            got = got.replace(b'forked', b'alone')
        assert got == want, name
