"""
Archive figures: ``python -m npts_ros batch`` over a synthetic archive on a local Dask cluster
of 1 and 2 workers (bags/s, samples/s), end to end.

The archive (:data:`BAGS` bags of :data:`DURATION_S` s at :data:`RATE_HZ` Hz, ISO 8608 roads
B-D at 40-90 km/h, made with ``python -m npts_ros synth``) lives in a temporary folder
(deleted after). Each run is the whole command in its own process, interpreter start and the
local cluster's start included, without plots (``--no-plots``, as the offline section's
replay); ``replay_busy_s`` is the sum of the per-bag replay times the table records, so
``overhead_s = wall_s - replay_busy_s / workers`` is what the engine and the process start
cost; on a machine shared with other work, ``load_average_1min_before`` says how busy it
was (with 2 cores, a load above 1 leaves the second worker less than a core).
``resume_wall_s``: the same command again, every bag current (digests only, no cluster).
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.common import log, measured_run

BAGS = 12
DURATION_S = 240.0
RATE_HZ = 400.0
WORKERS = (1, 2)


def _batch(archive: Path, out: Path, workers: int) -> list[str]:
    return [sys.executable, '-m', 'npts_ros', 'batch', str(archive), '-o', str(out),
            '--workers', str(workers), '--no-plots', '--quiet']


def run(*, bags: int = BAGS, duration_s: float = DURATION_S) -> dict[str, Any]:
    """The ``archive`` section of results.json."""
    from npts_ros.fleet.table import read_table

    work = Path(tempfile.mkdtemp(prefix='npts_bench_archive_'))
    try:
        archive = work / 'archive'
        log(f'archive: synthesising {bags} bags of {duration_s:g} s at {RATE_HZ:g} Hz')
        started = time.perf_counter()
        for i in range(bags):
            road, speed = 'BCD'[i % 3], 40.0 + 10.0 * (i % 6)
            measured_run([sys.executable, '-m', 'npts_ros', 'synth', '-o',
                          str(archive / f'vehicle{i % 2}' / f'transport{i:02d}'),
                          '--duration', str(duration_s), '--rate', str(RATE_HZ),
                          '--road-class', road, '--speed-kmh', str(speed), '--seed', str(i)],
                         timeout_s=600)
        result: dict[str, Any] = {'bags': bags, 'bag_duration_s': duration_s,
                                  'bag_rate_hz': RATE_HZ,
                                  'synth_wall_s': time.perf_counter() - started}
        for workers in WORKERS:
            out = work / f'out{workers}'
            log(f'archive: batch --workers {workers}')
            load = os.getloadavg()[0]
            done = measured_run(_batch(archive, out, workers), timeout_s=1800)
            rows = read_table(out / 'transports.parquet')
            samples = sum(int(r['samples'] or 0) for r in rows)
            busy = sum(float(r['wall_s'] or 0.0) for r in rows)
            wall = done['wall_s']
            figures = {'wall_s': wall, 'bags_per_s': len(rows) / wall,
                       'samples_per_s': samples / wall, 'samples': samples,
                       'failed': sum(r['status'] != 'ok' for r in rows),
                       'replay_busy_s': busy, 'overhead_s': wall - busy / workers,
                       'peak_rss_mb_client': done['peak_rss_mb'],
                       'load_average_1min_before': load}
            log(f'archive: {workers} worker(s): {figures["bags_per_s"]:.2f} bags/s, '
                f'{figures["samples_per_s"] / 1e3:.0f} k samples/s ({wall:.1f} s)')
            if workers == WORKERS[-1]:
                again = measured_run(_batch(archive, out, workers), timeout_s=600)
                figures['resume_wall_s'] = again['wall_s']
            result[f'workers_{workers}'] = figures
        one, two = result['workers_1'], result['workers_2']
        result['speedup_2_over_1'] = two['bags_per_s'] / one['bags_per_s']
        result['timing'] = ('wall time of each whole batch process: interpreter, local '
                            'cluster start and every replay; no plots')
        return result
    finally:
        shutil.rmtree(work, ignore_errors=True)
