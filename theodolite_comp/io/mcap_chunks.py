"""The raw records of an indexed MCAP bag, chunk by chunk with numpy: what rosbags yields, faster.

rosbags' MCAP reader costs about 3 µs per message in Python (a BytesIO, a
tuple and a heap step each); this reader reads the same records a chunk at
a time. It takes everything it needs from the rosbags reader the bag was
opened with (the chunk indexes from the summary, the connections, which
chunks rosbags would read), and only replaces rosbags' per-record loop:

* a chunk is read and checked as rosbags does (its CRC, its decompressed
  size; the same function decompresses it and raises the same errors);
* its message records are found through the chunk's message indexes,
  checked against the records themselves: every indexed offset holds a
  message record of that channel and log time, and the message records
  follow each other to the end of the chunk, after the records before the
  first one (schemas, channels), which hold no message. A chunk whose
  indexes fail any of this is walked record by record, as rosbags does;
* rosbags' order is kept: within a chunk the wanted messages sorted by log
  time (stable), chunks in file order. rosbags merges the chunks by log
  time, which is file order only when the chunks' time ranges do not
  overlap: a bag whose chunks overlap, and anything but indexed MCAP (sqlite3,
  per-message compression, an MCAP without a chunk index), is not read
  here: :func:`mcap_batches` returns None and the caller reads with rosbags.

Tested against rosbags on every message of bags of every compression, with
damaged indexes and damaged chunks (test/test_bag_reading.py).
"""

from __future__ import annotations

import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any, BinaryIO

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray
from rosbags.interfaces import Connection
from rosbags.rosbag2 import ReaderError
from rosbags.rosbag2.reader import DirectoryReader
from rosbags.rosbag2.storage_mcap import McapReader, decompress

from theodolite_comp.io.packed_records import Indices, PackedRecords

_MESSAGE = 0x05
_MESSAGE_INDEX = 0x07
#: opcode (1) + record length (8): what precedes every record's content.
_RECORD_PREFIX = 9
#: A message record's content before its data: channel id (2), sequence (4), log and publish
#: time (8 + 8).
_MESSAGE_HEADER = 22
#: A chunk record before its compression string: start, end, uncompressed size (8 each), CRC (4).
_CHUNK_FIXED = 9 + 28
_MESSAGE_HEAD = struct.Struct("<HIQQ")
#: The farthest a seek can go (rosbags skips a record by seeking over it).
_MAX_OFFSET = 2**63 - 1
_U64 = struct.Struct("<Q")


@dataclass(frozen=True)
class _Messages:
    """Message records of one chunk, in record order."""

    offsets: Indices  # of each record's opcode in the decompressed chunk
    lengths: Indices  # record content lengths (header included)
    channels: NDArray[np.int64]
    log_times: NDArray[np.int64]


@dataclass(frozen=True)
class _Plan:
    """What to read from one storage file: its chunks, and channel id -> bag connection."""

    storage: McapReader
    chunks: list[Any]  # rosbags' ChunkInfo, the ones it would read, in file order
    connections: dict[int, Connection]


def _storages(reader: Any) -> tuple[list[Any], str | None] | None:
    """The storage readers of a rosbags Reader, and its compression mode."""
    storage = getattr(reader, "storage", None)
    if isinstance(storage, DirectoryReader):
        return list(storage.storages), storage.metadata.compression_mode
    if isinstance(storage, McapReader):
        return [storage], None
    return None


def _matching(storage: McapReader, connections: Sequence[Connection]) -> dict[int, Connection]:
    """Storage channel id -> the wanted bag connection it carries (rosbags' own rule)."""
    out: dict[int, Connection] = {}
    for x in storage.connections:
        for y in connections:
            if (
                y.topic == x.topic
                and y.msgtype == x.msgtype
                and y.ext == x.ext
                and (not x.digest or not y.digest or y.digest == x.digest)
            ):
                out[x.id] = y
                break
    return out


def _plans(reader: Any, connections: Sequence[Connection]) -> list[_Plan] | None:
    """What to read per storage file, or None when this reader cannot give rosbags' order."""
    found = _storages(reader)
    if found is None:
        return None
    storages, compression_mode = found
    if compression_mode == "message" or not all(isinstance(s, McapReader) for s in storages):
        return None
    plans = []
    for storage in storages:
        if isinstance(reader.storage, McapReader):
            wanted = {c.id: c for c in connections}
        else:
            wanted = _matching(storage, connections)
        if not wanted:
            continue
        if not storage.chunks or storage.bio is None:
            return None  # rosbags scans an unindexed file: leave it to rosbags
        chunks = sorted(
            (c for c in storage.chunks if any(c.channel_count.get(i, 0) for i in wanted)),
            key=lambda c: c.chunk_start_offset,
        )
        if any(a.message_end_time > b.message_start_time for a, b in pairwise(chunks)):
            return None  # rosbags would interleave these chunks by log time
        plans.append(_Plan(storage, chunks, wanted))
    return plans


def _read_at(bio: BinaryIO, offset: int, size: int) -> bytes:
    """`size` bytes at `offset`, or rosbags' error for a truncated record."""
    bio.seek(offset)
    data = bio.read(size)
    if len(data) != size:
        msg = f"Truncated record at offset {offset}: expected {size} bytes, got {len(data)}."
        raise ReaderError(msg)
    return data


def _chunk_data(bio: BinaryIO, chunk: Any) -> tuple[bytes, bytes]:
    """The decompressed records of `chunk`, and the bytes after it (its message indexes).

    Read as rosbags reads it: the CRC from the chunk record, the compression
    and sizes from the chunk index.
    """
    start = chunk.chunk_start_offset
    head = _CHUNK_FIXED + 4 + len(chunk.compression) + 8
    bio.seek(start)
    raw = bio.read(chunk.chunk_length + chunk.message_index_length)
    if len(raw) < _CHUNK_FIXED:
        _read_at(bio, start + _CHUNK_FIXED - 4, 4)  # raises rosbags' error
    crc = int.from_bytes(raw[_CHUNK_FIXED - 4 : _CHUNK_FIXED], "little")
    compressed = raw[head : head + chunk.compressed_size]
    if len(compressed) != chunk.compressed_size:
        compressed = _read_at(bio, start + head, chunk.compressed_size)
    data = decompress(compressed, chunk.compression, chunk.uncompressed_size, crc)
    return data, raw[chunk.chunk_length :]


def _u64_at(buf: NDArray[np.uint8], offsets: Indices, at: int) -> NDArray[np.int64]:
    """The little-endian uint64 at `offsets + at` of `buf` (as int64)."""
    return sliding_window_view(buf, 8)[offsets + at].view("<u8").reshape(-1).astype(np.int64)


def _indexed(
    buf: NDArray[np.uint8], chunk: Any, indexes: bytes, chunk_offset: int
) -> _Messages | None:
    """The chunk's message records found through its message indexes; None: not consistent."""
    offsets, times, channels = [], [], []
    end = chunk_offset + chunk.chunk_length
    for channel, at in chunk.message_index_offsets.items():
        o = at - end
        if o < 0 or o + 15 > len(indexes) or indexes[o] != _MESSAGE_INDEX:
            return None
        (size,) = _U64.unpack_from(indexes, o + 1)
        (entries,) = struct.unpack_from("<I", indexes, o + 11)
        if (
            int.from_bytes(indexes[o + 9 : o + 11], "little") != channel
            or entries % 16
            or size != 6 + entries
            or o + 15 + entries > len(indexes)
        ):
            return None
        pairs = np.frombuffer(indexes, "<u8", count=entries // 8, offset=o + 15).reshape(-1, 2)
        times.append(pairs[:, 0])
        offsets.append(pairs[:, 1])
        channels.append(np.full(len(pairs), channel, dtype=np.int64))
    if not offsets:
        return None
    offset = np.concatenate(offsets)
    size = buf.size
    if offset.size == 0 or int(offset.max()) > size - _RECORD_PREFIX - _MESSAGE_HEADER:
        return None
    order = np.argsort(offset, kind="stable")
    at = offset[order].astype(np.int64)
    log_times = np.concatenate(times)[order]
    channel = np.concatenate(channels)[order]
    lengths = _u64_at(buf, at, 1)
    head = sliding_window_view(buf, 11)[at]
    ends = at + _RECORD_PREFIX + lengths
    if not (
        bool((head[:, 0] == _MESSAGE).all())
        and bool((lengths >= _MESSAGE_HEADER).all())
        and bool((head[:, 9:11].copy().view("<u2").reshape(-1) == channel).all())
        and bool((_u64_at(buf, at, 15) == log_times.astype(np.int64)).all())
        and bool((ends[:-1] == at[1:]).all())
        and int(ends[-1]) == size
        and not _has_message(buf, int(at[0]))
    ):
        return None
    return _Messages(at, lengths, channel, log_times.astype(np.int64))


def _has_message(buf: NDArray[np.uint8], stop: int) -> bool:
    """Whether the records from the chunk's start to `stop` hold a message, or do not end there."""
    pos = 0
    data = buf[:stop].tobytes()
    while pos < stop:
        if data[pos] == _MESSAGE or pos + _RECORD_PREFIX > stop:
            return True
        (size,) = _U64.unpack_from(data, pos + 1)
        pos += _RECORD_PREFIX + size
    return pos != stop


def _walked(buf: NDArray[np.uint8]) -> _Messages:
    """The chunk's message records, record by record (rosbags' walk, and its errors)."""
    data = buf.tobytes()
    size = len(data)
    pos = 0
    offsets, lengths, channels, times = [], [], [], []
    while pos < size:
        opcode = data[pos]
        if pos + _RECORD_PREFIX > size:
            msg = f"Truncated record at offset {pos + 1}: expected 8 bytes, got {size - pos - 1}."
            raise ReaderError(msg)
        (length,) = _U64.unpack_from(data, pos + 1)
        if pos + _RECORD_PREFIX + length > size:
            if opcode != _MESSAGE and pos + _RECORD_PREFIX + length <= _MAX_OFFSET:
                break  # rosbags seeks past the end of the chunk, and the chunk ends there
            msg = (
                f"Truncated record at offset {pos + _RECORD_PREFIX}: expected {length} bytes, "
                f"got {size - pos - _RECORD_PREFIX}."
            )
            raise ReaderError(msg)
        if opcode == _MESSAGE:
            if length < _MESSAGE_HEADER:
                msg = f"Invalid message record length {length}."
                raise ReaderError(msg)
            channel, _, log_time, _ = _MESSAGE_HEAD.unpack_from(data, pos + _RECORD_PREFIX)
            offsets.append(pos)
            lengths.append(length)
            channels.append(channel)
            times.append(log_time)
        pos += _RECORD_PREFIX + length
    return _Messages(
        np.array(offsets, dtype=np.int64),
        np.array(lengths, dtype=np.int64),
        np.array(channels, dtype=np.int64),
        np.array(times, dtype=np.uint64).astype(np.int64),
    )


@dataclass
class _Batch:
    """Chunks gathered until enough records: their buffers, and per topic the spans."""

    buffers: list[NDArray[np.uint8]]
    spans: dict[str, list[tuple[int, Indices, Indices]]]  # topic -> (buffer, starts, lengths)
    count: int = 0

    def packed(self) -> dict[str, PackedRecords]:
        bases = np.cumsum([0] + [b.size for b in self.buffers[:-1]], dtype=np.int64)
        buffer = self.buffers[0] if len(self.buffers) == 1 else np.concatenate(self.buffers)
        out = {}
        for topic, parts in self.spans.items():
            starts = np.concatenate([s + bases[k] for k, s, _ in parts])
            lengths = np.concatenate([n for _, _, n in parts])
            out[topic] = PackedRecords(buffer, starts, lengths)
        return out


def _chunk_messages(plan: _Plan, chunk: Any) -> tuple[NDArray[np.uint8], _Messages]:
    """The decompressed chunk, and its wanted messages in rosbags' order."""
    assert plan.storage.bio is not None
    data, indexes = _chunk_data(plan.storage.bio, chunk)
    buf = np.frombuffer(data, dtype=np.uint8)
    found = _indexed(buf, chunk, indexes, chunk.chunk_start_offset) if buf.size else None
    messages = found if found is not None else _walked(buf)
    wanted = np.fromiter(plan.connections, dtype=np.int64, count=len(plan.connections))
    keep = np.isin(messages.channels, wanted)
    # rosbags reads a chunk's messages within the time range its index declares.
    keep &= messages.log_times >= chunk.message_start_time
    keep &= messages.log_times < chunk.message_end_time + 1
    rows = np.flatnonzero(keep)
    rows = rows[np.argsort(messages.log_times[rows], kind="stable")]
    return buf, _Messages(
        messages.offsets[rows],
        messages.lengths[rows],
        messages.channels[rows],
        messages.log_times[rows],
    )


def _batches(plans: list[_Plan], min_records: int) -> Iterator[dict[str, PackedRecords]]:
    batch = _Batch([], {})
    for plan in plans:
        topic_of = {i: c.topic for i, c in plan.connections.items()}
        for chunk in plan.chunks:
            buf, messages = _chunk_messages(plan, chunk)
            if not messages.offsets.size:
                continue
            k = len(batch.buffers)
            batch.buffers.append(buf)
            starts = messages.offsets + _RECORD_PREFIX + _MESSAGE_HEADER
            lengths = messages.lengths - _MESSAGE_HEADER
            for channel in np.unique(messages.channels).tolist():
                sel = messages.channels == channel
                topic = topic_of[channel]
                batch.spans.setdefault(topic, []).append((k, starts[sel], lengths[sel]))
            batch.count += int(messages.offsets.size)
            if batch.count >= min_records:
                yield batch.packed()
                batch = _Batch([], {})
    if batch.count:
        yield batch.packed()


def mcap_batches(
    reader: Any, connections: Sequence[Connection], min_records: int
) -> Iterator[dict[str, PackedRecords]] | None:
    """Batches (topic -> its records, in rosbags' order) of at least `min_records` records.

    Args:
        reader: The open rosbags ``rosbag2.Reader`` of the bag.
        connections: The bag connections wanted (``reader.connections``).
        min_records: Records gathered before a batch is yielded (the last may hold fewer).

    Returns:
        The batches, or None when the bag is not indexed MCAP read in file
        order (read it with rosbags then).

    Raises:
        ReaderError: Iterating, on a damaged chunk (rosbags' errors).
    """
    plans = _plans(reader, connections)
    if plans is None:
        return None
    return _batches(plans, min_records)
