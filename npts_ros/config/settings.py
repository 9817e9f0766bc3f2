"""
The validated whole: :class:`Settings`, built once from ``{name: value}``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import scipy.signal

from npts_ros.config.schema import (
    MAX_PSD_BUFFER_BYTES,
    NODE_NAME,
    ROS_KEYS,
    SETTINGS,
    SETTINGS_BY_NAME,
    DiagnosticThresholds,
    TimeSource,
    Value,
    parse_bands,
    parse_offset,
)
from npts_ros.errors import ParameterError
from npts_ros.estimator import PSD_CHANNELS, EstimatorConfig
from npts_ros.imu.guards import (
    MAX_FRAME_ID_LENGTH,
)
from npts_ros.imu.mounting import mounting_rotation
from npts_ros.physics.params import (
    PARAMETER_INFO,
    NptsParameters,
    parameters_from_mapping,
)
from npts_ros.msgs.topics import FLOOR_IMU_TOPIC, absolute_name, topic_name_problem
from npts_ros.physics.plausible import mode_problem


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
                               and not k.startswith(ROS_KEYS)))
        for key in unknown:
            if key.startswith('model.'):     # a typo in a physical parameter is refused
                raise ParameterError(
                    f'{source}: unknown model parameter {key!r} (value {given[key]!r}); '
                    f'known: {", ".join(PARAMETER_INFO)}')
            if unknown_setting_refused(key):    # psd.npersegg, mdoel.K1: never ignored
                raise ParameterError(f'{source}: {unknown_setting_note(key)}')
        v = {s.name: (s.check(given[s.name], source=source) if s.name in given
                      else s.default) for s in SETTINGS}
        model = {f'model.{k}': v[f'model.{k}'] for k in PARAMETER_INFO}
        params = parameters_from_mapping(model, source=source)
        problem = mode_problem(params)
        if problem is not None:
            raise ParameterError(f'{source}: {problem}')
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
        try:
            parse_bands(str(v['validation.bands_hz']))
            for name in ('estimation.npts_offset_s', 'validation.neonate_offset_s'):
                parse_offset(v[name], name)
        except ParameterError as err:
            raise ParameterError(f'{source}: {err}') from None
        _check_measured_topics(v, source)
        if v['input.hold'] == 'compensated' and v['estimation.mode'] == 'kalman':
            raise ParameterError(f'{source}: input.hold compensated is not available with '
                                 'estimation.mode kalman (the filter steps the plain '
                                 'first-order hold); use input.hold foh')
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
                max_angular_velocity_rad_s=float(v['input.max_angular_velocity_rad_s']),
                surge_moment=str(v['model.surge_moment']))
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


def _check_measured_topics(values: Mapping[str, Any], source: str) -> None:
    """
    The measured IMUs' topics: valid ROS names ('' for none), none of them the floor IMU's
    (the estimator's input, ``floor/imu``) and not both the same.

    :raises ParameterError: one line naming the setting, its value and the rule.
    """
    seen = {absolute_name(FLOOR_IMU_TOPIC): 'the floor IMU\'s topic (the estimator\'s input)'}
    for name in ('estimation.npts_topic', 'validation.neonate_topic'):
        topic = str(values[name])
        if not topic:
            continue
        problem = topic_name_problem(topic)
        if problem is not None:
            raise ParameterError(f'{source}: {name} {topic!r} is not a ROS topic name: '
                                 f'{problem}')
        other = seen.get(absolute_name(topic))
        if other is not None:
            raise ParameterError(f'{source}: {name} {topic!r} is {other}: a measured IMU '
                                 'needs its own topic')
        seen[absolute_name(topic)] = f"also {name}'s topic"
    if values['estimation.mode'] == 'kalman' and not values['estimation.npts_topic']:
        raise ParameterError(f'{source}: estimation.mode kalman needs the NPTS IMU\'s topic, '
                             'but estimation.npts_topic is ""')


#: The sections of the settings (``model``, ``input``, ...): a name in one of them that is no
#: setting is a mistake (a typo, a setting of another version), never ignored.
SETTING_SECTIONS = tuple(sorted({s.name.split('.', 1)[0] + '.' for s in SETTINGS}))


#: difflib similarity from which an unknown name is a typo of a setting (``mdoel.K1``).
TYPO_SIMILARITY = 0.8


def unknown_setting_refused(name: str) -> bool:
    """
    Whether an unknown ``name`` is refused rather than ignored: it is in a section of the
    settings (``psd.npersegg``) or a near miss of one (``mdoel.K1``, difflib ratio >= 0.8).
    Other names (another node's, in a shared ``/**`` section) are ignored with a warning.
    """
    import difflib

    return name.startswith(SETTING_SECTIONS) or bool(difflib.get_close_matches(
        name, list(SETTINGS_BY_NAME), n=1, cutoff=TYPO_SIMILARITY))


def unknown_setting_note(name: str) -> str:
    """One line: ``name`` is not a setting, and the nearest known one (difflib)."""
    import difflib

    near = difflib.get_close_matches(name, list(SETTINGS_BY_NAME), n=1, cutoff=0.6)
    hint = f'did you mean {near[0]}?' if near else \
        'see the settings table (--help or the README)'
    return f'{name} is not a setting of this version ({hint})'
