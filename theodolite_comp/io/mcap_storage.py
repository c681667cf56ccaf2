"""rosbag2's MCAP storage written as the mcap library writes it, for rosbags' Writer.

It implements the storage protocol of rosbags' Writer (``add_msgtype``,
``add_connection``, ``write``, ``close``, ``abort``; and ``write_many``) on
:class:`~theodolite_comp.io.mcap_writer.McapWriter` (``mcap.writer.Writer``'s
bytes, with messages appended in bulk) and lays the file out as
rosbag2_storage_mcap (Jazzy) does: profile "ros2", schemas ``ros2msg`` (or
``ros2idl``) named after the type, channels with the
metadata ``offered_qos_profiles`` and ``topic_type_hash``, and a metadata
record ``rosbag2`` holding ``serialized_metadata`` (the bag's metadata YAML).
Beside these, a bag can carry attachments and further metadata records
(:meth:`McapStorage.attach`, :meth:`McapStorage.add_metadata`), written at
close, before the summary indexes them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from importlib.metadata import version as package_version
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag2.enums import CompressionMode

from theodolite_comp import __version__
from theodolite_comp.io.mcap_writer import McapWriter
from theodolite_comp.io.rosbag2_conventions import as_recorded, first_file_name

#: The metadata record rosbag2_storage_mcap reads the bag's metadata from.
ROSBAG2_RECORD = "rosbag2"

#: Chunk size of rosbag2_storage_mcap's writer (mcap's C++ default).
CHUNK_SIZE = 768 * 1024


@dataclass(frozen=True)
class Attachment:
    """A file carried inside the MCAP (an MCAP Attachment record)."""

    name: str
    media_type: str
    data: bytes
    log_time_ns: int = 0
    create_time_ns: int = 0


class McapStorage:
    """rosbags' storage writer protocol over the mcap library (module docstring).

    Args:
        path: The bag directory (the file is ``<bag>_0.mcap`` in it).
        compression: ``CompressionMode.STORAGE`` for zstd chunks, else none.
    """

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        self.path = first_file_name(path, "mcap")
        self._file = self.path.open("xb")
        self._mcap = McapWriter(
            self._file,
            chunk_size=CHUNK_SIZE,
            compression=(
                CompressionType.ZSTD
                if compression == CompressionMode.STORAGE
                else CompressionType.NONE
            ),
        )
        library = f"theodolite_comp {__version__}, mcap {package_version('mcap')}"
        self._mcap.start(profile="ros2", library=library)
        self._schemas: dict[str, int] = {}
        self._channels: dict[int, int] = {}
        self._attachments: list[Attachment] = []
        self._metadata: list[tuple[str, dict[str, str]]] = []

    def add_msgtype(self, connection: Any) -> None:
        """Register the connection's message type as an MCAP schema."""
        msg = connection.msgdef.format == MessageDefinitionFormat.MSG
        encoding = "ros2msg" if msg else "ros2idl"
        self._schemas[connection.msgtype] = self._mcap.register_schema(
            connection.msgtype, encoding, connection.msgdef.data.encode()
        )

    def add_connection(self, connection: Any, offered_qos_profiles: str) -> None:
        """Register the connection as an MCAP channel, with ros2 bag's channel metadata."""
        self._channels[connection.id] = self._mcap.register_channel(
            topic=connection.topic,
            message_encoding=connection.ext.serialization_format,
            schema_id=self._schemas[connection.msgtype],
            metadata={
                "offered_qos_profiles": offered_qos_profiles,
                "topic_type_hash": connection.digest,
            },
        )

    def write(self, connection: Any, timestamp: int, data: bytes) -> None:
        """Append one serialized message (log and publish time: `timestamp`)."""
        self._mcap.add_message(self._channels[connection.id], timestamp, data, timestamp)

    def write_many(self, connection: Any, timestamps: Sequence[int], records: list[bytes]) -> None:
        """Append serialized messages of one connection (log and publish time: each timestamp)."""
        self._mcap.add_messages(self._channels[connection.id], timestamps, records, timestamps)

    def attach(self, attachment: Attachment) -> None:
        """Carry a file in the MCAP (written at close)."""
        self._attachments.append(attachment)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Add an MCAP metadata record of string pairs (written at close)."""
        self._metadata.append((name, dict(data)))

    def close(self, version: int, metadata: str) -> None:
        """Write the attachments, the metadata records and the summary; close the file."""
        del version  # the metadata YAML carries it
        try:
            for a in self._attachments:
                self._mcap.add_attachment(
                    a.create_time_ns, a.log_time_ns, a.name, a.media_type, a.data
                )
            for name, data in self._metadata:
                self._mcap.add_metadata(name, data)
            self._mcap.add_metadata(ROSBAG2_RECORD, {"serialized_metadata": as_recorded(metadata)})
            self._mcap.finish()
        finally:
            self._file.close()

    def abort(self) -> None:
        """Close the file after an error (the bag is discarded)."""
        self._file.close()
