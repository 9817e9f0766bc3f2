"""
``whatif``: a 25-variant grid (5 mattress stiffnesses x 5 dampings) on a long bag against one
replay of it (issue 23's target: under 3x), same bag, same run.

``python -m bench.whatif [--duration S]`` synthesises a ``S`` s (default 278), 1 kHz bag with
``python -m npts_ros synth`` in a temporary folder (deleted after), then times in turn: one
``replay --no-plots``, the grid in this process (``--workers 1``) and on the default local
Dask cluster (``--engines`` chooses), each ``whatif`` with ``--no-html`` into a fresh folder
(nothing reused). Prints one JSON line: wall times (s) and the ratios to the replay. Not part
of ``make bench``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

from bench.common import log, measured_run, ratio

DURATION_S = 278.0
RATE_HZ = 1000.0
GRID = ('--vary', 'model.k=4000,6000,8000,12000,16000', '--vary', 'model.c=30,45,60,90,120')


ENGINES = {'in_process': ['--workers', '1'], 'dask_local': []}


def run(*, duration_s: float = DURATION_S,
        engines: tuple[str, ...] = tuple(ENGINES)) -> dict[str, Any]:
    """The timings (module docstring)."""
    work = Path(tempfile.mkdtemp(prefix='npts_bench_whatif_'))
    try:
        bag = work / 'road'
        log(f'whatif: synthesising a {duration_s:g} s, {RATE_HZ:g} Hz bag in {work}')
        measured_run([sys.executable, '-m', 'npts_ros', 'synth', '-o', str(bag),
                      '--duration', str(duration_s), '--rate', str(RATE_HZ)], timeout_s=600)
        replay = measured_run([sys.executable, '-m', 'npts_ros', 'replay', str(bag), '-o',
                               str(work / 'replay'), '--no-plots', '--quiet'], timeout_s=600)
        log(f'whatif: one replay {replay["wall_s"]:.2f} s')
        results: dict[str, Any] = {'duration_s': duration_s, 'rate_hz': RATE_HZ,
                                   'variants': 26, 'replay_s': replay['wall_s']}
        for label in engines:
            engine = ENGINES[label]
            done = measured_run([sys.executable, '-m', 'npts_ros', 'whatif', str(bag), '-o',
                                 str(work / label), *GRID, '--no-html', '--quiet', *engine],
                                timeout_s=1800)
            log(f'whatif: 25 variants + baseline, {label}: {done["wall_s"]:.2f} s')
            results[f'{label}_s'] = done['wall_s']
            results[f'{label}_peak_rss_mb'] = done['peak_rss_mb']
            results[f'{label}_vs_replay'] = ratio(done['wall_s'], replay['wall_s'])
        return results
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    """Run and print the JSON line."""
    parser = argparse.ArgumentParser(prog='python -m bench.whatif')
    parser.add_argument('--duration', type=float, default=DURATION_S, metavar='S')
    parser.add_argument('--engines', default=','.join(ENGINES),
                        help='which of %(default)s to time')
    args = parser.parse_args(argv)
    engines = tuple(e for e in args.engines.split(',') if e)
    unknown = [e for e in engines if e not in ENGINES]
    if unknown:
        parser.error(f'unknown engine {unknown[0]!r}')
    print(json.dumps(run(duration_s=args.duration, engines=engines)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
