"""
The estimation pipeline, ROS-free: raw floor IMU rows in, predictions, spectra and metrics out.

One code path serves the live node (a message, or a backlog, at a time) and the offline
tools (a whole bag in chunks), so both give the same numbers to float rounding::

    header stamps, reception times, specific force, gyro
      ──> SampleGate: sample time (header | receive | auto), guards, exact duplicates
      ──> SampleClock: long-run period, drops, gaps, rate changes, stamp restarts
      ──> mounting (given or auto), lever arm, gravity removal (FloorInputStream)
      ──> ModelStepper (exact FOH discretisation at the period in use)
      ──> RollingWelch (floor, NPTS, neonate vertical; NPTS pitch)
      ──> WbvMeter (ISO 2631-1 Wk: floor, NPTS, neonate vertical)

Decisions per sample (all counted in :class:`Health`):

* refused samples (non-finite, unstamped, all-zero, clipped, implausible) and exact repeats
  never reach the model, the PSD or the meters (:mod:`npts_ros.imu.stage`);
* the model is stepped at the *long-run* period of the stamps (the slope of stamps against
  sample count, :class:`~npts_ros.imu.stamps.SampleClock`), not at each stamp difference:
  coarse clock quanta, jitter and bursts never re-discretise it; the period in use moves
  only when the estimate moves by more than ``period_tolerance`` and four of its standard
  errors, and a move re-discretises with no jump in the state (beyond 1 % it is a rate
  change: PSD and ISO meters restart, metrics are combined over the parts);
* a gap (a sample far later than the stamp line predicts) restarts the model and the PSD at
  the sample after it: the motion in the gap is unknown, so it is not bridged;
* a stamp that goes back (a bag loop, a restarted driver) restarts model, PSD and clock;
* a rate change found in the stamps keeps the model state and holds the samples until the
  new period is known;
* until the period is known (and, with ``mounting_mode='auto'``, until
  ``mounting_auto_s`` of data give the mounting) samples are held, then processed together;
* a model state that is no longer finite is restarted and reported; an unexpected error in
  one block leaves the estimator ready for the next (:class:`ProcessingError`).
"""

from npts_ros.estimator.options import (
    EstimatorConfig,
)
from npts_ros.estimator.pipeline import (
    Estimator,
    ProcessingError,
)
from npts_ros.estimator.rates import (
    rate_problem,
)
from npts_ros.estimator.results import (
    METRIC_CHANNELS,
    PSD_CHANNELS,
    PSD_UNITS,
    Health,
    Predictions,
    empty_predictions,
    output_index,
)

__all__ = [
    'Estimator',
    'EstimatorConfig',
    'Health',
    'METRIC_CHANNELS',
    'PSD_CHANNELS',
    'PSD_UNITS',
    'Predictions',
    'ProcessingError',
    'empty_predictions',
    'output_index',
    'rate_problem',
]
