"""An MCAP writer with many messages appended at once: the mcap library's Writer, in bulk.

``mcap.writer.Writer`` costs about 5 µs per message in Python (a Message
record object, four struct packs and a message index entry each). This
writer lays the file out exactly as that Writer does with its defaults
(chunked, every index, CRCs of the chunks and the summary, schemas and
channels repeated in the summary), and writes the same bytes for the same
calls: it reuses the library's record classes for everything but the message
records and message indexes, which :meth:`McapWriter.add_messages` builds
with numpy, a chunk at a time. Chunks are cut where the library's Writer cuts
them (after the message that takes the chunk past ``chunk_size``).

test/test_bag_files.py checks the bytes against ``mcap.writer.Writer`` for
mixed sequences of single messages, bulk messages, schemas, channels,
attachments and metadata, each compression.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import IO, Any

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC, CompressionType
from numpy.typing import NDArray

#: A message record before its data: opcode, length, channel id, sequence, log and publish time.
_MESSAGE_HEAD = np.dtype(
    [
        ("opcode", "u1"),
        ("length", "<u8"),
        ("channel", "<u2"),
        ("sequence", "<u4"),
        ("log_time", "<u8"),
        ("publish_time", "<u8"),
    ]
)
_CONTENT_BEFORE_DATA = 22  # the record length counts these bytes of the head, and the data
_HEAD = struct.Struct("<BQHIQQ")


@dataclass
class _ChunkInProgress:
    """The records of the chunk being filled, and its message index entries per channel."""

    parts: list[bytes] = field(default_factory=list)
    size: int = 0
    messages: int = 0
    start_time: int = 0
    end_time: int = 0
    # channel id -> (log times, offsets) pieces, in order (arrays from add_messages, lists
    # from add_message), channels in the order of their first message
    index: dict[int, list[tuple[Any, Any]]] = field(default_factory=dict)

    def add_record(self, builder: RecordBuilder) -> None:
        data = builder.end()
        self.parts.append(data)
        self.size += len(data)


def _message_records(
    channel: int, log_times: NDArray[np.int64], publish_times: NDArray[np.int64], data: list[bytes]
) -> tuple[bytes, NDArray[np.int64]]:
    """The message records of `data`, and each one's size."""
    n = len(data)
    lengths = np.fromiter(map(len, data), dtype=np.int64, count=n)
    heads = np.zeros(n, dtype=_MESSAGE_HEAD)
    heads["opcode"] = Opcode.MESSAGE
    heads["length"] = lengths + _CONTENT_BEFORE_DATA
    heads["channel"] = channel
    heads["log_time"] = log_times
    heads["publish_time"] = publish_times
    width = _MESSAGE_HEAD.itemsize
    sizes = lengths + width
    if n and bool((lengths == lengths[0]).all()):  # one size: a (n, head + data) grid
        grid = np.empty((n, width + int(lengths[0])), dtype=np.uint8)
        grid[:, :width] = heads.view(np.uint8).reshape(n, width)
        grid[:, width:] = np.frombuffer(b"".join(data), dtype=np.uint8).reshape(n, -1)
        return grid.tobytes(), sizes
    head_bytes = heads.tobytes()
    pieces: list[bytes | memoryview] = []
    view = memoryview(head_bytes)
    for k, record in enumerate(data):
        pieces.append(view[k * width : (k + 1) * width])
        pieces.append(record)
    return b"".join(pieces), sizes


class McapWriter:
    """``mcap.writer.Writer`` with its default options, plus :meth:`add_messages`.

    Args:
        output: The stream to write to (not closed by :meth:`finish`).
        chunk_size: A chunk is finished once its records exceed this many bytes.
        compression: Of the chunks.
    """

    def __init__(
        self,
        output: IO[bytes],
        chunk_size: int = 1024 * 1024,
        compression: CompressionType = CompressionType.ZSTD,
    ) -> None:
        self._stream = output
        self._builder = RecordBuilder()
        self._chunk_size = chunk_size
        self._compression = compression
        self._chunk = _ChunkInProgress()
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._statistics = Statistics(
            attachment_count=0,
            channel_count=0,
            channel_message_counts={},
            chunk_count=0,
            message_count=0,
            metadata_count=0,
            message_start_time=0,
            message_end_time=0,
            schema_count=0,
        )

    # -- what the library's Writer offers ---------------------------------------------------

    def start(self, profile: str = "", library: str = "") -> None:
        self._stream.write(MCAP0_MAGIC)
        Header(profile, library).write(self._builder)
        self._flush()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema_id = len(self._schemas) + 1
        schema = Schema(id=schema_id, data=data, encoding=encoding, name=name)
        self._schemas[schema_id] = schema
        self._statistics.schema_count += 1
        self._in_chunk(schema)
        return schema_id

    def register_channel(
        self,
        topic: str,
        message_encoding: str,
        schema_id: int,
        metadata: dict[str, str] | None = None,
    ) -> int:
        channel_id = len(self._channels) + 1
        channel = Channel(
            id=channel_id,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata={} if metadata is None else metadata,
        )
        self._channels[channel_id] = channel
        self._statistics.channel_count += 1
        self._in_chunk(channel)
        return channel_id

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        record = (
            _HEAD.pack(
                Opcode.MESSAGE,
                _CONTENT_BEFORE_DATA + len(data),
                channel_id,
                sequence,
                log_time,
                publish_time,
            )
            + data
        )
        chunk, stats = self._chunk, self._statistics
        stats.message_start_time = (
            log_time if stats.message_count == 0 else min(log_time, stats.message_start_time)
        )
        stats.message_end_time = max(log_time, stats.message_end_time)
        counts = stats.channel_message_counts
        counts[channel_id] = counts.get(channel_id, 0) + 1
        stats.message_count += 1
        chunk.start_time = log_time if chunk.messages == 0 else min(log_time, chunk.start_time)
        chunk.end_time = max(log_time, chunk.end_time)
        entries = chunk.index.setdefault(channel_id, [])
        if not entries or not isinstance(entries[-1][0], list):
            entries.append(([], []))
        singles = entries[-1]
        singles[0].append(log_time)
        singles[1].append(chunk.size)
        chunk.parts.append(record)
        chunk.size += len(record)
        chunk.messages += 1
        if chunk.size > self._chunk_size:
            self._finish_chunk()

    def add_attachment(
        self, create_time: int, log_time: int, name: str, media_type: str, data: bytes
    ) -> None:
        self._flush()
        offset = self._stream.tell()
        self._statistics.attachment_count += 1
        attachment = Attachment(
            create_time=create_time, log_time=log_time, name=name, media_type=media_type, data=data
        )
        attachment.write(self._builder)
        self._attachment_indexes.append(
            AttachmentIndex(
                offset=offset,
                length=self._builder.count,
                create_time=create_time,
                log_time=log_time,
                data_size=len(data),
                name=name,
                media_type=media_type,
            )
        )
        self._flush()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._flush()
        offset = self._stream.tell()
        self._statistics.metadata_count += 1
        Metadata(name=name, metadata=data).write(self._builder)
        self._metadata_indexes.append(
            MetadataIndex(offset=offset, length=self._builder.count, name=name)
        )
        self._flush()

    def finish(self) -> None:
        """Finish the chunk in progress, then the summary and the footer (the stream stays open)."""
        self._finish_chunk()
        DataEnd(0).write(self._builder)
        self._flush()
        summary_start = self._stream.tell()
        summary = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: Sequence[Any]) -> None:
            start = summary.count
            for record in records:
                record.write(summary)
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + start,
                    group_length=summary.count - start,
                )
            )

        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        group(Opcode.STATISTICS, [self._statistics])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        data = summary.end()
        summary_start = summary_start if data else 0
        crc = zlib.crc32(data)
        crc = zlib.crc32(
            Opcode.FOOTER.to_bytes(1, "little")
            + (20).to_bytes(8, "little")
            + summary_start.to_bytes(8, "little")
            + summary_offset_start.to_bytes(8, "little"),
            crc,
        )
        self._stream.write(data)
        Footer(
            summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc
        ).write(self._builder)
        self._flush()
        self._stream.write(MCAP0_MAGIC)

    # -- in bulk ---------------------------------------------------------------------------

    def add_messages(
        self,
        channel_id: int,
        log_times: Sequence[int] | NDArray[np.int64],
        data: list[bytes],
        publish_times: Sequence[int] | NDArray[np.int64],
    ) -> None:
        """Append messages of one channel, as as many :meth:`add_message` calls would.

        Raises:
            ValueError: Lengths differ, or a time is outside uint64.
        """
        times = np.asarray(log_times, dtype=np.int64)
        published = np.asarray(publish_times, dtype=np.int64)
        if not (times.shape == published.shape == (len(data),)):
            msg = f"{len(data)} messages with {times.shape} log and {published.shape} publish times"
            raise ValueError(msg)
        if times.size and (int(times.min()) < 0 or int(published.min()) < 0):
            msg = "message times must be >= 0 (uint64 nanoseconds)"
            raise ValueError(msg)
        width = _MESSAGE_HEAD.itemsize
        ends = np.cumsum(np.fromiter(map(len, data), dtype=np.int64, count=len(data)) + width)
        start = 0
        while start < len(data):
            # The library's Writer finishes the chunk after the message that takes it past
            # chunk_size: the first whose cumulated size exceeds the room left.
            before = int(ends[start - 1]) if start else 0
            room = self._chunk_size - self._chunk.size
            stop = min(int(np.searchsorted(ends, before + room, side="right")) + 1, len(data))
            self._into_chunk(channel_id, times[start:stop], published[start:stop], data[start:stop])
            if self._chunk.size > self._chunk_size:
                self._finish_chunk()
            start = stop

    def _into_chunk(
        self,
        channel: int,
        times: NDArray[np.int64],
        published: NDArray[np.int64],
        data: list[bytes],
    ) -> None:
        chunk, stats = self._chunk, self._statistics
        first, last = int(times.min()), int(times.max())
        stats.message_start_time = (
            first if stats.message_count == 0 else min(first, stats.message_start_time)
        )
        stats.message_end_time = max(last, stats.message_end_time)
        counts = stats.channel_message_counts
        counts[channel] = counts.get(channel, 0) + len(data)
        stats.message_count += len(data)
        chunk.start_time = first if chunk.messages == 0 else min(first, chunk.start_time)
        chunk.end_time = max(last, chunk.end_time)
        records, sizes = _message_records(channel, times, published, data)
        offsets = chunk.size + np.concatenate(([0], np.cumsum(sizes[:-1])))
        chunk.index.setdefault(channel, []).append((times, offsets.astype(np.int64)))
        chunk.parts.append(records)
        chunk.size += len(records)
        chunk.messages += len(data)

    def _in_chunk(self, record: Schema | Channel) -> None:
        builder = RecordBuilder()
        record.write(builder)
        self._chunk.add_record(builder)
        if self._chunk.size > self._chunk_size:
            self._finish_chunk()

    def _finish_chunk(self) -> None:
        chunk = self._chunk
        if chunk.messages == 0:
            return
        self._statistics.chunk_count += 1
        data = b"".join(chunk.parts)
        compression, compressed = _compressed(data, self._compression)
        record = Chunk(
            compression=compression,
            data=compressed,
            message_start_time=chunk.start_time,
            message_end_time=chunk.end_time,
            uncompressed_crc=zlib.crc32(data),
            uncompressed_size=len(data),
        )
        self._flush()
        chunk_start = self._stream.tell()
        record.write(self._builder)
        index = ChunkIndex(
            message_start_time=chunk.start_time,
            message_end_time=chunk.end_time,
            chunk_start_offset=chunk_start,
            chunk_length=self._builder.count,
            message_index_offsets={},
            message_index_length=0,
            compression=compression,
            compressed_size=len(compressed),
            uncompressed_size=len(data),
        )
        self._flush()
        index_start = self._stream.tell()
        pieces = []
        at = 0
        for channel, entries in chunk.index.items():
            index.message_index_offsets[channel] = index_start + at
            times = np.concatenate([np.asarray(t, dtype=np.int64) for t, _ in entries])
            offsets = np.concatenate([np.asarray(o, dtype=np.int64) for _, o in entries])
            body = np.column_stack((times, offsets)).astype("<u8").tobytes()
            head = (
                Opcode.MESSAGE_INDEX.to_bytes(1, "little")
                + (6 + len(body)).to_bytes(8, "little")
                + channel.to_bytes(2, "little")
                + len(body).to_bytes(4, "little")
            )
            pieces += [head, body]
            at += len(head) + len(body)
        index.message_index_length = at
        self._stream.write(b"".join(pieces))
        self._chunk_indexes.append(index)
        self._chunk = _ChunkInProgress()

    def _flush(self) -> None:
        self._stream.write(self._builder.end())


def _compressed(data: bytes, compression: CompressionType) -> tuple[str, bytes]:
    if compression == CompressionType.ZSTD:
        import zstandard  # noqa: PLC0415 (the mcap library's own choice of zstd)

        return "zstd", zstandard.compress(data)
    if compression == CompressionType.LZ4:
        import lz4.frame  # type: ignore[import-untyped]  # noqa: PLC0415

        return "lz4", lz4.frame.compress(data)
    return "", data
