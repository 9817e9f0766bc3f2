"""
``predicted.csv``: the offline replay's per-sample predictions, written and read back.

:class:`PredictedCsvWriter` streams the file chunk by chunk (:data:`CSV_COLUMNS`; the time
column is written exactly from integer nanoseconds) and flushes every chunk, so a stopped run
leaves a readable file; :func:`read_predicted_csv` reads it back. A partial file (a stopped or
damaged replay) ends with one comment line, ``# incomplete: <reason>``
(:data:`PARTIAL_PREFIX`, :func:`partial_reason`), which :func:`read_predicted_csv` and
``numpy.loadtxt`` skip, and pandas with ``comment='#'``.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from types import TracebackType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from npts_ros.atomic import named, temporary_beside
from npts_ros.errors import InputError, OutputError
from npts_ros.imu.samples import NS_PER_S

#: ``predicted.csv`` header, in this order.
#: ``time_s`` is the sample's stamp (epoch or bag time); ``time_from_start_s`` the same time
#: counted from the first prediction of the run (the report's and the events' time axis).
CSV_COLUMNS = ('time_s', 'floor_z_acc', 'floor_x_acc', 'floor_pitch_rate', 'npts_z_acc',
               'npts_pitch_acc', 'neonate_z_acc', 'time_from_start_s')
#: SI unit of each CSV column.
CSV_UNITS = ('s', 'm/s^2', 'm/s^2', 'rad/s', 'm/s^2', 'rad/s^2', 'm/s^2', 's')
#: Start of the last line of a partial file.
PARTIAL_PREFIX = '# incomplete: '

# Columns of Predictions.floor, outputs -> CSV order (floor: z, pitch rate, x).
_FLOOR_TO_CSV = (0, 2, 1)
_VALUE_FORMAT = '%.10g'


def prediction_table(floor: ArrayLike, outputs: ArrayLike) -> NDArray[np.float64]:
    """
    The six value columns of ``predicted.csv`` from the estimator's arrays.

    :param floor: (n, 3) ``[floor_z_acc, floor_pitch_rate, floor_x_acc]`` (estimator order).
    :param outputs: (n, 3) ``[npts_z_acc, npts_pitch_acc, neonate_z_acc]``.
    :returns: (n, 6) in :data:`CSV_COLUMNS` order without the time columns.
    """
    floor = np.asarray(floor, dtype=float).reshape(-1, 3)
    outputs = np.asarray(outputs, dtype=float).reshape(-1, 3)
    if len(floor) != len(outputs):
        raise InputError(f'floor has {len(floor)} rows, outputs {len(outputs)}')
    return np.column_stack([floor[:, _FLOOR_TO_CSV], outputs])


class PredictedCsvWriter:
    """
    Write ``predicted.csv`` incrementally: header once, then one row per prediction.

    ``time_s`` is printed from the integer stamp as ``sec.nanosec`` (exact, 9 decimals), and
    ``time_from_start_s`` from the stamp minus the first row's, the same way;
    values with 10 significant digits (relative rounding 5e-11, far below any IMU's noise).
    Rows go to a temporary file beside ``path`` (:mod:`npts_ros.atomic`), flushed with every
    :meth:`write`; :meth:`close` renames it onto ``path``, after any partial marker. A
    write that failed (a full disk) leaves no ``predicted.csv`` at all, never a cut one
    under its name: :meth:`close` then removes the temporary file (as :meth:`discard` does).

    :param path: file to create; it must not exist, not even as a dangling symbolic link
        (the temporary file is created exclusively, so no link is ever followed).
    :raises OutputError: the path exists.
    """

    def __init__(self, path: str | os.PathLike[str], *,
                 extra_columns: tuple[str, ...] = ()) -> None:
        """Create the file and write the header row (``extra_columns`` after the usual)."""
        self.path = Path(path)
        self._extra = extra_columns
        self.rows = 0
        self._first_ns: int | None = None
        if self.path.exists() or self.path.is_symlink():
            msg = f'{self.path} already exists (or is a symbolic link): not replaced'
            raise OutputError(msg)
        self._temporary = temporary_beside(self.path)
        self._failed = False
        self._file: io.TextIOWrapper | None = self._temporary.open('w', encoding='ascii')
        self._write(','.join(CSV_COLUMNS + extra_columns) + '\n')

    def __enter__(self) -> PredictedCsvWriter:
        """Return self."""
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        """Close the file however the block ends (an exception: discard it)."""
        if exc is not None:
            self.discard()
        self.close()

    def write(self, stamp_ns: ArrayLike, floor: ArrayLike, outputs: ArrayLike,
              extra: ArrayLike | None = None) -> int:
        """
        Append rows; returns how many.

        :param stamp_ns: (n,) sample times, integer ns (>= 0).
        :param floor: (n, 3) estimator floor inputs (see :func:`prediction_table`).
        :param outputs: (n, 3) estimator outputs.
        :param extra: (n, len(extra_columns)) values of the extra columns.
        """
        if self._file is None:
            raise InputError(f'{self.path} is closed')
        stamps = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
        values = prediction_table(floor, outputs)
        added = (np.asarray(extra, dtype=float).reshape(len(values), len(self._extra))
                 if self._extra else np.empty((len(values), 0)))
        if len(stamps) != len(values):
            raise InputError(f'{len(stamps)} stamps for {len(values)} prediction rows')
        if not len(stamps):
            return 0
        if np.any(stamps < 0):
            raise InputError('predicted.csv needs stamps >= 0 ns')
        if self._first_ns is None:
            self._first_ns = int(stamps[0])
        sec, nsec = np.divmod(stamps, NS_PER_S)
        rel_sec, rel_nsec = np.divmod(stamps - self._first_ns, NS_PER_S)
        # the header's order: time_s, the six values, time_from_start_s, the extra columns
        table = np.column_stack([sec.astype(float), nsec.astype(float), values,
                                 rel_sec.astype(float), rel_nsec.astype(float), added])
        row = ('%d.%09d,' + ','.join([_VALUE_FORMAT] * values.shape[1]) + ',%d.%09d'
               + ''.join([',' + _VALUE_FORMAT] * added.shape[1]) + '\n')
        # what numpy.savetxt writes (each row: row % tuple(values)), in one format call
        self._write((row * len(table)) % tuple(table.ravel().tolist()))
        self.rows += len(stamps)
        return len(stamps)

    def mark_partial(self, reason: str) -> None:
        """End the file with ``# incomplete: <reason>`` (one line): it covers only part."""
        if self._file is None:
            raise InputError(f'{self.path} is closed')
        self._write(PARTIAL_PREFIX + ' '.join(reason.split()) + '\n')

    def _write(self, text: str) -> None:
        assert self._file is not None
        try:
            self._file.write(text)
            self._file.flush()
        except OSError as err:
            self._failed = True
            raise named(err, self.path) from None
        except BaseException:
            self._failed = True
            raise

    def detach(self) -> None:
        """Close this process's descriptor only, neither renaming nor removing the file: a
        forked child holding the same writer finishes it (its :meth:`close` renames)."""
        if self._file is not None:
            file, self._file = self._file, None
            file.close()

    def discard(self) -> None:
        """Close and remove the file: nothing is left under ``path`` (idempotent)."""
        self._failed = True
        self.close()

    def close(self) -> None:
        """Close the file and rename it onto ``path`` (idempotent; after a failed write or
        :meth:`discard` the temporary file is removed instead)."""
        if self._file is None:
            return
        file, self._file = self._file, None
        try:
            file.close()
        except BaseException:
            self._failed = True
            raise
        finally:
            if self._failed:
                self._temporary.unlink(missing_ok=True)
        if self._failed:
            return
        try:
            os.chmod(self._temporary, 0o644)
            os.replace(self._temporary, self.path)
        except BaseException:
            self._temporary.unlink(missing_ok=True)
            raise

def read_predicted_csv(path: str | os.PathLike[str]) -> dict[str, NDArray[np.float64]]:
    """
    Read ``predicted.csv`` back: column name -> (n,) float array (``time_s`` in s).

    Columns are found by name (added columns, e.g. ``neonate_z_acc_open_loop``, come back
    too); comment lines (``#``, the partial marker) are skipped.

    :raises InputError: a column of :data:`CSV_COLUMNS` is missing.
    """
    path = Path(path)
    with path.open(encoding='ascii') as stream:
        header = tuple(stream.readline().strip().split(','))
        missing = [name for name in CSV_COLUMNS if name not in header]
        if missing:
            raise InputError(f'{path}: header is {",".join(header)}, which lacks '
                             f'{",".join(missing)}')
        data = np.loadtxt(stream, delimiter=',', ndmin=2, comments='#')
    data = data.reshape(-1, len(header))
    return {name: data[:, i] for i, name in enumerate(header)}



def partial_reason(path: str | os.PathLike[str]) -> str | None:
    """The reason in a partial file's last line (:meth:`PredictedCsvWriter.mark_partial`)."""
    with Path(path).open('rb') as stream:
        stream.seek(0, os.SEEK_END)
        stream.seek(max(0, stream.tell() - 4096))
        lines = stream.read().decode('ascii', errors='replace').splitlines()
    last = lines[-1] if lines else ''
    return last.removeprefix(PARTIAL_PREFIX) if last.startswith(PARTIAL_PREFIX) else None
