"""
The input guards: what never reaches the model, each refusal under one reason.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from npts_ros.errors import ParameterError
from npts_ros.imu.guards import REASONS, count_clipped, sample_problems

G = 9.80665


def _rows(n=10):
    stamps = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 1_000_000
    forces = np.tile([0.1, -0.2, G], (n, 1))
    rates = np.tile([0.01, 0.02, -0.03], (n, 1))
    return stamps, forces, rates


def test_good_samples_pass_and_each_bad_one_is_named_once():
    stamps, forces, rates = _rows(10)
    assert sample_problems(stamps, forces, rates) == {}
    forces[1, 1] = math.nan
    forces[2, 0] = math.nan        # first reason wins: not finite, even with a zero stamp
    stamps[2] = 0
    rates[3, 2] = -math.inf
    stamps[4] = 0
    stamps[5] = -7
    forces[6] = 0.0
    forces[7, 2] = 1e6             # the absurd sample
    rates[8, 0] = 1e300
    problems = sample_problems(stamps, forces, rates)
    assert problems == {1: 'linear_acceleration not finite', 2: 'linear_acceleration not finite',
                        3: 'angular_velocity not finite', 4: 'header.stamp zero',
                        5: 'header.stamp negative', 6: 'linear_acceleration all zero',
                        7: 'linear_acceleration implausible', 8: 'angular_velocity implausible'}
    assert set(problems.values()) <= set(REASONS)


def test_full_scale_and_limits():
    stamps, forces, rates = _rows(4)
    full_scale = 16 * G
    forces[1, 2] = full_scale                 # saturated
    forces[2, 0] = -full_scale * 1.05         # beyond full scale: still "clipped"
    forces[3, 1] = 0.999 * full_scale         # below: kept
    assert sample_problems(stamps, forces, rates, full_scale_m_s2=full_scale) == {
        1: 'clipped', 2: 'clipped'}
    assert sample_problems(stamps, forces, rates) == {}          # 16 g is plausible
    assert sample_problems(stamps, forces, rates, max_specific_force_m_s2=100.0) == {
        1: 'linear_acceleration implausible', 2: 'linear_acceleration implausible',
        3: 'linear_acceleration implausible'}


def test_clipping_count_at_full_scale() -> None:
    full_scale = 16 * 9.80665             # a 16 g accelerometer, m/s^2
    x = np.random.default_rng(12).uniform(-100.0, 100.0, (1000, 3))
    x[[5, 17, 400], 0] = full_scale
    x[[9, 600], 2] = -full_scale
    x[3, 1] = full_scale * (1 - 1e-4)     # within the default 0.1 % margin
    x[4, 1] = full_scale * 0.99           # not clipped
    assert count_clipped(x, full_scale) == 6
    assert count_clipped(x, full_scale, rtol=0.0) == 5
    x[5, 2] = full_scale                  # a second clipped axis in the same sample
    assert count_clipped(x, full_scale) == 7
    assert count_clipped(x, full_scale, axis=1) == 6     # samples, not values
    with pytest.raises(ParameterError, match='full_scale'):
        count_clipped(x, 0.0)


