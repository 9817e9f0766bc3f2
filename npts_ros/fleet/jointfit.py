"""
One parameter set fitted jointly to several bags, with each bag's residual so that a
condition that does not fit stands out.

The criterion is the single-bag fit's paper criterion (:mod:`npts_ros.fit.identify`): log-
PSD least squares of the model's Welch-consistent spectra against each bag's measured ones,
over the bins of each bag's own band (:func:`npts_ros.fit.band.choose_band`) and coherence
mask, varying ``log(p / p_start)``, searched the same way: screened multi-start then least
squares (:func:`npts_ros.fit.multistart.global_least_squares`). The joint residual vector is
every bag's residuals, bag ``i``'s scaled by ``sqrt(w_i / mean(w))`` (``--fit-weight``: a
metadata column; default 1 each, so bags with the same segment length count equally per
bin).

Flagging (:data:`FLAG_FACTOR`): a PSD estimated by Welch's method from ``K`` segments
scatters about its expectation by ``10 / ln 10 x sqrt(v / K)`` dB r.m.s. (a log-chi-square
with ``2K / v`` degrees of freedom; ``v`` is the variance factor of the window's overlap,
1.06 for Hann at 50 %): :func:`npts_ros.fit.noise.welch_noise_db`. A bag that agrees with
the shared parameters has an r.m.s. residual below it (the prediction uses the bag's own
measured floor spectra, so much of that scatter is common to both sides: 0.3-0.35 of it in
the tests). After a fit, a bag whose residual is above :data:`FLAG_FACTOR` times its noise
level is flagged and left out, and the rest is fitted again, until the bags within it no
longer change (every bag is judged against each fit; :data:`MAX_ROUNDS` at most). The result
reports every bag's residuals at the start and at the final fit, its noise level, whether it
was used, and the flagged ones: a bag simulated with another mount sits at 3.9 times its
noise level in the tests.

Spectra are computed on the workers (:func:`bag_spectra`, one task per bag) and each joint
fit is one task (:func:`joint_fit`; one per group of the metadata with ``--fit-by``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from npts_ros.errors import InputError, NptsError, ParameterError
from npts_ros.fit import MeasuredSpectra, check_free, measured_spectra
from npts_ros.fit.band import choose_band
from npts_ros.fit.identify import Objective, band_bins
from npts_ros.fit.multistart import GlobalSolution, Search, global_least_squares
from npts_ros.fit.noise import welch_noise_db
from npts_ros.physics.params import NptsParameters

#: A bag is flagged when its r.m.s. residual exceeds this many times its Welch noise level.
FLAG_FACTOR = 2.0
#: Fit-and-flag rounds at most.
MAX_ROUNDS = 5


@dataclasses.dataclass(frozen=True)
class SpectraJob:
    """What a worker needs to compute one bag's measured spectra."""

    name: str
    bag: str
    targets: tuple[str, ...]
    imu_topic: str | None
    mounting: Any
    time_source: str
    nperseg: int
    tilt_warning_deg: float = 10.0


def bag_spectra(job: SpectraJob) -> MeasuredSpectra:
    """The bag's IMUs on one grid and their Welch spectra (as ``fit`` computes them)."""
    from npts_ros.fit.bagdata import read_fit_data

    data = read_fit_data(job.bag, targets=job.targets, floor_topic=job.imu_topic,
                         mounting=job.mounting, time_source=job.time_source,
                         tilt_warning_deg=job.tilt_warning_deg)
    return measured_spectra(data.floor_inputs, data.measured, data.fs, nperseg=job.nperseg)


def bag_spectra_or_reason(job: SpectraJob) -> MeasuredSpectra | str:
    """:func:`bag_spectra`, or the one-line reason a bag cannot give them (a task that
    never fails: a bag without the measured IMUs is a reason, not a worker error)."""
    try:
        return bag_spectra(job)
    except NptsError as err:
        return ' '.join(str(err).split())


@dataclasses.dataclass(frozen=True)
class BagResidual:
    """One bag in a joint fit: weight, r.m.s. residual per target (dB) at start and fit."""

    name: str
    weight: float
    band_hz: tuple[float, float]
    rms_db_start: dict[str, float]
    rms_db_fitted: dict[str, float]
    rms_db: float
    noise_db: float
    used: bool
    flagged: bool


@dataclasses.dataclass(frozen=True)
class JointFit:
    """The outcome of :func:`joint_fit` (``group``: the metadata group, None for all)."""

    group: str | None
    start: NptsParameters
    fitted: NptsParameters
    free: tuple[str, ...]
    targets: tuple[str, ...]
    bags: tuple[BagResidual, ...]
    excluded: dict[str, str]
    rounds: int
    success: bool
    message: str
    nfev: int

    @property
    def flagged(self) -> tuple[str, ...]:
        """Names of the bags that do not fit the shared parameters."""
        return tuple(b.name for b in self.bags if b.flagged)

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON-ready form (units: parameters SI, residuals dB)."""
        return {
            'group': self.group, 'free': list(self.free), 'targets': list(self.targets),
            'start': self.start.as_dict(), 'fitted': self.fitted.as_dict(),
            'ratio_fitted_over_start': {n: getattr(self.fitted, n) / getattr(self.start, n)
                                        for n in self.free},
            'flag_factor': FLAG_FACTOR, 'rounds': self.rounds,
            'flagged': list(self.flagged), 'excluded': dict(self.excluded),
            'success': self.success, 'message': self.message, 'nfev': self.nfev,
            'bags': [dataclasses.asdict(b) for b in self.bags],
            'units': {'rms_db': 'dB (10 log10 PSD ratio, r.m.s. over the used bins)',
                      'band_hz': 'Hz', 'parameters': 'SI (N/m, N s/m)'},
        }


def joint_fit(spectra: Mapping[str, MeasuredSpectra], *, start: NptsParameters,
              free: Sequence[str], targets: Sequence[str],
              weights: Mapping[str, float] | None = None,
              band_hz: Sequence[float] | None = None, min_coherence: float = 0.5,
              bound_factor: float = 10.0, group: str | None = None,
              flag: bool = True, search: Search = 'global') -> JointFit:
    """
    Fit ``free`` jointly to the bags of ``spectra`` (module docstring).

    :param spectra: bag name -> its measured spectra (:func:`bag_spectra`).
    :param weights: bag name -> weight > 0 (default 1 each).
    :param flag: flag and leave out the bags that do not fit (default True).
    :param search: ``'global'`` (default: the single-bag fit's screened multi-start,
        :mod:`npts_ros.fit.multistart`, in every round) or ``'single'``.
    :raises ParameterError: bad free names or bound factor.
    :raises InputError: no bag has usable spectra for the targets.
    """
    free = check_free(free, start)
    targets = tuple(targets)
    if not (math.isfinite(bound_factor) and bound_factor > 1.0):
        raise ParameterError(f'bound_factor must be a number > 1, got {bound_factor!r}')
    objectives: dict[str, Objective] = {}
    bands: dict[str, tuple[float, float]] = {}
    excluded: dict[str, str] = {}
    for name, bag in spectra.items():
        try:
            band = choose_band(bag, targets, band_hz=band_hz, start=start).hz
            objectives[name] = Objective(bag, band_bins(bag.f_hz, band), targets, start,
                                         'auto', min_coherence)
            bands[name] = band
        except NptsError as err:
            excluded[name] = ' '.join(str(err).split())
    if not objectives:
        raise InputError('no bag has usable spectra for the joint fit'
                         + (f' ({next(iter(excluded.values()))})' if excluded else ''))
    w = {n: float((weights or {}).get(n, 1.0)) for n in objectives}
    limit = math.log(bound_factor)
    base = np.array([getattr(start, n) for n in free])

    def params(theta: np.ndarray) -> NptsParameters:
        return start.replace(**dict(zip(free, (base * np.exp(theta)).tolist())))

    def solve(names: list[str]) -> GlobalSolution:
        scale = np.mean([w[n] for n in names])
        parts = [(math.sqrt(w[n] / scale), objectives[n].residuals_for(free)) for n in names]

        def residuals(theta: np.ndarray) -> np.ndarray:
            return np.concatenate([s * f(theta) for s, f in parts])
        return global_least_squares(residuals, len(free), limit, search=search)

    used = sorted(objectives)
    noise = {n: welch_noise_db(spectra[n]) for n in objectives}
    nfev, rounds = 0, 0
    while True:
        rounds += 1
        found = solve(used)
        solution = found.solution
        theta, nfev = solution.x, nfev + found.nfev
        fitted = params(theta)
        rms = {n: objectives[n].rms_db(fitted) for n in objectives}
        if not flag:
            break
        # every bag is judged against each fit, so one left out early can come back
        keep = [n for n in sorted(objectives) if rms[n] <= FLAG_FACTOR * noise[n]]
        if keep == used or not keep or rounds >= MAX_ROUNDS:
            break
        used = keep
    flagged = {n for n in objectives if flag and rms[n] > FLAG_FACTOR * noise[n]}
    bags = tuple(BagResidual(
        name=n, weight=w[n], band_hz=bands[n], rms_db_start=objectives[n].rmse_db(start),
        rms_db_fitted=objectives[n].rmse_db(fitted), rms_db=rms[n], noise_db=noise[n],
        used=n in used,
        flagged=n in flagged) for n in sorted(objectives))
    return JointFit(group=group, start=start, fitted=fitted, free=free, targets=targets,
                    bags=bags, excluded=excluded, rounds=rounds,
                    success=bool(solution.success), message=str(solution.message), nfev=nfev)
