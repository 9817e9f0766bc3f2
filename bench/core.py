"""
Core figures: the model stepper and the estimator pipeline, in this process.

Baselines measured here too: for a step, one bare numpy product of the fused (9, 12) step
matrix with the concatenated state-and-inputs vector (the least any numpy per-sample step
can cost); for whole arrays, ``scipy.signal.dlsim`` on the same discrete system; for the
estimator, the stepper alone (the model is the part of the pipeline that cannot be skipped).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np
import scipy.signal

from bench.common import log, ratio
from npts_ros.estimator import Estimator, EstimatorConfig
from npts_ros.imu.gravity import STANDARD_GRAVITY_MPS2 as GRAVITY
from npts_ros.physics.model import state_space
from npts_ros.physics.params import PAPER_PARAMETERS
from npts_ros.physics.stepper import ModelStepper

FS = 1000.0


def jittered_record(n: int, *, fs: float = FS, jitter_s: float = 20e-6, seed: int = 0,
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stamps (ns, with the synth tool's default 20 us jitter), specific force, gyro."""
    rng = np.random.default_rng(seed)
    stamps = (1_700_000_000 * 10 ** 9 + np.arange(n, dtype=np.int64) * int(round(1e9 / fs))
              + np.round(rng.normal(0.0, jitter_s * 1e9, n)).astype(np.int64))
    force = np.column_stack([0.2 * rng.standard_normal(n), 0.1 * rng.standard_normal(n),
                             GRAVITY + 0.5 * rng.standard_normal(n)])
    return stamps, force, 0.01 * rng.standard_normal((n, 3))


def _best(function, repeats: int = 3) -> float:  # type: ignore[no-untyped-def]
    """Smallest wall time of ``repeats`` calls (s): the least disturbed by other load."""
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return min(times)


def stepper_figures() -> dict[str, Any]:
    """ModelStepper.step per sample and .run over an array, against their baselines."""
    system = state_space(PAPER_PARAMETERS)
    rng = np.random.default_rng(3)
    u = rng.standard_normal((20_000, 3)) * [1.0, 0.05, 0.5]
    dt = 1.0 / FS
    stepper = ModelStepper(system)
    stepper.step(u[0], dt)
    rows = list(u[:5000])

    def steps() -> None:
        for sample in rows:
            stepper.step(sample, dt)

    per_sample_us = _best(steps) / len(rows) * 1e6
    model = stepper.discrete(dt)
    vector = np.zeros(model.step.shape[1])

    def bare() -> None:
        for sample in rows:
            model.step @ np.concatenate([vector[:6], sample, sample])

    bare_us = _best(bare) / len(rows) * 1e6
    long_u = rng.standard_normal((1_000_000, 3)) * [1.0, 0.05, 0.5]
    run_s = _best(lambda: ModelStepper(system).run(long_u, dt))
    modal_s = _best(lambda: ModelStepper(system, discretisation='modal').run(long_u, dt))
    # dlsim (scipy's loop for discrete models) on a system of the same size: a cost yardstick.
    dlsim_n = 50_000
    ad, bd, cd, dd = model.phi, model.gamma_prev + model.gamma_next, model.C, model.D
    dlsim_s = _best(lambda: scipy.signal.dlsim((ad, bd, cd, dd, dt), long_u[:dlsim_n]),
                    repeats=2)
    out = {
        'per_sample_us': per_sample_us,
        'array_samples_per_s': len(long_u) / run_s,
        'array_modal_samples_per_s': len(long_u) / modal_s,
        'baseline_numpy_matvec_us': bare_us,
        'baseline_dlsim_samples_per_s': dlsim_n / dlsim_s,
    }
    out['step_over_matvec'] = ratio(per_sample_us, bare_us)
    out['run_over_dlsim'] = ratio(out['array_samples_per_s'], out['baseline_dlsim_samples_per_s'])
    return out


def estimator_figures(config: EstimatorConfig) -> dict[str, Any]:
    """Estimator.process on one-row calls (live) and on 1000-row blocks (replay)."""
    stamps, force, gyro = jittered_record(132_000)
    warm = 2000
    live = Estimator(PAPER_PARAMETERS, config)
    live.process(stamps[:warm], force[:warm], gyro[:warm])
    n_live = 20_000
    costs = np.empty(n_live)
    adopted_before = live.period_s
    changes = 0
    for k, i in enumerate(range(warm, warm + n_live)):
        started = time.perf_counter()
        live.process(stamps[i:i + 1], force[i:i + 1], gyro[i:i + 1])
        costs[k] = time.perf_counter() - started
        if live.period_s != adopted_before:
            changes += 1
            adopted_before = live.period_s
    block = Estimator(PAPER_PARAMETERS, config)
    chunk = 1000

    def blocks() -> None:
        for i in range(0, len(stamps), chunk):
            block.process(stamps[i:i + chunk], force[i:i + chunk], gyro[i:i + chunk])

    block_s = _best(blocks, repeats=1)
    return {
        'period_tolerance': config.period_tolerance,
        'per_sample_us_mean': float(costs.mean() * 1e6),
        'per_sample_us_p50': float(np.percentile(costs, 50) * 1e6),
        'per_sample_us_p99': float(np.percentile(costs, 99) * 1e6),
        'period_changes_per_1000_samples': 1000.0 * changes / n_live,
        'block_samples_per_s': len(stamps) / block_s,
        'block_rows': chunk,
    }


def run() -> dict[str, Any]:
    """The ``stepper`` and ``estimator`` sections of results.json."""
    log('core: stepper per sample and over a 1e6-sample array (and baselines)')
    stepper = stepper_figures()
    log(f'core: step {stepper["per_sample_us"]:.2f} us, run '
        f'{stepper["array_samples_per_s"] / 1e6:.2f} M samples/s')
    default = EstimatorConfig()
    log(f'core: estimator, default settings (period_tolerance {default.period_tolerance:g})')
    estimator = estimator_figures(default)
    log(f'core: estimator {estimator["per_sample_us_mean"]:.1f} us per 1-row call, '
        f'{estimator["block_samples_per_s"] / 1e3:.0f} k samples/s in blocks')
    result: dict[str, Any] = {'stepper': stepper, 'estimator': estimator}
    if default.period_tolerance < 2e-3:
        log('core: estimator again with period_tolerance 2e-3 (fewer re-discretisations)')
        result['estimator_tolerance_2e-3'] = estimator_figures(
            dataclasses.replace(default, period_tolerance=2e-3))
    estimator['live_over_step'] = ratio(estimator['per_sample_us_mean'],
                                        stepper['per_sample_us'])
    estimator['block_over_run'] = ratio(estimator['block_samples_per_s'],
                                        stepper['array_samples_per_s'])
    return result
