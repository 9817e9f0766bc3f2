"""
The mattress (or any set of parameters) that minimises the neonate's exposure on these roads.

``--minimise neonate.a_w`` (or ``neonate.vdv``) ``--over model.k,model.c --bounds
model.k=2000:20000,model.c=10:200 --max-deflection-mm 20``: the objective is the neonate's
ISO 2631-1 Wk a_w (m/s^2) or VDV (m/s^1.75) over all the bags as one record (the a_w of the
records joined, :func:`~npts_ros.vibration.wbv.combine_metrics`), each evaluated as the
replay would (:mod:`npts_ros.whatif.evaluation`) on the floor motion prepared once.

The search (:func:`minimise`): a coarse grid over the bounds (log-spaced where the lower
bound is positive), then Nelder-Mead (:func:`scipy.optimize.minimize`, bounded) from its best
point, in coordinates normalised to the bounds. The static-deflection limit ``m g / k <=
max_deflection_mm`` raises the lower bound of ``k`` when ``k`` is searched and ``m`` is not
(``k >= m g / limit``), otherwise rejects the points beyond it. A point whose whole
parameter set the schema refuses (e.g. a mode outside 0.5-100 Hz: docs/model.md,
"Plausible parameters") is rejected the same way, so the bounds need only be
within each parameter's own range. Around the optimum the
objective's flatness is given per parameter (:data:`FLAT_FRACTION`): the range of that
parameter, the others held at the optimum, over which the objective stays within 1 % of its
optimum (found on a scan and refined by bisection): a wide range means the choice hardly
matters there.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import scipy.optimize

from npts_ros.config import SETTINGS_BY_NAME, Settings
from npts_ros.errors import InputError, ParameterError
from npts_ros.imu import STANDARD_GRAVITY_MPS2
from npts_ros.vibration.wbv import combine_metrics
from npts_ros.whatif.evaluation import variant_metrics, variant_outputs
from npts_ros.whatif.floor import PreparedFloor
from npts_ros.whatif.variants import RESERVED, Variant, static_deflection_mm, validated

#: Objectives: name -> (WbvMetrics field, unit).
OBJECTIVES = {'neonate.a_w': ('a_w', 'm/s^2'), 'neonate.vdv': ('vdv', 'm/s^1.75')}
#: The flatness range: the objective within this fraction of its optimum.
FLAT_FRACTION = 0.01
#: Coarse grid points per searched parameter, by how many are searched.
GRID_POINTS = {1: 17, 2: 9, 3: 5}
_SCAN_POINTS = 11
OPTIMUM = RESERVED


@dataclasses.dataclass(frozen=True)
class OptimiseSpec:
    """What to minimise (:data:`OBJECTIVES`), over which settings, within which bounds
    (``{name: (low, high)}``, SI), subject to the static-deflection limit (mm)."""

    objective: str
    over: tuple[str, ...]
    bounds: Mapping[str, tuple[float, float]]
    max_deflection_mm: float


@dataclasses.dataclass(frozen=True)
class Optimum:
    """
    The result: the optimum ``values`` (``{name: value}``, SI), its objective value and the
    baseline's (unit :data:`OBJECTIVES`), the gain over the baseline (%, positive: less
    exposure), the flat range of each parameter (``{name: (low, high)}``), which bound or
    limit the optimum sits on (``{name: 'lower bound' | 'upper bound' |
    'deflection limit'}``, absent if inside), the bounds searched (after the deflection
    limit), the evaluations made, and the optimum as a variant.
    """

    spec: OptimiseSpec
    values: Mapping[str, float]
    objective_value: float
    baseline_value: float
    gain_pct: float
    flat: Mapping[str, tuple[float, float]]
    on_bound: Mapping[str, str]
    searched_bounds: Mapping[str, tuple[float, float]]
    evaluations: int
    variant: Variant

    @property
    def unit(self) -> str:
        """The objective's unit."""
        return OBJECTIVES[self.spec.objective][1]


def parse_spec(objective: str, over: str, bounds: str, max_deflection_mm: float,
               baseline: Settings) -> OptimiseSpec:
    """
    ``--minimise``, ``--over``, ``--bounds``, ``--max-deflection-mm`` as a spec.

    :raises ParameterError: an unknown objective or setting, a missing or bad bound.
    """
    if objective not in OBJECTIVES:
        raise ParameterError(f'--minimise {objective!r}: choose from {", ".join(OBJECTIVES)}')
    names = tuple(n.strip() for n in over.split(',') if n.strip())
    if not names:
        raise ParameterError('--over: name at least one model parameter, e.g. model.k,model.c')
    values = baseline.values()
    for name in names:
        if not name.startswith('model.') or not isinstance(values.get(name), float):
            raise ParameterError(f'--over {name!r}: not a numeric model parameter '
                                 '(e.g. model.k, model.c)')
    if len(set(names)) != len(names):
        raise ParameterError(f'--over {over!r}: a parameter is named twice')
    given: dict[str, tuple[float, float]] = {}
    for item in (b.strip() for b in (bounds or '').split(',') if b.strip()):
        name, sep, text = item.partition('=')
        low, colon, high = text.partition(':')
        try:
            pair = (float(low), float(high))
        except ValueError:
            pair = (math.nan, math.nan)
        if not sep or not colon or not all(map(math.isfinite, pair)) or pair[0] >= pair[1]:
            raise ParameterError(f'--bounds {item!r}: expected NAME=LOW:HIGH with LOW < HIGH '
                                 '(e.g. model.k=2000:20000)')
        if name.strip() not in names:
            raise ParameterError(f'--bounds {item!r}: {name.strip()} is not in --over')
        given[name.strip()] = pair
    missing = [n for n in names if n not in given]
    if missing:
        raise ParameterError(f'--bounds: no bounds for {", ".join(missing)} (e.g. '
                             f'{missing[0]}=LOW:HIGH)')
    for name, (low, high) in given.items():       # both ends within the setting's range
        lo, hi = SETTINGS_BY_NAME[name].range or (-math.inf, math.inf)
        for value in (low, high):
            if not lo <= value <= hi:
                raise ParameterError(f'--bounds {name}={low:g}:{high:g}: {value:g} is outside '
                                     f'{name}\'s plausible range [{lo:g}, {hi:g}] '
                                     '(docs/model.md)')
    if not max_deflection_mm > 0 or not math.isfinite(max_deflection_mm):
        raise ParameterError(f'--max-deflection-mm must be > 0, got {max_deflection_mm}')
    return OptimiseSpec(objective, names, given, float(max_deflection_mm))


class _Objective:
    """The objective on the prepared bags, cached by point."""

    def __init__(self, spec: OptimiseSpec, baseline: Settings,
                 floors: Sequence[PreparedFloor]) -> None:
        self.spec, self.baseline, self.floors = spec, baseline, floors
        self.field = OBJECTIVES[spec.objective][0]
        self.cache: dict[tuple[float, ...], float] = {}
        self.refused = 0        # points whose parameter set the schema refuses

    def variant(self, values: Mapping[str, float], name: str = OPTIMUM) -> Variant:
        changes = dict(values)
        return Variant(name, validated(self.baseline, changes, name), changes, OPTIMUM)

    def __call__(self, values: Mapping[str, float]) -> float:
        key = tuple(float(values[n]) for n in self.spec.over)
        if key not in self.cache:
            try:
                variant = self.variant(values)
            except ParameterError:          # not a plausible set (e.g. a mode above 100 Hz)
                self.cache[key] = math.inf
                self.refused += 1
                return math.inf
            if static_deflection_mm(variant.params) > self.spec.max_deflection_mm * (1 + 1e-12):
                self.cache[key] = math.inf
            else:
                self.cache[key] = self.value_of(variant)
        return self.cache[key]

    def value_of(self, variant: Variant) -> float:
        """The objective of a variant over all the bags (no deflection check)."""
        neonate = [variant_metrics(f, variant, variant_outputs(f, variant))[1]
                   for f in self.floors]
        return float(getattr(combine_metrics(neonate), self.field))


def _axes(spec: OptimiseSpec, baseline: Settings
          ) -> tuple[dict[str, tuple[float, float]], dict[str, bool]]:
    """Bounds after the deflection limit, and which parameters are searched in log space."""
    bounds = dict(spec.bounds)
    if 'model.k' in bounds and 'model.m' not in bounds:
        k_min = baseline.params.m * STANDARD_GRAVITY_MPS2 / (spec.max_deflection_mm / 1000.0)
        low, high = bounds['model.k']
        if k_min > high:
            raise ParameterError(
                f'--max-deflection-mm {spec.max_deflection_mm:g}: a {baseline.params.m:g} kg '
                f'neonate needs k >= {k_min:.0f} N/m, above the upper bound {high:g}')
        bounds['model.k'] = (max(low, k_min), high)
    return bounds, {n: lo > 0 for n, (lo, _) in bounds.items()}


def minimise(spec: OptimiseSpec, baseline: Settings, floors: Sequence[PreparedFloor],
             *, baseline_value: float | None = None) -> Optimum:
    """
    Search the bounds for the minimum of the objective (module docstring).

    :param floors: the bags' floor motion, prepared with the baseline's input settings.
    :param baseline_value: the baseline's objective (default: evaluated here).
    :raises ParameterError: no point within the bounds satisfies the deflection limit.
    """
    objective = _Objective(spec, baseline, floors)
    bounds, log = _axes(spec, baseline)
    names = spec.over

    def point(x: Sequence[float]) -> dict[str, float]:
        values = {}
        for name, xi in zip(names, np.clip(x, 0.0, 1.0)):
            low, high = bounds[name]
            values[name] = (float(low * (high / low) ** xi) if log[name]
                            else float(low + (high - low) * xi))
        return values

    def scaled(x: Sequence[float]) -> float:
        return objective(point(x))

    n = GRID_POINTS.get(len(names), 3)
    axis = np.linspace(0.0, 1.0, n)
    grid = np.array(np.meshgrid(*([axis] * len(names)), indexing='ij')).reshape(len(names), -1)
    values = np.array([scaled(x) for x in grid.T])
    if not np.isfinite(values).any():
        raise ParameterError(f'no point within --bounds keeps the static deflection below '
                             f'{spec.max_deflection_mm:g} mm with a plausible model '
                             f'({objective.refused} of {len(values)} grid points refused by '
                             'the schema, docs/model.md)')
    start = grid[:, int(np.argmin(values))]
    step = 1.0 / (n - 1)
    simplex = [start] + [np.clip(start + step * np.eye(len(names))[i] *
                                 (1 if start[i] + step <= 1 else -1), 0, 1)
                         for i in range(len(names))]
    found = scipy.optimize.minimize(
        scaled, start, method='Nelder-Mead', bounds=[(0.0, 1.0)] * len(names),
        options={'xatol': 1e-5, 'fatol': 1e-9 * float(np.nanmin(values)),
                 'initial_simplex': np.array(simplex), 'maxiter': 400})
    x_best = found.x if found.fun <= float(np.min(values)) else start
    best_values = point(x_best)
    best = objective(best_values)
    flat = {name: _flat_range(scaled, x_best, i, best) for i, name in enumerate(names)}
    flat = {name: (point(_set(x_best, i, lo))[name], point(_set(x_best, i, hi))[name])
            for i, (name, (lo, hi)) in enumerate(flat.items())}
    on_bound = {}
    for i, name in enumerate(names):
        x = float(np.clip(x_best[i], 0, 1))
        if x <= 1e-4:
            on_bound[name] = ('deflection limit' if name == 'model.k'
                              and bounds[name][0] > spec.bounds[name][0] else 'lower bound')
        elif x >= 1 - 1e-4:
            on_bound[name] = 'upper bound'
    if baseline_value is None:
        baseline_value = objective.value_of(Variant('baseline', baseline, {}, 'baseline'))
    gain = 100.0 * (1.0 - best / baseline_value) if baseline_value > 0 else math.nan
    return Optimum(spec=spec, values=best_values, objective_value=best,
                   baseline_value=float(baseline_value), gain_pct=gain, flat=flat,
                   on_bound=on_bound, searched_bounds=bounds, evaluations=len(objective.cache),
                   variant=objective.variant(best_values))


def _set(x: Sequence[float], i: int, value: float) -> np.ndarray:
    y = np.array(x, dtype=float)
    y[i] = value
    return y


def _flat_range(f: Callable[[Sequence[float]], float], x: Sequence[float], i: int,
                best: float) -> tuple[float, float]:
    """The normalised range of coordinate ``i`` through ``x`` where ``f <= best (1 + 1 %)``."""
    level = best * (1.0 + FLAT_FRACTION)
    xi = float(np.clip(x[i], 0.0, 1.0))

    def g(t: float) -> float:
        value = f(_set(x, i, t))
        return (value if math.isfinite(value) else 10.0 * level) - level

    def edge(direction: int) -> float:
        scan = np.linspace(xi, 1.0 if direction > 0 else 0.0, _SCAN_POINTS)
        inside = xi
        for t in scan[1:]:
            if g(float(t)) > 0:
                return float(scipy.optimize.brentq(g, inside, float(t), xtol=1e-6)
                             ) if g(inside) < 0 else inside
            inside = float(t)
        return inside
    return edge(-1), edge(+1)


def check_floors(floors: Sequence[PreparedFloor]) -> None:
    """:raises InputError: no bag could be prepared for the optimisation."""
    if not floors:
        raise InputError('--minimise: no bag could be read; nothing to optimise on')
