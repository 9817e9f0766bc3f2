"""
``python -m bench.clock [--full]``: the measured IMUs on their own clocks (issue 21 point 5).

Independent simulations (:func:`npts_ros.sim.synth.synthesize_recording`, the truth's stretcher
interface K1, K2, C1, C2 20-30 % off the configured paper values, random signs per seed), the
NPTS IMU's stamps moved by a known offset. For each offset and seed: the offset estimated by
:mod:`npts_ros.estimation.clock` (error against the offset set), and the r.m.s. error of the
Kalman neonate estimate over that of the open-loop model, both against the truth's neonate
signal, with ``estimation.npts_offset_s`` auto and 0 (no compensation). Prints one line per case
and the worst figures; writes nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from npts_ros.config import Settings
from npts_ros.estimation.offline import kalman_replay
from npts_ros.estimator import Estimator, Predictions
from npts_ros.physics.params import PAPER_PARAMETERS as P
from npts_ros.sim.synth import synthesize_recording

SETTLE_S = 10.0


def wrong_interface(seed: int):
    """True K1, K2, C1, C2 20-30 % away from the paper's, random signs."""
    rng = np.random.default_rng(100 + seed)
    s = rng.choice([-1.0, 1.0], 4) * rng.uniform(0.2, 0.3, 4)
    return P.replace(K1=P.K1 * (1 + s[0]), K2=P.K2 * (1 + s[1]), C1=P.C1 * (1 + s[2]),
                     C2=P.C2 * (1 + s[3]))


def neonate_ratio(rec, offset_s: float, setting: str, *, fs: float, npts_every: int = 1):
    """(Kalman / open-loop neonate r.m.s. error, the clock summary) for one case."""
    settings = Settings.from_values({'estimation.mode': 'kalman',
                                     'estimation.npts_offset_s': setting,
                                     'model.surge_moment': 'paper'})
    est = Estimator(P, settings.estimator)
    f = rec.floor
    pred = Predictions.concatenate([est.process(f.header_stamp_ns, f.linear_acceleration,
                                                f.angular_velocity), est.flush()])
    n = rec.npts
    sel = slice(None, None, npts_every)
    shifted = dataclasses.replace(n, **{
        k.name: getattr(n, k.name)[sel] for k in dataclasses.fields(n)
        if isinstance(getattr(n, k.name), np.ndarray) and len(getattr(n, k.name)) == len(n)})
    shifted = dataclasses.replace(shifted, header_stamp_ns=shifted.header_stamp_ns
                                  + int(round(offset_s * 1e9)))
    out = kalman_replay(pred, shifted, settings, period_s=est.period_s)
    p = out.predictions
    truth = rec.truth[np.searchsorted(f.header_stamp_ns, p.stamp_ns), 2]
    late = p.stamp_ns >= p.stamp_ns[0] + int(SETTLE_S * 1e9)

    def rms(x):
        return float(np.sqrt(np.mean((x[late] - truth[late]) ** 2)))
    return rms(p.outputs[:, 2]) / rms(out.open_loop_neonate), out.summary['npts_clock']


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--full', action='store_true',
                        help='four seeds and seven offsets (3.5 min; default two and two)')
    args = parser.parse_args()
    fs = 500.0
    seeds = (0, 1, 2, 3) if args.full else (0, 1)
    offsets = (-2.0, -0.02, -0.01, 0.0, 0.01, 0.02, 2.0) if args.full else (-0.02, 0.02)
    worst_error, worst_ratio, worst_off = 0.0, 0.0, 0.0
    start = time.perf_counter()
    for seed in seeds:
        rec = synthesize_recording(duration_s=60.0, fs=fs, seed=seed, with_measured=True,
                                   params=wrong_interface(seed))
        for offset in offsets:
            ratio, clock = neonate_ratio(rec, offset, 'auto', fs=fs)
            ratio_off, _ = neonate_ratio(rec, offset, '0', fs=fs) if abs(offset) < 1 else (
                float('nan'), None)
            error = clock['estimate']['offset_s'] - offset
            worst_error = max(worst_error, abs(error))
            worst_ratio = max(worst_ratio, ratio)
            if ratio_off == ratio_off:
                worst_off = max(worst_off, ratio_off)
            print(f'seed {seed} offset {offset * 1e3:+8.1f} ms: estimated error '
                  f'{error * 1e3:+.3f} ms (std {clock["estimate"]["std_s"] * 1e3:.3f} ms), '
                  f'neonate error ratio auto {ratio:.3f}, uncompensated {ratio_off:.3f}',
                  flush=True)
    print(f'worst |offset error| {worst_error * 1e3:.3f} ms (target <= 1 ms); worst neonate '
          f'ratio with auto {worst_ratio:.3f} (target <= 0.3); uncompensated up to '
          f'{worst_off:.3f}; {time.perf_counter() - start:.0f} s')


if __name__ == '__main__':
    main()
