"""
What the pipeline gives: predictions per call, input health, the channels of PSD and metrics.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from npts_ros.imu.stamps import StampSummary

#: Channels of the rolling PSD, with units of the density.
PSD_CHANNELS = ('floor_z_acc', 'npts_z_acc', 'neonate_z_acc', 'npts_pitch_acc')
PSD_UNITS = ('(m/s^2)^2/Hz', '(m/s^2)^2/Hz', '(m/s^2)^2/Hz', '(rad/s^2)^2/Hz')
#: Channels of the ISO 2631-1 metrics (vertical, Wk).
METRIC_CHANNELS = ('floor', 'npts', 'neonate')


@dataclasses.dataclass(frozen=True)
class Predictions:
    """
    Predictions for the accepted samples of one :meth:`Estimator.process` call.

    ``stamp_ns`` (k,) sample times the predictions belong to; ``floor`` (k, 3) model inputs
    ``[floor_z_acc m/s^2, floor_pitch_rate rad/s, floor_x_acc m/s^2]``; ``outputs`` (k, 3)
    ``[npts_z_acc m/s^2, npts_pitch_acc rad/s^2, neonate_z_acc m/s^2]``; all REP 103,
    gravity removed. ``events`` are one-line notes (time source, mounting, restarts, rate
    changes).
    """

    stamp_ns: NDArray[np.int64]
    floor: NDArray[np.float64]
    outputs: NDArray[np.float64]
    events: tuple[str, ...] = ()

    def __len__(self) -> int:
        """Number of predictions."""
        return len(self.stamp_ns)

    @staticmethod
    def concatenate(parts: list[Predictions]) -> Predictions:
        """Join several results in order."""
        if not parts:
            return empty_predictions()
        return Predictions(
            stamp_ns=np.concatenate([p.stamp_ns for p in parts]),
            floor=np.vstack([p.floor for p in parts]),
            outputs=np.vstack([p.outputs for p in parts]),
            events=tuple(e for p in parts for e in p.events))


@dataclasses.dataclass(frozen=True)
class Health:
    """
    Input health since the start; every refused or lost sample is counted once, by name.

    ``received`` rows given; ``used`` rows that produced a prediction; ``bad`` refused rows
    per reason (:data:`npts_ros.imu.guards.REASONS`, plus ``'model state not finite'`` and
    ``'run too short for a period'``); ``duplicate`` exact repeats dropped; ``backwards``,
    ``gap``, ``rate_changes`` stamp events; ``missed`` samples the stamps show were dropped
    before they reached us; ``period_s``/``rate_hz`` the period in use; ``jitter_s`` r.m.s.
    of the stamps about their long-run line; ``stamps`` the sample clock's summary;
    ``time_source`` the sample time in use and why; ``mounting`` how the mounting was set;
    ``tilt_deg`` angle of gravity from the vehicle's up axis after the mounting (NaN before
    data); ``state_restarts`` model restarts for a non-finite state; ``processing_errors``
    blocks that failed and were skipped; ``refusal`` why the current sample rate cannot be
    used (None when it can).
    """

    received: int
    used: int
    bad: dict[str, int]
    duplicate: int
    backwards: int
    gap: int
    missed: int
    rate_changes: int
    period_s: float
    rate_hz: float
    jitter_s: float
    stamps: StampSummary
    time_source: str
    mounting: str
    tilt_deg: float
    state_restarts: int
    processing_errors: int
    refusal: str | None = None

    @property
    def clipped(self) -> int:
        """Samples refused at the accelerometer's full scale."""
        return self.bad.get('clipped', 0)

    @property
    def skipped(self) -> int:
        """Rows that produced no prediction and are not held (bad or duplicate)."""
        return sum(self.bad.values()) + self.duplicate

    def as_dict(self) -> dict[str, object]:
        """Plain-JSON dict; NaN becomes None."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out['stamps'] = self.stamps.as_dict()
        out['bad'] = dict(self.bad)
        out['skipped'] = self.skipped
        out['clipped'] = self.clipped
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in out.items()}



def output_index(name: str) -> int:
    """Column of a model output by name (:data:`npts_ros.physics.model.OUTPUT_NAMES`)."""
    from npts_ros.physics.model import OUTPUT_NAMES
    return OUTPUT_NAMES.index(name)



def empty_predictions() -> Predictions:
    return Predictions(stamp_ns=np.empty(0, dtype=np.int64), floor=np.empty((0, 3)),
                       outputs=np.empty((0, 3)))
