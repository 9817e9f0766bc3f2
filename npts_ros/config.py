"""
One configuration for the node and the offline tools: the params YAML <-> settings, ROS-free.

The node's ROS 2 params file (``config/npts_pitch.yaml``: ``estimator: ros__parameters:
{model, input, mounting, output, psd, metrics, diagnostics}``) is the single source of every
setting. :data:`SETTINGS` is its schema (name, default, unit and meaning, range or choices,
whether it may change at run time); the node declares exactly these ROS parameters, and
:func:`load_settings` reads the same file for ``replay``, ``fit`` and ``synth``, so one file
gives the same numbers live and offline. :class:`Settings` is the validated whole, built once
by :meth:`Settings.from_values` from ``{name: value}`` (defaults filled in); a setting that
is invalid, alone or together with the others (a window scipy does not know, PSD buffers
beyond the memory bound, ``noverlap >= nperseg``), is refused there with one line naming it.
Command-line flags override the file through ``overrides``; :meth:`Settings.values` lists
what was used (metrics.json records it).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np
import scipy.signal
import yaml

from npts_ros.errors import ParameterError
from npts_ros.estimator import PSD_CHANNELS, EstimatorConfig
from npts_ros.imu.guards import (MAX_ANGULAR_VELOCITY_RAD_S, MAX_FRAME_ID_LENGTH,
                                 MAX_SPECIFIC_FORCE_M_S2)
from npts_ros.imu.mounting import mounting_rotation
from npts_ros.physics.params import PARAMETER_INFO, PAPER_PARAMETERS, NptsParameters
from npts_ros.physics.params import parameters_from_mapping
from npts_ros.vibration.guidance import VDV_CAUTION_ZONE

#: Name of the node and of its section in the params file.
NODE_NAME = 'estimator'
#: Sample-time sources: the header stamp, the reception time (node clock live, bag receive
#: time offline), or auto (header unless the stamps are unusable or far worse; decided once
#: from the first samples and stated).
TIME_SOURCES: tuple[str, ...] = ('header', 'receive', 'auto')
#: Largest rolling-PSD buffer the settings may ask for, bytes (segments x nperseg x channels).
MAX_PSD_BUFFER_BYTES = 512 * 1024 * 1024
#: Keys a params file may hold that are not settings of ours (rclpy's own).
_ROS_KEYS = ('use_sim_time', 'qos_overrides.', 'start_type_description_service')

TimeSource = Literal['header', 'receive', 'auto']
Value = bool | int | float | str


@dataclasses.dataclass(frozen=True)
class Setting:
    """
    One setting: a ROS parameter of the node and a key of the params file.

    :param name: dotted name (``psd.nperseg``).
    :param default: default value; its Python type is the parameter's type.
    :param description: meaning, with the unit in brackets.
    :param read_only: False where the node accepts a change at run time.
    :param range: inclusive bounds for numbers.
    :param choices: allowed strings.
    """

    name: str
    default: Value
    description: str
    read_only: bool = True
    range: tuple[float, float] | None = None
    choices: tuple[str, ...] = ()

    @property
    def type_name(self) -> str:
        """ROS type name of the default."""
        return {bool: 'bool', int: 'integer', float: 'double', str: 'string'}[type(self.default)]

    def check(self, value: Any, *, source: str) -> Value:
        """Return ``value`` converted to this setting's type, or raise naming it."""
        if isinstance(self.default, str):
            if not isinstance(value, str):
                value = '' if value is None else str(value)
            if self.choices and value not in self.choices:
                raise ParameterError(f'{source}: {self.name} must be one of '
                                     f'{", ".join(self.choices)}, got {value!r}')
            return value
        if isinstance(self.default, bool):
            if not isinstance(value, bool):
                raise ParameterError(f'{source}: {self.name} must be true or false, '
                                     f'got {value!r}')
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer,
                                                             np.floating)):
            raise ParameterError(f'{source}: {self.name} expected a number, got {value!r}')
        if isinstance(self.default, int):
            if float(value) != int(value):
                raise ParameterError(f'{source}: {self.name} must be a whole number, '
                                     f'got {value!r}')
            number: int | float = int(value)
        else:
            number = float(value)
        if not math.isfinite(number) or (
                self.range is not None and not self.range[0] <= number <= self.range[1]):
            bounds = f' in [{self.range[0]:g}, {self.range[1]:g}]' if self.range else ''
            raise ParameterError(f'{source}: {self.name} must be a finite number{bounds}, '
                                 f'got {value!r}')
        return number


# Plausibility ranges (SI) of the model parameters; NptsParameters checks the physics.
_MODEL_RANGES: dict[str, tuple[float, float]] = {
    'K1': (0.0, 1e9), 'K2': (0.0, 1e9), 'k': (0.0, 1e9),
    'C1': (0.0, 1e7), 'C2': (0.0, 1e7), 'c': (0.0, 1e7),
    'M': (0.0, 1e4), 'm': (0.0, 1e3), 'Iy': (0.0, 1e5),
    'h': (0.0, 10.0), 'r': (0.0, 10.0), 'd1': (0.0, 10.0), 'd2': (0.0, 10.0),
    'f': (-10.0, 10.0),
}


@dataclasses.dataclass(frozen=True)
class DiagnosticThresholds:
    """
    Levels of the node's /diagnostics (each over one diagnostics period unless said otherwise).

    Input: ERROR when no sample arrived for ``stale_timeout_s`` (s); missed samples
    (drops seen in the stamps) as a fraction of those expected above ``drop_warn_fraction``
    WARN, above ``drop_error_fraction`` ERROR; bad samples (non-finite, implausible,
    clipped, zero/negative stamp, undecodable) as a fraction of those received likewise
    (``bad_*``); stamp jitter above ``jitter_warn_fraction`` of the period WARN.
    Vibration (whole run so far, per channel): ``k * a_w`` (m/s^2) at or above ``a_w_warn``
    WARN, above ``a_w_error`` ERROR (0 selects ISO 2631-1 Annex B's caution zone for the
    exposure duration, Eq. B.1); the VDV extrapolated to the exposure duration (m/s^1.75)
    likewise against ``vdv_warn`` and ``vdv_error`` (Annex B: 8.5 and 17). For a neonate
    these are exposure indices.
    """

    stale_timeout_s: float = 1.0
    drop_warn_fraction: float = 0.001
    drop_error_fraction: float = 0.05
    bad_warn_fraction: float = 0.0
    bad_error_fraction: float = 0.05
    jitter_warn_fraction: float = 0.1
    a_w_warn: float = 0.0
    a_w_error: float = 0.0
    vdv_warn: float = VDV_CAUTION_ZONE[0]
    vdv_error: float = VDV_CAUTION_ZONE[1]

    def __post_init__(self) -> None:
        """Check every threshold is finite, non-negative and warn <= error."""
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < 0:
                raise ParameterError(f'diagnostics.{field.name} must be a finite number >= 0, '
                                     f'got {value!r}')
        for warn, error in (('drop_warn_fraction', 'drop_error_fraction'),
                            ('bad_warn_fraction', 'bad_error_fraction'),
                            ('a_w_warn', 'a_w_error'), ('vdv_warn', 'vdv_error')):
            if getattr(self, error) and getattr(self, warn) > getattr(self, error):
                raise ParameterError(f'diagnostics.{warn} ({getattr(self, warn)}) must not '
                                     f'exceed diagnostics.{error} ({getattr(self, error)})')


def _settings() -> tuple[Setting, ...]:
    cfg, thr = EstimatorConfig(), DiagnosticThresholds()
    model = tuple(
        Setting(f'model.{symbol}', float(getattr(PAPER_PARAMETERS, symbol)),
                f'{meaning} [{unit}]; a change is validated with the whole set '
                f'(NptsParameters) and re-discretises the model',
                read_only=False, range=_MODEL_RANGES[symbol])
        for symbol, (unit, meaning) in PARAMETER_INFO.items())
    pi = math.pi
    return model + (
        Setting('input.stamp_source', cfg.time_source,
                'sample time: header (header.stamp), receive (reception time: node clock '
                'live, bag receive time offline) or auto (header stamps unless they are '
                'zero, not increasing or far worse than the reception times; decided once '
                'from the first samples and stated)', choices=TIME_SOURCES),
        Setting('input.expected_frame_id', '',
                'frame_id the IMU should report; other frames are counted and warned '
                'about on /diagnostics, the samples are kept ("" checks nothing)',
                read_only=False),
        Setting('input.batch_period_s', 0.05,
                'collect messages this long (steady clock) before processing them as '
                'one block [s]; 0 processes on arrival (a backlog still goes in one '
                'block)', range=(0.0, 1.0)),
        Setting('input.max_batch', 1000,
                'most messages processed in one block [messages]; the node takes up to 5 '
                'blocks per batch period, so this bounds the intake rate', read_only=False,
                range=(100, 1_000_000)),
        Setting('input.full_scale_m_s2', 0.0,
                'accelerometer full scale; samples at it are clipped: counted and skipped '
                '[m/s^2] (0: unknown, the plausibility limit applies)', range=(0.0, 1e4)),
        Setting('input.max_specific_force_m_s2', MAX_SPECIFIC_FORCE_M_S2,
                'plausibility limit of |linear_acceleration| per axis; beyond it a sample '
                'is skipped and counted [m/s^2]', range=(1.0, 1e5)),
        Setting('input.max_angular_velocity_rad_s', MAX_ANGULAR_VELOCITY_RAD_S,
                'plausibility limit of |angular_velocity| per axis; beyond it a sample is '
                'skipped and counted [rad/s]', range=(0.1, 1e4)),
        Setting('input.hold', cfg.hold,
                'input interpolation between samples for the exact discretisation: '
                'foh (first-order hold) or zoh', choices=('foh', 'zoh')),
        Setting('input.gravity_cutoff_hz', cfg.gravity_cutoff_hz,
                'cutoff of the gravity tracker removed from the specific force [Hz]',
                range=(0.001, 0.5)),
        Setting('input.gap_factor', cfg.gap_factor,
                'a sample later than the stamp line predicts by more than this many periods '
                '(beyond the stamp pattern\'s own spread) is a gap: model and PSD restart '
                'after it (not bridged) [periods]', range=(1.5, 1e6)),
        Setting('input.period_tolerance', cfg.period_tolerance,
                'relative move of the long-run period estimate that re-discretises the model '
                '(at least 4 standard errors of the estimate) [1]', range=(1e-6, 0.1)),
        Setting('input.warmup_samples', cfg.warmup_samples,
                'samples held at the start of a run until the period is known '
                '[samples]', range=(8, 100_000)),
        Setting('mounting.mode', cfg.mounting_mode,
                'fixed: the roll/pitch/yaw below; auto: roll and pitch from the gravity '
                'direction over the first mounting.auto_duration_s of data (yaw as given)',
                choices=('fixed', 'auto')),
        Setting('mounting.roll_rad', 0.0,
                'sensor frame orientation in the vehicle frame (REP 103, URDF rpy), '
                'roll about vehicle x [rad]', range=(-pi, pi)),
        Setting('mounting.pitch_rad', 0.0,
                'sensor frame orientation in the vehicle frame, pitch about vehicle y '
                '[rad]', range=(-pi, pi)),
        Setting('mounting.yaw_rad', 0.0,
                'sensor frame orientation in the vehicle frame, yaw about vehicle z '
                '[rad]', range=(-pi, pi)),
        Setting('mounting.x_m', 0.0,
                'IMU position ahead of the model reference point (floor under the NPTS '
                'centre of mass), REP 103 x [m]', range=(-20.0, 20.0)),
        Setting('mounting.y_m', 0.0,
                'IMU position left of the reference point, REP 103 y [m]',
                range=(-20.0, 20.0)),
        Setting('mounting.z_m', 0.0,
                'IMU position above the reference point, REP 103 z [m]',
                range=(-20.0, 20.0)),
        Setting('mounting.auto_duration_s', cfg.mounting_auto_s,
                'data averaged for mounting.mode auto (held, then processed) [s]',
                range=(0.1, 600.0)),
        Setting('mounting.tilt_warn_deg', cfg.tilt_warn_deg,
                'gravity more than this far from the vehicle\'s up axis after the mounting '
                'rotation: WARN (upside down or tilted) [deg]', range=(0.1, 180.0)),
        Setting('output.frame_id', 'base_link',
                'header.frame_id of npts/accel and neonate/accel (the vehicle frame, '
                'REP 103 x forward, z up)', read_only=False),
        Setting('psd.rate_hz', 1.0,
                'rate the rolling PSD is published at, node clock [Hz] (0: never)',
                range=(0.0, 100.0)),
        Setting('psd.nperseg', cfg.psd_nperseg,
                'PSD segment length (paper: 1000) [samples]', range=(8, 1 << 20)),
        Setting('psd.noverlap', -1,
                'PSD segment overlap [samples] (-1: nperseg // 2, the paper\'s 50 %)',
                range=(-1, 1 << 20)),
        Setting('psd.segments', cfg.psd_segments,
                'segments averaged by the rolling Welch PSD [segments]',
                range=(1, 10_000)),
        Setting('psd.window', cfg.psd_window,
                'PSD window, a scipy.signal.get_window name (hann, hamming, blackman, ...)'),
        Setting('psd.detrend', str(cfg.psd_detrend),
                'per-segment detrend', choices=('constant', 'linear', 'none')),
        Setting('metrics.tau_s', cfg.wbv_tau_s,
                'running r.m.s. integration time, ISO 2631-1 6.3.1 (MTVV) [s]',
                range=(0.01, 60.0)),
        Setting('metrics.exposure_s', cfg.exposure_s,
                'daily exposure duration for the ISO 2631-1 Annex B caution zones [s]',
                range=(1.0, 7 * 86400.0)),
        Setting('diagnostics.period_s', 1.0,
                'period of /diagnostics, node clock [s]', range=(0.01, 3600.0)),
        Setting('diagnostics.stale_timeout_s', thr.stale_timeout_s,
                'no sample for this long is an ERROR [s]', read_only=False,
                range=(0.0, 3600.0)),
        Setting('diagnostics.drop_warn_fraction', thr.drop_warn_fraction,
                'missed samples (drops seen in the stamps) per period above this fraction: '
                'WARN [1]', read_only=False, range=(0.0, 1.0)),
        Setting('diagnostics.drop_error_fraction', thr.drop_error_fraction,
                'missed samples per period above this fraction: ERROR [1]',
                read_only=False, range=(0.0, 1.0)),
        Setting('diagnostics.bad_warn_fraction', thr.bad_warn_fraction,
                'bad samples (NaN/Inf, implausible, clipped, zero stamp, undecodable) per '
                'period above this fraction: WARN [1]', read_only=False, range=(0.0, 1.0)),
        Setting('diagnostics.bad_error_fraction', thr.bad_error_fraction,
                'bad samples per period above this fraction: ERROR [1]',
                read_only=False, range=(0.0, 1.0)),
        Setting('diagnostics.jitter_warn_fraction', thr.jitter_warn_fraction,
                'stamp jitter (r.m.s. about the long-run stamp line) above this fraction of '
                'the period: WARN [1]', read_only=False, range=(0.0, 10.0)),
        Setting('diagnostics.a_w_warn', thr.a_w_warn,
                'k * a_w (ISO 2631-1 Wk, whole run) from this: WARN [m/s^2] (0: lower '
                'bound of the Annex B caution zone for metrics.exposure_s)',
                read_only=False, range=(0.0, 1000.0)),
        Setting('diagnostics.a_w_error', thr.a_w_error,
                'k * a_w above this: ERROR [m/s^2] (0: upper bound of the Annex B '
                'caution zone)', read_only=False, range=(0.0, 1000.0)),
        Setting('diagnostics.vdv_warn', thr.vdv_warn,
                'VDV extrapolated to metrics.exposure_s from this: WARN [m/s^1.75] '
                '(Annex B: 8.5)', read_only=False, range=(0.0, 1000.0)),
        Setting('diagnostics.vdv_error', thr.vdv_error,
                'VDV extrapolated to metrics.exposure_s above this: ERROR [m/s^1.75] '
                '(Annex B: 17)', read_only=False, range=(0.0, 1000.0)),
    )


#: Every setting, in the order of the params file (the node declares these parameters).
SETTINGS: tuple[Setting, ...] = _settings()
SETTINGS_BY_NAME: Mapping[str, Setting] = {s.name: s for s in SETTINGS}


@dataclasses.dataclass(frozen=True)
class Settings:
    """
    Everything the node and the offline tools run with, validated as a whole.

    :param params: model parameters.
    :param estimator: the estimation pipeline's settings.
    :param thresholds: diagnostics levels (live).
    :param expected_frame_id: frame_id the IMU should report ('' checks nothing).
    :param batch_period_s: live intake batching, s.
    :param max_batch: live intake block size, messages.
    :param frame_id: output frame_id.
    :param psd_rate_hz: live PSD publishing rate, Hz.
    :param diagnostics_period_s: live /diagnostics period, s.
    :param used: every setting's value as validated (``{name: value}``, all names).
    :param source: where the values came from (a file, a node name), for messages.
    :param unknown: keys of the source that are not settings (ignored, as ROS does).
    """

    params: NptsParameters
    estimator: EstimatorConfig
    thresholds: DiagnosticThresholds
    expected_frame_id: str
    batch_period_s: float
    max_batch: int
    frame_id: str
    psd_rate_hz: float
    diagnostics_period_s: float
    used: Mapping[str, Value] = dataclasses.field(default_factory=dict)
    source: str = NODE_NAME
    unknown: tuple[str, ...] = ()

    @property
    def stamp_source(self) -> TimeSource:
        """The sample-time source (``input.stamp_source``)."""
        return self.estimator.time_source

    @classmethod
    def from_values(cls, values: Mapping[str, Any] | None = None, *,
                    source: str = NODE_NAME) -> Settings:
        """
        Build from ``{setting name: value}``; names not given take their defaults.

        :raises ParameterError: a value out of range, of the wrong kind, or inconsistent with
            the others (one line naming it).
        """
        given = dict(values or {})
        unknown = tuple(sorted(k for k in given if k not in SETTINGS_BY_NAME
                               and not k.startswith(_ROS_KEYS)))
        for key in unknown:
            if key.startswith('model.'):     # a typo in a physical parameter is refused
                raise ParameterError(
                    f'{source}: unknown model parameter {key!r} (value {given[key]!r}); '
                    f'known: {", ".join(PARAMETER_INFO)}')
        v = {s.name: (s.check(given[s.name], source=source) if s.name in given
                      else s.default) for s in SETTINGS}
        model = {k: val for k, val in v.items() if k.startswith('model.')}
        params = parameters_from_mapping(model, source=source)
        nperseg, noverlap = int(v['psd.nperseg']), int(v['psd.noverlap'])
        if noverlap >= nperseg:
            raise ParameterError(f'{source}: psd.noverlap must be < psd.nperseg ({nperseg}), '
                                 f'got {noverlap}')
        buffer = int(v['psd.segments']) * nperseg * len(PSD_CHANNELS) * 8
        if buffer > MAX_PSD_BUFFER_BYTES:
            raise ParameterError(
                f'{source}: psd.segments x psd.nperseg = {int(v["psd.segments"])} x {nperseg} '
                f'needs {buffer / 2**20:.0f} MiB of PSD buffers, more than the '
                f'{MAX_PSD_BUFFER_BYTES / 2**20:.0f} MiB limit')
        window = str(v['psd.window'])
        try:
            scipy.signal.get_window(window, nperseg)
        except (ValueError, TypeError) as err:
            raise ParameterError(f'{source}: psd.window {window!r} is not a scipy.signal '
                                 f'window ({str(err).splitlines()[0]})') from None
        full_scale = float(v['input.full_scale_m_s2'])
        detrend = str(v['psd.detrend'])
        try:
            estimator = EstimatorConfig(
                mounting=tuple(map(tuple, mounting_rotation(
                    v['mounting.roll_rad'], v['mounting.pitch_rad'],
                    v['mounting.yaw_rad']).tolist())),
                mounting_mode=v['mounting.mode'],
                mounting_auto_s=float(v['mounting.auto_duration_s']),
                imu_position_m=(float(v['mounting.x_m']), float(v['mounting.y_m']),
                                float(v['mounting.z_m'])),
                tilt_warn_deg=float(v['mounting.tilt_warn_deg']),
                time_source=v['input.stamp_source'],
                gravity_cutoff_hz=float(v['input.gravity_cutoff_hz']),
                hold=v['input.hold'], gap_factor=float(v['input.gap_factor']),
                period_tolerance=float(v['input.period_tolerance']),
                warmup_samples=int(v['input.warmup_samples']),
                psd_nperseg=nperseg, psd_noverlap=None if noverlap < 0 else noverlap,
                psd_segments=int(v['psd.segments']), psd_window=window,
                psd_detrend=False if detrend == 'none' else detrend,
                wbv_tau_s=float(v['metrics.tau_s']),
                exposure_s=float(v['metrics.exposure_s']),
                full_scale_m_s2=full_scale if full_scale > 0 else None,
                max_specific_force_m_s2=float(v['input.max_specific_force_m_s2']),
                max_angular_velocity_rad_s=float(v['input.max_angular_velocity_rad_s']))
            thresholds = DiagnosticThresholds(**{
                f.name: float(v[f'diagnostics.{f.name}'])
                for f in dataclasses.fields(DiagnosticThresholds)})
        except ParameterError as err:
            raise ParameterError(f'{source}: {err}') from None
        frame_id = str(v['output.frame_id'])
        for name in ('output.frame_id', 'input.expected_frame_id'):
            if len(str(v[name])) > MAX_FRAME_ID_LENGTH:
                raise ParameterError(f'{source}: {name} is {len(str(v[name]))} characters, '
                                     f'longer than {MAX_FRAME_ID_LENGTH}')
        return cls(params=params, estimator=estimator, thresholds=thresholds,
                   expected_frame_id=str(v['input.expected_frame_id']),
                   batch_period_s=float(v['input.batch_period_s']),
                   max_batch=int(v['input.max_batch']), frame_id=frame_id,
                   psd_rate_hz=float(v['psd.rate_hz']),
                   diagnostics_period_s=float(v['diagnostics.period_s']),
                   used=v, source=source, unknown=unknown)

    def values(self) -> dict[str, Value]:
        """Every setting in use as ``{name: value}`` (the params file's vocabulary)."""
        return dict(self.used)

    def replace(self, overrides: Mapping[str, Any], *, source: str | None = None) -> Settings:
        """These settings with some changed (``{name: value}``), validated as a whole."""
        values: dict[str, Any] = dict(self.values())
        values.update(overrides)
        return Settings.from_values(values, source=source or self.source)


def read_ros_parameters(path: str | Path, *, node_name: str = NODE_NAME) -> dict[str, Any]:
    """
    Read the ``ros__parameters`` of ``node_name`` (and of ``/**``) from a ROS 2 params file.

    Nested mappings are flattened to dotted names, as ``--params-file`` does
    (``model: {K1: 1.0}`` becomes ``model.K1``).

    :raises ParameterError: missing, unreadable, binary or non-YAML file, or no section for
        the node (one line naming the file).
    """
    path = Path(path)
    document = read_params_document(path)
    flat: dict[str, Any] = {}
    found = False
    for key in ('/**', node_name, '/' + node_name):
        section = document.get(key)
        if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
            found = True
            flat.update(_flatten(section['ros__parameters']))
    if not found:
        raise ParameterError(f'{path}: no "{node_name}: ros__parameters:" section (has: '
                             f'{", ".join(map(str, document)) or "nothing"})')
    return flat


def read_params_document(path: str | Path) -> dict[str, Any]:
    """
    The YAML mapping of a params file (node names -> sections).

    :raises ParameterError: missing, unreadable, binary or non-YAML file, or not a mapping
        (one line naming the file).
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode('utf-8')
    except IsADirectoryError:
        raise ParameterError(f'{path}: is a directory, not a params file') from None
    except OSError as err:
        raise ParameterError(f'{path}: cannot read params file: {err.strerror}') from None
    except UnicodeDecodeError:
        raise ParameterError(f'{path}: not a params file (not UTF-8 text)') from None
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ParameterError(f'{path}: not valid YAML: {str(err).splitlines()[0]}') from None
    if not isinstance(document, dict):
        raise ParameterError(f'{path}: expected a mapping of node names, got '
                             f'{type(document).__name__}')
    return document


def load_settings(path: str | Path | None = None, *, overrides: Mapping[str, Any] | None = None,
                  node_name: str = NODE_NAME) -> Settings:
    """
    The settings of a params file (None: the defaults), with ``overrides`` applied on top.

    :param path: a ROS 2 params file, the node's (``config/npts_pitch.yaml`` layout).
    :param overrides: ``{setting name: value}`` from the command line; they win.
    :raises ParameterError: as :func:`read_ros_parameters` and :meth:`Settings.from_values`.
    """
    values = {} if path is None else read_ros_parameters(path, node_name=node_name)
    values.update(overrides or {})
    return Settings.from_values(values, source=NODE_NAME if path is None else str(path))


def load_parameters(path: str | Path, *, node_name: str = NODE_NAME) -> NptsParameters:
    """The model parameters (``model.*``) of a params file; the other settings are checked."""
    return load_settings(path, node_name=node_name).params


def dump_parameters(params: NptsParameters, path: str | Path, *, node_name: str = NODE_NAME,
                    header: str = '') -> None:
    """Write ``params`` as a ROS 2 params file that :func:`load_settings` reads back."""
    lines = [f'# {line}' for line in header.splitlines()]
    lines += [f'{node_name}:', '  ros__parameters:', '    model:']
    for name, value in params.as_dict().items():
        unit, meaning = PARAMETER_INFO[name]
        lines.append(f'      {name}: {value!r}  # {unit}, {meaning}')
    Path(path).write_text('\n'.join(lines) + '\n')


def settings_table() -> str:
    """The settings as a Markdown table (name, type, default, range, meaning)."""
    lines = ['| parameter | type | default | range / choices | description |',
             '|---|---|---|---|---|']
    for spec in SETTINGS:
        limits = (' / '.join(spec.choices) if spec.choices
                  else f'[{spec.range[0]:g}, {spec.range[1]:g}]' if spec.range else '')
        access = '' if spec.read_only else ' (settable at run time)'
        lines.append(f'| `{spec.name}` | {spec.type_name} | `{spec.default!r}` | {limits} | '
                     f'{spec.description}{access} |')
    return '\n'.join(lines)


def _flatten(mapping: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat
