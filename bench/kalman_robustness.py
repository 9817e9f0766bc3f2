"""
``python -m bench.kalman_robustness [--full]``: the Kalman correction off its easy case
(issue 21 point 6).

Independent simulations (the truth's stretcher interface 20-30 % off the configured paper
values, :func:`bench.clock.wrong_interface`), a 500 Hz floor IMU; the r.m.s. error of the
Kalman neonate estimate over the open loop's, against the truth's neonate signal, for: the
NPTS IMU at 100 Hz; the NPTS IMU 0.3 m ahead of the NPTS centre of mass (configured with
``estimation.npts_x_m``); the model-noise settings 3x and 1/3x the defaults. Prints one line
per case; writes nothing.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from bench.clock import SETTLE_S, wrong_interface
from npts_ros.config import Settings
from npts_ros.estimation.offline import kalman_replay
from npts_ros.estimator import Estimator, Predictions
from npts_ros.sim.synth import synthesize_recording


def _rows(arrays, sel):
    n = len(arrays.header_stamp_ns)
    return dataclasses.replace(arrays, **{
        f.name: getattr(arrays, f.name)[sel] for f in dataclasses.fields(arrays)
        if isinstance(getattr(arrays, f.name), np.ndarray) and len(getattr(arrays, f.name)) == n})


def ratio(rec, npts, **values) -> tuple[float, dict]:
    """Kalman / open-loop neonate r.m.s. error against the truth, and the summary."""
    settings = Settings.from_values({'estimation.mode': 'kalman', 'model.surge_moment': 'paper',
                                     **values})
    from npts_ros.physics.params import PAPER_PARAMETERS as P
    est = Estimator(P, settings.estimator)
    f = rec.floor
    pred = Predictions.concatenate([est.process(f.header_stamp_ns, f.linear_acceleration,
                                                f.angular_velocity), est.flush()])
    out = kalman_replay(pred, npts, settings, period_s=est.period_s)
    p = out.predictions
    truth = rec.truth[np.searchsorted(f.header_stamp_ns, p.stamp_ns), 2]
    late = p.stamp_ns >= p.stamp_ns[0] + int(SETTLE_S * 1e9)

    def rms(x):
        return float(np.sqrt(np.mean((x[late] - truth[late]) ** 2)))
    return rms(p.outputs[:, 2]) / rms(out.open_loop_neonate), out.summary


def slower(npts, factor: int):
    """The NPTS IMU at ``1 / factor`` of its rate, as an IMU at that rate reports: its digital
    anti-alias filter (zero-phase FIR, :func:`scipy.signal.decimate`) then every ``factor``-th
    sample; the covariances say the same noise density at the lower rate (``d^2 fs / 2``)."""
    import scipy.signal
    rows = _rows(npts, slice(None, None, factor))
    acc = scipy.signal.decimate(npts.linear_acceleration, factor, ftype='fir', axis=0,
                                zero_phase=True)[:len(rows.header_stamp_ns)]
    gyro = scipy.signal.decimate(npts.angular_velocity, factor, ftype='fir', axis=0,
                                 zero_phase=True)[:len(rows.header_stamp_ns)]
    return dataclasses.replace(
        rows, linear_acceleration=acc, angular_velocity=gyro,
        linear_acceleration_covariance0=rows.linear_acceleration_covariance0 / factor,
        angular_velocity_covariance0=rows.angular_velocity_covariance0 / factor)


def off_centre(rec, x_m: float):
    """The NPTS IMU moved ``x_m`` ahead of the NPTS centre of mass: ``z'' = q1'' - x q2''``."""
    acc = rec.npts.linear_acceleration.copy()
    acc[:, 2] -= x_m * rec.truth[:, 1]
    return dataclasses.replace(rec.npts, linear_acceleration=acc)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--full', action='store_true', help='four seeds (default two)')
    args = parser.parse_args()
    for seed in ((0, 1, 2, 3) if args.full else (0, 1)):
        rec = synthesize_recording(duration_s=60.0, fs=500.0, seed=seed, with_measured=True,
                                   params=wrong_interface(seed))
        cases = {
            'aligned 500 Hz': (rec.npts, {}),
            'NPTS IMU at 100 Hz': (slower(rec.npts, 5), {}),
            'NPTS at 100 Hz, no AA filter': (_rows(rec.npts, slice(None, None, 5)), {}),
            'NPTS IMU 0.3 m from the CoM': (off_centre(rec, 0.3), {'estimation.npts_x_m': 0.3}),
            'model noise 3x': (rec.npts, {'estimation.model_heave_noise': 0.009,
                                          'estimation.model_pitch_noise': 0.6}),
            'model noise 1/3x': (rec.npts, {'estimation.model_heave_noise': 0.001,
                                            'estimation.model_pitch_noise': 0.2 / 3}),
        }
        for name, (npts, values) in cases.items():
            r, summary = ratio(rec, npts, **values)
            st = summary['innovation_statistics'] or {}
            extra = ({'NIS': round(st['nis_mean'], 2), 'lag-1': [round(v, 2) for v in st[
                'lag1_autocorrelation']]} if 'nis_mean' in st else {})
            print(f'seed {seed} {name:28s}: neonate error ratio {r:.3f} {extra or ""}',
                  flush=True)


if __name__ == '__main__':
    main()
