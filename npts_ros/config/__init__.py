"""
One configuration for the node and the offline tools: the params YAML <-> settings, ROS-free.

The node's ROS 2 params file (``config/npts_pitch.yaml``: ``estimator: ros__parameters:
{model, input, mounting, output, psd, metrics, diagnostics}``) is the single source of every
setting. :data:`SETTINGS` is its schema (name, default, unit and meaning, range or choices,
whether it may change at run time); the node declares exactly these ROS parameters, and
:func:`load_settings` reads the same file for ``replay``, ``fit`` and ``synth``, so one file
gives the same numbers live and offline. :class:`Settings` is the validated whole, built once
by :meth:`Settings.from_values` from ``{name: value}`` (defaults filled in); a setting that
is invalid, alone or together with the others (a window scipy does not know, PSD buffers
beyond the memory bound, ``noverlap >= nperseg``), is refused there with one line naming it.
Command-line flags override the file through ``overrides``; :meth:`Settings.values` lists
what was used (metrics.json records it).
"""

from npts_ros.config.files import (
    dump_parameters,
    load_parameters,
    load_settings,
    read_params_document,
    read_ros_parameters,
    settings_table,
)
from npts_ros.config.schema import (
    MAX_PSD_BUFFER_BYTES,
    NODE_NAME,
    ROS_KEYS,
    SETTINGS,
    SETTINGS_BY_NAME,
    TIME_SOURCES,
    DiagnosticThresholds,
    Setting,
    TimeSource,
    Value,
)
from npts_ros.config.settings import (
    Settings,
)

__all__ = [
    'DiagnosticThresholds',
    'MAX_PSD_BUFFER_BYTES',
    'NODE_NAME',
    'ROS_KEYS',
    'SETTINGS',
    'SETTINGS_BY_NAME',
    'Setting',
    'Settings',
    'TIME_SOURCES',
    'TimeSource',
    'Value',
    'dump_parameters',
    'load_parameters',
    'load_settings',
    'read_params_document',
    'read_ros_parameters',
    'settings_table',
]
