"""Error hierarchy shared by the core, the bag tools and the node.

Every error a user can cause (a bad parameter, a bad sample array, an unreadable bag) is an
:class:`NptsError`, so the command-line tools can print it as one line without a traceback.
"""


class NptsError(Exception):
    """Base class of every error npts_ros raises on purpose."""


class ParameterError(NptsError, ValueError):
    """A physical or configuration parameter is missing, unknown or out of range."""


class InputError(NptsError, ValueError):
    """Sample data (arrays, stamps, messages) cannot be used as given."""


class BagError(NptsError):
    """A bag cannot be read or does not contain what was asked for."""
