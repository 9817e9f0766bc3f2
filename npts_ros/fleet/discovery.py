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
is prefixed by its archive's folder name (``archive-2`` etc. when those repeat). The batch's
output folder is never searched, even when it lies inside an archive (its per-bag ``bag/``
folders are rosbag2 folders too).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path

from npts_ros.bag.sources import BAG_FILE_SUFFIXES, is_rosbag2_folder
from npts_ros.errors import ParameterError


@dataclasses.dataclass(frozen=True)
class FoundBag:
    """One bag of the archive: its ``path`` and its unique ``name`` (a relative path)."""

    path: Path
    name: str


def find_bags(archives: Sequence[str | os.PathLike[str]], *,
              exclude: str | os.PathLike[str] | None = None) -> list[FoundBag]:
    """
    Every bag under ``archives`` (folders or bags), sorted by name.

    :param exclude: a folder never searched (the batch's output).
    :raises ParameterError: an archive does not exist, or no bag was found at all.
    """
    skip = Path(exclude).resolve() if exclude is not None else None
    resolved = [Path(a).resolve() for a in archives]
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
            found.append(FoundBag(path=path, name=name))
    if not found:
        where = ', '.join(str(a) for a in archives)
        raise ParameterError(f'no bag found in {where} (rosbag2 folders with metadata.yaml, '
                             f'{", ".join(BAG_FILE_SUFFIXES)} files)')
    paths = [bag.path.resolve() for bag in found]
    if len(set(paths)) != len(paths):       # an archive inside another one given
        repeated = sorted({str(p) for p in paths if paths.count(p) > 1})
        raise ParameterError(f'bag {repeated[0]} is in two of the archives given')
    return sorted(found, key=lambda bag: bag.name)


def _bags_in(archive: Path, skip: Path | None) -> list[Path]:
    """The bags of one archive argument (itself, if it is a bag)."""
    if archive.is_file() or is_rosbag2_folder(archive):
        if archive.is_file() and archive.suffix not in BAG_FILE_SUFFIXES:
            raise ParameterError(f'archive {archive} is neither a folder nor a bag '
                                 f'({", ".join(BAG_FILE_SUFFIXES)} file or rosbag2 folder)')
        return [archive]
    bags: list[Path] = []
    for folder, dirs, files in os.walk(archive, followlinks=False):
        here = Path(folder)
        keep = []
        for name in sorted(dirs):
            sub = here / name
            if skip is not None and sub.resolve() == skip:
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
