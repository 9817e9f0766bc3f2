"""
Confidence of fitted parameters: standard errors, sensitivities, correlations, identifiability.

From the Jacobian ``J`` of the dB residuals with respect to the log-parameters at the
solution, ``cov = s^2 (J^T J)^-1 * ENBW`` where ``s^2`` is the residual variance and ``ENBW``
(1.5 for Hann) the window's equivalent noise bandwidth in bins (:func:`enbw_bins`), which
accounts for the correlation of neighbouring Welch bins. The square roots of its diagonal
are approximate relative standard errors; they assume the misfit is random, which a model
error is not, so read them as orders of magnitude. A parameter is flagged as not
identifiable from the chosen targets when the targets barely see it (+10 % changes the dB
residuals by less than 0.05 dB r.m.s.), when its standard error exceeds 20 %, when it is
almost perfectly correlated with another free parameter (|rho| > 0.98: only their
combination is determined), or when it ends on a bound.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from npts_ros.physics.params import PARAMETER_INFO, NptsParameters

# A parameter is not identifiable when +10 % changes the residuals by less than this r.m.s.
# (dB), its relative standard error exceeds _MAX_REL_STD_ERROR, or it correlates with
# another free parameter beyond _MAX_CORRELATION.
_MIN_SENSITIVITY_DB = 0.05
_MAX_REL_STD_ERROR = 0.2
_MAX_CORRELATION = 0.98

#: dB residuals as a function of the log-parameters.
Residuals = Callable[[NDArray[np.float64]], NDArray[np.float64]]


@dataclasses.dataclass(frozen=True)
class ParameterEstimate:
    """
    One free parameter after the fit.

    ``rel_std_error``: approximate relative standard error (1 sigma; ``inf`` if the Jacobian
    is singular in its direction). ``sensitivity_db``: r.m.s. change of the dB residuals over
    the band for a +10 % change of this parameter alone. ``correlated_with``/``correlation``:
    the free parameter its estimate correlates with most, and that correlation.
    ``identifiable`` is False with the reasons in ``problems``.
    """

    name: str
    unit: str
    start: float
    value: float
    rel_std_error: float
    sensitivity_db: float
    correlated_with: str | None
    correlation: float
    at_bound: bool
    problems: tuple[str, ...]

    @property
    def ratio(self) -> float:
        """Fitted over start value."""
        return self.value / self.start

    @property
    def identifiable(self) -> bool:
        """Whether the chosen targets determine this parameter (no problem found)."""
        return not self.problems

    def as_json_dict(self) -> dict[str, object]:
        """JSON-ready fields (``inf`` becomes None)."""
        return {
            'name': self.name, 'unit': self.unit, 'start': self.start, 'value': self.value,
            'ratio': self.ratio, 'rel_std_error': finite_or_none(self.rel_std_error),
            'sensitivity_db_per_10pct': self.sensitivity_db,
            'correlated_with': self.correlated_with,
            'correlation': finite_or_none(self.correlation), 'at_bound': self.at_bound,
            'identifiable': self.identifiable, 'problems': list(self.problems),
        }


def enbw_bins(window: NDArray[np.float64]) -> float:
    """Equivalent noise bandwidth of the window in bins, ``N sum w^2 / (sum w)^2``."""
    return float(len(window) * np.sum(window ** 2) / np.sum(window) ** 2)


def central_jacobian(function: Residuals, theta: NDArray[np.float64], limit: float,
                     step: float = 1e-4) -> NDArray[np.float64]:
    """Central-difference Jacobian in log-parameters (one-sided at a bound)."""
    columns = []
    for i in range(len(theta)):
        up, down = theta.copy(), theta.copy()
        up[i] = min(theta[i] + step, limit)
        down[i] = max(theta[i] - step, -limit)
        columns.append((function(up) - function(down)) / (up[i] - down[i]))
    return np.column_stack(columns)


def confidence(free: tuple[str, ...], base: NDArray[np.float64], fitted: NptsParameters,
               jacobian: NDArray[np.float64], residual: NDArray[np.float64],
               theta: NDArray[np.float64], limit: float, enbw: float,
               ) -> tuple[tuple[ParameterEstimate, ...], NDArray[np.float64], dict[str, float],
                          float]:
    """
    Standard errors, sensitivities, correlations and identifiability flags (module docstring).

    :param free: names of the fitted parameters, in the Jacobian's column order.
    :param base: their start values; :param fitted: the parameters at the solution.
    :param jacobian: (m, n) dB residuals per log-parameter at the solution.
    :param residual: (m,) dB residuals there; :param theta: (n,) log-parameters there.
    :param limit: the bound on ``|theta|``; :param enbw: the window's ENBW in bins.
    :returns: the estimates, the correlation matrix, the weakest direction (unit vector
        over ``free``) and the condition number of the Jacobian.
    """
    m, n = jacobian.shape
    sensitivity = np.linalg.norm(jacobian, axis=0) / math.sqrt(m) * math.log(1.1)
    variance = float(np.sum(residual ** 2)) / max(m - n, 1) * enbw
    _, singular, vt = np.linalg.svd(jacobian, full_matrices=False)
    # (J^T J)^-1 through the SVD; a direction the data do not see at all (singular value
    # ~0) gets a huge but finite variance, so standard errors and correlations stay defined
    # (+-1 between the parameters that only move together) instead of becoming NaN.
    floor = max(singular[0], 1e-300) * 1e-8
    covariance = variance * np.einsum('ki,k,kj->ij', vt, 1.0 / np.maximum(singular, floor) ** 2,
                                      vt)
    std = np.sqrt(np.diag(covariance))
    correlation = np.clip(covariance / np.outer(std, std), -1.0, 1.0)
    np.fill_diagonal(correlation, 1.0)
    estimates = []
    for i, name in enumerate(free):
        others = [j for j in range(n) if j != i]
        partner, rho = None, 0.0
        if others:
            j = max(others, key=lambda k: abs(correlation[i, k]))
            partner, rho = free[j], float(correlation[i, j])
        problems = []
        if sensitivity[i] < _MIN_SENSITIVITY_DB:
            problems.append(f'targets barely see it ({sensitivity[i]:.3f} dB r.m.s. per +10 %)')
        if not std[i] <= _MAX_REL_STD_ERROR:
            problems.append(f'poorly determined (s.e. {_percent(std[i])})')
        if partner is not None and not abs(rho) <= _MAX_CORRELATION:
            problems.append(f'correlated with {partner} (rho {rho:+.3f}): only their '
                            'combination is determined')
        at_bound = bool(abs(abs(theta[i]) - limit) < 1e-6)
        if at_bound:
            problems.append('ended on a bound')
        estimates.append(ParameterEstimate(
            name=name, unit=PARAMETER_INFO[name][0], start=float(base[i]),
            value=float(getattr(fitted, name)), rel_std_error=float(std[i]),
            sensitivity_db=float(sensitivity[i]), correlated_with=partner, correlation=rho,
            at_bound=at_bound, problems=tuple(problems)))
    weakest = {name: float(v) for name, v in zip(free, vt[-1] * np.sign(vt[-1][np.argmax(
        np.abs(vt[-1]))]))}
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else math.inf
    return tuple(estimates), correlation, weakest, condition


def _percent(value: float) -> str:
    return f'{100 * value:.0f} %' if value <= 10.0 else 'over 1000 %'


def finite_or_none(value: float) -> float | None:
    """``value`` as a float, or None if it is infinite or NaN (JSON has neither)."""
    return float(value) if math.isfinite(value) else None
