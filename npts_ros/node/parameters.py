"""
The node's ROS parameters: the settings of :mod:`npts_ros.config`, declared with descriptors.

Each :class:`~npts_ros.config.Setting` becomes one declared parameter with its description
(unit in brackets), read-only flag, floating-point or integer range and allowed choices; the
values are validated as a whole by :meth:`npts_ros.config.Settings.from_values`, the same
function the offline tools use on the same params file.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from npts_ros.config import ROS_KEYS, SETTINGS, Setting, Settings
from npts_ros.config.settings import unknown_setting_note, unknown_setting_refused
from npts_ros.errors import ParameterError

#: Names of the node's own parameters (QoS overrides and use_sim_time are rclpy's).
SETTING_NAMES = frozenset(s.name for s in SETTINGS)


def descriptor(setting: Setting) -> ParameterDescriptor:
    """The ParameterDescriptor a setting is declared with."""
    result = ParameterDescriptor(description=setting.description,
                                 read_only=setting.read_only)
    if setting.name.startswith('model.') and isinstance(setting.default, float):
        result.dynamic_typing = True    # '8000' (an integer) in a params file is fine too
    if setting.name.endswith('_offset_s') and isinstance(setting.default, str):
        result.dynamic_typing = True    # auto, or a number of seconds
    if setting.range is not None and isinstance(setting.default, float):
        result.floating_point_range = [FloatingPointRange(
            from_value=float(setting.range[0]), to_value=float(setting.range[1]), step=0.0)]
    elif setting.range is not None and isinstance(setting.default, int):
        result.integer_range = [IntegerRange(
            from_value=int(setting.range[0]), to_value=int(setting.range[1]), step=1)]
    if setting.choices:
        result.additional_constraints = f'one of: {", ".join(setting.choices)}'
    return result


def declare_settings(node: Node) -> None:
    """Declare every setting as a parameter of ``node`` (values from --params-file, -p)."""
    for setting in SETTINGS:
        node.declare_parameter(setting.name, setting.default, descriptor(setting))


def unknown_overrides(node: Node) -> list[str]:
    """
    The node's parameter overrides (``-p``, ``--params-file``) that are no setting and not
    rclpy's own, one warning line each; rclpy keeps such overrides aside without a word.

    :raises ParameterError: one of them is in a section of the settings or a near miss of a
        setting (``-p mdoel.K1:=5e5``): one line naming it and the nearest known name.
    """
    notes = []
    for name in sorted(node._parameter_overrides):     # rclpy's overrides of this node
        if name in SETTING_NAMES or name.startswith(ROS_KEYS):
            continue
        if unknown_setting_refused(name):
            raise ParameterError(f'{node.get_name()}: {unknown_setting_note(name)}')
        notes.append(f'{unknown_setting_note(name)}: ignored')
    return notes


def parameter_values(node: Node, changes: Sequence[Parameter] = ()) -> dict[str, Any]:
    """``{name: value}`` of every setting, with ``changes`` (not yet applied) on top."""
    values = {s.name: node.get_parameter(s.name).value for s in SETTINGS}
    values.update({p.name: p.value for p in changes if p.name in values})
    return values


def settings_of(node: Node, changes: Sequence[Parameter] = ()) -> Settings:
    """The node's settings, validated as a whole (:class:`~npts_ros.config.Settings`)."""
    return Settings.from_values(parameter_values(node, changes), source=node.get_name())
