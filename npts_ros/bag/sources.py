"""Opening a bag: rosbags first, then the fallbacks that read what rosbags refuses.

:func:`open_source` takes a rosbag2 folder (with ``metadata.yaml``, or with one storage file
left by an interrupted recording), a bare ``.mcap`` or ``.db3`` file, or a ROS 1 ``.bag`` and
returns an :class:`OpenedBag`: the message source and what opening it learnt. In order:

1. :class:`rosbags.highlevel.AnyReader`, with the typestore built from the definitions stored
   in the bag (ROS 2 Jazzy types when it has none; ROS 1 messages come out with ROS 2 type
   names, as AnyReader gives them);
2. a rosbag2 whose types AnyReader rejects (one bad custom definition fails it whole) is
   opened with the rosbags rosbag2 reader and every definition that parses;
3. a truncated or corrupted MCAP that rosbags cannot open is read record by record with the
   ``mcap`` library up to the damage, which ends the stream with
   :class:`~npts_ros.bag.errors.BagDamagedError`.

A damaged sqlite3 or ROS 1 file that rosbags cannot open gives a one-line
:class:`~npts_ros.bag.errors.BagFormatError` (neither can be read past a broken index).
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Collection, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol

from mcap.exceptions import EndOfFile
from mcap.records import Channel, Chunk, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.highlevel import AnyReader
from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    MessageDefinition,
    MessageDefinitionFormat,
)
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosbags.rosbag2.metadata import parse_qos
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader
from rosbags.typesys import (
    Stores,
    get_types_from_idl,
    get_types_from_msg,
    get_typestore,
)
from rosbags.typesys.store import Typestore

from npts_ros.bag.errors import (
    BagDamagedError,
    BagFormatError,
    BagNotFoundError,
    describe,
    one_line,
)

__all__ = [
    'BAG_FILE_SUFFIXES',
    'BagSource',
    'OpenedBag',
    'Storage',
    'jazzy_typestore',
    'is_rosbag2_folder',
    'open_source',
]

Storage = Literal['mcap', 'sqlite3', 'rosbag1']

_MCAP_MAGIC = b'\x89MCAP0\r\n'
_STORAGE_SUFFIXES = ('.mcap', '.db3')
#: File endings of a bag given as one file (rosbag2 storage files, ROS 1 bags).
BAG_FILE_SUFFIXES = (*_STORAGE_SUFFIXES, '.bag')
_JAZZY: list[Typestore] = []


def jazzy_typestore() -> Typestore:
    """The ROS 2 Jazzy typestore (built once): the default types of bags without their own."""
    if not _JAZZY:
        _JAZZY.append(get_typestore(Stores.ROS2_JAZZY))
    return _JAZZY[0]


class BagSource(Protocol):
    """What a reader needs of an opened bag; AnyReader has it, the fallbacks mimic it.

    Also what rosbags' converters take as their source (``is2``, ``typestore``).
    """

    is2: bool
    typestore: Typestore
    connections: list[Connection]

    def messages(
        self, connections: Collection[Connection] = (),
    ) -> Iterator[tuple[Connection, int, bytes]]: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class OpenedBag:
    """A bag opened by :func:`open_source`: its messages and what opening it learnt.

    :param source: the messages (close it when done).
    :param storage: ``'mcap'``, ``'sqlite3'`` or ``'rosbag1'``.
    :param ros_distro: as recorded in rosbag2 metadata (None if unknown).
    :param start_ns: bag receive time of the first message, ns (meaningless without one).
    :param end_ns: bag receive time of the last message, ns (meaningless without one).
    :param damage: set when the bag can only be read up to a damage (MCAP salvage).
    :param notes: how the bag was read when it needed a fallback (one line each).
    """

    source: BagSource
    storage: Storage
    ros_distro: str | None
    start_ns: int
    end_ns: int
    damage: str | None
    notes: tuple[str, ...]


def _typestore_for(
    connections: Sequence[Connection], default: Typestore,
) -> tuple[Typestore, list[str]]:
    """Typestore with the default's types plus every bag definition rosbags can parse."""
    typs = dict(default.fielddefs)
    problems = []
    for msgtype, msgdef in {(c.msgtype, c.msgdef) for c in connections}:
        try:
            if msgdef.format == MessageDefinitionFormat.MSG:
                typs.update(get_types_from_msg(msgdef.data, msgtype))
            elif msgdef.format == MessageDefinitionFormat.IDL:
                sep = '=' * 80 + '\n'
                for part in msgdef.data.split(sep)[1:] or [msgdef.data]:
                    typs.update(get_types_from_idl(part.split('\n', 1)[-1]))
        except Exception as exc:  # noqa: BLE001 - any parse failure only loses that type
            problems.append(f'{msgtype} ({one_line(str(exc))})')
    store = get_typestore(Stores.EMPTY)
    store.register(typs)
    return store, problems


class _LenientRosbag2:
    """A rosbag2 opened without AnyReader's all-or-nothing type checks."""

    is2 = True

    def __init__(self, target: Path, default: Typestore) -> None:
        self.reader = Rosbag2Reader(target)
        self.reader.open()
        self.connections = self.reader.connections
        self.typestore, self.type_problems = _typestore_for(self.connections, default)

    def messages(
        self, connections: Collection[Connection] = (),
    ) -> Iterator[tuple[Connection, int, bytes]]:
        return self.reader.messages(connections)

    def close(self) -> None:
        self.reader.close()


class _McapSalvage:
    """The intact records of a damaged MCAP file, read in file order with the mcap library."""

    is2 = True

    def __init__(self, path: Path, default: Typestore) -> None:
        self.path = path
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        counts: dict[int, int] = defaultdict(int)
        self.start_time, self.end_time = 2**63 - 1, 0
        self.damage: str | None = None
        try:
            for channel_id, log_time, _ in self._scan():
                counts[channel_id] += 1
                self.start_time = min(self.start_time, log_time)
                self.end_time = max(self.end_time, log_time)
        except BagDamagedError as exc:
            self.damage = exc.reason
        self.message_count = sum(counts.values())
        self.connections = [
            Connection(
                id=cid,
                topic=ch.topic,
                msgtype=schema.name if (schema := self._schemas.get(ch.schema_id)) else '',
                msgdef=MessageDefinition(
                    MessageDefinitionFormat.IDL if schema and 'idl' in schema.encoding
                    else MessageDefinitionFormat.MSG if schema else MessageDefinitionFormat.NONE,
                    schema.data.decode(errors='replace') if schema else '',
                ),
                digest='',
                msgcount=counts.get(cid, 0),
                ext=ConnectionExtRosbag2(
                    ch.message_encoding, parse_qos(ch.metadata.get('offered_qos_profiles', '')),
                ),
                owner=self,
            )
            for cid, ch in sorted(self._channels.items())
        ]
        self.typestore, self.type_problems = _typestore_for(self.connections, default)

    def _note(self, record: object) -> Message | None:
        if isinstance(record, Schema):
            self._schemas[record.id] = record
        elif isinstance(record, Channel):
            self._channels[record.id] = record
        elif isinstance(record, Message):
            return record
        return None

    def _scan(self) -> Iterator[tuple[int, int, bytes]]:
        """Yield (channel id, log time, data) up to the damage, then raise BagDamagedError."""
        size = self.path.stat().st_size
        try:
            with self.path.open('rb') as stream:
                for record in StreamReader(stream, emit_chunks=True,
                                           record_size_limit=size).records:
                    if isinstance(record, Chunk):
                        if not record.compression and len(record.data) != record.uncompressed_size:
                            raise EndOfFile
                        inner = [self._note(r) for r in breakup_chunk(record, validate_crc=True)]
                        messages = sorted((m for m in inner if m), key=lambda m: m.log_time)
                    else:
                        messages = [m] if (m := self._note(record)) else []
                    for message in messages:
                        yield message.channel_id, message.log_time, message.data
                    if isinstance(record, Footer):
                        return
        except EndOfFile:
            reason = f'file ends inside a record at {size} bytes (truncated)'
            raise BagDamagedError(self.path, reason) from None
        except Exception as exc:  # noqa: BLE001 - mcap, zstd, lz4, struct errors on bad bytes
            reason = f'unreadable record ({describe(exc)})'
            raise BagDamagedError(self.path, reason) from None

    def messages(
        self, connections: Collection[Connection] = (),
    ) -> Iterator[tuple[Connection, int, bytes]]:
        wanted = {c.id: c for c in connections or self.connections}
        for channel_id, log_time, data in self._scan():
            if (conn := wanted.get(channel_id)) is not None:
                yield conn, log_time, data

    def close(self) -> None:
        """Nothing stays open between scans."""


def is_rosbag2_folder(path: Path) -> bool:
    """A rosbag2 folder: a folder holding ``metadata.yaml`` (what :func:`open_source` opens)."""
    return path.is_dir() and (path / 'metadata.yaml').exists()


def _storage_target(path: Path, notes: list[str]) -> Path:
    """The path rosbags should open: the folder, or its single storage file."""
    if path.is_dir():
        if is_rosbag2_folder(path):
            return path
        files = sorted(p for p in path.iterdir() if p.suffix in _STORAGE_SUFFIXES)
        if len(files) == 1:
            notes.append(f'no metadata.yaml (recording interrupted?): read {files[0].name}')
            return files[0]
        found = ', '.join(p.name for p in files) or 'none'
        msg = (
            f'not a bag: {path} has no metadata.yaml and not exactly one .mcap/.db3 file '
            f'(found: {found})'
        )
        raise BagFormatError(msg)
    if path.suffix in BAG_FILE_SUFFIXES:
        return path
    msg = (
        f'not a bag: {path} (expected a rosbag2 folder with metadata.yaml, an .mcap or .db3 '
        f'file, or a ROS 1 .bag file)'
    )
    raise BagFormatError(msg)


def _refuse_special_files(target: Path) -> None:
    """Only regular files are read: a FIFO or device named like a bag (or in a rosbag2
    folder) would block the reader forever, a link loop fail deep inside it.

    :raises BagFormatError: one of them, named.
    """
    import stat

    for file in ([target] if not target.is_dir() else sorted(target.iterdir())):
        try:
            mode = file.stat().st_mode
        except OSError as err:
            msg = f'not a bag: {file} cannot be read ({err.strerror})'
            raise BagFormatError(msg) from None
        if not (stat.S_ISREG(mode) or (stat.S_ISDIR(mode) and file != target)):
            kind = 'a FIFO (named pipe)' if stat.S_ISFIFO(mode) else 'a device or socket'
            msg = f'not a bag: {file} is {kind}, not a regular file (never opened)'
            raise BagFormatError(msg)


def _single_mcap(target: Path) -> Path | None:
    """The one MCAP file behind target, if it starts with the MCAP magic."""
    files = [target] if target.is_file() else sorted(target.glob('*.mcap'))
    if len(files) != 1 or files[0].suffix != '.mcap':
        return None
    try:
        with files[0].open('rb') as stream:
            return files[0] if stream.read(8) == _MCAP_MAGIC else None
    except OSError:
        return None


def _storage_name(reader: Any) -> Storage:
    """Storage of a rosbags rosbag2 reader (a rosbag2 folder holds one kind of file)."""
    storage = reader.storage
    storage = getattr(storage, 'storages', [storage])[0]
    return 'sqlite3' if isinstance(storage, Sqlite3Reader) else 'mcap'


def _open(path: Path, typestore: Typestore, notes: list[str]) -> BagSource:
    """Open with AnyReader; fall back to lenient types, then to MCAP salvage."""
    if not path.exists():
        msg = f'bag not found: {path} does not exist'
        if path.is_symlink():
            msg = (f'bag not found: {path} is a symbolic link (to {os.readlink(path)}) that '
                   'loops or points nowhere')
        raise BagNotFoundError(msg)
    target = _storage_target(path, notes)
    _refuse_special_files(target)
    try:
        reader = AnyReader([target], default_typestore=typestore)
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises several types on bad files
        problem = describe(exc)
    else:
        return reader
    if target.suffix != '.bag':
        try:
            lenient = _LenientRosbag2(target, typestore)
        except Exception:  # noqa: BLE001 - the storage itself is unreadable: try salvage
            pass
        else:
            skipped = '; '.join(lenient.type_problems) or 'none'
            notes.append(f'rosbags rejected the types ({problem}); unparsed types: {skipped}')
            return lenient
        if (mcap := _single_mcap(target)) is not None:
            salvage = _McapSalvage(mcap, typestore)
            if not salvage.message_count:
                raise BagDamagedError(path, salvage.damage or problem)
            notes.append(f'rosbags cannot open it ({problem}); read up to the damage')
            if salvage.damage is None:
                salvage.damage = problem
            return salvage
    msg = f'cannot read bag {path}: {problem}'
    raise BagFormatError(msg)


def open_source(path: Path, typestore: Typestore | None = None) -> OpenedBag:
    """Open the bag at ``path`` (see the module docstring).

    :param typestore: types for bags that store no definitions (default ROS 2 Jazzy).
    :raises BagError: the path is missing, not a bag, or unreadable (one-line message).
    """
    notes: list[str] = []
    source = _open(path, typestore or jazzy_typestore(), notes)
    damage = None
    if isinstance(source, AnyReader):
        first, after = source.start_time, source.end_time
        reader: Any = source.readers[0]
        distro = reader.ros_distro if source.is2 else None
        storage: Storage = _storage_name(reader) if source.is2 else 'rosbag1'
    elif isinstance(source, _LenientRosbag2):
        first, after = source.reader.start_time, source.reader.end_time
        distro, storage = source.reader.ros_distro, _storage_name(source.reader)
    else:
        assert isinstance(source, _McapSalvage)
        first, after, distro, storage = source.start_time, source.end_time + 1, None, 'mcap'
        damage = source.damage
    return OpenedBag(
        source=source, storage=storage, ros_distro=distro, start_ns=first, end_ns=after - 1,
        damage=damage, notes=tuple(notes),
    )
