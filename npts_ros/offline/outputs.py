"""
Where the offline tools write, and what they may replace.

The replay's folder is ``OUT/predicted.csv``, ``OUT/metrics.json``, ``OUT/bag/`` (rosbag2,
mcap) and the PSD plots (:data:`~npts_ros.offline.figures.PLOTS`). Two rules, each refused
in one line (:class:`~npts_ros.errors.OutputError`) before anything is written:

* nothing is written through a symbolic link: an output name inside OUT that is a link
  (dangling or not) is refused, with or without ``--overwrite``, so no file outside OUT is
  ever created, truncated or removed (OUT itself may be a link to a folder: it is what the
  user named); files are then created exclusively, so a link appearing later is not
  followed either;
* nothing is replaced without ``--overwrite``: :func:`check_output` refuses a folder that
  holds an earlier replay's files, :func:`check_bag_path` a path that exists; with
  ``--overwrite`` the earlier outputs are removed, and only what the tool itself writes
  (a replay's files; a folder holding only a bag's files).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from npts_ros.atomic import disk_error, is_disk_error
from npts_ros.errors import OutputError
from npts_ros.offline.figures import PLOTS
from npts_ros.report.html import REPORT_HTML

#: File names inside OUT.
PREDICTED_CSV = 'predicted.csv'
METRICS_JSON = 'metrics.json'
BAG = 'bag'
#: Every name a replay writes in OUT.
OUTPUT_NAMES = (BAG, PREDICTED_CSV, METRICS_JSON, *PLOTS.values(), REPORT_HTML)
#: What a rosbag2 folder written by the tools holds.
_BAG_FILE_SUFFIXES = ('.mcap', '.db3', '.zstd')


def refuse_link(path: Path, *, inside: Path | None = None) -> None:
    """
    Refuse to write ``path`` if it is a symbolic link.

    :param inside: the output folder ``path`` belongs to (for the message).
    :raises OutputError: it is one (dangling or not).
    """
    if not path.is_symlink():
        return
    target = os.readlink(path)
    where = f', so nothing outside {inside} is touched' if inside is not None else ''
    msg = (f'{path} is a symbolic link (to {target}): outputs are never written through a '
           f'link{where}; remove the link or choose another output')
    raise OutputError(msg)


def check_output(out: Path, *, overwrite: bool) -> None:
    """
    Make ``out`` ready for a replay: refuse links and an earlier replay unless overwriting.

    :raises OutputError: OUT is a file or a dangling link, an output name in it is a link,
        it holds a replay's files and ``overwrite`` is False, or it cannot be created.
    """
    if out.is_symlink() and not out.exists():
        msg = (f'output folder {out} is a symbolic link to {os.readlink(out)}, which does not '
               'exist: create it or choose another -o')
        raise OutputError(msg)
    if out.exists() and not out.is_dir():
        msg = f'output {out} exists and is not a folder'
        raise OutputError(msg)
    for name in OUTPUT_NAMES:
        refuse_link(out / name, inside=out)
    present = [out / name for name in OUTPUT_NAMES if (out / name).exists()]
    if present and not overwrite:
        names = ', '.join(p.name for p in present)
        msg = (f'output folder {out} already holds a replay ({names}): choose another -o or '
               'pass --overwrite')
        raise OutputError(msg)
    for path in present:
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()
    try:                        # e.g. -o /proc/npts: one line now, not a traceback later
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        if is_disk_error(err):      # a full or read-only disk: named as every write names it
            raise disk_error(err, path=out, kept='nothing written') from None
        msg = f'cannot create output folder {out}: {err.strerror or err}; nothing written'
        raise OutputError(msg) from None


def check_bag_path(path: Path, *, overwrite: bool) -> None:
    """
    Refuse a path for a new rosbag2 folder: a link, or an existing path unless overwriting an
    earlier bag folder (:func:`remove_earlier_bag` then removes it). Nothing is changed.

    :raises OutputError: ``path`` is a link; exists without ``overwrite``; or is not a
        folder of bag files (metadata.yaml, .mcap, .db3), which is never removed.
    """
    refuse_link(path)
    if not path.exists():
        return
    if not overwrite:
        msg = f'{path} already exists: choose another output or pass --overwrite'
        raise OutputError(msg)
    entries = list(path.iterdir()) if path.is_dir() else None
    if entries is None or any(
            e.is_symlink() or not e.is_file()
            or not (e.name == 'metadata.yaml' or e.name.endswith(_BAG_FILE_SUFFIXES))
            for e in entries):
        msg = (f'{path} exists and is not a bag folder (only metadata.yaml and .mcap/.db3 '
               'files): not replaced, even with --overwrite; choose another output')
        raise OutputError(msg)


def remove_earlier_bag(path: Path) -> None:
    """Remove the bag folder at ``path``, if any, after :func:`check_bag_path` allows it."""
    check_bag_path(path, overwrite=True)
    if path.exists():
        shutil.rmtree(path)
