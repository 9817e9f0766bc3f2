"""
The variants a what-if compares: the baseline, a grid of changed settings, whole params files.

* the **baseline** is the params file in use (``--params``, else the node's defaults);
* ``--vary NAME=V1,V2,...`` changes one setting (``model.k``, ``model.m``, any setting of
  :mod:`npts_ros.config.schema`) from the baseline; several ``--vary`` give their grid (every
  combination), named ``k=4000 m=0.7`` (the changed settings, ``model.`` dropped);
* ``--variant NAME=FILE.yaml`` is a whole params file (another stretcher, another
  mattress), not a change of the baseline.

Every variant is validated by the same schema as the node's params file
(:meth:`~npts_ros.config.Settings.replace`, :func:`~npts_ros.config.load_settings`) and
refused in one line naming it. Each is checked physically
(:func:`static_deflection_mm`): the mattress's static deflection under the neonate,
``m g / k``; above :data:`DEFLECTION_WARN_MM` the variant is flagged.
"""

from __future__ import annotations

import dataclasses
import itertools
import re
from collections.abc import Mapping, Sequence
from typing import Any

import yaml

from npts_ros.config import Settings, load_settings
from npts_ros.config.schema import SETTINGS_BY_NAME
from npts_ros.errors import ParameterError
from npts_ros.imu import STANDARD_GRAVITY_MPS2
from npts_ros.physics.params import NptsParameters

#: Name of the baseline variant.
BASELINE = 'baseline'
#: Name of the optimiser's variant (``--minimise``).
RESERVED = 'optimum'
#: Static deflection of the mattress under the neonate above which a variant is flagged, mm.
#: The model is linear (paper Sec. IV): a mattress soft enough that the baby sinks in by more
#: than 20 mm (a third of a typical 60 mm transport mattress) leaves the range where a linear
#: spring describes it, and may bottom out on a bump: the figures are then not to be trusted.
DEFLECTION_WARN_MM = 20.0

_NAME = re.compile(r'^[A-Za-z0-9_.+-][A-Za-z0-9_.+ =,-]{0,63}$')


@dataclasses.dataclass(frozen=True)
class Variant:
    """
    One variant: its ``name``, its validated ``settings``, the settings it ``changes`` from
    the baseline (``{name: value}``; a whole file: all it sets differently), and where it
    comes from (``'baseline'``, ``'vary'``, ``'optimum'`` or the params file's path).
    """

    name: str
    settings: Settings
    changes: Mapping[str, Any]
    source: str

    @property
    def params(self) -> NptsParameters:
        """Its model parameters."""
        return self.settings.params


def static_deflection_mm(params: NptsParameters) -> float:
    """The mattress's static deflection under the neonate, ``m g / k`` (mm)."""
    return 1000.0 * params.m * STANDARD_GRAVITY_MPS2 / params.k


def deflection_warning(variant: Variant, limit_mm: float = DEFLECTION_WARN_MM) -> str | None:
    """A one-line warning when the variant's static deflection exceeds ``limit_mm``."""
    deflection = static_deflection_mm(variant.params)
    if deflection <= limit_mm:
        return None
    p = variant.params
    return (f'variant {variant.name!r}: the mattress deflects {deflection:.1f} mm under the '
            f'neonate (m g / k = {p.m:g} kg x {STANDARD_GRAVITY_MPS2:g} m/s^2 / {p.k:g} N/m), '
            f'more than {limit_mm:g} mm: beyond the linear range of the model')


def parse_vary(spec: str) -> tuple[str, tuple[Any, ...]]:
    """
    ``model.k=4000,8000`` -> ``('model.k', (4000, 8000))`` (values parsed as YAML scalars).

    :raises ParameterError: not ``NAME=V1,V2...``, an unknown setting, or a repeated value.
    """
    name, sep, text = spec.partition('=')
    name = name.strip()
    if not sep or not name or not text.strip():
        raise ParameterError(f'--vary {spec!r}: expected NAME=V1,V2,... (e.g. '
                             'model.k=4000,8000,16000)')
    if name not in SETTINGS_BY_NAME:
        symbols = [k for k in SETTINGS_BY_NAME if k.startswith('model.')]
        raise ParameterError(f'--vary {spec!r}: {name!r} is not a setting (model parameters: '
                             f'{", ".join(symbols)})')
    values = []
    for token in text.split(','):
        token = token.strip()
        try:
            value = yaml.safe_load(token) if token else None
        except yaml.YAMLError:
            value = token
        if value is None:
            raise ParameterError(f'--vary {spec!r}: an empty value')
        values.append(value)
    if len(set(map(repr, values))) != len(values):
        raise ParameterError(f'--vary {spec!r}: a value is repeated')
    return name, tuple(values)


def _short(name: str) -> str:
    return name.removeprefix('model.')


def _value_text(value: Any) -> str:
    return f'{value:g}' if isinstance(value, float) else str(value)


def grid_variants(baseline: Settings, varies: Sequence[str]) -> list[Variant]:
    """
    Every combination of the ``--vary`` specs, each validated from the baseline.

    :raises ParameterError: a bad spec, a setting varied twice, or an invalid variant (named).
    """
    parsed = [parse_vary(spec) for spec in varies]
    names = [name for name, _ in parsed]
    for name in names:
        if names.count(name) > 1:
            raise ParameterError(f'--vary: {name} is varied twice; give all its values in '
                                 'one --vary')
    variants = []
    for combination in itertools.product(*(values for _, values in parsed)):
        changes = dict(zip(names, combination))
        label = ' '.join(f'{_short(k)}={_value_text(v)}' for k, v in changes.items())
        variants.append(Variant(label, validated(baseline, changes, label), changes, 'vary'))
    return variants


def validated(baseline: Settings, changes: Mapping[str, Any], name: str) -> Settings:
    """The baseline with ``changes``, validated by the schema; refused naming the variant."""
    try:
        return baseline.replace(dict(changes), source=f'variant {name!r}')
    except ParameterError as err:
        raise ParameterError(str(err) if str(err).startswith('variant ')
                             else f'variant {name!r}: {err}') from None


def file_variants(baseline: Settings, specs: Sequence[str]) -> list[Variant]:
    """
    ``NAME=FILE.yaml`` -> the variant of that whole params file.

    :raises ParameterError: a bad spec, or an unreadable or invalid file (named).
    """
    variants = []
    for spec in specs:
        name, sep, path = spec.partition('=')
        name, path = name.strip(), path.strip()
        if not sep or not name or not path:
            raise ParameterError(f'--variant {spec!r}: expected NAME=FILE.yaml')
        try:
            settings = load_settings(path)
        except ParameterError as err:
            raise ParameterError(f'variant {name!r}: {err}') from None
        before, after = baseline.values(), settings.values()
        changes = {k: v for k, v in after.items() if before.get(k) != v}
        variants.append(Variant(name, settings, changes, path))
    return variants


def all_variants(baseline: Settings, *, varies: Sequence[str] = (),
                 files: Sequence[str] = ()) -> list[Variant]:
    """The baseline first, then the grid, then the files; names checked unique and plain."""
    variants = [Variant(BASELINE, baseline, {}, BASELINE)]
    variants += grid_variants(baseline, varies) if varies else []
    variants += file_variants(baseline, files)
    seen: set[str] = set()
    for variant in variants:
        if not _NAME.match(variant.name):
            raise ParameterError(f'variant name {variant.name!r}: use letters, digits and '
                                 '_ . + - = , (at most 64 characters)')
        if variant.name in seen:
            raise ParameterError(f'variant name {variant.name!r} is given twice')
        if variant.name == RESERVED and variant.source != RESERVED:
            raise ParameterError(f'variant name {RESERVED!r} is the optimiser\'s; choose '
                                 'another')
        seen.add(variant.name)
    return variants
