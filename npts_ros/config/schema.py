"""
The schema of every setting: name, default, unit and meaning, range or choices.

:data:`SETTINGS` is what the node declares as ROS parameters and what a params file may
hold; :class:`Setting` checks one value; :class:`DiagnosticThresholds` are the levels of
the node's /diagnostics.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, Literal

import numpy as np

from npts_ros.errors import ParameterError
from npts_ros.estimator import EstimatorConfig
from npts_ros.estimator.options import HOLDS
from npts_ros.imu.guards import (
    MAX_ANGULAR_VELOCITY_RAD_S,
    MAX_SPECIFIC_FORCE_M_S2,
)
from npts_ros.physics.model import SURGE_MOMENTS
from npts_ros.physics.params import (
    ASSUMED_SYMBOLS,
    PAPER_PARAMETERS,
    PARAMETER_INFO,
)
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
ROS_KEYS = ('use_sim_time', 'qos_overrides.', 'start_type_description_service')

TimeSource = Literal['header', 'receive', 'auto']
Value = bool | int | float | str

def parse_bands(text: str) -> tuple[tuple[float, float], ...]:
    """``'2-6, 6-10'`` -> ``((2.0, 6.0), (6.0, 10.0))`` Hz (``validation.bands_hz``)."""
    bands = []
    for part in str(text).split(','):
        item = part.strip()
        try:
            lo, hi = (float(x) for x in item.split('-'))
        except ValueError:
            raise ParameterError(f'validation.bands_hz: {item!r} is not a band LO-HI in Hz '
                                 f'(e.g. "2-6, 6-10, 10-16"), in {text!r}') from None
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi):
            raise ParameterError(f'validation.bands_hz: band {item!r} needs 0 <= LO < HI Hz')
        bands.append((lo, hi))
    return tuple(bands)


#: A measured IMU's stamp further than this from the floor's newest sample time is refused
#: (:mod:`npts_ros.estimation.clock`), and no clock offset may be set beyond it, s.
CLOCK_WINDOW_S = 10.0


def parse_offset(text: object, name: str) -> float | None:
    """``'auto'`` -> None (estimated from the data), else the clock offset, s."""
    value = str(text).strip()
    if value == 'auto':
        return None
    try:
        seconds = float(value)
    except ValueError:
        seconds = math.nan
    if not (math.isfinite(seconds) and abs(seconds) <= CLOCK_WINDOW_S):
        raise ParameterError(f'{name} must be auto or a clock offset in seconds within '
                             f'+-{CLOCK_WINDOW_S:g}, got {value!r}')
    return seconds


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
            if self.name.startswith('model.') and self.range is not None:
                bounds += ' (its plausible range for a stretcher, docs/model.md)'
            raise ParameterError(f'{source}: {self.name} must be a finite number{bounds}, '
                                 f'got {value!r}')
        return number


# Plausibility ranges (SI) of the model parameters: a stretcher with its NPTS and a neonate
# (or manikin), about the paper's Tables I and III (docs/model.md, "Plausible parameters");
# physics/plausible.py checks the modes the whole set gives.
_MODEL_RANGES: dict[str, tuple[float, float]] = {
    'K1': (1e3, 1e7), 'K2': (1e3, 1e7), 'k': (100.0, 1e6),
    'C1': (0.0, 1e5), 'C2': (0.0, 1e5), 'c': (0.0, 1e4),
    'M': (10.0, 2000.0), 'm': (0.2, 20.0), 'Iy': (0.5, 5000.0),
    'h': (0.05, 3.0), 'r': (0.05, 3.0), 'd1': (0.05, 3.0), 'd2': (0.05, 3.0),
    'f': (-3.0, 3.0),
    # the 3-D kinds' parameters (assumed values, docs/model3d.md)
    'Ix': (0.5, 5000.0), 'Iz': (0.5, 5000.0), 'b_foot': (0.05, 1.5), 'b_head': (0.05, 1.5),
    'y_patient': (-1.5, 1.5), 'foot_left_share': (0.0, 1.0), 'head_left_share': (0.0, 1.0),
    'kx_wheel': (100.0, 1e12), 'ky_wheel': (100.0, 1e12),
    'cx_wheel': (0.0, 1e5), 'cy_wheel': (0.0, 1e5),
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
                f'(NptsParameters; every undamped mode 0.5-100 Hz, over-damped modes '
                f'allowed; docs/model.md) '
                f'and re-discretises the model'
                + ('; used by the 3-D model kinds (`modes --kind`, docs/model3d.md), '
                   'not yet by the live pitch model' if symbol in ASSUMED_SYMBOLS else ''),
                read_only=False, range=_MODEL_RANGES[symbol])
        for symbol, (unit, meaning) in PARAMETER_INFO.items())
    pi = math.pi
    return model + (
        Setting('model.surge_moment', cfg.surge_moment,
                'surge moment per floor surge acceleration: dalembert ((M r + m h) x\'\', '
                'the inertial forces of a rigid body pivoting at the floor, derived twice '
                'independently; the default) or paper (Iy x\'\' / r, Eq. 29 linearised: '
                '1.70x, +4.63 dB on every surge path with Table I; reproduces the paper\'s '
                'figures) '
                '(docs/kalman_and_options.md)', choices=SURGE_MOMENTS),
        Setting('input.stamp_source', cfg.time_source,
                'sample time: header (header.stamp), receive (reception time: node clock '
                'live, bag receive time offline) or auto (header stamps unless they are '
                'zero, not increasing or far worse than the reception times; decided once '
                'from the first samples and stated)', choices=TIME_SOURCES),
        Setting('input.expected_frame_id', '',
                'frame_id the IMU should report; other frames are counted and warned '
                'about on /diagnostics, the samples are kept ("" checks nothing)',
                read_only=False),
        Setting('input.batch_period_s', 0.001,
                'after a message arrives, let more arrive this long (steady clock) '
                'before processing them as one block [s]; 0 processes on arrival (a '
                'backlog still goes in one block)', range=(0.0, 1.0)),
        Setting('input.max_batch', 1000,
                'most messages processed in one block [messages]; a backlog is taken in '
                'blocks of this size (at least 100, so a 1 kHz stream is never throttled)',
                read_only=False,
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
                'input interpolation between samples for the exact discretisation: foh '
                '(first-order hold, -1.2 dB at fs/5), zoh, or compensated (foh with an '
                'inverse-sinc^2 equaliser on the samples: 0.07 dB from the continuous model '
                'up to fs/5 at 100 Hz, 0.11 dB at 200 Hz; outputs 3 samples later, stamped '
                'with their own sample time; not with estimation.mode kalman) '
                '(docs/kalman_and_options.md)', choices=HOLDS),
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
                'daily exposure duration for the ISO 2631-1 Annex B caution zones [s] (0: '
                'the transport as recorded, its own duration; no extrapolation)',
                range=(0.0, 7 * 86400.0)),
        Setting('estimation.mode', 'open_loop',
                'open_loop: the model driven by the floor IMU alone; kalman: its state '
                'corrected by the NPTS IMU (estimation.npts_topic) with a steady-state Kalman '
                'filter (docs/kalman_and_options.md); falls back to open loop while that '
                'IMU is silent', choices=('open_loop', 'kalman')),
        Setting('estimation.npts_topic', 'npts/imu',
                'sensor_msgs/Imu topic of the IMU at the NPTS centre of mass'),
        Setting('estimation.npts_x_m', 0.0,
                'NPTS IMU position ahead of the NPTS centre of mass, REP 103 x [m]',
                range=(-5.0, 5.0)),
        Setting('estimation.floor_accel_noise', 0.0,
                'floor accelerometer noise density, one-sided [(m/s^2)/sqrt(Hz)] (0: from '
                'the messages\' linear_acceleration_covariance, else a typical MEMS IMU\'s)',
                range=(0.0, 10.0)),
        Setting('estimation.floor_gyro_noise', 0.0,
                'floor gyro noise density [(rad/s)/sqrt(Hz)] (0: from the covariance, else '
                'typical)', range=(0.0, 10.0)),
        Setting('estimation.npts_accel_noise', 0.0,
                'NPTS accelerometer noise density [(m/s^2)/sqrt(Hz)] (0: from the covariance, '
                'else typical)', range=(0.0, 10.0)),
        Setting('estimation.npts_gyro_noise', 0.0,
                'NPTS gyro noise density [(rad/s)/sqrt(Hz)] (0: from the covariance, else '
                'typical)', range=(0.0, 10.0)),
        Setting('estimation.model_heave_noise', 0.003,
                'model error as white NPTS heave acceleration [(m/s^2)/sqrt(Hz)]',
                range=(0.0, 100.0)),
        Setting('estimation.model_pitch_noise', 0.2,
                'model error as white NPTS pitch acceleration [(rad/s^2)/sqrt(Hz)]',
                range=(0.0, 100.0)),
        Setting('estimation.max_wait_s', 0.25,
                'longest wait of a floor sample for the NPTS IMU, sample time [s]; then it '
                'goes uncorrected (counted)', range=(0.001, 10.0)),
        Setting('estimation.npts_offset_s', 'auto',
                'clock offset of the NPTS IMU: its stamps run this far ahead of the floor '
                'IMU\'s [s] (negative: behind); auto: estimated from the data (surge cross '
                'spectrum, docs/kalman_and_options.md) and applied when significant; used by '
                'the Kalman correction and the model validation'),
        Setting('validation.neonate_offset_s', 'auto',
                'clock offset of the neonate / manikin IMU against the floor IMU [s]; auto: '
                'estimated from the data, as estimation.npts_offset_s'),
        Setting('validation.offset_warn_s', 0.002,
                'a measured IMU whose clock offset left uncompensated exceeds this is a WARN '
                '(a delay distorts the Kalman correction; band power and coherence are blind '
                'to it) [s]', range=(0.0001, 10.0)),
        Setting('validation.neonate_topic', 'neonate/imu',
                'sensor_msgs/Imu topic of an IMU on the neonate or manikin, checked against '
                'the model with the NPTS IMU (estimation.npts_topic) ("": none)'),
        Setting('validation.bands_hz', '2-6, 6-10, 10-16',
                'frequency bands of the model validation, "LO-HI, ..." [Hz]: measured '
                'against open-loop predicted PSD and coherence per band'),
        Setting('validation.db_threshold', 3.0,
                'a band whose measured PSD is this far from the prediction mismatches [dB]',
                range=(0.1, 60.0)),
        Setting('validation.coherence_min', 0.5,
                'bands with less mean coherence between measured and predicted are not '
                'judged (sensor noise or unmodelled input) [1]', range=(0.0, 1.0)),
        Setting('validation.warn_after_s', 60.0,
                'a mismatch lasting this long (sample time) is a WARN "model does not fit '
                'this vehicle" on /diagnostics [s]', range=(0.0, 86400.0)),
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
