"""
Command-line dispatcher: ``python -m npts_ros <tool> ...``, ``npts <tool> ...`` and the
``ros2 run npts_ros <tool>`` launchers (``scripts/``).

Each tool lives in its own module and exposes ``add_arguments(parser)`` and ``run(args)``;
this module only wires them up and turns :class:`~npts_ros.errors.NptsError` (a user
mistake: bad file, bad parameter, bad bag) and a bad command line into one line on stderr
and exit status 2, and
Ctrl-C into exit status 130 (a tool stopped by another signal,
:class:`~npts_ros.errors.Interrupted`: 128 + its number), never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from npts_ros.errors import Interrupted, NptsError

#: tool name -> (module, one-line help)
TOOLS: dict[str, tuple[str, str]] = {
    'modes': ('npts_ros.tools.modes', 'modal analysis of the NPTS model (Eq. 31)'),
    'estimator': ('npts_ros.node.estimator_node',
                  'the live estimator node (same as ros2 run npts_ros estimator)'),
    'replay': ('npts_ros.tools.replay', 'replay a bag offline (report) or live (publish)'),
    'synth': ('npts_ros.tools.synth', 'synthesise a road bag (ISO 8608 road, half-car, IMU)'),
    'fit': ('npts_ros.tools.fit', 'fit stiffness and damping to measured PSDs'),
    'batch': ('npts_ros.tools.batch',
              'replay an archive of bags on Dask: one table, a fleet report, a joint fit'),
    'whatif': ('npts_ros.tools.whatif',
               'the model under variants (mattress, stretcher, baby) on recorded roads'),
    'demo': ('npts_ros.tools.demo', 'the main job on the bundled sample bag'),
    'watch': ('npts_ros.tools.watch', "a terminal view of a running node's diagnostics and PSD"),
    'record': ('npts_ros.tools.record',
               'record IMU topics to an MCAP bag without a ROS install (Ctrl-C to stop)'),
}


#: What a failed write keeps, for a tool whose outputs are all written atomically.
_KEPT = ('every output already written is whole, nothing half-written is left under an '
         "output's name")


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``python -m npts_ros <tool> [options]``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ('-h', '--help') or argv[0] not in TOOLS:
        width = max(map(len, TOOLS))
        lines = [f'  {name:<{width}}  {help_}' for name, (_, help_) in TOOLS.items()]
        text = ('usage: python -m npts_ros <tool> [options]   (or: npts <tool> [options])\n\n'
                'tools:\n' + '\n'.join(lines))
        if argv and argv[0] not in ('-h', '--help'):
            print(f'npts_ros: unknown tool {argv[0]!r}\n{text}', file=sys.stderr)
            return 2
        print(text)
        return 0 if argv else 2
    return run_tool(argv[0], argv[1:])


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line, like the tools' own (exit 2).

    :param error_prefix: what the line starts with (``npts_ros <tool>``).
    """

    def __init__(self, *args: Any, error_prefix: str, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.error_prefix = error_prefix

    def error(self, message: str) -> NoReturn:
        """Print ``<prefix>: error: <message> (see --help)`` and exit with status 2."""
        self.exit(2, f'{self.error_prefix}: error: {" ".join(message.split())} (see --help)\n')


#: BLAS thread pools set to one thread unless the environment says otherwise (see
#: :func:`single_threaded_blas`).
BLAS_THREAD_VARIABLES = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')


def single_threaded_blas() -> None:
    """
    One BLAS thread for this process, unless the environment sets one of
    :data:`BLAS_THREAD_VARIABLES` (it must happen before numpy is imported to count).

    The tools' matrix products are small (the model's 6 x 3 input matrices against a block of
    samples): a BLAS thread pool has nothing to share, and on a loaded 2-core machine its
    threads spin for each product. Measured on the estimator's blocks, 300 k samples:
    1.1 s of CPU with OpenBLAS's default pool, 0.38 s with one thread.
    """
    for variable in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(variable, '1')


def run_tool(name: str, argv: Sequence[str]) -> int:
    """Parse ``argv`` for tool ``name`` and run it with the one-line error policy."""
    module_name, help_ = TOOLS[name]
    single_threaded_blas()
    module = importlib.import_module(module_name)
    if hasattr(module, 'main') and not hasattr(module, 'run'):
        return int(module.main(list(argv)) or 0)
    parser = OneLineParser(prog=f'python -m npts_ros {name}', description=help_,
                           error_prefix=f'npts_ros {name}')
    module.add_arguments(parser)
    args = parser.parse_args(list(argv))
    try:
        return int(module.run(args) or 0)
    except NptsError as err:
        print(f'npts_ros {name}: error: {err}', file=sys.stderr)
        return 2
    except OSError as err:      # a full or read-only disk under an output: one line too
        from npts_ros.atomic import disk_error, is_disk_error
        if not is_disk_error(err):
            raise
        where = err.filename or getattr(args, 'output', None)   # write() names no file
        print(f'npts_ros {name}: error: {disk_error(err, path=where, kept=_KEPT)}',
              file=sys.stderr)
        return 2
    except Interrupted as err:
        by = '' if err.signal == signal.SIGINT else f' by {err.signal.name}'
        print(f'npts_ros {name}: interrupted{by}', file=sys.stderr)
        return err.exit_status
    except KeyboardInterrupt:
        print(f'npts_ros {name}: interrupted', file=sys.stderr)
        return 130
