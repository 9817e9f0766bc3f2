"""
The live estimator node: ``ros2 run npts_ros estimator`` (or ``python -m npts_ros estimator``).

Glue only (STYLE.md rule 2): parameters -> a frozen :class:`NodeSettings` -> one
:class:`~npts_ros.estimator.Estimator`; IMU messages -> :mod:`npts_ros.node.messages` -> the
estimator -> messages -> publishers. The numbers are the offline replay's: the same
estimator, the same IMU decoder.

Topics (relative names, remappable with ``--ros-args -r``):

* ``floor/imu`` in, sensor_msgs/msg/Imu, sensor-data QoS (best effort, volatile) with a
  history of 1000 so a backlog waits in the queue instead of being overwritten;
* ``npts/accel``, ``neonate/accel`` out, geometry_msgs/msg/AccelStamped, one per accepted
  sample, reliable keep-last 2000;
* ``psd`` out, std_msgs/msg/Float64MultiArray (layout: :mod:`npts_ros.node.messages`), at
  ``psd.rate_hz`` when new samples arrived;
* ``/diagnostics`` out, diagnostic_msgs/msg/DiagnosticArray, every ``diagnostics.period_s``.

Every topic's history, depth, reliability and durability can be overridden at start-up
with rclpy's QoS overriding parameters, e.g.
``-p qos_overrides./floor/imu.subscription.reliability:=reliable``.

Blocks, not messages: the subscription is raw (CDR bytes) and its messages are taken with
the subscription handle's ``take_message`` and decoded (numpy) and processed as one block,
so the per-call cost of the core and of the executor is shared. With
``input.batch_period_s`` > 0 (default 0.05 s) the subscription sits in a callback group the
executor never runs, and a steady-clock timer takes everything waiting every period: no
executor wake-up per message. With 0, each message's callback takes every other one waiting.
Either way a backlog (the node fell behind) is processed in blocks of up to
``input.max_batch``; nothing is dropped while the subscription's history (depth) holds it,
so the depth must cover ``rate * (batch_period + longest stall)``.

Model parameters (``model.K1`` ...) can be changed at run time (``ros2 param set``): the
whole set is validated by :class:`~npts_ros.physics.params.NptsParameters`, an invalid value is
refused with the reason and the model is untouched, a valid one re-discretises the model
from the next sample on, keeping its state.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped
import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.executors import ExternalShutdownException
import rclpy.logging
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSPolicyKind, QoSProfile,
                       ReliabilityPolicy)
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray

from npts_ros.node import messages
from npts_ros.errors import NptsError, ParameterError
from npts_ros.estimator import Estimator, EstimatorConfig
from npts_ros.imu import mounting_rotation
from npts_ros.msgs.topics import (DIAGNOSTICS_TOPIC, FLOOR_IMU_TOPIC as IMU_TOPIC,
                                  NEONATE_ACCEL_TOPIC as NEONATE_TOPIC,
                                  NPTS_ACCEL_TOPIC as NPTS_TOPIC, OUTPUT_FRAME_ID, PSD_TOPIC)
from npts_ros.physics.params import NptsParameters, PARAMETER_INFO, parameters_from_mapping

NODE_NAME = 'estimator'

#: Sensor-data QoS (rclpy.qos.qos_profile_sensor_data) with a deep history for backlogs.
IMU_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=ReliabilityPolicy.BEST_EFFORT,
                     durability=DurabilityPolicy.VOLATILE)
#: Predictions: reliable, and deep enough that a processed backlog (up to input.max_batch,
#: twice over) is not overwritten before a reliable subscriber has it.
ACCEL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
#: PSD and diagnostics: reliable keep-last 10 (rclpy's default profile).
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
_QOS_OVERRIDES = (QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH, QoSPolicyKind.RELIABILITY,
                  QoSPolicyKind.DURABILITY)

_DEFAULT_CONFIG = EstimatorConfig()
_DEFAULT_PARAMS = NptsParameters()
_DEFAULT_THRESHOLDS = messages.DiagnosticThresholds()

# Plausibility ranges (SI) of the model parameters for the ROS descriptors; NptsParameters
# checks the physics (strictly positive, positive-definite mass matrix).
_MODEL_RANGES: dict[str, tuple[float, float]] = {
    'K1': (0.0, 1e9), 'K2': (0.0, 1e9), 'k': (0.0, 1e9),
    'C1': (0.0, 1e7), 'C2': (0.0, 1e7), 'c': (0.0, 1e7),
    'M': (0.0, 1e4), 'm': (0.0, 1e3), 'Iy': (0.0, 1e5),
    'h': (0.0, 10.0), 'r': (0.0, 10.0), 'd1': (0.0, 10.0), 'd2': (0.0, 10.0),
    'f': (-10.0, 10.0),
}


@dataclasses.dataclass(frozen=True)
class ParameterSpec:
    """One declared ROS parameter: name, default, description (with unit), constraints."""

    name: str
    default: bool | int | float | str
    description: str
    read_only: bool = True
    range: tuple[float, float] | None = None
    choices: tuple[str, ...] = ()

    @property
    def type_name(self) -> str:
        """ROS type name of the default."""
        return {bool: 'bool', int: 'integer', float: 'double', str: 'string'}[
            type(self.default)]

    def descriptor(self) -> ParameterDescriptor:
        """The ParameterDescriptor to declare it with."""
        descriptor = ParameterDescriptor(description=self.description,
                                         read_only=self.read_only)
        if self.name.startswith('model.'):
            descriptor.dynamic_typing = True    # '8000' in a params file is fine too
        if self.range is not None and isinstance(self.default, float):
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(self.range[0]), to_value=float(self.range[1]), step=0.0)]
        elif self.range is not None and isinstance(self.default, int):
            descriptor.integer_range = [IntegerRange(
                from_value=int(self.range[0]), to_value=int(self.range[1]), step=1)]
        if self.choices:
            descriptor.additional_constraints = f'one of: {", ".join(self.choices)}'
        return descriptor


def _specs() -> tuple[ParameterSpec, ...]:
    cfg, thr = _DEFAULT_CONFIG, _DEFAULT_THRESHOLDS
    model = tuple(
        ParameterSpec(f'model.{symbol}', getattr(_DEFAULT_PARAMS, symbol),
                      f'{meaning} [{unit}]; a change is validated with the whole set '
                      f'(NptsParameters) and re-discretises the model',
                      read_only=False, range=_MODEL_RANGES[symbol])
        for symbol, (unit, meaning) in PARAMETER_INFO.items())
    pi = math.pi
    return model + (
        ParameterSpec('input.stamp_source', 'auto',
                      'sample time: header (header.stamp), receive (reception time on the '
                      'node clock) or auto (header, reception time where the stamp is zero)',
                      choices=messages.STAMP_SOURCES),
        ParameterSpec('input.expected_frame_id', '',
                      'frame_id the IMU should report; other frames are counted and warned '
                      'about on /diagnostics, the samples are kept ("" checks nothing)',
                      read_only=False),
        ParameterSpec('input.batch_period_s', 0.05,
                      'collect messages this long (steady clock) before processing them as '
                      'one block [s]; 0 processes on arrival (a backlog still goes in one '
                      'block)', range=(0.0, 1.0)),
        ParameterSpec('input.max_batch', 1000,
                      'most messages processed in one block [messages]', read_only=False,
                      range=(1, 1_000_000)),
        ParameterSpec('input.full_scale_m_s2', 0.0,
                      'accelerometer full scale; samples at it are counted as clipped '
                      '[m/s^2] (0: unknown, not checked)', range=(0.0, 1e4)),
        ParameterSpec('input.hold', cfg.hold,
                      'input interpolation between samples for the exact discretisation: '
                      'foh (first-order hold) or zoh', choices=('foh', 'zoh')),
        ParameterSpec('input.gravity_cutoff_hz', cfg.gravity_cutoff_hz,
                      'cutoff of the gravity tracker removed from the specific force [Hz]',
                      range=(0.0, 0.5)),
        ParameterSpec('input.period_window', cfg.period_window,
                      'stamp differences in the sample period estimate [samples]',
                      range=(3, 100_000)),
        ParameterSpec('input.gap_factor', cfg.gap_factor,
                      'a stamp step above this many periods is a gap: model and PSD restart '
                      'after it (not bridged) [periods]', range=(1.0, 1e6)),
        ParameterSpec('input.period_tolerance', cfg.period_tolerance,
                      'relative move of the period estimate that re-discretises the model '
                      '[1]', range=(0.0, 0.5)),
        ParameterSpec('input.warmup_samples', cfg.warmup_samples,
                      'samples held at the start of a run until the period is known '
                      '[samples]', range=(2, 100_000)),
        ParameterSpec('mounting.roll_rad', 0.0,
                      'sensor frame orientation in the vehicle frame (REP 103, URDF rpy), '
                      'roll about vehicle x [rad]', range=(-pi, pi)),
        ParameterSpec('mounting.pitch_rad', 0.0,
                      'sensor frame orientation in the vehicle frame, pitch about vehicle y '
                      '[rad]', range=(-pi, pi)),
        ParameterSpec('mounting.yaw_rad', 0.0,
                      'sensor frame orientation in the vehicle frame, yaw about vehicle z '
                      '[rad]', range=(-pi, pi)),
        ParameterSpec('output.frame_id', OUTPUT_FRAME_ID,
                      'header.frame_id of npts/accel and neonate/accel (the vehicle frame, '
                      'REP 103 x forward, z up)', read_only=False),
        ParameterSpec('psd.rate_hz', 1.0,
                      'rate the rolling PSD is published at, node clock [Hz] (0: never)',
                      range=(0.0, 100.0)),
        ParameterSpec('psd.nperseg', cfg.psd_nperseg,
                      'PSD segment length (paper: 1000) [samples]', range=(8, 1 << 20)),
        ParameterSpec('psd.noverlap', -1,
                      'PSD segment overlap [samples] (-1: nperseg // 2, the paper\'s 50 %)',
                      range=(-1, 1 << 20)),
        ParameterSpec('psd.segments', cfg.psd_segments,
                      'segments averaged by the rolling Welch PSD [segments]',
                      range=(1, 10_000)),
        ParameterSpec('psd.window', cfg.psd_window, 'PSD window, a scipy.signal window name'),
        ParameterSpec('psd.detrend', str(cfg.psd_detrend),
                      'per-segment detrend', choices=('constant', 'linear', 'none')),
        ParameterSpec('metrics.tau_s', cfg.wbv_tau_s,
                      'running r.m.s. integration time, ISO 2631-1 6.3.1 (MTVV) [s]',
                      range=(0.01, 60.0)),
        ParameterSpec('metrics.exposure_s', cfg.exposure_s,
                      'daily exposure duration for the ISO 2631-1 Annex B caution zones [s]',
                      range=(1.0, 7 * 86400.0)),
        ParameterSpec('diagnostics.period_s', 1.0,
                      'period of /diagnostics, node clock [s]', range=(0.01, 3600.0)),
        ParameterSpec('diagnostics.stale_timeout_s', thr.stale_timeout_s,
                      'no sample for this long is an ERROR [s]', read_only=False,
                      range=(0.0, 3600.0)),
        ParameterSpec('diagnostics.drop_warn_fraction', thr.drop_warn_fraction,
                      'missed samples (stamp gaps) per period above this fraction: WARN [1]',
                      read_only=False, range=(0.0, 1.0)),
        ParameterSpec('diagnostics.drop_error_fraction', thr.drop_error_fraction,
                      'missed samples per period above this fraction: ERROR [1]',
                      read_only=False, range=(0.0, 1.0)),
        ParameterSpec('diagnostics.bad_warn_fraction', thr.bad_warn_fraction,
                      'bad samples (NaN/Inf, zero stamp, undecodable) per period above this '
                      'fraction: WARN [1]', read_only=False, range=(0.0, 1.0)),
        ParameterSpec('diagnostics.bad_error_fraction', thr.bad_error_fraction,
                      'bad samples per period above this fraction: ERROR [1]',
                      read_only=False, range=(0.0, 1.0)),
        ParameterSpec('diagnostics.jitter_warn_fraction', thr.jitter_warn_fraction,
                      'stamp jitter (std) above this fraction of the period: WARN [1]',
                      read_only=False, range=(0.0, 10.0)),
        ParameterSpec('diagnostics.a_w_warn', thr.a_w_warn,
                      'k * a_w (ISO 2631-1 Wk, whole run) from this: WARN [m/s^2] (0: lower '
                      'bound of the Annex B caution zone for metrics.exposure_s)',
                      read_only=False, range=(0.0, 1000.0)),
        ParameterSpec('diagnostics.a_w_error', thr.a_w_error,
                      'k * a_w above this: ERROR [m/s^2] (0: upper bound of the Annex B '
                      'caution zone)', read_only=False, range=(0.0, 1000.0)),
        ParameterSpec('diagnostics.vdv_warn', thr.vdv_warn,
                      'VDV extrapolated to metrics.exposure_s from this: WARN [m/s^1.75] '
                      '(Annex B: 8.5)', read_only=False, range=(0.0, 1000.0)),
        ParameterSpec('diagnostics.vdv_error', thr.vdv_error,
                      'VDV extrapolated to metrics.exposure_s above this: ERROR [m/s^1.75] '
                      '(Annex B: 17)', read_only=False, range=(0.0, 1000.0)),
    )


#: Every parameter the node declares itself (QoS overrides are declared by rclpy).
PARAMETERS: tuple[ParameterSpec, ...] = _specs()


@dataclasses.dataclass(frozen=True)
class NodeSettings:
    """Everything the node runs with, built and validated once from parameter values."""

    params: NptsParameters
    config: EstimatorConfig
    thresholds: messages.DiagnosticThresholds
    stamp_source: messages.StampSource
    expected_frame_id: str
    batch_period_s: float
    max_batch: int
    frame_id: str
    psd_rate_hz: float
    psd_window: str
    psd_detrend: str
    diagnostics_period_s: float

    @classmethod
    def from_values(cls, values: Mapping[str, Any], *, source: str = NODE_NAME) -> NodeSettings:
        """
        Build from ``{parameter name: value}`` (every name of :data:`PARAMETERS`).

        :raises ParameterError: a value out of range or of the wrong kind, naming it.
        """
        model = {k: v for k, v in values.items() if k.startswith('model.')}
        params = parameters_from_mapping(model, source=source)
        stamp_source = values['input.stamp_source']
        if stamp_source not in messages.STAMP_SOURCES:
            raise ParameterError(f'{source}: input.stamp_source must be one of '
                                 f'{", ".join(messages.STAMP_SOURCES)}, got {stamp_source!r}')
        detrend = values['psd.detrend']
        if detrend not in ('constant', 'linear', 'none'):
            raise ParameterError(f"{source}: psd.detrend must be 'constant', 'linear' or "
                                 f"'none', got {detrend!r}")
        noverlap = int(values['psd.noverlap'])
        full_scale = float(values['input.full_scale_m_s2'])
        try:
            config = EstimatorConfig(
                mounting=tuple(map(tuple, mounting_rotation(
                    values['mounting.roll_rad'], values['mounting.pitch_rad'],
                    values['mounting.yaw_rad']).tolist())),
                gravity_cutoff_hz=float(values['input.gravity_cutoff_hz']),
                hold=values['input.hold'], period_window=int(values['input.period_window']),
                gap_factor=float(values['input.gap_factor']),
                period_tolerance=float(values['input.period_tolerance']),
                warmup_samples=int(values['input.warmup_samples']),
                psd_nperseg=int(values['psd.nperseg']),
                psd_noverlap=None if noverlap < 0 else noverlap,
                psd_segments=int(values['psd.segments']), psd_window=values['psd.window'],
                psd_detrend=False if detrend == 'none' else detrend,
                wbv_tau_s=float(values['metrics.tau_s']),
                exposure_s=float(values['metrics.exposure_s']),
                full_scale_m_s2=full_scale if full_scale > 0 else None)
            thresholds = messages.DiagnosticThresholds(**{
                f.name: float(values[f'diagnostics.{f.name}'])
                for f in dataclasses.fields(messages.DiagnosticThresholds)})
        except ParameterError as err:
            raise ParameterError(f'{source}: {err}') from None
        if noverlap >= config.psd_nperseg:
            raise ParameterError(f'{source}: psd.noverlap must be < psd.nperseg '
                                 f'({config.psd_nperseg}), got {noverlap}')
        return cls(params=params, config=config, thresholds=thresholds,
                   stamp_source=stamp_source,
                   expected_frame_id=str(values['input.expected_frame_id']),
                   batch_period_s=float(values['input.batch_period_s']),
                   max_batch=int(values['input.max_batch']),
                   frame_id=str(values['output.frame_id']),
                   psd_rate_hz=float(values['psd.rate_hz']),
                   psd_window=str(values['psd.window']), psd_detrend=detrend,
                   diagnostics_period_s=float(values['diagnostics.period_s']))


class EstimatorNode(Node):
    """
    The NPTS estimator node (module docstring): floor IMU in, predictions, PSD, diagnostics.

    :param node_name: node name (the params file section is ``estimator``).
    :param kwargs: passed to :class:`rclpy.node.Node` (``context``, ``namespace`` ...).
    :raises ParameterError: a parameter value is invalid (the message names it).
    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        """Declare the parameters, build the estimator, wire topics and timers."""
        super().__init__(node_name, **kwargs)
        for spec in PARAMETERS:
            self.declare_parameter(spec.name, spec.default, spec.descriptor())
        self._settings = NodeSettings.from_values(self._parameter_values(),
                                                  source=self.get_name())
        self._estimator = Estimator(self._settings.params, self._settings.config)
        self._staged: NodeSettings | None = None
        self._pending_raw: list[bytes] = []
        self._pending_receive: list[int] = []
        self._counters = messages.IntakeCounters()
        self._previous: tuple[Any, messages.IntakeCounters] | None = None
        self._last_arrival: float | None = None      # time.monotonic() of the last message
        self._last_psd_stamp: int | None = None
        self._logged_receive_stamps = False
        self._last_event_log = -math.inf
        self._unlogged_events = 0

        overrides = QoSOverridingOptions(_QOS_OVERRIDES)
        self._npts_pub = self.create_publisher(AccelStamped, NPTS_TOPIC, copy.copy(ACCEL_QOS),
                                               qos_overriding_options=overrides)
        self._neonate_pub = self.create_publisher(AccelStamped, NEONATE_TOPIC,
                                                  copy.copy(ACCEL_QOS),
                                                  qos_overriding_options=overrides)
        self._psd_pub = self.create_publisher(Float64MultiArray, PSD_TOPIC, copy.copy(STATE_QOS),
                                              qos_overriding_options=overrides)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                                      copy.copy(STATE_QOS),
                                                      qos_overriding_options=overrides)
        settings = self._settings
        polled = settings.batch_period_s > 0
        self._imu_sub = self.create_subscription(
            Imu, IMU_TOPIC, self._on_imu, copy.copy(IMU_QOS), qos_overriding_options=overrides,
            raw=True, callback_group=_PolledGroup() if polled else None)
        if polled:
            self.create_timer(settings.batch_period_s, self._poll,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        if settings.psd_rate_hz > 0:
            self.create_timer(1.0 / settings.psd_rate_hz, self._publish_psd)
        self.create_timer(settings.diagnostics_period_s, self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.get_logger().info(self._startup_summary())

    # --- parameters -----------------------------------------------------------------------

    def _parameter_values(self, changes: Sequence[Parameter] = ()) -> dict[str, Any]:
        values = {spec.name: self.get_parameter(spec.name).value for spec in PARAMETERS}
        values.update({p.name: p.value for p in changes if p.name in values})
        return values

    def _validate_parameters(self, changes: list[Parameter]) -> SetParametersResult:
        """Refuse a change that does not give valid settings as a whole (with the reason)."""
        if not any(p.name in _SPEC_NAMES for p in changes):
            return SetParametersResult(successful=True)
        try:
            self._staged = NodeSettings.from_values(self._parameter_values(changes),
                                                    source=self.get_name())
        except (ParameterError, TypeError, ValueError) as err:
            self._staged = None
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, changes: list[Parameter]) -> None:
        """Use validated settings; new model parameters re-discretise the model."""
        staged, self._staged = self._staged, None
        if staged is None or not any(p.name in _SPEC_NAMES for p in changes):
            return
        if staged.params != self._estimator.params:
            old, new = self._estimator.params.as_dict(), staged.params.as_dict()
            self._estimator.set_parameters(staged.params)
            changed = ', '.join(f'{k} {old[k]!r} -> {new[k]!r}' for k in new if old[k] != new[k])
            self.get_logger().info(f'model parameters changed ({changed}): re-discretised')
        self._settings = staged

    # --- input ----------------------------------------------------------------------------

    def _on_imu(self, raw: bytes, info: Mapping[str, int]) -> None:
        """Take this message and every other one waiting; process them as one block."""
        self._pending_raw.append(raw)
        self._pending_receive.append(int(info.get('received_timestamp', 0)))
        self._take_waiting()
        self._process_pending()

    def _poll(self) -> None:
        """Batch timer: take what waits in the subscription queue, a block at a time."""
        for _ in range(_POLL_BLOCKS):
            if not self._take_waiting():
                break
            full = len(self._pending_raw) >= self._settings.max_batch
            self._process_pending()
            if not full:
                break

    def _take_waiting(self) -> int:
        """Take waiting messages (up to ``input.max_batch`` pending); return how many."""
        handle, taken_count = self._imu_sub.handle, 0
        with handle:
            while len(self._pending_raw) < self._settings.max_batch:
                taken = handle.take_message(Imu, True)
                if taken is None:
                    break
                self._pending_raw.append(taken[0])
                self._pending_receive.append(int(taken[1].get('received_timestamp', 0)))
                taken_count += 1
        if self._pending_raw:
            self._last_arrival = time.monotonic()
        return taken_count

    def _process_pending(self) -> None:
        """Decode, estimate and publish the collected messages; never raise."""
        if not self._pending_raw:
            return
        raws, received = self._pending_raw, self._pending_receive
        self._pending_raw, self._pending_receive = [], []
        started = time.perf_counter()
        try:
            self._process(raws, received)
        except Exception as err:  # noqa: BLE001 - a bad batch must not kill the node
            self._counters.processing_errors += 1
            self.get_logger().error(f'could not process {len(raws)} IMU messages: '
                                    f'{type(err).__name__}: {err}',
                                    throttle_duration_sec=5.0)
        self._counters.processing_s += time.perf_counter() - started

    def _process(self, raws: list[bytes], received: list[int]) -> None:
        settings = self._settings
        system_now = time.time_ns()
        node_now = self.get_clock().now().nanoseconds
        receive = np.asarray(received, dtype=np.int64)
        receive = np.where(receive > 0, receive, system_now) + (node_now - system_now)
        batch = messages.imu_arrays_from_raw(raws, receive)
        stamps, receive_stamped = messages.sample_stamps(batch, settings.stamp_source)
        self._counters.add(batch, messages=len(raws), receive_stamped=receive_stamped,
                           expected_frame_id=settings.expected_frame_id)
        if receive_stamped and settings.stamp_source == 'auto' and \
                not self._logged_receive_stamps:
            self._logged_receive_stamps = True
            self.get_logger().warning('IMU header stamps are zero: using the reception time '
                                      '(input.stamp_source auto)')
        try:
            predictions = self._estimator.process(stamps, batch.linear_acceleration,
                                                  batch.angular_velocity)
        except NptsError as err:
            self._counters.processing_errors += 1
            self.get_logger().error(f'estimator refused {len(batch)} samples: {err}',
                                    throttle_duration_sec=5.0)
            return
        self._log_events(predictions.events)
        self._counters.add_events(predictions.events)
        if len(predictions):
            npts, neonate = messages.accel_stamped_raw(predictions, frame_id=settings.frame_id)
            for data in npts:
                self._npts_pub.publish(data)
            for data in neonate:
                self._neonate_pub.publish(data)

    def _log_events(self, events: Sequence[str]) -> None:
        """Log resets and rate changes, at most one line a second (all are on /diagnostics)."""
        for event in events:
            now = time.monotonic()
            if now - self._last_event_log < 1.0:
                self._unlogged_events += 1
                continue
            more = (f' ({self._unlogged_events} more events before, see /diagnostics)'
                    if self._unlogged_events else '')
            self.get_logger().info(f'{self._imu_sub.topic_name}: {event}{more}')
            self._last_event_log, self._unlogged_events = now, 0

    # --- outputs on timers ------------------------------------------------------------------

    def _psd_snapshot(self) -> messages.PsdSnapshot | None:
        return messages.psd_snapshot(self._estimator, window=self._settings.psd_window,
                                     detrend=self._settings.psd_detrend)

    def _publish_psd(self) -> None:
        """Publish the rolling PSD if samples arrived since the last one."""
        if self._estimator.newest_stamp_ns == self._last_psd_stamp:
            return
        snapshot = self._psd_snapshot()
        if snapshot is None:
            return
        if self._last_psd_stamp is None:
            paths = messages.foxglove_psd_paths(self._psd_pub.topic_name, len(snapshot.f_hz))
            self.get_logger().info(
                f'first PSD on {self._psd_pub.topic_name}; Foxglove Plot x: '
                f'{paths["frequency_hz"]}, y: ' + ', '.join(
                    f'{row} {path}' for row, path in paths.items() if row != 'frequency_hz'))
        self._last_psd_stamp = snapshot.stamp_ns
        self._psd_pub.publish(messages.psd_message(snapshot))

    def _publish_diagnostics(self) -> None:
        """Input health, ISO 2631-1 figures and the model on /diagnostics."""
        settings, name = self._settings, self.get_name()
        health = self._estimator.health()
        since = (math.nan if self._last_arrival is None
                 else time.monotonic() - self._last_arrival)
        previous, previous_counters = self._previous or (None, None)
        statuses = [messages.input_status(
            f'{name}: input', topic=self._imu_sub.topic_name, health=health,
            previous=previous, counters=self._counters, previous_counters=previous_counters,
            since_last_sample_s=since, stamp_source=settings.stamp_source,
            expected_frame_id=settings.expected_frame_id, thresholds=settings.thresholds)]
        statuses += messages.vibration_statuses(name, self._estimator,
                                                psd=self._psd_snapshot(),
                                                thresholds=settings.thresholds)
        statuses.append(messages.model_status(
            f'{name}: model', params=self._estimator.params.as_dict(),
            period_s=self._estimator.period_s, hold=settings.config.hold))
        self._previous = (health, self._counters.snapshot())
        self._diagnostics_pub.publish(messages.diagnostic_array(
            self.get_clock().now().nanoseconds, statuses))

    # --- reporting ------------------------------------------------------------------------

    def _startup_summary(self) -> str:
        s = self._settings
        qos = self._imu_sub.qos_profile
        return (f'listening on {self._imu_sub.topic_name} ({qos.reliability.name.lower()}, '
                f'depth {qos.depth}, stamps: {s.stamp_source}); publishing '
                f'{self._npts_pub.topic_name}, {self._neonate_pub.topic_name} '
                f'(frame {s.frame_id!r}), {self._psd_pub.topic_name} at {s.psd_rate_hz:g} Hz, '
                f'{DIAGNOSTICS_TOPIC} every {s.diagnostics_period_s:g} s; model '
                + ', '.join(f'{k}={v:g}' for k, v in s.params.as_dict().items()))

    def summary(self) -> str:
        """One line: samples received/used/skipped and the neonate's a_w so far."""
        health = self._estimator.health()
        neonate = self._estimator.metrics()['neonate']
        return (f'{self._counters.messages} IMU messages, {health.used} predictions, '
                f'{health.skipped + self._counters.undecodable} skipped, '
                f'{self._counters.batches} blocks (largest {self._counters.max_batch}); '
                f'neonate a_w {neonate.a_w:.4f} m/s^2 over {neonate.duration_s:.1f} s '
                '(exposure index)')


_SPEC_NAMES = frozenset(spec.name for spec in PARAMETERS)
# Blocks of input.max_batch one batch-timer tick may process when behind.
_POLL_BLOCKS = 5


class _PolledGroup(CallbackGroup):
    """
    A callback group the executor never runs: its subscription stays out of the wait set.

    With ``input.batch_period_s`` > 0 the IMU subscription is in one, and the batch timer
    takes its messages (``take_message``) instead: no executor wake-up per message.
    """

    def can_execute(self, entity: Any) -> bool:
        """Never: the entity is polled."""
        return False

    def beginning_execution(self, entity: Any) -> bool:
        """Never."""
        return False

    def ending_execution(self, entity: Any) -> None:
        """Nothing to release."""


def parameter_table() -> str:
    """The declared parameters as a Markdown table (name, type, default, range, meaning)."""
    lines = ['| parameter | type | default | range / choices | description |',
             '|---|---|---|---|---|']
    for spec in PARAMETERS:
        limits = (' / '.join(spec.choices) if spec.choices
                  else f'[{spec.range[0]:g}, {spec.range[1]:g}]' if spec.range else '')
        access = '' if spec.read_only else ' (settable at run time)'
        lines.append(f'| `{spec.name}` | {spec.type_name} | `{spec.default!r}` | {limits} | '
                     f'{spec.description}{access} |')
    return '\n'.join(lines)


_USAGE = """usage: ros2 run npts_ros estimator [--ros-args ...]
       python -m npts_ros estimator [--ros-args ...]

The live NPTS estimator node. Typical use:
  --ros-args --params-file config/npts_pitch.yaml [-p name:=value] [-r floor/imu:=/my/imu]

Parameters:
"""


def main(argv: Sequence[str] | None = None) -> int:
    """
    Run the node until Ctrl-C or SIGTERM; return the exit status (0, 2 on a bad parameter).

    :param argv: arguments after the program name (default: ``sys.argv[1:]``).
    """
    args = list(sys.argv[1:] if argv is None else argv)
    user_args = args[:args.index('--ros-args')] if '--ros-args' in args else args
    if '-h' in user_args or '--help' in user_args:
        print(_USAGE + parameter_table())
        return 0
    rclpy.init(args=['estimator', *args])
    node: EstimatorNode | None = None
    status = 0
    try:
        node = EstimatorNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        # SIGINT/SIGTERM can shut the context down while the executor builds its wait set;
        # rclpy then raises RCLError instead of ExternalShutdownException. That is still a
        # requested shutdown; anything else is a real error.
        if rclpy.ok():
            raise
    except (ParameterError, InvalidParameterTypeException,
            InvalidParameterValueException) as err:
        print(f'npts_ros estimator: error: {err}', file=sys.stderr)
        status = 2
    finally:
        if node is not None:
            summary = node.summary()
            node.destroy_node()
            # After destroy_node the logger writes to the console only (the context may be
            # shut down already, so /rosout is gone).
            rclpy.logging.get_logger(NODE_NAME).info(summary)
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
