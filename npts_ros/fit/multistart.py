"""
Global least squares over the log-parameter box: screened multi-start, then trust-region
refinement (:func:`global_least_squares`), for the single-bag and the joint fit.

Why multi-start. The log-PSD criterion has local minima: two dampings (``C1`` and ``C2``
of the two mounts) can trade places, and from the paper's start a trust-region fit
(:func:`scipy.optimize.least_squares`) alone stopped in one for 3 of 12
simulated bags whose truth lies 0.5-1.7x the paper's values, with a residual 3.8-35 times
the noise and the worst parameter 11-123 % off. A global optimiser of :mod:`scipy.optimize`
(differential evolution, dual annealing) needs thousands of evaluations of a 6-parameter
problem; a modal start from the measured peaks needs peaks, which the damped modes
(damping ratios 0.16-0.21, modes 1.4-3 Hz apart) barely show. A quasi-random screen is
cheap here because an evaluation is one frequency response (about 5-10 ms): the criterion is
evaluated at :data:`SCREEN_POINTS` scrambled Sobol points (:class:`scipy.stats.qmc.Sobol`,
fixed seed, so the result is reproducible) over ``start x [1/3, 3]`` of each free
parameter, plus the start itself; a least-squares fit runs from the start and from the
:data:`LOCAL_STARTS` best distinct points; the lowest final cost wins. Every local fit
ends in a minimum, so the report can say how many distinct minima were found and whether
the single-start fit from the start (the former method) would have stopped in another.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Literal

import numpy as np
import scipy.optimize
import scipy.stats
from numpy.typing import NDArray

#: Sobol points screened (a power of two).
SCREEN_POINTS = 128
#: Least-squares fits started from the best screened points (besides the start).
LOCAL_STARTS = 3
#: Half-width of the screened box in log-parameters: start / 3 .. start * 3.
SCREEN_HALF_WIDTH = math.log(3.0)
#: Screened points closer than this (log-parameters, max norm) to a chosen one are skipped;
#: local minima closer than this are the same minimum.
DISTINCT = 0.05

#: ``'global'``: the screened multi-start; ``'single'``: one fit from the start.
Search = Literal['global', 'single']


@dataclasses.dataclass(frozen=True)
class GlobalSolution:
    """
    The best of the local fits (``solution``, a :class:`scipy.optimize.OptimizeResult`),
    with ``minima``: the distinct minima found as ``(cost, theta)``, best first; ``start_cost``
    the cost where the fit from the start alone ended; ``nfev`` all evaluations.
    """

    solution: scipy.optimize.OptimizeResult
    minima: tuple[tuple[float, NDArray[np.float64]], ...]
    start_cost: float
    nfev: int

    @property
    def start_fit_was_local(self) -> bool:
        """Whether the fit from the start alone ended in a minimum worse than the best."""
        best = float(self.solution.cost)
        return self.start_cost > best * 1.05 + 1e-12


def global_least_squares(residuals: Callable[[NDArray[np.float64]], NDArray[np.float64]],
                         n: int, limit: float, *, search: Search = 'global',
                         loss: str = 'linear',
                         x0: NDArray[np.float64] | None = None) -> GlobalSolution:
    """
    Minimise ``sum(residuals(theta)^2)`` (or ``loss``) over ``|theta_i| <= limit``.

    :param residuals: the residual vector of ``n`` log-parameters.
    :param limit: bound on each ``|theta_i|`` (log of the bound factor).
    :param search: ``'global'`` (module docstring) or ``'single'`` (one fit from ``x0``).
    :param x0: the start (default zeros: the start parameters).
    """
    origin = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
    starts = [origin]
    nfev = 0
    if search == 'global':
        half = min(SCREEN_HALF_WIDTH, limit)
        points = scipy.stats.qmc.Sobol(d=n, scramble=True, seed=0).random(SCREEN_POINTS)
        points = (2.0 * points - 1.0) * half
        costs = np.array([_cost(residuals(p)) for p in points])
        nfev += len(points)
        for i in np.argsort(costs):
            if len(starts) > LOCAL_STARTS:
                break
            if all(np.max(np.abs(points[i] - s)) > DISTINCT for s in starts):
                starts.append(points[i])
    solutions = []
    for theta in starts:
        solution = scipy.optimize.least_squares(
            residuals, theta, bounds=(-limit, limit), method='trf', loss=loss, x_scale=1.0,
            xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=200 * (n + 1))
        nfev += int(solution.nfev) + int(solution.njev or 0) * n   # a Jacobian costs n
        solutions.append(solution)
    best = min(solutions, key=lambda s: float(s.cost))
    minima: list[tuple[float, NDArray[np.float64]]] = []
    for solution in sorted(solutions, key=lambda s: float(s.cost)):
        if all(np.max(np.abs(solution.x - x)) > DISTINCT for _, x in minima):
            minima.append((float(solution.cost), solution.x))
    return GlobalSolution(solution=best, minima=tuple(minima),
                          start_cost=float(solutions[0].cost), nfev=nfev)


def _cost(values: NDArray[np.float64]) -> float:
    return 0.5 * float(np.sum(values ** 2))
