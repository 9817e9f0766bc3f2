"""
A long replay's second process: it writes ``predicted.csv`` and draws the report's time figures.

Formatting the rows (``%.10g``, :class:`~npts_ros.report.csv.PredictedCsvWriter`) costs about
2 us a row and holds the GIL (0.6 s of a 278 s, 1 kHz replay), and the report's time figures
another ~0.6 s after matplotlib's import (~0.4 s). :class:`OutputWorker` creates the file and
its header here (a path that exists is refused at once, as before), then forks a child that
owns the writer: the predictions go through a pipe (numpy arrays, pickled as buffers) and the
same writer formats and flushes them on the other core, so the bytes are the writer's. The
child imports matplotlib meanwhile, feeds the predictions to the time figures' decimated
state (:class:`~npts_ros.report.timeseries.TimeRecord`, from :meth:`OutputWorker.keep_record`
on: bounded memory for any record length), and at the end draws the time figures of
:func:`~npts_ros.offline.report.replay_time_figures` from it (nothing more is sent) while a
fork of it, matplotlib already imported and warm, draws the PSD plots: one matplotlib import
and warm-up (~1 s of CPU) instead of one per process, during the replay's loop, when the
second core also formats the rows and compresses the output bag.

Stops: the child ignores SIGINT, SIGTERM and SIGHUP (the replay decides when to stop, and
marks the file partial through :meth:`OutputWorker.mark_partial`). A parent that dies without
closing (SIGKILL) closes the child's pipe: the child then closes the file with the rows it
has, as the in-process writer would have left them.
"""

from __future__ import annotations

import atexit
import contextlib
import multiprocessing
import os
import queue
import signal
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from npts_ros.errors import InputError, OutputError
from npts_ros.offline.stop import STOP_SIGNALS
from npts_ros.report.csv import PredictedCsvWriter
from npts_ros.report.html import Figure
from npts_ros.report.metrics import ReplayMetrics
from npts_ros.report.timeseries import TimeRecord

__all__ = ['OutputWorker', 'fork_available']

#: Longest wait for the child to finish the file or the figures, s.
_REPLY_TIMEOUT_S = 300.0
#: Blocks of rows queued for the child at most (memory stays flat).
_QUEUED = 8
#: A job for :meth:`OutputWorker.draw_figures`: ``(function, args, kwargs)``.
Job = tuple[Callable[..., Any], tuple[Any, ...], dict[str, Any]]


def fork_available() -> bool:
    """True where a child can be forked (POSIX)."""
    return 'fork' in multiprocessing.get_all_start_methods()


class _Child:
    """A forked child on a pipe, with a sender thread; see :class:`OutputWorker`."""

    def __init__(self, writer: PredictedCsvWriter, name: str, *, figures: bool) -> None:
        self._failure: str | None = None
        self._draws = figures
        context = multiprocessing.get_context('fork')
        self._conn, child_conn = context.Pipe()
        self._process: Any = context.Process(target=_serve, args=(child_conn, self._conn,
                                                                   writer, figures),
                                             name=name, daemon=True)
        # stop signals wait while the child starts: it ignores them before it could die of one
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        try:
            self._process.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        child_conn.close()
        # a thread sends (pipe writes release the GIL): the replay never waits for the child
        self._outbox: queue.Queue[tuple[Any, ...] | None] = queue.Queue(maxsize=_QUEUED)
        self._sender = threading.Thread(target=self._pump, name=f'{name}-send', daemon=True)
        self._sender.start()
        # before multiprocessing's own exit handler, which would SIGTERM the child (ignored
        # there) and wait for it forever, should the caller never reach stop()
        atexit.register(self.stop)

    def stop(self) -> None:
        """End the child (idempotent)."""
        if self._process is None:
            return
        atexit.unregister(self.stop)
        self._send(('stop',))
        process, self._process = self._process, None
        if self._failure is not None and process.is_alive():
            process.kill()          # a child that stopped reading: the sender's write fails
        self._outbox.put(None)
        self._sender.join()
        self._conn.close()
        process.join(5.0)
        if process.is_alive():
            process.kill()
            process.join()

    def _send(self, message: tuple[Any, ...]) -> None:
        """Queue ``message`` for the child (waits only while :data:`_QUEUED` are queued)."""
        if self._failure is None:
            self._outbox.put(message)

    def _pump(self) -> None:
        """The sender thread: queued messages to the child, in order, until None."""
        while (message := self._outbox.get()) is not None:
            try:
                if self._failure is None:
                    self._conn.send(message)
            except (BrokenPipeError, ConnectionResetError, OSError):
                self._failure = 'the output process ended'
            except Exception as exc:  # noqa: BLE001 - e.g. unpicklable: never a silent hang
                self._failure = f'could not hand {message[0]!r} to the output process: ' \
                    f'{type(exc).__name__}: {exc}'
            finally:
                self._outbox.task_done()
        self._outbox.task_done()

    def _reply(self, expected: str, *, timeout_s: float = _REPLY_TIMEOUT_S) -> Any:
        """The child's answer ``expected`` (None after noting its error as the failure)."""
        with self._outbox.all_tasks_done:       # everything queued is sent (or given up)
            if not self._outbox.all_tasks_done.wait_for(
                    lambda: not self._outbox.unfinished_tasks, timeout_s):
                self._failure = self._failure or 'the output process stopped reading'
                return None
        if self._failure is not None:       # what the answer would answer was never sent
            return None
        try:
            if not self._conn.poll(timeout_s):
                self._failure = self._failure or f'no answer from the output process in ' \
                    f'{timeout_s:g} s'
                return None
            kind, detail = self._conn.recv()
        except (EOFError, OSError):
            self._failure = self._failure or 'the output process ended unexpectedly'
            return None
        if kind == 'error':     # the child's reason, not the broken pipe it left
            self._failure = str(detail)
            return None
        return detail if kind == expected else None


class OutputWorker(_Child):
    """
    :class:`~npts_ros.report.csv.PredictedCsvWriter`'s interface, the writing in a child,
    and :meth:`time_figures` drawn there; :meth:`stop` ends the child.

    :param path: file to create (refused if it exists, as the writer does).
    :param figures: import matplotlib and keep the time figures' state
        (:meth:`keep_record`) for :meth:`draw_figures` (False: the child only writes the file).
    :raises OutputError: the path exists.
    """

    def __init__(self, path: str | Path, *, figures: bool = True) -> None:
        writer = PredictedCsvWriter(path)              # header written and flushed
        self.path = writer.path
        self.rows = 0
        self._csv_open = True
        super().__init__(writer, 'npts-output', figures=figures)
        writer.detach()     # the parent's copy; the child's finishes (and renames) the file

    # --- the writer's interface --------------------------------------------------------

    def write(self, stamp_ns: ArrayLike, floor: ArrayLike, outputs: ArrayLike) -> int:
        """Hand rows to the child (see :meth:`PredictedCsvWriter.write`); returns how many."""
        self._check_open()
        count = len(stamp_ns)       # type: ignore[arg-type]
        self._send(('rows', np.asarray(stamp_ns), np.asarray(floor), np.asarray(outputs)))
        self.rows += count
        return count

    def mark_partial(self, reason: str) -> None:
        """End the file with the partial marker (see :meth:`PredictedCsvWriter.mark_partial`)."""
        self._check_open()
        self._send(('partial', reason))

    def close(self) -> None:
        """Let the child finish the file and wait for that (idempotent); the child stays.

        :raises OutputError: the child could not write the file (its reason).
        """
        if not self._csv_open:
            return
        self._csv_open = False
        self._send(('close',))
        self._reply('closed')
        if self._failure is not None:
            self.stop()
            raise OutputError(f'{self.path}: {self._failure}')

    # --- figures and the end -------------------------------------------------------------

    def keep_record(self, fs: float, tau_s: float) -> None:
        """From the next rows on, the child keeps the time figures' decimated state
        (:class:`~npts_ros.report.timeseries.TimeRecord` at ``fs`` Hz, running r.m.s.
        ``tau_s`` s) of the rows it is sent; without it, no time figure is drawn there."""
        if self._process is not None and self._draws:
            self._send(('record', float(fs), float(tau_s)))

    def draw_figures(self, metrics: ReplayMetrics, which: tuple[str, ...],
                     job: Job | None = None) -> None:
        """
        Ask the child for the report's time figures ``which`` of the rows written and, at
        the same time in a fork of it (matplotlib already warm), for ``job``
        ``(function, args, kwargs)`` (picklable; the PSD plots).
        """
        if self._process is not None and self._draws:
            self._send(('figures', metrics, which, job))

    def figures(self) -> tuple[list[Figure], Any] | None:
        """``(time figures, the job's result or None if it failed)`` of :meth:`draw_figures`;
        None: the child failed, or was started without ``figures`` (the caller draws)."""
        if self._failure is not None or self._process is None or not self._draws:
            return None
        return self._reply('figures')

    def stop(self) -> None:
        """End the child (idempotent); the file is closed first if it is not yet."""
        if self._process is not None and self._csv_open:
            self._csv_open = False
            self._send(('close',))
            self._reply('closed')
        super().stop()

    # --- internals -------------------------------------------------------------------------

    def _check_open(self) -> None:
        if not self._csv_open:
            raise InputError(f'{self.path} is closed')


def _warm_up() -> None:
    """Import matplotlib and draw once while the rows come in: fonts, Agg, and what the
    report's figures need on their first use (the log axis's mathtext tick labels, the
    legend, the title), ~0.2 s that the first real figure would otherwise pay at the end."""
    import io

    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure as MplFigure
    fig = MplFigure(figsize=(2, 1))
    ax = fig.subplots()
    ax.semilogy([0.0, 1.0], [1e-4, 1e-1], label='x')
    ax.set_xlabel('time from start (s)')
    ax.set_title('t')
    ax.grid(True, which='both')
    ax.legend(fontsize='small')
    fig.text(0.0, 0.0, 'n', fontsize=6.5)
    fig.savefig(io.BytesIO(), format='png')


def _serve(conn: Connection, parent_end: Connection, writer: PredictedCsvWriter,
           figures: bool) -> None:
    """The child: write rows until ``close``, draw figures on request, end at ``stop``.

    Only with ``figures`` does it import matplotlib and keep the time figures' state
    (after ``record``) of the rows it wrote.
    """
    for signum in STOP_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
    parent_end.close()
    warm = threading.Thread(target=_warm_up if figures else lambda: None, daemon=True)
    warm.start()
    record: TimeRecord | None = None
    try:
        while True:
            try:
                message = conn.recv()
            except (EOFError, OSError):
                break                       # the parent is gone: keep what was written
            kind = message[0]
            if kind == 'rows':
                writer.write(*message[1:])
                if record is not None:
                    record.push(*message[1:])
            elif kind == 'record':
                if figures:
                    record = TimeRecord(message[1], tau_s=message[2])
            elif kind == 'partial':
                writer.mark_partial(message[1])
            elif kind == 'close':
                writer.close()
                conn.send(('closed', writer.rows))
            elif kind == 'figures':
                warm.join()
                metrics, which, job = message[1:]
                side = _fork_call(job) if job is not None else None
                try:
                    drawn = _figures(metrics, which, record)
                finally:        # the fork is done before anyone draws its files again
                    result = _forked_result(*side) if side else None
                conn.send(('figures', (drawn, result)))
            else:
                break
    except Exception as exc:  # noqa: BLE001 - reported to the parent, which raises it
        # the rows written so far go under their name before the parent hears of the error
        # (the writer renames its temporary file at close; the parent may read it at once)
        with contextlib.suppress(Exception):
            writer.close()
        try:
            conn.send(('error', f'{type(exc).__name__}: {exc}'))
        except OSError:
            pass
    writer.close()


def _fork_call(job: Job) -> tuple[int, Connection]:
    """Run ``job`` in a fork of this child (its matplotlib is warm); its pid and answer pipe.

    A plain ``os.fork``: the child is a daemonic multiprocessing process, which may not
    start processes of its own. The fork inherits the ignored stop signals.
    """
    function, args, kwargs = job
    reader, writer = multiprocessing.Pipe(duplex=False)
    pid = os.fork()
    if pid == 0:                            # the fork: answer once, never come back
        try:
            reader.close()
            try:
                answer: tuple[str, Any] = ('result', function(*args, **kwargs))
            except Exception as exc:  # noqa: BLE001 - the caller draws it itself then
                answer = ('error', f'{type(exc).__name__}: {exc}')
            writer.send(answer)
        finally:
            os._exit(0)
    writer.close()
    return pid, reader


def _forked_result(pid: int, reader: Connection) -> Any:
    """The answer of :func:`_fork_call`'s fork (None if it failed or took too long)."""
    kind, value = 'error', None
    try:
        if reader.poll(_REPLY_TIMEOUT_S):
            kind, value = reader.recv()
    except (EOFError, OSError):
        pass
    finally:
        reader.close()
        if kind != 'result':
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        os.waitpid(pid, 0)
    return value if kind == 'result' else None


def _figures(metrics: ReplayMetrics, which: tuple[str, ...],
             record: TimeRecord | None) -> list[Figure]:
    from npts_ros.offline.report import replay_time_figures
    return replay_time_figures(metrics, record, which=which)
