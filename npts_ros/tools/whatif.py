"""
``whatif``: the model under variants of its parameters on recorded roads, compared.

::

    python -m npts_ros whatif BAG... -o OUT [--params FILE]
        [--vary model.k=4000,8000,16000]... [--variant NAME=FILE.yaml]...
        [--minimise neonate.a_w --over model.k,model.c
         --bounds model.k=2000:20000,model.c=10:200 [--max-deflection-mm 20]]
        [--workers N | --scheduler tcp://host:port]

Arguments and the printed summary only: :func:`npts_ros.whatif.run.run_whatif` does the work
(docs/whatif.md). BAG may be bags or archive folders (searched as ``batch`` does). Every
variant's figures are those of ``replay BAG --params VARIANT.yaml``; the floor motion is read
and prepared once per bag.
"""

from __future__ import annotations

import argparse
import math
import sys

from npts_ros.config import load_settings
from npts_ros.tools.replay import overrides_from
from npts_ros.whatif.optimisation import OBJECTIVES, parse_spec
from npts_ros.whatif.run import run_whatif
from npts_ros.whatif.variants import DEFLECTION_WARN_MM, all_variants


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the ``whatif`` options."""
    parser.add_argument('bags', nargs='+', metavar='BAG',
                        help='bags (rosbag2 folders, .mcap, .db3, ROS 1 .bag) or folders '
                             'searched for them')
    parser.add_argument('-o', '--output', required=True, metavar='OUT',
                        help='output folder (created; re-running resumes it)')
    parser.add_argument('--params', metavar='FILE',
                        help="the baseline: the node's ROS 2 params file (default: the "
                             "paper's model and the node's defaults)")
    parser.add_argument('--vary', action='append', default=[], metavar='NAME=V1,V2,...',
                        help='a setting and its values, e.g. model.k=4000,8000,16000 '
                             '(repeatable: every combination)')
    parser.add_argument('--variant', action='append', default=[], metavar='NAME=FILE',
                        help='a whole params file as a variant (repeatable)')
    parser.add_argument('--deflection-limit-mm', type=float, default=DEFLECTION_WARN_MM,
                        metavar='MM', help='flag variants whose mattress deflects more than '
                                           'this under the neonate, m g / k (default '
                                           '%(default)g mm)')
    opt = parser.add_argument_group('optimisation (--minimise)')
    opt.add_argument('--minimise', '--minimize', choices=tuple(OBJECTIVES), metavar='OBJ',
                     help=f'minimise this over all the bags ({", ".join(OBJECTIVES)})')
    opt.add_argument('--over', metavar='LIST', help='parameters searched, e.g. model.k,model.c')
    opt.add_argument('--bounds', metavar='LIST',
                     help='their bounds, SI, e.g. model.k=2000:20000,model.c=10:200')
    opt.add_argument('--max-deflection-mm', type=float, metavar='MM',
                     help='static deflection limit m g / k of the search, mm (default: '
                          '--deflection-limit-mm)')
    engine = parser.add_mutually_exclusive_group()
    engine.add_argument('--workers', type=int, metavar='N',
                        help='local Dask cluster of N worker processes (default: one per '
                             'core; 1: in this process, no cluster)')
    engine.add_argument('--scheduler', metavar='ADDR',
                        help='an existing Dask scheduler, e.g. tcp://10.0.0.5:8786')
    parser.add_argument('--imu-topic', metavar='T', help='floor IMU topic, as for replay')
    parser.add_argument('--mounting', metavar='auto|ROLL,PITCH,YAW',
                        help='sensor orientation, as for replay (default: the params file)')
    parser.add_argument('--time-source', choices=('auto', 'header', 'receive', 'bag'),
                        help='sample times, as for replay (default: the params file)')
    parser.add_argument('--no-html', action='store_true', help='skip whatif.html')
    parser.add_argument('--chunk-size', type=int, default=10_000, metavar='N',
                        help='IMU samples read per chunk (default 10000)')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')


def run(args: argparse.Namespace) -> int:
    """Run the what-if and print its summary."""
    from npts_ros.errors import ParameterError

    baseline = load_settings(args.params, overrides=overrides_from(args))
    for key in baseline.unknown:
        print(f'npts_ros whatif: warning: {baseline.source}: {key} is not a setting (ignored, '
              'as the node does)', file=sys.stderr)
    if args.chunk_size < 1:
        raise ParameterError(f'--chunk-size must be at least 1 sample, got {args.chunk_size}')
    if not args.deflection_limit_mm > 0 or not math.isfinite(args.deflection_limit_mm):
        raise ParameterError(f'--deflection-limit-mm must be > 0, got '
                             f'{args.deflection_limit_mm}')
    if baseline.values()['estimation.mode'] != 'open_loop':
        print('npts_ros whatif: warning: estimation.mode kalman: the variants are compared '
              'open loop (a Kalman filter corrects toward the NPTS IMU the recorded '
              'stretcher had, not the variant)', file=sys.stderr)
    variants = all_variants(baseline, varies=args.vary, files=args.variant)
    spec = None
    if args.minimise or args.over or args.bounds:
        if not (args.minimise and args.over):
            raise ParameterError('--minimise needs --over (and --bounds), e.g. --minimise '
                                 'neonate.a_w --over model.k,model.c --bounds '
                                 'model.k=2000:20000,model.c=10:200')
        limit = args.max_deflection_mm if args.max_deflection_mm is not None \
            else args.deflection_limit_mm
        spec = parse_spec(args.minimise, args.over, args.bounds or '', limit, baseline)
    result = run_whatif(args.bags, args.output, baseline=baseline, variants=variants,
                        imu_topic=args.imu_topic, chunk_size=args.chunk_size,
                        workers=args.workers, scheduler=args.scheduler, optimise=spec,
                        deflection_limit_mm=args.deflection_limit_mm, html=not args.no_html,
                        progress=None if args.quiet else sys.stderr)
    for warning in result.warnings:
        print(f'npts_ros whatif: warning: {warning}', file=sys.stderr)
    print(summary_text(result))
    return 0


def summary_text(result) -> str:  # noqa: ANN001 - WhatifResult
    """The printed summary: counts, the best variants per bag, the optimum, the files."""
    ok = [r for r in result.rows if r['status'] != 'failed']
    partial = sum(r['status'] == 'partial' for r in result.rows)
    bags = list(dict.fromkeys(r['bag'] for r in result.rows))
    lines = [f'whatif: {len(result.variants)} variants x {len(bags)} bags: '
             f'{len(ok) - partial} ok, {partial} partial, '
             f'{len(result.rows) - len(ok)} failed ({result.evaluated} evaluated, '
             f'{result.reused} reused; {result.workers} workers)']
    for bag in bags:
        mine = [r for r in ok if r['bag'] == bag]
        base = next((r for r in mine if r['variant'] == 'baseline'), None)
        if base is not None:
            lines.append(f'  {bag}: baseline neonate a_w {base["neonate_a_w_m_s2"]:.4g} m/s^2,'
                         f' VDV {base["neonate_vdv_m_s1_75"]:.4g} m/s^1.75')
        best = sorted((r for r in mine if r['neonate_a_w_change_pct'] is not None),
                      key=lambda r: r['neonate_a_w_change_pct'])[:3]
        for r in best:
            lines.append(f'    {r["variant"]}: a_w {r["neonate_a_w_m_s2"]:.4g} m/s^2 '
                         f'({r["neonate_a_w_change_pct"]:+.1f} %), peak |H| '
                         f'{r["peak_transmissibility"]:.3g} at '
                         f'{r["peak_transmissibility_hz"]:.2f} Hz, deflection '
                         f'{r["static_deflection_mm"]:.2f} mm')
    for bag in bags:
        reasons = {r['reason'] for r in result.rows if r['bag'] == bag
                   and r['status'] != 'ok'}
        for r in result.rows:
            if r['bag'] == bag and r['status'] != 'ok' and r['reason'] in reasons:
                reasons.discard(r['reason'])
                lines.append(f'  {r["status"]}: {bag}: {r["variant"]}: {r["reason"]}')
    o = result.optimum
    if o is not None:
        values = ', '.join(f'{k} = {v:.4g}' for k, v in o.values.items())
        flat = ', '.join(f'{k} {lo:.4g}-{hi:.4g}' for k, (lo, hi) in o.flat.items())
        bounds = ', '.join(f'{k} at its {v}' for k, v in o.on_bound.items())
        lines.append(f'optimum ({o.spec.objective}, deflection <= '
                     f'{o.spec.max_deflection_mm:g} mm): {values}: {o.objective_value:.4g} '
                     f'{o.unit} against the baseline {o.baseline_value:.4g} {o.unit} '
                     f'({o.gain_pct:.1f} % less; {o.evaluations} evaluations)')
        lines.append(f'  within 1 % of the optimum: {flat}' + (f'; {bounds}' if bounds else ''))
    lines.append('wrote:')
    lines.extend(f'  {p}' for p in result.paths)
    return '\n'.join(lines)
