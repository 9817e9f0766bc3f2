"""Physical parameters of the NPTS pitch-plane model (paper Tables I and III).

One parameter set, one loader, used by the node, the replay, the synthesiser and the fit tool.
Parameters are named by the paper's symbols everywhere (params file, ROS parameters
``model.<symbol>``, ``metrics.json``, fit output), in SI units.

The params file is a ROS 2 parameters file, so the same file serves ``--ros-args
--params-file`` and the offline tools::

    estimator:
      ros__parameters:
        model:
          K1: 420000.0
          ...
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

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
}

_STRICTLY_POSITIVE = ('K1', 'K2', 'k', 'M', 'm', 'Iy', 'h', 'r', 'd1', 'd2')
_NON_NEGATIVE = ('C1', 'C2', 'c')

#: Symbols of the parameters the fit tool may free: the paper's tuned Table III.
STIFFNESS_DAMPING = ('K1', 'K2', 'k', 'C1', 'C2', 'c')


@dataclasses.dataclass(frozen=True)
class NptsParameters:
    """
    Physical parameters of the pitch-plane model, SI units, paper symbols.

    Defaults are the paper's Tables I and III. Construction validates every value, so an
    instance is always a physically meaningful model (positive masses, inertia, stiffnesses
    and lengths; non-negative damping; positive-definite mass matrix of Eq. 31).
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


def read_ros_parameters(path: str | Path, *, node_name: str = 'estimator') -> dict[str, Any]:
    """
    Read the ``ros__parameters`` of ``node_name`` (or ``/**``) from a ROS 2 params file.

    Nested mappings are flattened to dotted names, as ``--params-file`` does
    (``model: {K1: 1.0}`` becomes ``model.K1``).

    :raises ParameterError: missing or unreadable file, no section for the node.
    """
    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text(encoding='utf-8'))
    except OSError as err:
        raise ParameterError(f'{path}: cannot read params file: {err.strerror}') from None
    except UnicodeDecodeError as err:
        msg = (f'{path}: not a params file: not UTF-8 text (byte {err.start} is '
               f'0x{err.object[err.start]:02x}); expected a ROS 2 params file (YAML)')
        raise ParameterError(msg) from None
    except yaml.YAMLError as err:
        raise ParameterError(f'{path}: not valid YAML: {str(err).splitlines()[0]}') from None
    if not isinstance(document, dict):
        raise ParameterError(f'{path}: expected a mapping of node names, got {document!r}')
    flat: dict[str, Any] = {}
    found = False
    for key in ('/**', node_name, '/' + node_name):
        section = document.get(key)
        if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
            found = True
            flat.update(_flatten(section['ros__parameters']))
    if not found:
        raise ParameterError(
            f'{path}: no "{node_name}: ros__parameters:" section (has: '
            f'{", ".join(map(str, document))})')
    return flat


def load_parameters(path: str | Path, *, node_name: str = 'estimator') -> NptsParameters:
    """
    Load the model parameters (``model.*``) from a ROS 2 params file.

    Symbols the file omits keep the paper's values; other (non-model) node parameters are
    left for the node. Unknown ``model.*`` keys are rejected.
    """
    flat = read_ros_parameters(path, node_name=node_name)
    model = {key: value for key, value in flat.items() if key.startswith('model.')}
    return parameters_from_mapping(model, source=str(path))


def dump_parameters(params: NptsParameters, path: str | Path, *, node_name: str = 'estimator',
                    header: str = '') -> None:
    """Write ``params`` as a ROS 2 params file that :func:`load_parameters` reads back."""
    lines = [f'# {line}' for line in header.splitlines()]
    lines += [f'{node_name}:', '  ros__parameters:', '    model:']
    for name, value in params.as_dict().items():
        unit, meaning = PARAMETER_INFO[name]
        lines.append(f'      {name}: {value!r}  # {unit}, {meaning}')
    Path(path).write_text('\n'.join(lines) + '\n')


def _flatten(mapping: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat
