"""
The params file: read it (ROS 2 layout, flattened to dotted names), load settings from it,
write fitted parameters back.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from npts_ros.config.schema import NODE_NAME, SETTINGS
from npts_ros.config.settings import Settings
from npts_ros.errors import ParameterError
from npts_ros.physics.model import DEFAULT_SURGE_MOMENT
from npts_ros.physics.params import (
    PARAMETER_INFO,
    NptsParameters,
)


def read_ros_parameters(path: str | Path, *, node_name: str = NODE_NAME) -> dict[str, Any]:
    """
    Read the ``ros__parameters`` of ``node_name`` (and of ``/**``) from a ROS 2 params file.

    Nested mappings are flattened to dotted names, as ``--params-file`` does
    (``model: {K1: 1.0}`` becomes ``model.K1``).

    :raises ParameterError: missing, unreadable, binary or non-YAML file, or no section for
        the node (one line naming the file).
    """
    path = Path(path)
    document = read_params_document(path)
    flat: dict[str, Any] = {}
    found = False
    for key in ('/**', node_name, '/' + node_name):
        section = document.get(key)
        if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
            found = True
            flat.update(_flatten(section['ros__parameters']))
    if not found:
        raise ParameterError(f'{path}: no "{node_name}: ros__parameters:" section (has: '
                             f'{", ".join(map(str, document)) or "nothing"})')
    return flat


def read_params_document(path: str | Path) -> dict[str, Any]:
    """
    The YAML mapping of a params file (node names -> sections).

    :raises ParameterError: missing, unreadable, binary or non-YAML file, or not a mapping
        (one line naming the file).
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode('utf-8')
    except OSError as err:
        raise ParameterError(f'{path}: cannot read params file: {err.strerror}') from None
    except UnicodeDecodeError as err:
        msg = (f'{path}: not a params file: not UTF-8 text (byte {err.start} is '
               f'0x{err.object[err.start]:02x}); expected a ROS 2 params file (YAML)')
        raise ParameterError(msg) from None
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ParameterError(f'{path}: not valid YAML: {str(err).splitlines()[0]}') from None
    if not isinstance(document, dict):
        raise ParameterError(f'{path}: expected a mapping of node names, got '
                             f'{type(document).__name__}')
    return document


def load_settings(path: str | Path | None = None, *, overrides: Mapping[str, Any] | None = None,
                  node_name: str = NODE_NAME) -> Settings:
    """
    The settings of a params file (None: the defaults), with ``overrides`` applied on top.

    :param path: a ROS 2 params file, the node's (``config/npts_pitch.yaml`` layout).
    :param overrides: ``{setting name: value}`` from the command line; they win.
    :raises ParameterError: as :func:`read_ros_parameters` and :meth:`Settings.from_values`.
    """
    values = {} if path is None else read_ros_parameters(path, node_name=node_name)
    values.update(overrides or {})
    return Settings.from_values(values, source=NODE_NAME if path is None else str(path))


#: Help of the offline tools' ``-p`` (as the node's ``--ros-args -p``).
OVERRIDE_HELP = ('set one setting, as the node\'s --ros-args -p does (repeatable; wins over '
                 '--params; e.g. -p model.k:=6000.0)')


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """
    ``NAME:=VALUE`` items of a command line (``-p``) -> ``{name: value}``, each value read as
    YAML, as ROS reads ``-p`` values (``6000`` an integer, ``6000.0`` and ``1e-300`` floats,
    ``true``).

    :raises ParameterError: not ``NAME:=VALUE``, or NAME is no setting (one line, with the
        nearest known name): on the command line a name is never ignored.
    """
    from npts_ros.config.schema import ROS_KEYS, SETTINGS_BY_NAME
    from npts_ros.config.settings import unknown_setting_note

    overrides: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition(':=')
        name = name.strip()
        if not sep or not name:
            raise ParameterError(f'-p expects NAME:=VALUE, got {item!r}')
        if name not in SETTINGS_BY_NAME and not name.startswith(ROS_KEYS):
            raise ParameterError(f'-p {item}: {unknown_setting_note(name)}')
        try:
            value = yaml.safe_load(text) if text.strip() else ''
        except yaml.YAMLError as err:
            raise ParameterError(f'-p {item}: value is not valid YAML: '
                                 f'{str(err).splitlines()[0]}') from None
        overrides[name] = _number(value) if isinstance(value, str) else value
    return overrides


def _number(text: str) -> Any:
    """``'1e-300'`` -> 1e-300 (YAML 1.1 wants a dot, rcl's parser does not), else text."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def load_parameters(path: str | Path, *, node_name: str = NODE_NAME) -> NptsParameters:
    """The model parameters (``model.*``) of a params file; the other settings are checked."""
    return load_settings(path, node_name=node_name).params


def dump_parameters(params: NptsParameters, path: str | Path, *, node_name: str = NODE_NAME,
                    header: str = '', surge_moment: str = DEFAULT_SURGE_MOMENT) -> None:
    """Write ``params`` as a ROS 2 params file that :func:`load_settings` reads back
    (``model.surge_moment`` too when it is not the default ``'dalembert'``)."""
    lines = [f'# {line}' for line in header.splitlines()]
    lines += [f'{node_name}:', '  ros__parameters:', '    model:']
    for name, value in params.as_dict().items():
        unit, meaning = PARAMETER_INFO[name]
        lines.append(f'      {name}: {value!r}  # {unit}, {meaning}')
    if surge_moment != DEFAULT_SURGE_MOMENT:
        lines.append(f'      surge_moment: {surge_moment}  # the surge moment fitted with')
    from npts_ros.atomic import write_text_atomically
    write_text_atomically(path, '\n'.join(lines) + '\n')


def settings_table() -> str:
    """The settings as a Markdown table (name, type, default, range, meaning)."""
    lines = ['| parameter | type | default | range / choices | description |',
             '|---|---|---|---|---|']
    for spec in SETTINGS:
        limits = (' / '.join(spec.choices) if spec.choices
                  else f'[{spec.range[0]:g}, {spec.range[1]:g}]' if spec.range else '')
        access = '' if spec.read_only else ' (settable at run time)'
        lines.append(f'| `{spec.name}` | {spec.type_name} | `{spec.default!r}` | {limits} | '
                     f'{spec.description}{access} |')
    return '\n'.join(lines)


def _flatten(mapping: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat
