"""Error hierarchy shared by the core, the bag tools and the node.

Every error a user can cause (a bad parameter, a bad sample array, an unreadable bag) is an
:class:`NptsError`, so the command-line tools can print it as one line without a traceback.
:class:`Interrupted` is a stop signal (SIGINT, SIGTERM, SIGHUP) that ended a tool; the tools
exit with ``128 + signal number``, as a shell reports a process the signal killed.
"""

import signal


class NptsError(Exception):
    """Base class of every error npts_ros raises on purpose."""


class ParameterError(NptsError, ValueError):
    """A physical or configuration parameter is missing, unknown or out of range."""


class InputError(NptsError, ValueError):
    """Sample data (arrays, stamps, messages) cannot be used as given."""


class BagError(NptsError):
    """A bag cannot be read or does not contain what was asked for."""


class OutputError(NptsError):
    """An output cannot be written as asked: it exists, is a symbolic link, is not a folder."""


class Interrupted(KeyboardInterrupt):
    """A stop signal ended the run (a KeyboardInterrupt, so Ctrl-C handling still applies).

    :param signum: the signal.
    """

    def __init__(self, signum: signal.Signals) -> None:
        self.signal = signal.Signals(signum)
        super().__init__(f'interrupted by {self.signal.name}')

    @property
    def exit_status(self) -> int:
        """``128 + signal number`` (130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP)."""
        return 128 + int(self.signal)

