"""
``batch``: replay an archive of transports on Dask into one table, a fleet report and,
with ``--fit``, a joint fit across bags.

::

    python -m npts_ros batch ARCHIVE... -o OUT [--params FILE] [--metadata table.csv]
        [--workers N | --scheduler tcp://host:port] [--no-plots] [--fit [--fit-by COLUMN]]

Arguments and the printed summary only: :func:`npts_ros.fleet.batch.run_batch` does the
work (docs/fleet.md). Every bag is replayed as ``replay BAG -o OUT/bags/<name>`` would, with
the same settings (``--params`` and the same overriding options).
"""

from __future__ import annotations

import argparse
import sys

from npts_ros.config import load_settings
from npts_ros.config.files import OVERRIDE_HELP
from npts_ros.config.settings import unknown_setting_note
from npts_ros.fit import TARGETS, check_free
from npts_ros.fleet.batch import FitOptions, run_batch
from npts_ros.fleet.engine import check_scheduler_address
from npts_ros.fleet.metadata import read_metadata
from npts_ros.physics.params import STIFFNESS_DAMPING
from npts_ros.tools.replay import overrides_from


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the ``batch`` options."""
    parser.add_argument('archives', nargs='+', metavar='ARCHIVE',
                        help='folders searched recursively for bags (rosbag2 folders, .mcap, '
                             '.db3, ROS 1 .bag), or bags')
    parser.add_argument('-o', '--output', required=True, metavar='OUT',
                        help='output folder (created; re-running resumes it)')
    parser.add_argument('--params', metavar='FILE',
                        help="the node's ROS 2 params file, as for replay (default: the "
                             "paper's model and the node's defaults)")
    parser.add_argument('-p', dest='param', action='append', default=[],
                        metavar='NAME:=VALUE', help=OVERRIDE_HELP)
    parser.add_argument('--metadata', metavar='CSV',
                        help='table keyed by bag name (column "bag"): vehicle, route, ... '
                             'for grouping in fleet.html and --fit-by')
    engine = parser.add_mutually_exclusive_group()
    engine.add_argument('--workers', type=int, metavar='N',
                        help='local Dask cluster of N worker processes (default: one per core)')
    engine.add_argument('--scheduler', metavar='ADDR',
                        help='an existing Dask scheduler, e.g. tcp://10.0.0.5:8786')
    parser.add_argument('--imu-topic', metavar='T', help='floor IMU topic, as for replay')
    parser.add_argument('--mounting', metavar='auto|ROLL,PITCH,YAW',
                        help='sensor orientation, as for replay (default: the params file)')
    parser.add_argument('--time-source', choices=('auto', 'header', 'receive', 'bag'),
                        help='sample times, as for replay (default: the params file, else auto)')
    parser.add_argument('--exposure', type=float, metavar='S',
                        help='daily exposure for the caution zones, s (default: the params '
                             'file, else 0 = each transport as recorded)')
    parser.add_argument('--estimation', choices=('open_loop', 'kalman'),
                        help='as for replay (default: the params file, else open_loop)')
    parser.add_argument('--no-plots', action='store_true',
                        help="skip each bag's PSD plots and report.html")
    parser.add_argument('--chunk-size', type=int, default=10_000, metavar='N',
                        help='IMU samples read per chunk (default 10000)')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    fit = parser.add_argument_group('joint fit across bags (--fit)')
    fit.add_argument('--fit', action='store_true',
                     help='fit one parameter set jointly to the bags with measured IMUs '
                          '(start: the --params model), flag the bags that do not fit')
    fit.add_argument('--fit-by', metavar='COLUMN',
                     help='one fit per value of this metadata column instead')
    fit.add_argument('--fit-weight', metavar='COLUMN',
                     help='metadata column of per-bag weights > 0 (default 1 each)')
    fit.add_argument('--fit-free', default=','.join(STIFFNESS_DAMPING), metavar='LIST',
                     help='parameters to fit (default all of %(default)s)')
    fit.add_argument('--fit-targets', default='npts,neonate,pitch', metavar='LIST',
                     help=f'measured targets (from {",".join(TARGETS)}; default %(default)s)')
    fit.add_argument('--fit-band', nargs=2, type=float, metavar=('F_LO', 'F_HI'),
                     help='fit band, Hz (default: each bag\'s own, as fit chooses it)')
    fit.add_argument('--fit-nperseg', type=int, default=1000, metavar='N',
                     help='Welch segment length, samples (default 1000)')


def run(args: argparse.Namespace) -> int:
    """Run the batch and print its summary."""
    from npts_ros.errors import ParameterError

    if args.scheduler:
        check_scheduler_address(args.scheduler)
    settings = load_settings(args.params, overrides=overrides_from(args))
    for key in settings.unknown:
        print(f'npts_ros batch: warning: {settings.source}: {unknown_setting_note(key)}: '
              'ignored, as the node does', file=sys.stderr)
    if args.chunk_size < 1:
        raise ParameterError(f'--chunk-size must be at least 1 sample, got {args.chunk_size}')
    metadata = read_metadata(args.metadata) if args.metadata else None
    fit = None
    if args.fit or args.fit_by or args.fit_weight:
        targets = tuple(t.strip() for t in args.fit_targets.split(',') if t.strip())
        for target in targets:
            if target not in TARGETS:
                raise ParameterError(f'--fit-targets: unknown target {target!r}; choose from '
                                     f'{", ".join(TARGETS)}')
        fit = FitOptions(free=check_free(args.fit_free, settings.params), targets=targets,
                         band_hz=tuple(args.fit_band) if args.fit_band else None,
                         by=args.fit_by, weight=args.fit_weight, nperseg=args.fit_nperseg)
    result = run_batch(args.archives, args.output, settings=settings, params_file=args.params,
                       imu_topic=args.imu_topic, plots=not args.no_plots,
                       chunk_size=args.chunk_size, workers=args.workers,
                       scheduler=args.scheduler, metadata=metadata, fit=fit,
                       progress=None if args.quiet else sys.stderr)
    if metadata is not None:
        for name in metadata.unknown([r['name'] for r in result.rows]):
            print(f'npts_ros batch: warning: {metadata.source}: bag {name!r} is not in the '
                  'archive', file=sys.stderr)
    print(f'batch: {len(result.rows)} bags: {result.count("ok")} ok, '
          f'{result.count("partial")} partial, {result.count("failed")} failed'
          + (f', {result.count("duplicate")} duplicate (counted once)'
             if result.count('duplicate') else '')
          + f' ({result.replayed} replayed, {result.reused} reused; {result.workers} workers)')
    for row in result.rows:
        if row['status'] != 'ok':
            print(f'  {row["status"]}: {row["name"]}: {row["reason"]}')
    for fit_result in result.fits:
        print(f'fit {fit_result.group or "all bags"}: {len(fit_result.bags)} bags, flagged: '
              f'{", ".join(fit_result.flagged) or "none"}')
    print('wrote:')
    print('\n'.join(f'  {p}' for p in result.paths))
    return 0
