"""
Confidence of fitted parameters: standard errors, sensitivities, correlations, identifiability.

Standard errors that cover the truth. The fit minimises ``|W r|^2`` over the log-parameters
(``r`` the dB residuals, ``W`` their weights: 1 for the PSD criteria, ``1 / sigma`` for the
coherence-weighted FRF criterion). With ``J`` the Jacobian of ``W r`` at the solution and
``Sigma`` the covariance of ``W r`` at the truth (:mod:`npts_ros.fit.noise`: each residual's
noise level, and the correlation of Welch bins ``l`` apart, 4/9 and 1/36 for Hann, which
treating the bins as independent ignores), the sandwich
``cov = (J^T J)^-1 J^T Sigma J (J^T J)^-1`` is the covariance of the estimate. It is scaled
up (never down) by the ratio of the observed ``|W r|^2`` to its expectation at the truth,
``tr(Sigma) - tr((J^T J)^-1 J^T Sigma J)``: a residual above the noise (model error) widens
the errors instead of leaving them at the noise's. The square root of that ratio is the fit's
``residual / noise`` (about 1 when the model fits to the noise). Over seeds of simulated
bags the true value lies within 2 such standard errors in 94 % of 96 cases
(``bench/fit_coverage.py``: 16 seeds, truths 0.5-1.5x the paper's; 99 % of 72 without the
floor IMU's noise, whose errors-in-variables bias of H1 is not included).

A parameter is flagged as not identifiable from the chosen targets when the targets barely
see it (+10 % changes the dB residuals by less than 0.05 dB r.m.s.), when its standard error
exceeds 20 %, when it is almost perfectly correlated with another free parameter
(|rho| > 0.98: only their combination is determined), or when it ends on a bound. Pairs
correlated beyond :data:`CORRELATED` are named in the report.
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
#: Pairs of estimates correlated beyond this are named in the report.
CORRELATED = 0.8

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


@dataclasses.dataclass(frozen=True)
class Covariance:
    """
    The estimate's covariance in log-parameters (``matrix``; module docstring), the
    ``noise_ratio`` (observed over expected weighted residual, square-rooted: the fit's
    residual / noise) and the Wald distance of the solution from the start,
    ``theta^T cov^-1 theta`` (chi-square with ``n`` degrees of freedom if the start were true).
    """

    matrix: NDArray[np.float64]
    noise_ratio: float
    start_distance: float


def confidence(free: tuple[str, ...], base: NDArray[np.float64], fitted: NptsParameters,
               jacobian: NDArray[np.float64], residual: NDArray[np.float64],
               noise_covariance: NDArray[np.float64], theta: NDArray[np.float64],
               limit: float, jacobian_db: NDArray[np.float64] | None = None,
               ) -> tuple[tuple[ParameterEstimate, ...], NDArray[np.float64], dict[str, float],
                          float, Covariance]:
    """
    Standard errors, sensitivities, correlations and identifiability flags (module docstring).

    :param free: names of the fitted parameters, in the Jacobian's column order.
    :param base: their start values; :param fitted: the parameters at the solution.
    :param jacobian: (m, n) weighted residuals per log-parameter at the solution.
    :param residual: (m,) weighted residuals there; :param theta: (n,) log-parameters there.
    :param noise_covariance: (m, m) covariance of the weighted residuals at the truth.
    :param limit: the bound on ``|theta|``.
    :param jacobian_db: (m, n) Jacobian of the unweighted dB residuals, for the
        sensitivities (default ``jacobian``).
    :returns: the estimates, the correlation matrix, the weakest direction (unit vector
        over ``free``), the condition number of the Jacobian, and the covariance.
    """
    m, n = jacobian.shape
    in_db = jacobian if jacobian_db is None else jacobian_db
    sensitivity = np.linalg.norm(in_db, axis=0) / math.sqrt(m) * math.log(1.1)
    left, singular, vt = np.linalg.svd(jacobian, full_matrices=False)
    # The sandwich through the SVD J = U S V^T: cov = V S^-1 (U^T Sigma U) S^-1 V^T. A
    # direction the data do not see at all (singular value ~0) gets a huge but finite
    # variance, so standard errors and correlations stay defined (+-1 between the
    # parameters that only move together) instead of becoming NaN.
    floor = max(singular[0], 1e-300) * 1e-8
    inverse_s = 1.0 / np.maximum(singular, floor)
    projected = left.T @ noise_covariance @ left
    sandwich = (vt.T * inverse_s) @ projected @ (inverse_s[:, None] * vt)
    expected = float(np.trace(noise_covariance) - np.trace(projected))
    observed = float(np.sum(residual ** 2))
    ratio = observed / max(expected, 1e-300)
    covariance = sandwich * max(ratio, 1.0)
    std = np.sqrt(np.diag(covariance))
    correlation = np.clip(covariance / np.outer(std, std), -1.0, 1.0)
    np.fill_diagonal(correlation, 1.0)
    distance = float(theta @ np.linalg.pinv(covariance, hermitian=True) @ theta)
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
    return (tuple(estimates), correlation, weakest, condition,
            Covariance(covariance, math.sqrt(max(ratio, 0.0)), distance))


def _percent(value: float) -> str:
    return f'{100 * value:.0f} %' if value <= 10.0 else 'over 1000 %'


def finite_or_none(value: float) -> float | None:
    """``value`` as a float, or None if it is infinite or NaN (JSON has neither)."""
    return float(value) if math.isfinite(value) else None
