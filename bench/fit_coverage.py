"""
Fit benchmark: recovery errors, residual against the noise and standard-error coverage over
seeds, and the time of ``fit`` on a 278 s bag.

Truth: for each seed, Table III stiffness and damping drawn 0.5-1.5x the paper's; floor
heave, pitch rate (partly the heave 25 ms later, as from the other axle) and surge as
band-limited noise; the measured IMUs simulated by :func:`scipy.signal.lsim` (linear
interpolation between samples) of the model's state space at twice the analysed rate, every
other sample kept, with white noise on every IMU (0.02 m/s^2, 0.002 rad/s). The fit starts
from the paper's values with its defaults. Printed: per parameter the r.m.s. and worst
relative error, the fraction of truths within 2 reported standard errors (coverage), the
residual over its noise level, the statuses, the time per fit; then ``python -m npts_ros fit``
on a 278 s, 500 Hz bag made with ``synth --with-measured`` (wall time, with the load).

Run: ``python -m bench.fit_coverage [SEEDS] [DURATION_S]`` (default 16 seeds of 120 s,
about a minute on two cores).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.signal

from npts_ros.config.schema import SETTINGS_BY_NAME
from npts_ros.fit import fit_parameters, measured_spectra
from npts_ros.physics.model import state_space
from npts_ros.physics.params import PAPER_PARAMETERS, STIFFNESS_DAMPING, NptsParameters

FS_HZ = 500.0
ACC_NOISE = 0.02
GYRO_NOISE = 0.002
SURGE_MOMENT = SETTINGS_BY_NAME['model.surge_moment'].default


def drawn_truth(seed: int) -> NptsParameters:
    """Stiffness and damping 0.5-1.5x the paper's."""
    rng = np.random.default_rng(100 + seed)
    ratios = dict(zip(STIFFNESS_DAMPING, rng.uniform(0.5, 1.5, 6)))
    return PAPER_PARAMETERS.replace(**{n: getattr(PAPER_PARAMETERS, n) * r
                                       for n, r in ratios.items()})


def simulate(params: NptsParameters, seed: int, duration_s: float):
    """Floor inputs and measured targets (module docstring)."""
    fs = 2 * FS_HZ
    rng = np.random.default_rng(seed)
    sos = scipy.signal.butter(4, [0.3, 40.0], btype='bandpass', fs=fs, output='sos')
    u = scipy.signal.sosfilt(sos, rng.standard_normal((int(fs * duration_s), 3)), axis=0)
    lag = int(round(0.025 * fs))
    u[lag:, 1] = 0.6 * u[lag:, 1] + 0.8 * (u[:-lag, 0] - u[lag:, 0])
    u = u / u.std(axis=0) * np.array([1.0, 0.05, 0.3])
    system = state_space(params, surge_moment=SURGE_MOMENT)
    c = np.vstack([system.C[[0, 2]], np.eye(6)[4]])     # npts, neonate, pitch rate
    d = np.vstack([system.D[[0, 2]], np.zeros(3)])
    t = np.arange(len(u)) / fs
    _, y, _ = scipy.signal.lsim((system.A, system.B, c, d), u, t)
    u, y = u[::2], y[::2]
    noise = np.random.default_rng(seed + 1000)
    u = u + noise.standard_normal(u.shape) * [ACC_NOISE, GYRO_NOISE, ACC_NOISE]
    measured = {'npts': y[:, 0] + ACC_NOISE * noise.standard_normal(len(y)),
                'neonate': y[:, 1] + ACC_NOISE * noise.standard_normal(len(y)),
                'pitch': y[:, 2] + GYRO_NOISE * noise.standard_normal(len(y))}
    return u, measured


def sweep(seeds: int, duration_s: float) -> None:
    errors = {n: [] for n in STIFFNESS_DAMPING}
    z, ratios, statuses, times = [], [], [], []
    for seed in range(seeds):
        truth = drawn_truth(seed)
        u, measured = simulate(truth, seed, duration_s)
        spectra = measured_spectra(u, measured, FS_HZ)
        t0 = time.perf_counter()
        result = fit_parameters(spectra, surge_moment=SURGE_MOMENT)
        times.append(time.perf_counter() - t0)
        statuses.append(result.status)
        ratios.append(result.noise_ratio)
        for e in result.estimates:
            errors[e.name].append(e.value / getattr(truth, e.name) - 1)
            z.append(np.log(e.value / getattr(truth, e.name)) / e.rel_std_error)
    print(f'{seeds} seeds, {duration_s:g} s at {FS_HZ:g} Hz, truths 0.5-1.5x the paper, '
          f'surge moment {SURGE_MOMENT}')
    print(f'{"param":<6} {"rms err %":>9} {"worst %":>8}')
    for name, values in errors.items():
        v = 100 * np.array(values)
        print(f'{name:<6} {np.sqrt(np.mean(v ** 2)):>9.2f} {np.max(np.abs(v)):>8.2f}')
    z = np.abs(np.array(z))
    print(f'coverage within 2 s.e.: {np.mean(z < 2):.3f} of {len(z)} (within 1 s.e. '
          f'{np.mean(z < 1):.3f}; Gaussian 0.954, 0.683); largest |error| / s.e. {z.max():.1f}')
    print(f'residual / noise: median {np.median(ratios):.2f}, max {np.max(ratios):.2f}')
    print('statuses: ' + ', '.join(f'{s} {statuses.count(s)}' for s in sorted(set(statuses))))
    print(f'time per fit: median {np.median(times):.2f} s, max {np.max(times):.2f} s '
          f'(load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores)')


def cli_time() -> None:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    with tempfile.TemporaryDirectory() as folder:
        bag = Path(folder) / 'bag'
        subprocess.run([sys.executable, '-m', 'npts_ros', 'synth', '-o', str(bag),
                        '--duration', '278', '--rate', '500', '--with-measured'],
                       check=True, env=env, capture_output=True)
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, '-m', 'npts_ros', 'fit', str(bag), '-o',
                               str(Path(folder) / 'fit.yaml')], env=env,
                              capture_output=True, text=True)
        wall = time.perf_counter() - t0
    line = next((s for s in done.stdout.splitlines() if s.startswith('status:')), '?')
    print(f'fit of a 278 s, 500 Hz synth bag: {wall:.1f} s wall, end to end (load average '
          f'{load:.2f} before, {os.getloadavg()[0]:.2f} after, {os.cpu_count()} cores); {line}')


if __name__ == '__main__':
    sweep(int(sys.argv[1]) if len(sys.argv) > 1 else 16,
          float(sys.argv[2]) if len(sys.argv) > 2 else 120.0)
    cli_time()
