"""rosbags' rosbag2 Writer, writing what ros2 bag record writes (:mod:`.rosbag2_conventions`)."""

from __future__ import annotations

import sqlite3
from collections.abc import Mapping, Sequence
from itertools import repeat
from pathlib import Path
from types import MappingProxyType

from rosbags.interfaces import Connection
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

from theodolite_comp.io.mcap_storage import McapStorage
from theodolite_comp.io.rosbag2_conventions import as_recorded, first_file_name, ros_distro


class Sqlite3Storage(Sqlite3Writer):
    """rosbags' sqlite3 storage, with ros2 bag's file name and the distribution recorded."""

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        if compression == CompressionMode.STORAGE:
            msg = "the sqlite3 storage has no storage-side compression"
            raise WriterError(msg)
        self.path = first_file_name(path, "db3")
        self.conn = sqlite3.connect(f"file:{self.path}", uri=True)
        self.conn.executescript(self.SQLITE_SCHEMA)
        self.conn.execute("UPDATE schema SET ros_distro = ?", (ros_distro(),))
        self.cursor = self.conn.cursor()

    def write_many(
        self, connection: Connection, timestamps: Sequence[int], records: list[bytes]
    ) -> None:
        """The rows :meth:`write` would insert one by one, in one statement."""
        self.cursor.executemany(
            "INSERT INTO messages (topic_id, timestamp, data) VALUES(?, ?, ?)",
            zip(repeat(connection.id), timestamps, records, strict=False),
        )

    def close(self, version: int, metadata: str) -> None:
        super().close(version, as_recorded(metadata))


class Rosbag2Writer(Writer):
    """rosbags' rosbag2 Writer with this module's storages and metadata.yaml."""

    STORAGE_PLUGINS: Mapping[StoragePlugin, type] = MappingProxyType(
        {StoragePlugin.SQLITE3: Sqlite3Storage, StoragePlugin.MCAP: McapStorage}
    )

    def write_many(
        self, connection: Connection, timestamps: Sequence[int], records: list[bytes]
    ) -> None:
        """What as many :meth:`write` calls would do, with one call of the storage.

        Raises:
            WriterError: Bag not open or topic not registered (as :meth:`write`).
            ValueError: Not one timestamp per record.
        """
        if len(timestamps) != len(records):
            msg = f"{len(records)} records with {len(timestamps)} timestamps"
            raise ValueError(msg)
        storage: object = self.storage
        write_many = getattr(storage, "write_many", None)
        if (
            not records
            or storage is None
            or connection not in self.connections
            or self.compression_mode == CompressionMode.MESSAGE
            or write_many is None
        ):
            for timestamp, data in zip(timestamps, records, strict=True):
                self.write(connection, timestamp, data)
            return
        write_many(connection, timestamps, records)
        self.counts[connection.id] += len(records)
        first, last = min(timestamps), max(timestamps)
        self.min_timestamp = min(first, self.min_timestamp)
        self.max_timestamp = max(last, self.max_timestamp)

    def close(self) -> None:
        super().close()
        self.metapath.write_text(as_recorded(self.metapath.read_text("utf-8")), "utf-8")
