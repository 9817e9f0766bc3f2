"""Physical parameters of the NPTS model (paper Tables I and III; the 3-D kinds' assumptions).

One validated parameter set, used by the node, the replay, the synthesiser and the fit tool.
Parameters are named by the paper's symbols everywhere (params file, ROS parameters
``model.<symbol>``, ``metrics.json``, fit output), in SI units. Reading and writing them in
the params file is :mod:`npts_ros.config`'s job.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from npts_ros.errors import ParameterError

#: Unit and meaning of each parameter, by the paper's symbol (Tables I and III).
PARAMETER_INFO: dict[str, tuple[str, str]] = {
    'K1': ('N/m', 'stiffness of the foot interface, spring-damper 1 (Table III)'),
    'K2': ('N/m', 'stiffness of the head interface, spring-damper 2 (Table III)'),
    'k': ('N/m', 'stiffness of the mattress under the neonate (Table III)'),
    'C1': ('N s/m', 'damping of the foot interface (Table III)'),
    'C2': ('N s/m', 'damping of the head interface (Table III)'),
    'c': ('N s/m', 'damping of the mattress (Table III)'),
    'M': ('kg', 'mass of NPTS and stretcher (Table I)'),
    'm': ('kg', 'mass of the neonate, a point mass (Table I)'),
    'Iy': ('kg m^2', 'pitch moment of inertia about the NPTS centre of mass (Table I)'),
    'h': ('m', 'initial height of the neonate above the datum (Table I)'),
    'r': ('m', 'initial height of the NPTS centre of mass above the datum (Table I)'),
    'd1': ('m', 'centre of mass to foot of stretcher, spring-damper 1 (Table I)'),
    'd2': ('m', 'centre of mass to head of stretcher, spring-damper 2 (Table I)'),
    'f': ('m', 'forward offset of the neonate from the NPTS centre of mass (Table I)'),
    # The 3-D kinds (physics/kinds.py, docs/model3d.md): no published values exist; every one
    # is an ASSUMPTION until a fit or a measurement replaces it.
    'Ix': ('kg m^2', 'roll moment of inertia about the NPTS centre of mass (ASSUMPTION: box '
                     'estimate, plausible 8-16)'),
    'Iz': ('kg m^2', 'yaw moment of inertia about the NPTS centre of mass, 7dof only '
                     '(ASSUMPTION: = Iy)'),
    'b_foot': ('m', 'half-track of the foot wheel pair, wheels at y = +-b_foot (ASSUMPTION: '
                    'stretcher base ~0.5 m wide; measure it)'),
    'b_head': ('m', 'half-track of the head wheel pair, wheels at y = +-b_head (ASSUMPTION: '
                    'stretcher base ~0.5 m wide; measure it)'),
    'y_patient': ('m', 'lateral offset of the neonate, REP 103 y (left) from the NPTS centre '
                       'of mass (ASSUMPTION: on the centreline)'),
    'foot_left_share': ('1', 'share of K1 and C1 carried by the left foot wheel (ASSUMPTION: '
                             'even split)'),
    'head_left_share': ('1', 'share of K2 and C2 carried by the left head wheel (ASSUMPTION: '
                             'even split)'),
    'kx_wheel': ('N/m', 'longitudinal stiffness per wheel, 7dof only (ASSUMPTION: identify '
                        'from data)'),
    'ky_wheel': ('N/m', 'lateral stiffness per wheel, 7dof only (ASSUMPTION: identify from '
                        'data)'),
    'cx_wheel': ('N s/m', 'longitudinal damping per wheel, 7dof only (ASSUMPTION: identify '
                          'from data)'),
    'cy_wheel': ('N s/m', 'lateral damping per wheel, 7dof only (ASSUMPTION: identify from '
                          'data)'),
}

#: Symbols of the paper's Tables I and III (the pitch model's parameters).
PAPER_SYMBOLS = ('K1', 'K2', 'k', 'C1', 'C2', 'c', 'M', 'm', 'Iy', 'h', 'r', 'd1', 'd2', 'f')
#: Symbols of the 3-D kinds with assumed values (docs/model3d.md, "Assumed parameters").
ASSUMED_SYMBOLS = ('Ix', 'Iz', 'b_foot', 'b_head', 'y_patient', 'foot_left_share',
                   'head_left_share', 'kx_wheel', 'ky_wheel', 'cx_wheel', 'cy_wheel')

_STRICTLY_POSITIVE = ('K1', 'K2', 'k', 'M', 'm', 'Iy', 'h', 'r', 'd1', 'd2',
                      'Ix', 'Iz', 'b_foot', 'b_head', 'kx_wheel', 'ky_wheel')
_NON_NEGATIVE = ('C1', 'C2', 'c', 'cx_wheel', 'cy_wheel')
_FRACTIONS = ('foot_left_share', 'head_left_share')

#: Symbols of the parameters the fit tool may free: the paper's tuned Table III.
STIFFNESS_DAMPING = ('K1', 'K2', 'k', 'C1', 'C2', 'c')


@dataclasses.dataclass(frozen=True)
class NptsParameters:
    """
    Physical parameters of the NPTS model, SI units, paper symbols.

    Defaults are the paper's Tables I and III (:data:`PAPER_SYMBOLS`), then the 3-D kinds'
    assumed values (:data:`ASSUMED_SYMBOLS`, docs/model3d.md), which the pitch model ignores.
    Construction validates every value, so an instance is always a physically meaningful
    model (positive masses, inertias, stiffnesses, lengths and half-tracks; non-negative
    damping; wheel shares in [0, 1]; positive-definite mass matrices).
    """

    K1: float = 420000.0
    K2: float = 240000.0
    k: float = 8000.0
    C1: float = 1700.0
    C2: float = 1700.0
    c: float = 60.0
    M: float = 227.5
    m: float = 2.5
    Iy: float = 72.8
    h: float = 0.6
    r: float = 0.43
    d1: float = 0.99
    d2: float = 1.04
    f: float = 0.335
    Ix: float = 12.0
    Iz: float = 72.8
    b_foot: float = 0.25
    b_head: float = 0.25
    y_patient: float = 0.0
    foot_left_share: float = 0.5
    head_left_share: float = 0.5
    kx_wheel: float = 5e4
    ky_wheel: float = 5e4
    cx_wheel: float = 500.0
    cy_wheel: float = 500.0

    def __post_init__(self) -> None:
        for name in PARAMETER_INFO:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating,
                                                                 np.integer)):
                raise ParameterError(
                    f'parameter {name}: expected a number in {PARAMETER_INFO[name][0]}, '
                    f'got {value!r}')
            value = float(value)
            object.__setattr__(self, name, value)
            if not math.isfinite(value):
                raise ParameterError(f'parameter {name}: must be finite, got {value}')
        for name in _STRICTLY_POSITIVE:
            if getattr(self, name) <= 0.0:
                raise ParameterError(
                    f'parameter {name} ({PARAMETER_INFO[name][1]}): must be > 0 '
                    f'{PARAMETER_INFO[name][0]}, got {getattr(self, name)}')
        for name in _NON_NEGATIVE:
            if getattr(self, name) < 0.0:
                raise ParameterError(
                    f'parameter {name} ({PARAMETER_INFO[name][1]}): must be >= 0 '
                    f'{PARAMETER_INFO[name][0]}, got {getattr(self, name)}')
        for name in _FRACTIONS:
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ParameterError(
                    f'parameter {name} ({PARAMETER_INFO[name][1]}): must be in [0, 1], '
                    f'got {getattr(self, name)}')
        # The mass matrix of Eq. 31 is then positive definite, no check needed: its kinetic
        # energy is M q1'^2 + (M r^2 + Iy + m h^2) q2'^2 + m (q1' - f q2' + q3')^2 (twice T),
        # which is > 0 for any non-zero velocity when M, Iy and m are > 0.

    def replace(self, **changes: float) -> NptsParameters:
        """Return a validated copy with some parameters changed (paper symbols as keys)."""
        unknown = sorted(set(changes) - set(PARAMETER_INFO))
        if unknown:
            raise ParameterError(
                f'unknown parameter(s) {", ".join(unknown)}; known: {", ".join(PARAMETER_INFO)}')
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """Return the parameters as ``{symbol: value}`` in SI units."""
        return {name: float(getattr(self, name)) for name in PARAMETER_INFO}


#: The paper's parameter set (Tables I and III).
PAPER_PARAMETERS = NptsParameters()


def parameters_from_mapping(values: Mapping[str, Any], *, base: NptsParameters | None = None,
                            source: str = 'parameters') -> NptsParameters:
    """
    Build parameters from ``{symbol: value}``, starting from ``base`` (default: the paper's).

    :param values: paper symbols as keys; a ``model.`` prefix on a key is accepted.
    :param base: values for the symbols not given.
    :param source: what to name in error messages (a file path, a node name).
    :raises ParameterError: unknown key, non-numeric or out-of-range value.
    """
    changes: dict[str, float] = {}
    for key, value in values.items():
        symbol = str(key).removeprefix('model.')
        if symbol not in PARAMETER_INFO:
            raise ParameterError(
                f'{source}: unknown model parameter {key!r} (value {value!r}); '
                f'known: {", ".join(PARAMETER_INFO)}')
        changes[symbol] = value
    try:
        return (base or PAPER_PARAMETERS).replace(**changes)
    except ParameterError as err:
        raise ParameterError(f'{source}: {err}') from None
