"""
Memory figures: does RSS stay flat over a long run?

* the node: fed by the publisher of :mod:`bench.child` at one high rate for
  :data:`FEED_S` seconds, its RSS sampled twice a second. An hour of 1 kHz data (3.6 M
  messages) at the rate this 2-core machine sustains would take far longer than a bench
  run, so the feed is scaled down (the figures say how many messages it was);
* the core: the :class:`Estimator` in its own process over up to an hour of 1 kHz data
  (3.6 M samples) in 1000-row blocks, scaled to what fits in :data:`CORE_BUDGET_S`.

``rss_start_mb`` is taken once the first tenth of the feed has passed (warm-up, caches,
allocator pools), ``rss_end_mb`` at its end; ``growth_mb_per_million`` is the slope of a
line through the second half.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench.common import ROOT, child_command, die_with_parent, log, ros_env
from bench.live import PAUSE_S, WARMUP, _node_command, _node_env, _terminate

FEED_S = 60.0
CORE_SAMPLES = 3_600_000
CORE_BUDGET_S = 45.0


def _figures(samples: np.ndarray, rss_mb: np.ndarray, total: int) -> dict[str, Any]:
    """Start/end RSS and the late growth slope from (messages so far, RSS) samples."""
    start = int(np.searchsorted(samples, 0.1 * total))
    late = samples >= 0.5 * total
    slope = float('nan')
    if late.sum() >= 3 and np.ptp(samples[late]) > 0:
        slope = float(np.polyfit(samples[late] / 1e6, rss_mb[late], 1)[0])
    return {'rss_start_mb': float(rss_mb[min(start, len(rss_mb) - 1)]),
            'rss_end_mb': float(rss_mb[-1]), 'rss_max_mb': float(rss_mb.max()),
            'growth_mb_per_million': slope, 'samples': int(total)}


def node_memory(domain: int, rate_hz: float, *, feed_s: float = FEED_S) -> dict[str, Any]:
    """The node's RSS while it estimates ``rate_hz * feed_s`` messages."""
    import psutil

    work = Path(tempfile.mkdtemp(prefix='npts_mem_'))
    steps = [WARMUP, (rate_hz, feed_s)]
    target_log = open(work / 'node.log', 'w')  # noqa: SIM115 - closed below
    target = subprocess.Popen(_node_command(), cwd=ROOT, env=_node_env(domain),
                              stdout=target_log, stderr=subprocess.STDOUT,
                              preexec_fn=die_with_parent)
    publisher = None
    try:
        publisher = subprocess.Popen(
            child_command('publisher', json.dumps({'steps': steps, 'pause_s': PAUSE_S}),
                          work / 'published.npz'),
            cwd=ROOT, env=ros_env(domain), stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL, preexec_fn=die_with_parent)
        probe = psutil.Process(target.pid)
        points: list[tuple[float, float]] = []
        deadline = time.monotonic() + feed_s + 60.0
        while publisher.poll() is None and time.monotonic() < deadline:
            points.append((time.monotonic(), probe.memory_info().rss / 2 ** 20))
            time.sleep(0.5)
        if publisher.poll() is None or not (work / 'published.npz').exists():
            raise RuntimeError('the memory feed did not finish in time')
        steps_done = np.load(work / 'published.npz')['steps']
        rate, _, count, first_s, elapsed_s = steps_done[-1]
        t = np.array([p[0] for p in points])
        rss = np.array([p[1] for p in points])
        inside = (t >= first_s) & (t <= first_s + elapsed_s)
        fed = np.clip((t[inside] - first_s) / elapsed_s, 0.0, 1.0) * count
        result = _figures(fed, rss[inside], int(count))
        result.update({'rate_hz': float(rate), 'achieved_rate_hz': count / elapsed_s,
                       'feed_s': float(elapsed_s)})
        return result
    finally:
        if publisher is not None:
            _terminate(publisher)
        _terminate(target)
        target_log.close()
        shutil.rmtree(work, ignore_errors=True)


def core_memory(block_samples_per_s: float | None) -> dict[str, Any]:
    """The Estimator's RSS over up to 3.6 M samples (1 h at 1 kHz), in its own process."""
    rate = block_samples_per_s or 100_000.0
    samples = int(min(CORE_SAMPLES, max(100_000, rate * CORE_BUDGET_S)) // 1000 * 1000)
    work = Path(tempfile.mkdtemp(prefix='npts_core_mem_'))
    try:
        out = work / 'series.npy'
        subprocess.run(child_command('core-memory', samples, 1000.0, out), cwd=ROOT,
                       check=True, timeout=CORE_BUDGET_S * 6, capture_output=True)
        series = np.load(out)
        result = _figures(series[:, 0], series[:, 2], samples)
        result['seconds'] = float(series[-1, 1])
        result['hours_of_1khz_data'] = samples / 3.6e6
        return result
    finally:
        shutil.rmtree(work, ignore_errors=True)


def run(domain: int, *, rate_hz: float = 2000.0, block_samples_per_s: float | None = None,
        feed_s: float = FEED_S) -> dict[str, Any]:
    """The ``memory`` section of results.json (node figures at the top level)."""
    log(f'memory: node fed at {rate_hz:g} Hz for {feed_s:g} s')
    try:
        node = node_memory(domain, rate_hz, feed_s=feed_s)
        log(f'memory: node RSS {node["rss_start_mb"]:.1f} -> {node["rss_end_mb"]:.1f} MB over '
            f'{node["samples"]} messages')
    except Exception as err:  # noqa: BLE001 - report and carry on with the core
        log(f'memory: node feed failed: {err}')
        node = {'error': str(err)}
    log('memory: core Estimator over up to 3.6 M samples')
    core = core_memory(block_samples_per_s)
    log(f'memory: core RSS {core["rss_start_mb"]:.1f} -> {core["rss_end_mb"]:.1f} MB over '
        f'{core["samples"]} samples')
    result = {k: node.get(k) for k in ('rss_start_mb', 'rss_end_mb', 'samples')}
    result.update({'node': node, 'core': core,
                   'note': 'node feed scaled down from 1 h of 1 kHz data to fit the run'})
    return result
