"""
Every output file is written atomically: into a temporary file beside it, renamed onto it.

One helper for every writer (the replay's CSV, PNGs, bulk MCAP, report.html, metrics.json,
the batch's record.json, tables and fleet.html): :func:`atomic_path` gives a new temporary
path in the target's own folder (created exclusively, so no link is followed; hidden, named
``.<name>.<random>.tmp``); the writer writes it; on success it is renamed onto the target
with :func:`os.replace` (one step on the same file system: a reader sees the old file or the
new one, never half of one), on any failure it is removed. So after a full disk, a
read-only disk or a crash no output is half-written under its own name, and a file that
vouches for others (``metrics.json`` ``complete: true``) is renamed into place only after
them.

:func:`disk_error` turns the ``OSError`` of a full disk (ENOSPC, EDQUOT), a read-only file
system (EROFS) or a refused permission (EACCES, EPERM) into the one-line
:class:`~npts_ros.errors.OutputError` naming the path and what was kept.
"""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from npts_ros.errors import OutputError

#: errno -> what it means for an output, in words.
DISK_PROBLEMS = {errno.ENOSPC: 'the disk is full', errno.EDQUOT: 'the disk quota is exceeded',
                 errno.EROFS: 'the file system is read-only',
                 errno.EACCES: 'permission denied', errno.EPERM: 'permission denied',
                 errno.EFBIG: 'the file is too large for the file system'}


def temporary_beside(path: Path) -> Path:
    """A new empty temporary file in ``path``'s folder (hidden, ``.tmp``)."""
    try:
        fd, temporary = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp',
                                         dir=path.parent)
    except OSError as err:
        raise named(err, path) from None
    os.close(fd)
    return Path(temporary)


def named(err: OSError, path: str | os.PathLike[str]) -> OSError:
    """``err`` naming the output ``path`` (a failed write() names no file; a temporary
    file's name is not what the user asked for)."""
    if err.filename is None or '.tmp' in str(err.filename):
        err.filename = str(path)
    return err


@contextmanager
def atomic_path(path: str | os.PathLike[str], *, mode: int = 0o644) -> Iterator[Path]:
    """
    A temporary path to write; renamed onto ``path`` when the block ends without error.

    :param mode: permissions of the final file.
    """
    path = Path(path)
    temporary = temporary_beside(path)
    try:
        yield temporary
        os.chmod(temporary, mode)
        os.replace(temporary, path)
    except OSError as err:
        temporary.unlink(missing_ok=True)
        raise named(err, path) from err.__cause__
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def write_atomically(path: str | os.PathLike[str], write: Callable[[Path], object]) -> Path:
    """``write(temporary)``, then the temporary file renamed onto ``path``; returns ``path``."""
    with atomic_path(path) as temporary:
        write(temporary)
    return Path(path)


def write_text_atomically(path: str | os.PathLike[str], text: str) -> Path:
    """``text`` (UTF-8) into ``path``, atomically."""
    return write_atomically(path, lambda t: t.write_text(text, encoding='utf-8'))


def write_bytes_atomically(path: str | os.PathLike[str], data: bytes) -> Path:
    """``data`` into ``path``, atomically."""
    return write_atomically(path, lambda t: t.write_bytes(data))


def is_disk_error(err: BaseException) -> bool:
    """Whether ``err`` is a full disk, a read-only file system or a refused permission."""
    return isinstance(err, OSError) and err.errno in DISK_PROBLEMS


def disk_error(err: OSError, *, path: str | os.PathLike[str] | None = None,
               kept: str = 'nothing was claimed complete') -> OutputError:
    """
    The one-line error of a failed write (module docstring).

    :param path: the output being written (else the error's own file name).
    :param kept: what is still there and valid, in words.
    """
    where = path if path is not None else (err.filename or 'an output')
    problem = DISK_PROBLEMS.get(err.errno or 0, err.strerror or type(err).__name__)
    return OutputError(f'cannot write {where}: {problem}'
                       f' ({errno.errorcode.get(err.errno or 0, "error")}); {kept}')
