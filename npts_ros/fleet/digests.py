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
(None): its bag is always redone.

:func:`settings_digest` hashes every setting the replay used (:meth:`Settings.values`, the
params file with the command line's overrides: model, input stage, mounting, PSD, metrics),
the batch options that change the per-bag outputs (floor IMU topic, plots) and the package
version, as canonical JSON; :func:`model_digest` the model parameters alone (SI values).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path

import npts_ros
from npts_ros.config import Settings
from npts_ros.physics.params import NptsParameters

#: Bytes hashed at each end of a file.
END_BYTES = 1 << 20
#: Prefix naming the method in the digest string (a changed method never matches).
FILE_METHOD = 'size-mtime-sha256-1MiB-ends'


def file_digest(path: str | os.PathLike[str]) -> str | None:
    """The digest of the bag at ``path`` (module docstring); None if it cannot be read."""
    path = Path(path)
    h = hashlib.sha256()
    try:
        files = ([path] if path.is_file()
                 else sorted(p for p in path.rglob('*') if p.is_file()))
        if not files:
            return None
        for file in files:
            st = file.stat()
            name = file.name if file == path else file.relative_to(path).as_posix()
            h.update(f'{name}\0{st.st_size}\0{st.st_mtime_ns}\0'.encode())
            with file.open('rb') as stream:
                h.update(stream.read(END_BYTES))
                if st.st_size > END_BYTES:
                    stream.seek(max(st.st_size - END_BYTES, END_BYTES))
                    h.update(stream.read(END_BYTES))
    except OSError:
        return None
    return f'{FILE_METHOD}:{h.hexdigest()}'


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
