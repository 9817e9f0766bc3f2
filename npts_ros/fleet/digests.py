"""
What decides whether a bag's earlier outputs are still valid: a file digest and a settings
digest (and the model digest the table shows).

:func:`file_digest` is **size + mtime + SHA-256 of the first and last MiB** of every file of
the bag (a bare file, or each file of a rosbag2 folder with its relative name), not a full
SHA-256. Why: a re-run must decide for every bag of a fleet archive (hundreds of hours, tens
to hundreds of GB, often on a network share) whether to redo it, and a full hash reads all of
it again, about as long as reading the bags for the replay itself; the partial digest reads
2 MiB per file. It still catches what happens to bags in practice: a bag rewritten or
re-recorded (mtime), truncated or appended (size, last MiB: an MCAP's summary and footer, a
ROS 1 bag's index, sqlite pages), or re-exported (first MiB: header, schemas). What it does
not catch is an edit in the middle of a file that keeps its size and its mtime (a deliberate
``touch -r``); that is stated in ``docs/fleet.md``. A file that cannot be read has no digest
(None): its bag is always redone. Only regular files are read (a FIFO inside a rosbag2
folder would block): a folder holding anything else has no digest either.

:func:`content_digest` is the same without the bare file's name and the mtimes: two bags
with the same bytes under two names (a copy) have the same content digest, so the batch
replays one of them and names the other a duplicate of it. The same partial hash applies:
two bags over 2 MiB that differ only in the middle, at equal size, would pass for copies
(an MCAP's or ROS 1 bag's index at the end, which lists every chunk, makes that unlikely
for real recordings).

:func:`settings_digest` hashes every setting the replay used (:meth:`Settings.values`, the
params file with the command line's overrides: model, input stage, mounting, PSD, metrics),
the batch options that change the per-bag outputs (floor IMU topic, plots) and the package
version, as canonical JSON; :func:`model_digest` the model parameters alone (SI values).
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
from collections.abc import Mapping
from pathlib import Path

import npts_ros
from npts_ros.config import Settings
from npts_ros.physics.params import NptsParameters

#: Bytes hashed at each end of a file.
END_BYTES = 1 << 20
#: Prefix naming the method in the digest string (a changed method never matches).
FILE_METHOD = 'size-mtime-sha256-1MiB-ends'


#: Prefix of the content digest.
CONTENT_METHOD = 'size-sha256-1MiB-ends'


def file_digest(path: str | os.PathLike[str]) -> str | None:
    """The digest of the bag at ``path`` (module docstring); None if it cannot be read."""
    found = _digest(Path(path), stamps=True)
    return None if found is None else f'{FILE_METHOD}:{found}'


def content_digest(path: str | os.PathLike[str]) -> str | None:
    """The digest of the bag's bytes alone (module docstring); None if it cannot be read."""
    found = _digest(Path(path), stamps=False)
    return None if found is None else f'{CONTENT_METHOD}:{found}'


def _digest(path: Path, *, stamps: bool) -> str | None:
    h = hashlib.sha256()
    try:
        if path.is_dir():
            entries = sorted(p for p in path.rglob('*') if not p.is_dir())
            if any(not stat.S_ISREG(p.stat().st_mode) for p in entries):
                return None             # a FIFO or device would block, a broken link fail
            files = entries
        else:
            files = [path] if stat.S_ISREG(path.stat().st_mode) else []
        if not files:
            return None
        for file in files:
            st = file.stat()
            name = (('' if not stamps else file.name) if file == path
                    else file.relative_to(path).as_posix())
            stamp = st.st_mtime_ns if stamps else ''
            h.update(f'{name}\0{st.st_size}\0{stamp}\0'.encode())
            with file.open('rb') as stream:
                h.update(stream.read(END_BYTES))
                if st.st_size > END_BYTES:
                    stream.seek(max(st.st_size - END_BYTES, END_BYTES))
                    h.update(stream.read(END_BYTES))
    except OSError:
        return None
    return h.hexdigest()


def settings_digest(settings: Settings, options: Mapping[str, object]) -> str:
    """SHA-256 of the settings used, the output options and the package version."""
    document = {'settings': dict(settings.values()), 'options': dict(options),
                'npts_ros': npts_ros.__version__}
    return 'sha256:' + _sha256_json(document)


def model_digest(params: NptsParameters) -> str:
    """SHA-256 of the model parameters (Tables I and III, SI), first 16 hex digits."""
    return 'sha256:' + _sha256_json(params.as_dict())[:16]


def _sha256_json(document: object) -> str:
    text = json.dumps(document, sort_keys=True, separators=(',', ':'), allow_nan=True,
                      default=str)
    return hashlib.sha256(text.encode()).hexdigest()
