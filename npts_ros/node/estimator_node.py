"""
The live estimator node: ``ros2 run npts_ros estimator`` (or ``python -m npts_ros estimator``).

Glue only: parameters -> a frozen :class:`~npts_ros.config.Settings` -> one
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
* ``/diagnostics`` out, diagnostic_msgs/msg/DiagnosticArray, every ``diagnostics.period_s``;
* ``estimation.npts_topic`` (``npts/imu``) and ``validation.neonate_topic`` (``neonate/imu``)
  in, sensor_msgs/msg/Imu, the same QoS as ``floor/imu``: the NPTS IMU corrects the model in
  ``estimation.mode: kalman`` (:class:`~npts_ros.estimation.aligned.AlignedKalman`; then
  ``npts/accel`` and ``neonate/accel`` carry the filtered estimate and
  ``neonate/accel_open_loop`` the open-loop neonate), and both are checked against the
  open-loop model in either mode (:mod:`npts_ros.estimation.validation`), all through
  :class:`~npts_ros.estimation.live.MeasuredImus`.

Every topic's history, depth, reliability and durability can be overridden at start-up
with rclpy's QoS overriding parameters, e.g.
``-p qos_overrides./floor/imu.subscription.reliability:=reliable``.

Blocks, not messages: the subscription is raw (CDR bytes) and its messages are taken with
the subscription handle's ``take_message`` and decoded (numpy) and processed as one block,
so the per-call cost of the core is shared. The subscription is not in the executor: a
thread of its own (:mod:`npts_ros.node.intake`) waits on a wait set holding only it, takes
everything waiting per wake-up, lets more arrive for at most ``input.batch_period_s``
(default 1 ms; 0: none) and processes them as one block; the timers, parameter services
and the other publishers run in the executor (a lock keeps the two threads apart). A backlog
(the node fell behind) is processed in blocks of up to ``input.max_batch``; nothing is
dropped while the subscription's history (depth) holds it, so the depth must cover
``rate * (batch_period + longest stall)``.

Model parameters (``model.K1`` ...) can be changed at run time (``ros2 param set``): the
whole set is validated by :class:`~npts_ros.physics.params.NptsParameters`, an invalid value is
refused with the reason and the model is untouched, a valid one re-discretises the model
from the next sample on, keeping its state.
"""

from __future__ import annotations

import copy
import math
import os
import socket
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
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

from npts_ros.config import NODE_NAME, Settings, read_params_document, settings_table
from npts_ros.errors import NptsError, ParameterError
from npts_ros.estimation.live import MeasuredImus
from npts_ros.estimator import Estimator, Predictions
from npts_ros.estimator.events import PredictionEvents
from npts_ros.estimator.results import empty_predictions
from npts_ros.msgs.topics import (DIAGNOSTICS_TOPIC, FLOOR_IMU_TOPIC as IMU_TOPIC,
                                  NEONATE_ACCEL_TOPIC as NEONATE_TOPIC,
                                  NEONATE_OPEN_LOOP_TOPIC,
                                  NPTS_ACCEL_TOPIC as NPTS_TOPIC, PSD_TOPIC)
from npts_ros.node import diagnostics, messages
from npts_ros.node.intake import Intake, PolledGroup
from npts_ros.node.parameters import (
    SETTING_NAMES,
    declare_settings,
    settings_of,
    unknown_overrides,
)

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
        declare_settings(self)
        for note in unknown_overrides(self):
            self.get_logger().warning(note)
        self._settings = settings_of(self)
        self._estimator = Estimator(self._settings.params, self._settings.estimator)
        self._staged: Settings | None = None
        self._pending_raw: list[bytes] = []
        self._pending_receive: list[int] = []
        self._pending_sequence: list[int] = []
        self._counters = diagnostics.IntakeCounters()
        self._previous: tuple[Any, diagnostics.IntakeCounters] | None = None
        self._last_arrival: float | None = None      # time.monotonic() of the last message
        self._last_psd_stamp: int | None = None
        self._last_event_log = -math.inf
        self._unlogged_events = 0
        # events on /diagnostics lag by at most 0.25 s; detecting per block was 45 % of the
        # intake thread's time at 1 kHz
        self._discrete = PredictionEvents(batch_s=_EVENTS_BATCH_S)
        self._lock = threading.Lock()           # intake thread vs executor (timers, params)
        self._measured = MeasuredImus(self._settings)
        self._previous_measured_bad: dict[str, dict[str, int]] = {}
        self._pending_measured: dict[str, list[tuple[bytes, int]]] = {}
        self._measured_messages: dict[str, int] = {}
        self._measured_arrival: dict[str, float] = {}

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
        self._imu_sub = self.create_subscription(
            Imu, IMU_TOPIC, _never_called, copy.copy(IMU_QOS), qos_overriding_options=overrides,
            raw=True, callback_group=PolledGroup())
        self._open_loop_pub = (self.create_publisher(
            AccelStamped, NEONATE_OPEN_LOOP_TOPIC, copy.copy(ACCEL_QOS),
            qos_overriding_options=overrides) if self._measured.kalman is not None else None)
        self._measured_subs: dict[str, Any] = {}
        used = settings.values()
        resolved = {self._imu_sub.topic_name: f'the floor IMU\'s {IMU_TOPIC}'}
        for source, name in (('npts', 'estimation.npts_topic'),
                             ('neonate', 'validation.neonate_topic')):
            topic = str(used[name])
            if topic:
                final = self.resolve_topic_name(topic)      # with the remaps (-r)
                if final in resolved:
                    raise ParameterError(f'{self.get_name()}: {name} {topic!r} resolves to '
                                         f'{final}, as {resolved[final]} does: a measured '
                                         'IMU needs its own topic')
                resolved[final] = name
                self._measured_subs[source] = self.create_subscription(
                    Imu, topic, _never_called, copy.copy(IMU_QOS),
                    qos_overriding_options=overrides, raw=True, callback_group=PolledGroup())
                self._pending_measured[source] = []
                self._measured_messages[source] = 0
        self._intake = Intake([self._imu_sub, *self._measured_subs.values()], self.context,
                              self._on_ready)
        if settings.psd_rate_hz > 0:
            self.create_timer(1.0 / settings.psd_rate_hz, self._publish_psd)
        # Steady clock: /diagnostics keeps coming even with use_sim_time and no /clock.
        self.create_timer(settings.diagnostics_period_s, self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._graph_hint = ''
        self.create_timer(_GRAPH_CHECK_S, self._check_graph,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.get_logger().info(self._startup_summary())
        self._intake.start()

    def destroy_node(self) -> None:
        """Stop the intake thread, then destroy the node."""
        self._intake.stop()
        super().destroy_node()

    # --- parameters -----------------------------------------------------------------------

    def _validate_parameters(self, changes: list[Parameter]) -> SetParametersResult:
        """Refuse a change that does not give valid settings as a whole (with the reason)."""
        if not any(p.name in SETTING_NAMES for p in changes):
            return SetParametersResult(successful=True)
        try:
            self._staged = settings_of(self, changes)
        except (ParameterError, TypeError, ValueError) as err:
            self._staged = None
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, changes: list[Parameter]) -> None:
        """Use validated settings; new model parameters re-discretise the model."""
        with self._lock:
            self._apply_staged(changes)

    def _apply_staged(self, changes: list[Parameter]) -> None:
        staged, self._staged = self._staged, None
        if staged is None or not any(p.name in SETTING_NAMES for p in changes):
            return
        if any(p.name == 'mounting.mode' for p in changes) and \
                staged.estimator.mounting_mode == 'auto':
            self._estimator.remount()
            self.get_logger().info('mounting auto: estimating again from the next '
                                   f'{staged.estimator.mounting_auto_s:g} s of data')
        if staged.params != self._estimator.params:
            old, new = self._estimator.params.as_dict(), staged.params.as_dict()
            self._estimator.set_parameters(staged.params)
            self._measured.set_parameters(staged.params)
            changed = ', '.join(f'{k} {old[k]!r} -> {new[k]!r}' for k in new if old[k] != new[k])
            self.get_logger().info(f'model parameters changed ({changed}): re-discretised')
        self._settings = staged

    # --- input ----------------------------------------------------------------------------

    def _on_ready(self) -> None:
        """Intake thread: take what waits, let more come for input.batch_period_s, process.

        A full block (input.max_batch) is processed at once; a backlog comes back at once.
        """
        self._take_waiting()
        self._take_measured()
        settings = self._settings
        if len(self._pending_raw) < settings.max_batch and \
                self._intake.hold(int(settings.batch_period_s * 1e9)):
            self._take_waiting()
            self._take_measured()
        with self._lock:
            measured = self._process_measured()
            if self._pending_raw:
                self._process_pending()
            elif measured:     # the measured rows may cover floor samples waiting for them
                self._release_measured(empty_predictions())

    def _take_measured(self) -> None:
        """Take the waiting NPTS / neonate IMU messages (up to ``input.max_batch`` each)."""
        for source, sub in self._measured_subs.items():
            pending = self._pending_measured[source]
            handle = sub.handle
            with handle:
                while len(pending) < self._settings.max_batch:
                    taken = handle.take_message(Imu, True)
                    if taken is None:
                        break
                    pending.append((taken[0], int(taken[1].get('received_timestamp', 0))))
            if pending:
                self._measured_arrival[source] = time.monotonic()

    def _process_measured(self) -> bool:
        """
        Decode the measured IMUs' messages into the Kalman and the validation; never raise.
        Returns whether any message was taken.
        """
        taken = False
        for source, pending in self._pending_measured.items():
            if not pending:
                continue
            self._pending_measured[source] = []
            taken = True
            try:
                system_now = time.time_ns()
                node_now = self.get_clock().now().nanoseconds
                receive = np.array([r for _, r in pending], dtype=np.int64)
                receive = np.where(receive > 0, receive, system_now) + (node_now - system_now)
                rows = messages.imu_arrays_from_raw([raw for raw, _ in pending], receive)
                self._measured_messages[source] += len(pending)
                undecodable = len(pending) - len(rows)
                if undecodable:
                    self._measured.bad[source]['undecodable'] += undecodable
                self._measured.push_measured(source, rows, self._estimator.time_source)
            except Exception as err:  # noqa: BLE001 - a bad batch must not kill the node
                self._counters.processing_errors += 1
                self.get_logger().error(f'could not process {len(pending)} {source} IMU '
                                        f'messages: {type(err).__name__}: {err}',
                                        throttle_duration_sec=5.0)
        return taken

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
                self._pending_sequence.append(
                    int(taken[1].get('publication_sequence_number', 0)))
                taken_count += 1
        if self._pending_raw:
            self._last_arrival = time.monotonic()
        return taken_count

    def _process_pending(self) -> None:
        """Decode, estimate and publish the collected messages; never raise."""
        if not self._pending_raw:
            return
        raws, received = self._pending_raw, self._pending_receive
        self._counters.add_sequence(self._pending_sequence)
        self._pending_raw, self._pending_receive, self._pending_sequence = [], [], []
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
        self._counters.add(batch, messages=len(raws),
                           expected_frame_id=settings.expected_frame_id,
                           max_batch=settings.max_batch)
        try:
            predictions = self._estimator.process(
                batch.header_stamp_ns, batch.linear_acceleration, batch.angular_velocity,
                receive_ns=batch.receive_time_ns)
        except NptsError as err:
            self._counters.processing_errors += 1
            self.get_logger().error(f'{len(batch)} IMU samples not processed: {err}',
                                    throttle_duration_sec=5.0)
            return
        self._log_events(predictions.events)
        self._counters.add_events(predictions.events)
        self._discrete.push(predictions, self._estimator.period_s)
        self._release_measured(predictions)

    def _release_measured(self, predictions: Predictions) -> None:
        """
        ``predictions`` (possibly none) into the validation and the Kalman; publish the
        filtered estimate they release in kalman mode, ``predictions`` themselves otherwise.
        A wake with only measured rows releases the floor samples those rows now cover: the
        outputs do not depend on which stream's last message came first.
        """
        settings = self._settings
        if self._measured_subs:
            self._measured.decided(self._estimator.time_source)
        try:
            released = self._measured.push_predictions(predictions, self._estimator.period_s)
        except Exception as err:  # noqa: BLE001 - a bad batch must not kill the node
            self._counters.processing_errors += 1
            self.get_logger().error(f'could not align the measured IMUs: '
                                    f'{type(err).__name__}: {err}', throttle_duration_sec=5.0)
            if self._measured.kalman is None:
                self._publish(predictions)      # open loop: the predictions stand on their own
            return
        if released is not None:        # kalman: the filtered estimate, once aligned
            self._log_events(released.predictions.events)
            self._counters.add_events(released.predictions.events)
            self._publish(released.predictions)
            if self._open_loop_pub is not None and len(released.predictions):
                _, open_loop = messages.accel_stamped_raw(
                    Predictions(stamp_ns=released.predictions.stamp_ns,
                                floor=released.predictions.floor, outputs=released.open_loop),
                    frame_id=settings.frame_id)
                for data in open_loop:
                    self._open_loop_pub.publish(data)
        else:
            self._publish(predictions)

    def _publish(self, predictions: Predictions) -> None:
        """``npts/accel`` and ``neonate/accel`` of ``predictions``."""
        if len(predictions):
            npts, neonate = messages.accel_stamped_raw(predictions,
                                                       frame_id=self._settings.frame_id)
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
        used = self._settings.values()
        return messages.psd_snapshot(self._estimator, window=str(used['psd.window']),
                                     detrend=str(used['psd.detrend']))

    def _publish_psd(self) -> None:
        """Publish the rolling PSD if samples arrived since the last one."""
        with self._lock:
            self._publish_psd_locked()

    def _publish_psd_locked(self) -> None:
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
        with self._lock:
            self._publish_diagnostics_locked()

    def _publish_diagnostics_locked(self) -> None:
        settings, name = self._settings, self.get_name()
        health = self._estimator.health()
        since = (math.nan if self._last_arrival is None
                 else time.monotonic() - self._last_arrival)
        previous, previous_counters = self._previous or (None, None)
        statuses = [diagnostics.input_status(
            f'{name}: input', topic=self._imu_sub.topic_name, health=health,
            previous=previous, counters=self._counters, previous_counters=previous_counters,
            since_last_sample_s=since, expected_frame_id=settings.expected_frame_id,
            thresholds=settings.thresholds, tilt_warn_deg=settings.estimator.tilt_warn_deg,
            hint=self._graph_hint, clock_note=self._clock_note())]
        statuses += diagnostics.vibration_statuses(name, self._estimator,
                                                   psd=self._psd_snapshot(),
                                                   thresholds=settings.thresholds)
        statuses.append(diagnostics.model_status(
            f'{name}: model', params=self._estimator.params.as_dict(),
            period_s=self._estimator.period_s, hold=settings.estimator.hold,
            surge_moment=settings.estimator.surge_moment,
            instance=f'{socket.gethostname()} pid {os.getpid()}'))
        now = time.monotonic()
        statuses.append(diagnostics.estimation_status(
            f'{name}: estimation', measured=self._measured,
            topics={k: sub.topic_name for k, sub in self._measured_subs.items()},
            messages=dict(self._measured_messages),
            since_s={k: now - t for k, t in self._measured_arrival.items()},
            previous_bad=self._previous_measured_bad))
        self._previous_measured_bad = {k: dict(c) for k, c in self._measured.bad.items()}
        statuses.append(diagnostics.validation_status(
            f'{name}: model validation', snapshot=self._measured.validation.snapshot(),
            config=self._measured.validation.config,
            topics={k: sub.topic_name for k, sub in self._measured_subs.items()},
            clock_problems=self._measured.clock_problems()))
        statuses.append(diagnostics.events_status(
            f'{name}: events', events=self._discrete.events, total=self._discrete.total,
            origin_ns=self._discrete.origin_ns, settings=self._discrete.settings))
        self._previous = (health, self._counters.snapshot())
        self._diagnostics_pub.publish(diagnostics.diagnostic_array(
            self.get_clock().now().nanoseconds, statuses))

    def _clock_note(self) -> str:
        """A problem with the node clock that stops timers and stamps, or ''."""
        if self.get_parameter('use_sim_time').value and self.get_clock().now().nanoseconds == 0:
            return 'use_sim_time is true but no /clock has arrived: the PSD is not published'
        return ''

    def _check_graph(self) -> None:
        """Hints for an empty input topic, and a warning for a second node of our name."""
        names = [n for n, ns in self.get_node_names_and_namespaces()
                 if n == self.get_name() and ns == self.get_namespace()]
        if len(names) > 1:
            self.get_logger().warning(
                f'{len(names)} nodes named {self.get_fully_qualified_name()} are running: '
                'their topics and parameters mix (start one, or rename with __node:=)',
                throttle_duration_sec=60.0)
        if self._last_arrival is not None:
            self._graph_hint = ''
            return
        topic = self._imu_sub.topic_name
        ours = {topic, *(sub.topic_name for sub in self._measured_subs.values())}
        imu_topics = sorted(name for name, types in self.get_topic_names_and_types()
                            if 'sensor_msgs/msg/Imu' in types and name not in ours
                            and self.count_publishers(name) > 0)
        if imu_topics:
            self._graph_hint = (f'Imu topics present: {", ".join(imu_topics)}; remap with '
                                f'--ros-args -r floor/imu:={imu_topics[0]}')
        else:
            self._graph_hint = 'no sensor_msgs/msg/Imu topic is being published'
        self.get_logger().warning(f'no message on {topic} yet: {self._graph_hint}',
                                  throttle_duration_sec=30.0)

    # --- reporting ------------------------------------------------------------------------

    def _startup_summary(self) -> str:
        s = self._settings
        qos = self._imu_sub.qos_profile
        return (f'listening on {self._imu_sub.topic_name} ({qos.reliability.name.lower()}, '
                f'depth {qos.depth}, stamps: {s.stamp_source}); publishing '
                f'{self._npts_pub.topic_name}, {self._neonate_pub.topic_name} '
                f'(frame {s.frame_id!r}), {self._psd_pub.topic_name} at {s.psd_rate_hz:g} Hz, '
                f'{DIAGNOSTICS_TOPIC} every {s.diagnostics_period_s:g} s; '
                f'estimation {self._measured.mode}'
                + (f' (NPTS IMU {self._measured_subs["npts"].topic_name})'
                   if 'npts' in self._measured_subs else '')
                + (', validation with ' + ', '.join(sub.topic_name for sub in
                                                    self._measured_subs.values())
                   if self._measured_subs else '') + '; model '
                + ', '.join(f'{k}={v:g}' for k, v in s.params.as_dict().items()))

    def summary(self) -> str:
        """One line: samples received/used/skipped and the neonate's a_w so far."""
        with self._lock:
            return self._summary()

    def _summary(self) -> str:
        health = self._estimator.health()
        neonate = self._estimator.metrics()['neonate']
        return (f'{self._counters.messages} IMU messages, {health.used} predictions, '
                f'{health.skipped + self._counters.undecodable} skipped, '
                f'{self._counters.batches} blocks (largest {self._counters.max_batch}); '
                f'neonate a_w {neonate.a_w:.4f} m/s^2 over {neonate.duration_s:.1f} s '
                '(exposure index)')


# Seconds between checks of the ROS graph (input topic hints, node-name clashes).
_GRAPH_CHECK_S = 5.0
#: Record time of predictions the event detectors take at once, s.
_EVENTS_BATCH_S = 0.25
def _never_called(raw: bytes) -> None:
    """The subscription's callback: never run (PolledGroup), the intake takes its messages."""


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
        print(_USAGE + settings_table())
        return 0
    try:
        for path in _params_files(args):
            read_params_document(path)
        rclpy.init(args=['estimator', *args])
    except (ParameterError, _rclpy.RCLError) as err:
        print(f'npts_ros estimator: error: {str(err).splitlines()[0]}', file=sys.stderr)
        return 2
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


def _params_files(args: Sequence[str]) -> list[str]:
    """The ``--params-file`` paths among ROS arguments."""
    return [args[i + 1] for i, arg in enumerate(args[:-1]) if arg == '--params-file']


if __name__ == '__main__':
    sys.exit(main())
