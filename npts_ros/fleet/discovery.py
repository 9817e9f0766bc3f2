"""
The bags of an archive: rosbag2 folders, bare ``.mcap`` / ``.db3`` files and ROS 1 ``.bag``
files, found recursively, each with a name unique across the archives given.

What counts as a bag is what :func:`npts_ros.bag.sources.open_source` opens: a folder holding
``metadata.yaml`` is one rosbag2 (not searched further: its storage files are its own), and
outside such folders every file ending in ``.mcap``, ``.db3`` or ``.bag`` is one. A folder
without ``metadata.yaml`` is searched (an interrupted recording's lone ``.mcap`` is then found
as a bare file, which the reader opens the same way).

Names are the bag's path relative to its archive (POSIX separators), so two archives (or two
folders of one) holding the same file name never collide; with several archives each name
is prefixed by its archive's folder name (``archive-2`` etc. when those repeat).

Only regular files are bags: a FIFO, a device or a socket named like one would block or
make no sense to read, and a link that loops or points nowhere cannot be read; each is found
as a :class:`FoundBag` with its ``problem`` (one line), which the batch lists as a failed
row without opening it. Links are followed to a bag (a file, a rosbag2 folder) but never
into a folder to search (they could loop).

Outputs are never searched: not the batch's own output folder (``exclude``, even when it is
an archive itself or lies inside one), and not any earlier batch's, which holds the marker
file :data:`OUTPUT_MARKER` (written by every batch in its ``-o``). Inside a marked folder the
per-bag outputs (``bags/``, whose ``bag/`` folders are rosbag2 folders too) are skipped; a
marked folder below an archive is skipped whole.
"""

from __future__ import annotations

import dataclasses
import os
import stat
from collections.abc import Sequence
from pathlib import Path

from npts_ros.bag.sources import BAG_FILE_SUFFIXES, is_rosbag2_folder
from npts_ros.errors import ParameterError


#: The file that marks a folder as a batch's output (:mod:`npts_ros.fleet.batch` writes it).
OUTPUT_MARKER = '.npts_ros-batch-output'
#: The folder of a batch output holding the per-bag replays (never searched for bags).
BAGS_FOLDER = 'bags'


@dataclasses.dataclass(frozen=True)
class FoundBag:
    """One bag of the archive: its ``path``, its unique ``name`` (a relative path) and, for
    a path named like a bag that is not one to read, the ``problem`` (one line)."""

    path: Path
    name: str
    problem: str | None = None


def find_bags(archives: Sequence[str | os.PathLike[str]], *,
              exclude: str | os.PathLike[str] | None = None) -> list[FoundBag]:
    """
    Every bag under ``archives`` (folders or bags), sorted by name.

    :param exclude: a folder never searched (the batch's output).
    :raises ParameterError: an archive does not exist, or no bag was found at all.
    """
    skip = _resolved(Path(exclude)) if exclude is not None else None
    resolved = [_resolved(Path(a)) for a in archives]
    for i, path in enumerate(resolved):
        if path in resolved[:i]:
            raise ParameterError(f'archive {archives[i]} is given twice')
    labels = _labels([Path(a) for a in archives])
    found: list[FoundBag] = []
    for archive, label in zip((Path(a) for a in archives), labels):
        if not archive.exists():
            raise ParameterError(f'archive {archive} does not exist')
        for path in _bags_in(archive, skip):
            relative = (path.name if path == archive
                        else path.relative_to(archive).as_posix())
            name = relative if len(archives) == 1 else f'{label}/{relative}'
            found.append(FoundBag(path=path, name=name, problem=not_a_bag_file(path)))
    if not found:
        where = ', '.join(str(a) for a in archives)
        raise ParameterError(f'no bag found in {where} (rosbag2 folders with metadata.yaml, '
                             f'{", ".join(BAG_FILE_SUFFIXES)} files)')
    # its folder resolved, not a link to a bag: that is a bag of its own (a duplicate)
    paths = [_resolved(bag.path.parent) / bag.path.name for bag in found]
    if len(set(paths)) != len(paths):       # an archive inside another one given
        repeated = sorted({str(p) for p in paths if paths.count(p) > 1})
        raise ParameterError(f'bag {repeated[0]} is in two of the archives given')
    return sorted(found, key=lambda bag: bag.name)


def not_a_bag_file(path: Path) -> str | None:
    """Why ``path`` (named like a bag) cannot be read as one, in one line; None if it can:
    a folder, or a regular file (a link is followed)."""
    try:
        mode = path.stat().st_mode
    except OSError as err:
        if path.is_symlink():
            target = os.readlink(path)
            return (f'{path} is a symbolic link to {target}, which '
                    + ('loops' if _loops(err) else 'does not exist') + ': skipped')
        return f'{path} cannot be read ({err.strerror}): skipped'
    if stat.S_ISDIR(mode) or stat.S_ISREG(mode):
        return None
    kind = ('a FIFO (named pipe)' if stat.S_ISFIFO(mode) else
            'a socket' if stat.S_ISSOCK(mode) else
            'a device' if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else 'not a file')
    return f'{path} is {kind}, not a regular file: skipped (it is never opened)'


def _loops(err: OSError) -> bool:
    import errno
    return err.errno == errno.ELOOP


def _resolved(path: Path) -> Path:
    """``path`` made absolute with its links resolved as far as they go (a loop stays)."""
    return Path(os.path.realpath(path))


def is_batch_output(folder: Path) -> bool:
    """Whether ``folder`` is a batch's output folder (it holds :data:`OUTPUT_MARKER`)."""
    return (folder / OUTPUT_MARKER).is_file()


def _bags_in(archive: Path, skip: Path | None) -> list[Path]:
    """The bags of one archive argument (itself, if it is a bag)."""
    if not archive.is_dir() or is_rosbag2_folder(archive):
        if archive.suffix not in BAG_FILE_SUFFIXES and not archive.is_dir():
            raise ParameterError(f'archive {archive} is neither a folder nor a bag '
                                 f'({", ".join(BAG_FILE_SUFFIXES)} file or rosbag2 folder)')
        return [archive]
    bags: list[Path] = []
    for folder, dirs, files in os.walk(archive, followlinks=False):
        here = Path(folder)
        output = is_batch_output(here) or (skip is not None and _resolved(here) == skip)
        keep = []
        for name in sorted(dirs):
            sub = here / name
            if output and name == BAGS_FOLDER:
                continue
            if (skip is not None and _resolved(sub) == skip) or is_batch_output(sub):
                continue
            if is_rosbag2_folder(sub):
                bags.append(sub)
            else:
                keep.append(name)
        dirs[:] = keep
        bags.extend(here / f for f in sorted(files) if Path(f).suffix in BAG_FILE_SUFFIXES)
    return bags


def _labels(archives: list[Path]) -> list[str]:
    """The archives' folder names, made unique with ``-2``, ``-3`` ... where they repeat."""
    labels: list[str] = []
    for archive in archives:
        base = archive.resolve().name or 'archive'
        label, n = base, 1
        while label in labels:
            n += 1
            label = f'{base}-{n}'
        labels.append(label)
    return labels
