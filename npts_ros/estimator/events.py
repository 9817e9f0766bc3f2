"""
Shocks and transients in the estimator's predictions, for the replay and the node alike.

:class:`PredictionEvents` feeds the floor, NPTS and neonate vertical accelerations (m/s^2)
of each :class:`~npts_ros.estimator.Predictions` to one
:class:`~npts_ros.vibration.events.ChannelEvents`, on a time axis that counts from the first
prediction (s; the CSV's ``time_from_start_s``). The detectors start at the first
prediction's sample rate and restart (events kept) when the estimator's rate changes by more
than 1 %, as the estimator's own ISO meters do.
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
    """

    def __init__(self, settings: EventSettings | None = None, *, keep: int = 100) -> None:
        self.settings = settings or EventSettings()
        self.keep = keep
        self.origin_ns: int | None = None
        self._log: ChannelEvents | None = None
        self._earlier: list[VibrationEvent] = []
        self._earlier_total = 0

    @property
    def events(self) -> list[VibrationEvent]:
        """The latest events (at most ``keep``), by the time they closed."""
        current = self._log.events if self._log is not None else []
        return (self._earlier + current)[-self.keep:]

    @property
    def total(self) -> int:
        """Events found so far."""
        return self._earlier_total + (self._log.total if self._log is not None else 0)

    def push(self, predictions: Predictions, period_s: float) -> list[VibrationEvent]:
        """Take one result of the estimator at its period in use (s); the events closed."""
        if not len(predictions) or not math.isfinite(period_s) or period_s <= 0.0:
            return []
        fs = 1.0 / period_s
        new: list[VibrationEvent] = []
        if self._log is not None and abs(self._log.fs / fs - 1.0) > _RATE_TOLERANCE:
            new = self._restart()
        if self._log is None:
            self._log = ChannelEvents(fs, EVENT_CHANNELS, self.settings, keep=self.keep)
        if self.origin_ns is None:
            self.origin_ns = int(predictions.stamp_ns[0])
        time_s = (predictions.stamp_ns - self.origin_ns).astype(np.float64) / NS_PER_S
        columns = {'floor': predictions.floor[:, 0], 'npts': predictions.outputs[:, 0],
                   'neonate': predictions.outputs[:, 2]}
        return new + self._log.push(time_s, columns)

    def close(self) -> list[VibrationEvent]:
        """End of the record: the events still open."""
        return self._log.close() if self._log is not None else []

    def _restart(self) -> list[VibrationEvent]:
        assert self._log is not None
        closed = self._log.close()
        self._earlier = self.events
        self._earlier_total = self.total
        self._log = None
        return closed
