"""
Shocks and transients in the estimator's predictions, for the replay and the node alike.

:class:`PredictionEvents` feeds the floor, NPTS and neonate vertical accelerations (m/s^2)
of each :class:`~npts_ros.estimator.Predictions` to one
:class:`~npts_ros.vibration.events.ChannelEvents`, on a time axis that counts from the first
prediction (s; the CSV's ``time_from_start_s``). The detectors start at the first
prediction's sample rate and restart (events kept) when the estimator's rate changes by more
than 1 %, as the estimator's own ISO meters do.

The detectors give the same events for any split of the record into pushes, and their
per-call cost is far larger than their per-row cost, so the live node batches
(``batch_s``): predictions wait until ``batch_s`` of them (at one period) are pending, and
anything that reads the events processes the pending rows first.
"""

from __future__ import annotations

import math

import numpy as np

from npts_ros.estimator.results import Predictions
from npts_ros.imu.samples import NS_PER_S
from npts_ros.vibration.events import ChannelEvents, EventSettings, VibrationEvent

#: Channels searched, in the order of the events' ``channel``.
EVENT_CHANNELS = ('floor', 'npts', 'neonate')
_RATE_TOLERANCE = 0.01


class PredictionEvents:
    """
    Events of the predictions so far; ``keep`` most recent kept, ``total`` counted.

    :param settings: detector settings; :param keep: events kept (the latest).
    :param batch_s: rows wait until this much record time (s) is pending (0: none wait).
    """

    def __init__(self, settings: EventSettings | None = None, *, keep: int = 100,
                 batch_s: float = 0.0) -> None:
        self.settings = settings or EventSettings()
        self.keep = keep
        self.batch_s = batch_s
        self._origin_ns: int | None = None
        self._log: ChannelEvents | None = None
        self._earlier: list[VibrationEvent] = []
        self._earlier_total = 0
        self._pending: list[Predictions] = []
        self._pending_rows = 0
        self._pending_period_s = math.nan

    @property
    def origin_ns(self) -> int | None:
        """Stamp of the first prediction, ns: the events' time origin (None: none yet)."""
        self._flush()
        return self._origin_ns

    @property
    def events(self) -> list[VibrationEvent]:
        """The latest events (at most ``keep``), by the time they closed."""
        self._flush()
        current = self._log.events if self._log is not None else []
        return (self._earlier + current)[-self.keep:]

    @property
    def total(self) -> int:
        """Events found so far."""
        self._flush()
        return self._earlier_total + (self._log.total if self._log is not None else 0)

    def push(self, predictions: Predictions, period_s: float) -> list[VibrationEvent]:
        """Take one result of the estimator at its period in use (s); the events closed.

        With ``batch_s``, the rows may wait (see the module docstring): the events they close
        come with a later call.
        """
        if not len(predictions) or not math.isfinite(period_s) or period_s <= 0.0:
            return []
        if self.batch_s <= 0.0:
            return self._detect(predictions, period_s)
        closed = self._flush() if period_s != self._pending_period_s else []
        self._pending.append(predictions)
        self._pending_rows += len(predictions)
        self._pending_period_s = period_s
        if self._pending_rows * period_s >= self.batch_s:
            closed += self._flush()
        return closed

    def _flush(self) -> list[VibrationEvent]:
        """Detect in the pending rows; the events closed."""
        if not self._pending:
            return []
        pending = self._pending
        self._pending, self._pending_rows = [], 0
        return self._detect(pending[0] if len(pending) == 1 else
                            Predictions.concatenate(pending), self._pending_period_s)

    def _detect(self, predictions: Predictions, period_s: float) -> list[VibrationEvent]:
        fs = 1.0 / period_s
        new: list[VibrationEvent] = []
        if self._log is not None and abs(self._log.fs / fs - 1.0) > _RATE_TOLERANCE:
            new = self._restart()
        if self._log is None:
            self._log = ChannelEvents(fs, EVENT_CHANNELS, self.settings, keep=self.keep)
        if self._origin_ns is None:
            self._origin_ns = int(predictions.stamp_ns[0])
        time_s = (predictions.stamp_ns - self._origin_ns).astype(np.float64) / NS_PER_S
        columns = {'floor': predictions.floor[:, 0], 'npts': predictions.outputs[:, 0],
                   'neonate': predictions.outputs[:, 2]}
        return new + self._log.push(time_s, columns)

    def close(self) -> list[VibrationEvent]:
        """End of the record: the events still open (the pending rows detected first)."""
        closed = self._flush()
        return closed + (self._log.close() if self._log is not None else [])

    def _restart(self) -> list[VibrationEvent]:
        assert self._log is not None
        closed = self._log.close()
        self._earlier = (self._earlier + self._log.events)[-self.keep:]
        self._earlier_total += self._log.total
        self._log = None
        return closed
