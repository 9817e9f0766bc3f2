"""
``predicted.csv`` of a long replay written by a child process: the replay only hands rows over.

Formatting the rows (``%.10g``, :class:`~npts_ros.report.csv.PredictedCsvWriter`) costs
about 2 us a row and holds the GIL: 0.6 s of a 278 s, 1 kHz replay, its largest cost after
the model. :class:`CsvWriterProcess` creates the file and its header here (so a path that
exists is refused at once, as before), then forks a child that owns the writer: rows go
through a pipe (numpy arrays, pickled as buffers), and the same writer formats and flushes
them on the other core. The bytes are the writer's.

Stops: the child ignores SIGINT, SIGTERM and SIGHUP (the replay decides when to stop, and
marks the file partial through :meth:`CsvWriterProcess.mark_partial`). A parent that dies
without closing (SIGKILL) closes the child's pipe: the child then closes the file with the
rows it has, as the in-process writer would have left them.
"""

from __future__ import annotations

import multiprocessing
import signal
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from numpy.typing import ArrayLike

from npts_ros.errors import InputError, OutputError
from npts_ros.offline.stop import STOP_SIGNALS
from npts_ros.report.csv import PredictedCsvWriter

__all__ = ['CsvWriterProcess', 'fork_available']

#: Longest wait for the child to finish the file at close, s.
_CLOSE_TIMEOUT_S = 120.0


def fork_available() -> bool:
    """True where a child can be forked (POSIX)."""
    return 'fork' in multiprocessing.get_all_start_methods()


class CsvWriterProcess:
    """
    :class:`~npts_ros.report.csv.PredictedCsvWriter`'s interface, the writing in a child.

    :param path: file to create (refused if it exists, as the writer does).
    :param extra_columns: columns after the usual ones.
    :raises OutputError: the path exists.
    """

    def __init__(self, path: str | Path, *, extra_columns: tuple[str, ...] = ()) -> None:
        writer = PredictedCsvWriter(path, extra_columns=extra_columns)   # header flushed
        self.path = writer.path
        self.rows = 0
        self._failure: str | None = None
        context = multiprocessing.get_context('fork')
        self._conn, child_conn = context.Pipe()
        self._process = context.Process(target=_serve, args=(child_conn, self._conn, writer),
                                        name='npts-csv', daemon=True)
        self._process.start()
        child_conn.close()
        writer.close()      # the parent's copy; the child's descriptor stays open

    def write(self, stamp_ns: ArrayLike, floor: ArrayLike, outputs: ArrayLike,
              extra: ArrayLike | None = None) -> int:
        """Hand rows to the child (see :meth:`PredictedCsvWriter.write`); returns how many."""
        self._check_open()
        count = len(stamp_ns)       # type: ignore[arg-type]
        self._send(('rows', stamp_ns, floor, outputs, extra))
        self.rows += count
        return count

    def mark_partial(self, reason: str) -> None:
        """End the file with the partial marker (see :meth:`PredictedCsvWriter.mark_partial`)."""
        self._check_open()
        self._send(('partial', reason))

    def close(self) -> None:
        """Let the child finish the file and wait for it (idempotent).

        :raises OutputError: the child could not write the file (its reason).
        """
        if self._process is None:
            return
        process, self._process = self._process, None
        self._send(('close',))
        if self._failure is None:
            try:
                if self._conn.poll(_CLOSE_TIMEOUT_S):
                    kind, detail = self._conn.recv()
                    if kind == 'error':
                        self._failure = str(detail)
                else:
                    self._failure = f'the CSV writer did not finish in {_CLOSE_TIMEOUT_S:g} s'
            except (EOFError, OSError):
                self._failure = 'the CSV writer process ended without finishing the file'
        self._conn.close()
        process.join(5.0)
        if process.is_alive():
            process.kill()
            process.join()
        if self._failure is not None:
            raise OutputError(f'{self.path}: {self._failure}')

    def _check_open(self) -> None:
        if self._process is None:
            raise InputError(f'{self.path} is closed')

    def _send(self, message: tuple[Any, ...]) -> None:
        if self._failure is not None:
            return
        try:
            self._conn.send(message)
        except (BrokenPipeError, ConnectionResetError, OSError):
            self._failure = self._child_error() or 'the CSV writer process ended'

    def _child_error(self) -> str | None:
        """The error the child sent before it ended, if any."""
        try:
            if self._conn.poll(1.0):
                kind, detail = self._conn.recv()
                return str(detail) if kind == 'error' else None
        except (EOFError, OSError):
            pass
        return None


def _serve(conn: Connection, parent_end: Connection, writer: PredictedCsvWriter) -> None:
    """The child: write what comes until ``close`` (or the parent is gone), then report."""
    for signum in STOP_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)
    parent_end.close()
    try:
        while True:
            try:
                message = conn.recv()
            except (EOFError, OSError):
                break                       # the parent is gone: keep what was written
            if message[0] == 'rows':
                writer.write(*message[1:])
            elif message[0] == 'partial':
                writer.mark_partial(message[1])
            else:
                break
        writer.close()
        conn.send(('ok', writer.rows))
    except Exception as exc:  # noqa: BLE001 - reported to the parent, which raises it
        try:
            conn.send(('error', f'{type(exc).__name__}: {exc}'))
        except OSError:
            pass
        writer.close()
