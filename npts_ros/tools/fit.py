"""
``fit``: fit the Table III stiffness and damping to the measured PSDs of a road bag.

::

    python -m npts_ros fit BAG -o PARAMS.yaml [--params START.yaml] [--free K1,K2,k,C1,C2,c]
        [--band 0.5 30] [--targets npts,neonate,pitch] [--imu-topic floor/imu] [--report DIR]

Reads the floor IMU (``floor/imu``) and the measured IMUs (``npts/imu`` for the ``npts`` and
``pitch`` targets, ``neonate/imu`` for ``neonate``), brings them onto one uniform time grid
at the floor IMU's rate (linear interpolation in time; each topic's sample times are its
header stamps unless the reader finds them unusable, then the bag receive times, as
``replay`` decides; ``--time-source`` forces either), rotates each into the vehicle frame and
removes gravity exactly as the estimator does (:func:`npts_ros.imu.floor_inputs`), and fits
with :mod:`npts_ros.fit`. ``--mounting`` means what it means for ``replay``: a given
``ROLL,PITCH,YAW`` applies to every IMU, ``auto`` finds each IMU's roll and pitch from its
own mean specific force (yaw 0).

Writes ``PARAMS.yaml`` (a ROS 2 params file that ``--params-file``, ``replay --params`` and
``modes --params`` read unchanged, with a header saying how it was fitted) and, beside it or
in ``--report DIR``, ``<stem>.report.json`` (method, RMSE per target before and after,
fitted values with standard errors, sensitivities, correlations and identifiability, modal
frequencies) and one plot per target, ``<stem>.psd_<target>.png``.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from npts_ros import __version__
from npts_ros.bag.errors import BagTopicError
from npts_ros.bag.reader import open_bag
from npts_ros.bag.summary import StampCheck
from npts_ros.errors import InputError, ParameterError
from npts_ros.fit import (TARGET_INFO, TARGETS, FitResult, check_free, fit_parameters,
                          measured_spectra)
from npts_ros.imu import estimate_mounting, floor_inputs, mounting_rotation
from npts_ros.config import dump_parameters, load_parameters
from npts_ros.imu.samples import NS_PER_S
from npts_ros.msgs.topics import FLOOR_IMU_TOPIC, NEONATE_IMU_TOPIC, NPTS_IMU_TOPIC
from npts_ros.physics.params import PAPER_PARAMETERS, STIFFNESS_DAMPING
from npts_ros.report import PsdCurve, plot_psd, write_json
from npts_ros.tools.replay import TILT_WARNING_DEG, parse_mounting

#: A step between samples longer than this many periods is a gap the fit will not bridge.
GAP_PERIODS = 5.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the ``fit`` options."""
    parser.add_argument('bag', metavar='BAG', help='rosbag2 folder, .mcap/.db3 file or ROS 1 bag')
    parser.add_argument('-o', '--output', required=True, metavar='PARAMS.yaml',
                        help='params file to write (ROS 2 params file, node "estimator")')
    parser.add_argument('--params', metavar='START.yaml',
                        help="starting parameters (default: the paper's Tables I and III)")
    parser.add_argument('--free', default=','.join(STIFFNESS_DAMPING), metavar='LIST',
                        help='comma-separated parameters to fit (default: all of '
                             f'{",".join(STIFFNESS_DAMPING)})')
    parser.add_argument('--band', nargs=2, type=float, default=(0.5, 30.0),
                        metavar=('F_LO', 'F_HI'), help='fit band, Hz (default 0.5 30)')
    parser.add_argument('--targets', default='npts,neonate,pitch', metavar='LIST',
                        help='measured targets to fit: npts (npts/imu vertical), pitch '
                             '(npts/imu gyro y), neonate (neonate/imu vertical)')
    parser.add_argument('--imu-topic', default=None, metavar='TOPIC',
                        help=f'floor IMU topic (default {FLOOR_IMU_TOPIC}, or the only '
                             'unmeasured Imu topic)')
    parser.add_argument('--npts-topic', default=TARGET_INFO['npts'].topic, metavar='TOPIC',
                        help='IMU at the NPTS centre of mass (default %(default)s)')
    parser.add_argument('--neonate-topic', default=TARGET_INFO['neonate'].topic,
                        metavar='TOPIC', help='IMU at the neonate (default %(default)s)')
    parser.add_argument('--report', metavar='DIR',
                        help='folder for the report and plots (default: beside the YAML)')
    parser.add_argument('--spectrum', choices=('auto', 'coherent'), default='auto',
                        help='fit the auto PSDs (default, the paper\'s criterion) or their '
                             'floor-coherent part (robust to output sensor noise)')
    parser.add_argument('--min-coherence', type=float, default=0.5, metavar='G2',
                        help='leave out bins where a target\'s coherence with the floor is '
                             'below this (default 0.5; 0 uses every bin)')
    parser.add_argument('--nperseg', type=int, default=1000, metavar='N',
                        help='Welch segment length, samples (default 1000, the paper\'s)')
    parser.add_argument('--noverlap', type=int, default=None, metavar='N',
                        help='Welch overlap, samples (default nperseg/2)')
    parser.add_argument('--window', default='hann', help='scipy window name (default hann)')
    parser.add_argument('--loss', default='linear',
                        choices=('linear', 'soft_l1', 'huber', 'cauchy', 'arctan'),
                        help='least-squares loss (default linear)')
    parser.add_argument('--bound-factor', type=float, default=10.0, metavar='F',
                        help='parameters stay within start/F .. start*F (default 10)')
    parser.add_argument('--keep-unidentifiable', action='store_true',
                        help='keep fitted values of parameters the targets do not determine '
                             '(default: hold them at their start values and refit the rest)')
    parser.add_argument('--mounting', default='0,0,0', metavar='auto|ROLL,PITCH,YAW',
                        help='orientation of the IMUs in the vehicle frame, radians (or NNdeg), '
                             'URDF rpy, for all of them; auto = each from its gravity '
                             '(default 0,0,0)')
    parser.add_argument('--time-source', choices=('auto', 'header', 'bag'), default='auto',
                        help='sample times: header stamps, bag receive times, or auto '
                             '(header unless all zero / not increasing)')


def run(args: argparse.Namespace) -> int:
    """Read the bag, fit, write the params file and the report, print the summary."""
    t_start = time.perf_counter()
    start = load_parameters(args.params) if args.params else PAPER_PARAMETERS
    targets = _names(args.targets, TARGETS, 'target')
    free = check_free(args.free, start)
    output = Path(args.output)
    if output.suffix not in ('.yaml', '.yml'):
        raise ParameterError(f'output {output} should be a .yaml params file')
    report_dir = Path(args.report) if args.report else output.parent

    timing: dict[str, float] = {}
    data = read_fit_data(args.bag, targets=targets, floor_topic=args.imu_topic,
                         npts_topic=args.npts_topic, neonate_topic=args.neonate_topic,
                         mounting=parse_mounting(args.mounting),
                         time_source=args.time_source)
    timing['read_bag'] = time.perf_counter() - t_start
    spectra = measured_spectra(data.floor_inputs, data.measured, data.fs,
                               nperseg=args.nperseg, noverlap=args.noverlap,
                               window=args.window)
    result = fit_parameters(
        spectra, start=start, free=free, targets=targets, band_hz=args.band,
        spectrum=args.spectrum, min_coherence=args.min_coherence,
        bound_factor=args.bound_factor, loss=args.loss,
        unidentifiable='keep' if args.keep_unidentifiable else 'hold')
    timing['spectra'] = time.perf_counter() - t_start - timing['read_bag'] - result.runtime_s
    timing['fit'] = result.runtime_s

    output.parent.mkdir(parents=True, exist_ok=True)
    report_dir.mkdir(parents=True, exist_ok=True)
    report_path = report_dir / f'{output.stem}.report.json'
    dump_parameters(result.fitted, output,
                    header=_header(result, args, data, report_path))
    plots = write_plots(result, report_dir, stem=output.stem)
    document = {
        'tool': 'npts_ros fit', 'version': __version__, 'bag': str(args.bag),
        'output': str(output), 'start_params': args.params or 'paper (Tables I and III)',
        'topics': data.topics, 'time_sources': data.time_sources,
        'mounting': data.mounting, 'span_s': data.span_s,
        **result.as_json_dict(),
        'plots': [str(p) for p in plots],
    }
    timing['total'] = time.perf_counter() - t_start
    document['timing_s'] = timing
    document['warnings'] = list(data.warnings) + document['warnings']
    write_json(report_path, document)
    print(result.summary())
    for warning in data.warnings:
        print(f'warning: {warning}')
    print(f'\nwrote {output}, {report_path} and {len(plots)} plot(s) in {report_dir} '
          f'({time.perf_counter() - t_start:.2f} s in all)')
    return 0


@dataclasses.dataclass(frozen=True)
class FitData:
    """
    A bag's IMU data on one uniform time grid, ready for :func:`npts_ros.fit.measured_spectra`.

    ``floor_inputs`` (n, 3) and ``measured`` (target -> (n,)) are in the units
    :func:`~npts_ros.fit.measured_spectra` documents; ``fs`` in Hz; ``topics`` maps
    ``floor`` and each measured IMU role to its stored topic name; ``time_sources`` gives
    ``'header'`` or ``'bag'`` per topic; ``span_s`` is ``(start, end)`` of the common span
    in the topics' clock, s; ``mounting`` per topic the rotation used and how it was found;
    ``warnings`` what the user should check (gravity far from +z after the mounting).
    """

    floor_inputs: NDArray[np.float64]
    measured: dict[str, NDArray[np.float64]]
    fs: float
    topics: dict[str, str]
    time_sources: dict[str, str]
    span_s: tuple[float, float]
    mounting: dict[str, dict[str, object]]
    warnings: tuple[str, ...]


def read_fit_data(bag_path: str | Path, *, targets: Sequence[str],
                  floor_topic: str | None = None, npts_topic: str = NPTS_IMU_TOPIC,
                  neonate_topic: str = NEONATE_IMU_TOPIC,
                  mounting: str | tuple[float, float, float] = (0.0, 0.0, 0.0),
                  time_source: str = 'auto') -> FitData:
    """
    Read the floor IMU and the IMUs the targets need, resampled onto the floor IMU's rate.

    :param mounting: ``'auto'`` or ``(roll, pitch, yaw)`` in radians for every IMU (see
        :func:`npts_ros.imu.mounting_rotation`).
    :param time_source: ``'auto'``, ``'header'`` or ``'bag'``.

    :raises BagTopicError: a needed topic is missing (the message lists the bag's topics).
    :raises InputError: a gap in a topic, too little overlap between topics, or a sample
        rate that cannot be found.
    """
    roles: dict[str, str] = {}
    needed: dict[str, list[str]] = {}
    for target in targets:
        role = 'neonate' if target == 'neonate' else 'npts'
        needed.setdefault(role, []).append(target)
    with open_bag(bag_path) as bag:
        roles['floor'] = bag.find_imu_topic(floor_topic)
        for role, topic in (('npts', npts_topic), ('neonate', neonate_topic)):
            if role not in needed:
                continue
            if bag.summary.topic(topic) is None:
                raise BagTopicError(
                    f'bag {bag_path} has no topic {topic!r}, needed by target(s) '
                    f'{", ".join(needed[role])}; it has: {bag.summary.topic_list()}; choose '
                    f'--targets the bag supports or name the topic (--{role}-topic)')
            roles[role] = bag.resolve_imu_topic(topic)
        arrays = bag.read_imu_topics(list(dict.fromkeys(roles.values())))

    times, sources = {}, {}
    for role, topic in roles.items():
        source = (StampCheck.from_arrays(arrays[topic]).time_source if time_source == 'auto'
                  else time_source)
        times[role] = _check_times(arrays[topic].time_ns(source), topic)
        sources[topic] = source
    steps = np.diff(times['floor'])
    period_ns = float(np.median(steps))
    fs = NS_PER_S / period_ns
    first = max(int(t[0]) for t in times.values())
    last = min(int(t[-1]) for t in times.values())
    if last <= first:
        raise InputError(f'topics {", ".join(roles.values())} in bag {bag_path} do not '
                         'overlap in time')
    grid = np.arange(0.0, (last - first) / NS_PER_S + 0.5 / fs, 1.0 / fs)
    grid = grid[grid <= (last - first) / NS_PER_S]

    series, mounts, warnings = {}, {}, []
    for role, topic in roles.items():
        imu = arrays[topic]
        t = (times[role] - first) / NS_PER_S
        force = _interp(grid, t, imu.linear_acceleration)
        rate = _interp(grid, t, imu.angular_velocity)
        if mounting == 'auto':
            estimate = estimate_mounting(imu.linear_acceleration)
            rotation = estimate.rotation
            mounts[topic] = {'mode': 'auto', 'summary': estimate.summary()}
        else:
            rotation = mounting_rotation(*mounting)
            mounts[topic] = {'mode': 'given', 'roll_pitch_yaw_rad': list(mounting)}
        mounts[topic]['rotation'] = rotation.tolist()
        tilt = _tilt_deg(rotation, imu.linear_acceleration)
        mounts[topic]['gravity_from_up_deg'] = tilt
        if tilt > TILT_WARNING_DEG:
            warnings.append(f'gravity is {tilt:.1f} deg from +z of the vehicle frame for '
                            f'{topic} after the mounting, so its vertical channel is wrong; '
                            'pass --mounting auto or ROLL,PITCH,YAW')
        series[role] = floor_inputs(force, rate, rotation=rotation, fs=fs)
    measured = {}
    for target in targets:
        role = 'neonate' if target == 'neonate' else 'npts'
        column = 1 if target == 'pitch' else 0      # [z acc, pitch rate, x acc]
        measured[target] = series[role][:, column]
    return FitData(floor_inputs=series['floor'], measured=measured, fs=fs,
                   topics={role: topic for role, topic in roles.items()},
                   time_sources=sources, span_s=(first / NS_PER_S, last / NS_PER_S),
                   mounting=mounts, warnings=tuple(warnings))


def write_plots(result: FitResult, folder: Path, *, stem: str) -> list[Path]:
    """One PSD plot per target: measured, start and fitted, RMSE in dB in the legend."""
    paths = []
    band = result.band_hz
    for i, target in enumerate(result.targets):
        info = TARGET_INFO[target]
        f = result.plot_f_hz
        curves = [
            PsdCurve(f, result.measured[:, i], 'measured', {'color': 'k', 'lw': 1.2}),
            PsdCurve(f, result.predicted_start[:, i],
                     f'start model (RMSE {result.rmse_db_start[target]:.2f} dB)',
                     {'color': 'tab:blue', 'ls': '--', 'lw': 1.0}),
            PsdCurve(f, result.predicted_fitted[:, i],
                     f'fitted model (RMSE {result.rmse_db_fitted[target]:.2f} dB)',
                     {'color': 'tab:red', 'lw': 1.2}),
        ]
        note = (f'{result.spectrum} PSD; RMSE over {result.bins_used[target]} bins in '
                f'{band[0]:g}-{band[1]:g} Hz; Welch {result.spectra.nperseg} points, '
                f'{result.spectra.noverlap} overlap, fs {result.spectra.fs:g} Hz')
        paths.append(plot_psd(folder / f'{stem}.psd_{target}.png', curves,
                              title=f'{info.quantity}: measured vs model',
                              ylabel=f'PSD {info.psd_unit}', f_max_hz=float(f[-1]),
                              note=note))
    return paths


def _names(text: str, allowed: Sequence[str], what: str) -> tuple[str, ...]:
    names = tuple(name.strip() for name in str(text).split(',') if name.strip())
    if not names:
        raise ParameterError(f'no {what}s given; choose from {", ".join(allowed)}')
    for name in names:
        if name not in allowed:
            raise ParameterError(f'unknown {what} {name!r}; choose from {", ".join(allowed)}')
    return names


def _check_times(t_ns: NDArray[np.int64], topic: str) -> NDArray[np.int64]:
    if len(t_ns) < 2:
        raise InputError(f'topic {topic} has {len(t_ns)} samples; need many more to fit')
    steps = np.diff(t_ns)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise InputError(f'topic {topic}: sample times do not increase at sample {i + 1} '
                         f'({t_ns[i + 1] / NS_PER_S:.6f} s after {t_ns[i] / NS_PER_S:.6f} s)')
    period = float(np.median(steps))
    gaps = np.flatnonzero(steps > GAP_PERIODS * period)
    if len(gaps):
        i = int(gaps[0])
        raise InputError(f'topic {topic}: {len(gaps)} gap(s) in the samples, the first '
                         f'{steps[i] / NS_PER_S:.3f} s long at {t_ns[i] / NS_PER_S:.3f} s '
                         f'(median period {period / NS_PER_S * 1e3:.3f} ms); a spectral fit '
                         'needs contiguous data: cut the bag at the gap')
    return t_ns


def _tilt_deg(rotation: NDArray[np.float64], forces: NDArray[np.float64]) -> float:
    """Angle between the mean specific force after the mounting and the vehicle's +z, deg."""
    mean = rotation @ np.mean(forces, axis=0)
    norm = float(np.linalg.norm(mean))
    return float(np.degrees(np.arccos(np.clip(mean[2] / norm, -1.0, 1.0)))) if norm else 180.0


def _interp(grid: NDArray[np.float64], t: NDArray[np.float64],
            values: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.column_stack([np.interp(grid, t, values[:, k]) for k in range(values.shape[1])])


def _header(result: FitResult, args: argparse.Namespace, data: FitData,
            report_path: Path) -> str:
    now = datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')
    rmse = ', '.join(f'{t} {result.rmse_db_start[t]:.2f} -> {result.rmse_db_fitted[t]:.2f}'
                     for t in result.targets)
    lines = [
        f'Fitted by `python -m npts_ros fit` (npts_ros {__version__}) on {now}.',
        f'bag: {args.bag} ({data.span_s[1] - data.span_s[0]:.1f} s at {data.fs:.1f} Hz); '
        f'targets: {", ".join(result.targets)}; free: {", ".join(result.free)}',
        f'log-PSD least squares ({result.spectrum} PSD) over {result.band_hz[0]:g}-'
        f'{result.band_hz[1]:g} Hz, Welch {result.spectra.nperseg} points '
        f'{result.spectra.noverlap} overlap; start: {args.params or "paper Tables I, III"}',
        f'RMSE dB (start -> fitted): {rmse}',
    ]
    if result.held:
        lines.append('held at start (not identifiable from these targets): '
                     + ', '.join(e.name for e in result.held))
    lines += [f'warning: {w}' for w in result.warnings if 'identifiable' not in w]
    lines.append(f'report: {report_path}')
    return '\n'.join(lines)
