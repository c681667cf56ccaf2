"""rosbag2 reading and writing with rosbags (no ROS needed), MCAP or sqlite3.

Messages are typed by :func:`theodolite_comp.io.interfaces.typestore`, the same
.msg text rclpy was built from. Writing goes to a temporary directory beside
the target and is renamed into place only when the bag closes cleanly, so an
error never leaves a half-written bag under the requested name. Bags are
written as ``ros2 bag record`` writes them (:mod:`.rosbag2_conventions`: fully
qualified topic names, offered QoS, type hashes, ``ros_distro``, MCAP by the
mcap library); topic names are matched with or without the leading slash.
"""

from __future__ import annotations

import copy
import os
import shutil
import signal
import sqlite3
import struct
import tempfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosbags.rosbag2 import ReaderError, StoragePlugin, WriterError
from rosbags.rosbag2.reader import DirectoryReader
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from theodolite_comp.bounded_yaml import not_a_regular_file
from theodolite_comp.errors import BagError, OutputError
from theodolite_comp.io.cdr_layout import CdrLayout, cdr_layout
from theodolite_comp.io.interfaces import typestore
from theodolite_comp.io.mcap_chunks import mcap_batches
from theodolite_comp.io.mcap_storage import Attachment, McapStorage
from theodolite_comp.io.packed_records import PackedRecords
from theodolite_comp.io.rosbag2_conventions import RECORDED_QOS, fully_qualified
from theodolite_comp.io.rosbag2_writer import Rosbag2Writer

#: What rosbags raises on a damaged bag, opening or reading (turned into BagError).
READ_ERRORS: tuple[type[BaseException], ...] = (
    AnyReaderError,
    ReaderError,
    OSError,
    ValueError,
    IndexError,
    KeyError,
    OverflowError,  # a garbled record length in an MCAP chunk
    struct.error,
    sqlite3.Error,
    SerdeError,
)

#: Whether :meth:`BagReader.record_batches` reads indexed MCAP itself (False: always rosbags).
FAST_READING = True

Storage = Literal["mcap", "sqlite3"]
#: The signals a command is interrupted by (cli.py: both raise, so clean-ups run).
_INTERRUPTS = frozenset({signal.SIGINT, signal.SIGTERM})
_PLUGINS: dict[str, StoragePlugin] = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}


def check_new_path(path: Path | str, what: str = "output") -> Path:
    """A path where a new file or directory can be made: checked before any work is done.

    Refused: anything there already, a dangling symbolic link included; a
    parent that is not a directory; a directory that is not writable (the
    nearest one that exists, since missing parents are created).

    Raises:
        BagError: saying which of these, and where.
    """
    p = Path(path)
    if p.is_symlink() and not p.exists():
        msg = f"{what} {p} is a dangling symbolic link (to {os.readlink(p)}); choose a new path"
        raise BagError(msg)
    if p.exists():
        msg = f"{what} {p} exists already; choose a new output path"
        raise BagError(msg)
    if not p.name or p.name in {".", ".."}:
        msg = f"{what} {p}: expected a new name"
        raise BagError(msg)
    parent = p.absolute().parent
    while not parent.exists() and not parent.is_symlink() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        msg = f"{what} {p}: {parent} is not a directory"
        raise BagError(msg)
    try:  # a real attempt: permission bits say nothing for root or a read-only mount
        os.rmdir(tempfile.mkdtemp(prefix=f".{p.name}.probe-", dir=parent))
    except OSError as err:
        msg = f"{what} {p}: cannot write in {parent} ({err.strerror or err})"
        raise BagError(msg) from None
    return p


class BagWriter:
    """Write a new rosbag2; use as a context manager.

    Args:
        path: The bag directory to create; must not exist.
        storage: "mcap" (default) or "sqlite3".

    Raises:
        BagError: The path exists, or the storage is unknown.
    """

    def __init__(self, path: Path | str, storage: Storage = "mcap") -> None:
        self.path = Path(path)
        if storage not in _PLUGINS:
            msg = f"unknown bag storage {storage!r}; expected 'mcap' or 'sqlite3'"
            raise BagError(msg)
        check_new_path(self.path, "bag")
        self.storage = storage
        self._store = typestore()
        self._tmpdir: Path | None = None
        self._writer: Rosbag2Writer | None = None
        # By the name given and by its fully qualified form (one connection for both).
        self._connections: dict[str, Connection] = {}

    def __enter__(self) -> BagWriter:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # Ctrl-C or SIGTERM held until the staging directory is known to the clean-up below
        # (a signal between its creation and the `try` left it behind).
        held = signal.pthread_sigmask(signal.SIG_BLOCK, _INTERRUPTS)
        try:
            self._tmpdir = Path(
                tempfile.mkdtemp(prefix=f".{self.path.name}.", dir=self.path.parent)
            )
        except BaseException:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
            raise
        try:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)  # one held is raised here
            self._writer = Rosbag2Writer(
                self._tmpdir / self.path.name, version=9, storage_plugin=_PLUGINS[self.storage]
            )
            self._writer.open()
        except (OSError, sqlite3.Error) as err:  # a disk full: no fault of the input
            shutil.rmtree(self._tmpdir, ignore_errors=True)
            msg = f"could not start writing {self.path}: {err}"
            raise OutputError(msg) from err
        except BaseException:  # Ctrl-C, SIGTERM: __exit__ will not run, so clean up here
            shutil.rmtree(self._tmpdir, ignore_errors=True)
            raise
        return self

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic (fully qualified names)."""
        if self._writer is None:
            return {}
        return {c.topic: self._writer.counts[c.id] for c in self._writer.connections}

    def _open_writer(self) -> Rosbag2Writer:
        if self._writer is None or self._tmpdir is None:
            msg = "BagWriter used outside its `with` block"
            raise BagError(msg)
        return self._writer

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Declare a topic (done implicitly by :meth:`write`; explicit for empty topics).

        The bag records it fully qualified (``theodolite/compensated`` is
        ``/theodolite/compensated``), offered with :data:`RECORDED_QOS`.
        """
        self._connection(topic, msgtype)

    def _connection(self, topic: str, msgtype: str) -> Connection:
        writer = self._open_writer()
        if topic not in self._connections:
            name = fully_qualified(topic)
            if name not in self._connections:
                self._connections[name] = writer.add_connection(
                    name, msgtype, typestore=self._store, offered_qos_profiles=[RECORDED_QOS]
                )
            self._connections[topic] = self._connections[name]
        return self._connections[topic]

    def write(self, topic: str, msgtype: str, timestamp_ns: int, message: object) -> None:
        """Serialize `message` (a rosbags message of `msgtype`) and append it to `topic`."""
        conn = self._connections.get(topic) or self._connection(topic, msgtype)
        assert self._writer is not None
        self._writer.write(conn, int(timestamp_ns), self._store.serialize_cdr(message, msgtype))

    def write_raw(self, topic: str, msgtype: str, timestamp_ns: int, data: bytes) -> None:
        """Append already serialized CDR bytes."""
        conn = self._connections.get(topic) or self._connection(topic, msgtype)
        assert self._writer is not None
        self._writer.write(conn, int(timestamp_ns), data)

    def set_custom_data(self, key: str, value: str) -> None:
        """A ``custom_data`` entry of the bag's metadata (metadata.yaml and inside the file)."""
        self._open_writer().set_custom_data(key, value)

    def attach(self, attachment: Attachment) -> None:
        """Carry a file inside the bag (MCAP only: an Attachment record)."""
        self._mcap_storage("attachments").attach(attachment)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """An MCAP metadata record of string pairs (MCAP only)."""
        self._mcap_storage("metadata records").add_metadata(name, data)

    def _mcap_storage(self, what: str) -> McapStorage:
        storage: object = self._open_writer().storage
        if not isinstance(storage, McapStorage):
            msg = f"{self.path}: {what} need the MCAP storage, not {self.storage}"
            raise BagError(msg)
        return storage

    def write_raw_many(
        self, topic: str, msgtype: str, timestamps_ns: Iterable[int], records: Iterable[bytes]
    ) -> None:
        """Append already serialized CDR records, one per timestamp, in order (in one call)."""
        conn = self._connections.get(topic) or self._connection(topic, msgtype)
        assert self._writer is not None
        self._writer.write_many(conn, [int(t) for t in timestamps_ns], list(records))

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        assert self._tmpdir is not None and self._writer is not None
        try:
            if exc_type is None:
                self._writer.close()
                (self._tmpdir / self.path.name).rename(self.path)
        except (OSError, sqlite3.Error) as err:  # a disk full: no fault of the input
            msg = f"could not finish writing {self.path}: {err}"
            raise OutputError(msg) from err
        except WriterError as err:
            msg = f"could not finish writing {self.path}: {err}"
            raise BagError(msg) from err
        finally:
            shutil.rmtree(self._tmpdir, ignore_errors=True)
        if isinstance(exc, sqlite3.Error):  # (the sqlite3 storage's writes, a disk full)
            msg = f"could not write {self.path}: {exc}"
            raise OutputError(msg) from exc


class _Rosbag2Directory(AnyReader):
    """AnyReader for a rosbag2 directory whatever its name.

    AnyReader (rosbags 0.11) takes every path ending in '.bag' for a ROS 1 bag,
    so a rosbag2 directory named like `mission.bag` would not open. The
    attributes set here are AnyReader.__init__'s for one rosbag2 path.
    """

    def __init__(self, path: Path, default_typestore: Typestore) -> None:
        self.paths = [path]
        self.is2 = True
        self.stack = None
        self.connections = []
        self.default_typestore = default_typestore
        self.typestore = get_typestore(Stores.EMPTY)
        try:
            self.readers = [Rosbag2Reader(path)]
        except ReaderError as err:
            raise AnyReaderError(*err.args) from None


@dataclass(frozen=True)
class BagMessage:
    """One deserialized message of a bag."""

    topic: str
    msgtype: str
    timestamp_ns: int
    message: Any


#: The largest metadata.yaml read (a bag of a thousand storage files and topics has ~1 MB).
MAX_METADATA_BYTES = 16 * 1024 * 1024


def check_bag_files(path: Path) -> None:
    """Refuse a bag whose files would block or never end on reading, before one is opened.

    A bag directory's metadata.yaml must be a regular file of at most
    `MAX_METADATA_BYTES`, and every other entry a regular file or a directory
    (a storage file that is a FIFO blocked the reader; metadata.yaml linked
    to /dev/zero raised MemoryError); a bare storage file must be a regular file.

    Raises:
        BagError: naming the file and what it is.
    """
    if not path.is_dir():
        refusal = not_a_regular_file(path, "bag")
    else:
        metadata = path / "metadata.yaml"
        refusal = not_a_regular_file(metadata, f"bag {path}:", MAX_METADATA_BYTES)
        for entry in sorted(path.iterdir()):
            if refusal is None and not entry.is_dir():
                refusal = not_a_regular_file(entry, f"bag {path}:")
    if refusal is not None:
        raise BagError(refusal)


class BagReader:
    """Read a rosbag2 (MCAP or sqlite3) with this package's types; a context manager.

    Raises:
        BagError: The path is missing, not a bag, truncated or corrupt.
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        if not self.path.exists():
            msg = f"bag {self.path} does not exist"
            raise BagError(msg)
        self._reader: AnyReader | None = None

    def __enter__(self) -> BagReader:
        check_bag_files(self.path)
        try:
            if self.path.is_dir():
                self._reader = _Rosbag2Directory(self.path, typestore())
            else:
                self._reader = AnyReader([self.path], default_typestore=typestore())
            self._reader.open()
        except READ_ERRORS as err:
            msg = f"cannot read bag {self.path}: {err}"
            raise BagError(msg) from err
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._reader is not None:
            self._reader.close()

    @property
    def reader(self) -> AnyReader:
        if self._reader is None:
            msg = "BagReader used outside its `with` block"
            raise BagError(msg)
        return self._reader

    def topics(self) -> dict[str, tuple[str, int]]:
        """Topic name → (message type, message count)."""
        out: dict[str, tuple[str, int]] = {}
        for conn in self.reader.connections:
            _, count = out.get(conn.topic, (conn.msgtype, 0))
            out[conn.topic] = (conn.msgtype, count + conn.msgcount)
        return out

    def require_topics(self, topics: Iterable[str]) -> None:
        """Raise BagError naming every wanted topic the bag lacks."""
        present = {fully_qualified(t) for t in self.topics()}
        missing = [t for t in topics if fully_qualified(t) not in present]
        if missing:
            msg = (
                f"bag {self.path} lacks topic(s) {', '.join(missing)}; it has: "
                f"{', '.join(sorted(present)) or 'none'}"
            )
            raise BagError(msg)

    def deserializer(self) -> Callable[[bytes, str], Any]:
        """``deserialize(raw, msgtype)`` with the typestore AnyReader built from the bag.

        For tight loops; it raises one of `READ_ERRORS` on bad data.
        """
        reader = self.reader
        return reader.typestore.deserialize_cdr if reader.is2 else reader.deserialize

    def cdr_layout(self, msgtype: str) -> CdrLayout | None:
        """The CDR layout of `msgtype` as the bag defines it (None: not CDR, or no layout).

        The bag's own definitions, not this package's: they are what its bytes were written in.
        """
        reader = self.reader
        if not reader.is2:  # ROS 1 messages are not CDR
            return None
        try:
            return cdr_layout(reader.typestore, msgtype)
        except KeyError:
            return None

    def connection_messages(
        self, topics: Iterable[str] | None = None
    ) -> Iterator[tuple[Connection, int, bytes]]:
        """(connection, timestamp_ns, CDR bytes) in time order; storage errors are BagError."""
        return self._raw(topics)

    def record_batches(
        self, topics: Iterable[str], min_records: int
    ) -> Iterator[dict[str, PackedRecords]] | None:
        """The raw records of `topics` in batches (topic -> records), read chunk by chunk.

        The same records in the same order as :meth:`connection_messages`, at
        least `min_records` per batch, for an indexed MCAP bag
        (:mod:`.mcap_chunks`); None for any other bag, to be read with
        :meth:`connection_messages`. Iterating raises one of `READ_ERRORS` on
        a damaged chunk.
        """
        conns = self._connections(topics)
        readers = self.reader.readers
        if not FAST_READING or not conns or len(readers) != 1 or not self.reader.is2:
            return None
        if self.storage_files() > 1:
            return None  # read with file_messages, which says where each one is from
        return mcap_batches(readers[0], conns, min_records)

    def _directory(self) -> DirectoryReader | None:
        """The rosbag2 directory reader of the bag (None: a bare storage file)."""
        readers = self.reader.readers
        storage = getattr(readers[0], "storage", None) if len(readers) == 1 else None
        return storage if isinstance(storage, DirectoryReader) else None

    def storage_files(self) -> int:
        """How many storage files (.mcap, .db3) hold the bag's messages."""
        directory = self._directory()
        return len(directory.storages) if directory is not None else len(self.reader.readers)

    def file_messages(
        self, topics: Iterable[str] | None = None
    ) -> Iterator[tuple[int, Connection, int, bytes]]:
        """(storage file number, connection, timestamp_ns, CDR bytes): `connection_messages`
        in the same order (file by file, as rosbags reads a directory), with the file
        each message is in."""
        directory = self._directory()
        conns = self._connections(topics)
        if directory is None or len(directory.storages) < 2 or not conns:
            for conn, timestamp, raw in self._raw(topics):
                yield 0, conn, timestamp, raw
            return
        for k, storage in enumerate(directory.storages):
            # rosbags' own matching of connections to each file's channels, one file at a time.
            one = copy.copy(directory)
            one.storages = [storage]
            try:
                for conn, timestamp, raw in one.messages(conns):
                    yield k, conn, timestamp, raw
            except READ_ERRORS as err:
                msg = f"bag {self.path} is corrupt or truncated: {err}"
                raise BagError(msg) from err

    def _connections(self, topics: Iterable[str] | None) -> list[Connection]:
        """The connections of `topics` (names with or without the leading slash), or all."""
        wanted = None if topics is None else {fully_qualified(t) for t in topics}
        return [
            c
            for c in self.reader.connections
            if wanted is None or fully_qualified(c.topic) in wanted
        ]

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Deserialized messages in time order, of the given topics (all by default)."""
        for conn, timestamp, raw in self._raw(topics):
            try:
                message = self.reader.deserialize(raw, conn.msgtype)
            except READ_ERRORS as err:
                msg = f"bag {self.path} is corrupt or truncated: {err}"
                raise BagError(msg) from err
            yield BagMessage(conn.topic, conn.msgtype, timestamp, message)

    def topic_messages(self, topics: Iterable[str]) -> Iterator[tuple[str, Any]]:
        """(topic, deserialized message) in time order: `messages` without the wrapper."""
        deserialize = self.deserializer()
        try:
            for conn, _, raw in self._raw(topics):
                yield conn.topic, deserialize(raw, conn.msgtype)
        except READ_ERRORS as err:
            msg = f"bag {self.path} is corrupt or truncated: {err}"
            raise BagError(msg) from err

    def raw_messages(
        self, topics: Iterable[str] | None = None
    ) -> Iterator[tuple[str, str, int, bytes]]:
        """(topic, msgtype, timestamp_ns, CDR bytes) in time order, without deserializing."""
        for conn, timestamp, raw in self._raw(topics):
            yield conn.topic, conn.msgtype, timestamp, bytes(raw)

    def _raw(self, topics: Iterable[str] | None) -> Iterator[tuple[Connection, int, bytes]]:
        conns = self._connections(topics)
        if not conns:
            # AnyReader reads every topic when given no connection: none wanted is none read.
            return
        readers = self.reader.readers
        # One rosbag2 reader: read it directly (AnyReader would merge its one stream by time).
        source = readers[0] if len(readers) == 1 else self.reader
        try:
            yield from source.messages(connections=conns)
        except READ_ERRORS as err:
            msg = f"bag {self.path} is corrupt or truncated: {err}"
            raise BagError(msg) from err
