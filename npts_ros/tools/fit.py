"""
``fit``: fit the Table III stiffness and damping to the measured PSDs of a road bag.

::

    python -m npts_ros fit BAG -o PARAMS.yaml [--params START.yaml] [--free K1,K2,k,C1,C2,c]
        [--band 0.5 30] [--targets npts,neonate,pitch] [--imu-topic floor/imu] [--report DIR]
        [--spectrum choose|frf|auto|coherent] [--search global|single]

Argument parsing and printing only: :func:`npts_ros.fit.bagdata.read_fit_data` reads the
floor IMU (``floor/imu``) and the measured IMUs (``npts/imu`` for the ``npts`` and ``pitch``
targets, ``neonate/imu`` for ``neonate``) onto one time grid, :mod:`npts_ros.fit` fits, and
:mod:`npts_ros.fit.outputs` writes the results. ``--mounting`` means what it means for
``replay``: a given ``ROLL,PITCH,YAW`` applies to every IMU, ``auto`` finds each IMU's roll
and pitch from its own mean specific force (yaw 0); ``--time-source`` forces header stamps
or bag receive times.

The summary's second line is the fit's status (:func:`npts_ros.fit.identify.judge`): ``ok``,
``no significant change`` (the start values are written), ``local minimum or model
mismatch`` or ``not converged``.

Writes ``PARAMS.yaml`` (a ROS 2 params file that ``--params-file``, ``replay --params`` and
``modes --params`` read unchanged, with a header saying how it was fitted) and, beside it or
in ``--report DIR``, ``<stem>.report.json`` (method, RMSE per target before and after,
fitted values with standard errors, sensitivities, correlations and identifiability, modal
frequencies) and one plot per target, ``<stem>.psd_<target>.png``; existing files only with
``--overwrite``, and never through a symbolic link (:mod:`npts_ros.fit.outputs`).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence

from npts_ros.msgs.topics import FLOOR_IMU_TOPIC
from npts_ros.errors import ParameterError
from npts_ros.fit import (
    TARGET_INFO,
    TARGETS,
    check_fit_options,
    check_free,
    fit_parameters,
    measured_spectra,
)
from npts_ros.fit.bagdata import read_fit_data
from npts_ros.fit.outputs import (params_header, plan_outputs, report_document,
                                  write_params, write_plots, write_report)
from npts_ros.config.files import OVERRIDE_HELP, parse_overrides
from npts_ros.config import Settings, load_settings
from npts_ros.physics.model import DEFAULT_SURGE_MOMENT
from npts_ros.physics.params import PAPER_PARAMETERS, STIFFNESS_DAMPING, NptsParameters
from npts_ros.tools.replay import TILT_WARNING_DEG, parse_mounting


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the ``fit`` options."""
    parser.add_argument('bag', metavar='BAG', help='rosbag2 folder, .mcap/.db3 file or ROS 1 bag')
    parser.add_argument('-o', '--output', required=True, metavar='PARAMS.yaml',
                        help='params file to write (ROS 2 params file, node "estimator")')
    parser.add_argument('--params', metavar='START.yaml',
                        help="starting parameters (default: the paper's Tables I and III)")
    parser.add_argument('-p', dest='param', action='append', default=[],
                        metavar='NAME:=VALUE', help=OVERRIDE_HELP)
    parser.add_argument('--free', default=','.join(STIFFNESS_DAMPING), metavar='LIST',
                        help='comma-separated parameters to fit (default: all of '
                             f'{",".join(STIFFNESS_DAMPING)})')
    parser.add_argument('--band', nargs=2, type=float, default=None,
                        metavar=('F_LO', 'F_HI'),
                        help='fit band, Hz (default from the data: 0.5 Hz or the PSD '
                             'resolution up to 30 Hz, ending lower where IMU noise takes over)')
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
    parser.add_argument('--overwrite', action='store_true',
                        help='replace existing output files (default: refuse)')
    parser.add_argument('--spectrum', choices=('choose', 'frf', 'auto', 'coherent'),
                        default='choose',
                        help='frf: the complex frequency response from the floor (H1, '
                             'magnitude and phase, coherence-weighted); auto: the auto PSDs '
                             '(the paper\'s criterion); coherent: their floor-coherent part; '
                             'choose (default): frf when every target\'s mean coherence with '
                             'the floor over the band is >= 0.9, else auto')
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
    parser.add_argument('--search', choices=('global', 'single'), default='global',
                        help='global (default): screened multi-start (Sobol points, then '
                             'least squares from the best); single: one least-squares fit '
                             'from the start (can stop in a local minimum)')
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
    start_settings = (load_settings(args.params, overrides=parse_overrides(args.param))
                      if args.params or args.param else None)
    start = start_settings.params if start_settings else PAPER_PARAMETERS
    surge_moment = (start_settings.estimator.surge_moment if start_settings
                    else DEFAULT_SURGE_MOMENT)
    targets = _names(args.targets, TARGETS, 'target')
    free = check_free(args.free, start)
    check_fit_options(spectrum=args.spectrum, loss=args.loss, bound_factor=args.bound_factor,
                      min_coherence=args.min_coherence, band_hz=args.band,
                      nperseg=args.nperseg, noverlap=args.noverlap)    # before the bag is read
    outputs = plan_outputs(args.output, targets=targets, report_dir=args.report,
                           overwrite=args.overwrite)

    timing: dict[str, float] = {}
    data = read_fit_data(args.bag, targets=targets, floor_topic=args.imu_topic,
                         npts_topic=args.npts_topic, neonate_topic=args.neonate_topic,
                         mounting=parse_mounting(args.mounting),
                         time_source=args.time_source, tilt_warning_deg=TILT_WARNING_DEG)
    timing['read_bag'] = time.perf_counter() - t_start
    spectra = measured_spectra(data.floor_inputs, data.measured, data.fs,
                               nperseg=args.nperseg, noverlap=args.noverlap,
                               window=args.window)
    result = fit_parameters(
        spectra, start=start, free=free, targets=targets, band_hz=args.band,
        spectrum=args.spectrum, min_coherence=args.min_coherence,
        bound_factor=args.bound_factor, loss=args.loss,
        unidentifiable='keep' if args.keep_unidentifiable else 'hold', search=args.search,
        surge_moment=surge_moment)  # type: ignore[arg-type]
    timing['spectra'] = time.perf_counter() - t_start - timing['read_bag'] - result.runtime_s
    timing['fit'] = result.runtime_s

    write_params(result, outputs, surge_moment=surge_moment, header=params_header(
        result, data, bag=str(args.bag), start=args.params or 'paper Tables I, III',
        report_path=outputs.report))
    plots = write_plots(result, outputs)
    document = report_document(result, data, bag=str(args.bag), output=outputs.params,
                               start=args.params or 'paper (Tables I and III)',
                               plots=plots)
    timing['total'] = time.perf_counter() - t_start
    document['timing_s'] = timing
    write_report(document, outputs)
    print(result.summary())
    for warning in data.warnings:
        print(f'warning: {warning}')
    problem = _implausible(result.fitted, surge_moment)
    if problem is not None:
        print(f'warning: the fitted parameters are not a plausible stretcher ({problem}): '
              f'the node and replay refuse {outputs.params}')
    print(f'\nwrote {outputs.params}, {outputs.report} and {len(plots)} plot(s) in '
          f'{outputs.report.parent} ({time.perf_counter() - t_start:.2f} s in all)')
    return 0


def _implausible(params: NptsParameters, surge_moment: str) -> str | None:
    """Why the settings would refuse ``params`` (plausible ranges, modes), or None."""
    values = {f'model.{k}': v for k, v in params.as_dict().items()}
    values['model.surge_moment'] = surge_moment
    try:
        Settings.from_values(values, source='fit')
    except ParameterError as err:
        return str(err).removeprefix('fit: ')
    return None


def _names(text: str, allowed: Sequence[str], what: str) -> tuple[str, ...]:
    names = tuple(name.strip() for name in str(text).split(',') if name.strip())
    if not names:
        raise ParameterError(f'no {what}s given; choose from {", ".join(allowed)}')
    for name in names:
        if name not in allowed:
            raise ParameterError(f'unknown {what} {name!r}; choose from {", ".join(allowed)}')
    return names
