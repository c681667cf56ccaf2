"""The chunk reader of indexed MCAP (io/mcap_chunks) against rosbags, on every message.

Each bag is read both ways, through ``BagReader.record_batches`` (the chunk
reader) and through rosbags' reader record by record, and every topic must
give the same records, byte for byte, in the same order: the real ros2 bag
recording (zstd chunks), bags of this package's writer (topics registered
mid-chunk, strings of every length), bare MCAP files of each chunk
compression and chunk size, damaged message indexes, chunks whose messages
fall outside their indexed time range. Bags it must leave to rosbags
(sqlite3, chunks overlapping in time, no chunk index) are checked to be left
to it; damaged chunks fail as they fail in rosbags.
"""

from __future__ import annotations

import dataclasses
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapLibraryWriter
from rosbags.rosbag2 import ReaderError

from theodolite_comp.errors import BagError
from theodolite_comp.io import bag_files, mcap_chunks
from theodolite_comp.io.bag_files import BagReader, BagWriter
from theodolite_comp.io.bag_reading import read_bag_data
from theodolite_comp.io.interfaces import typestore

from conftest import data_path

ATT = "theodolite_comp_msgs/msg/ShipAttitude"
THEO = "theodolite_comp_msgs/msg/TheodoliteAngles"
FIX = "sensor_msgs/msg/NavSatFix"
Records = dict[str, list[bytes]]


def by_rosbags(path: Path) -> Records:
    out: Records = {}
    with BagReader(path) as reader:
        for conn, _, raw in reader.connection_messages(list(reader.topics())):
            out.setdefault(conn.topic, []).append(bytes(raw))
    return out


def by_chunks(path: Path, min_records: int = 1) -> Records | None:
    """The records of every topic through the chunk reader; None when it leaves the bag."""
    with BagReader(path) as reader:
        batches = reader.record_batches(list(reader.topics()), min_records)
        if batches is None:
            return None
        out: Records = {}
        for batch in batches:
            for topic, records in batch.items():
                out.setdefault(topic, []).extend(records[i] for i in range(len(records)))
    return out


@pytest.fixture
def paths(monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    """Counts of the chunks found through their message indexes and of those walked."""
    counts = {"indexed": 0, "walked": 0}

    def counting(name: str, f: Callable[..., Any]) -> Callable[..., Any]:
        def wrapped(*args: Any) -> Any:
            out = f(*args)
            if name == "walked" or out is not None:
                counts[name] += 1
            return out

        return wrapped

    monkeypatch.setattr(mcap_chunks, "_indexed", counting("indexed", mcap_chunks._indexed))
    monkeypatch.setattr(mcap_chunks, "_walked", counting("walked", mcap_chunks._walked))
    return counts


def _header(store: Any, stamp_ns: int, frame: str) -> Any:
    Time = store.types["builtin_interfaces/msg/Time"]
    Header = store.types["std_msgs/msg/Header"]
    return Header(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=frame)


def _messages(n: int) -> list[tuple[str, str, int, Any]]:
    """(topic, type, log time, message): three topics interleaved, strings of 0-11 bytes."""
    store = typestore()
    fix_status = store.types["sensor_msgs/msg/NavSatStatus"]
    out = []
    for k in range(n):
        t = 10**18 + 10**7 * k
        frame = "x" * (k % 7)
        out.append(
            (
                "/attitude",
                ATT,
                t,
                store.types[ATT](header=_header(store, t, frame), roll=0.1, pitch=k, heading=1.0),
            )
        )
        if k % 2:
            out.append(
                (
                    "/theodolite/angles",
                    THEO,
                    t + 1,
                    store.types[THEO](
                        header=_header(store, t, "deck"),
                        target_id="é" * (k % 6),
                        azimuth=0.5,
                        elevation=k * 1e-3,
                    ),
                )
            )
        if k % 5 == 0:
            out.append(
                (
                    "/gps1/fix",
                    FIX,
                    t + 2,
                    store.types[FIX](
                        header=_header(store, t, "g" * (k % 4)),
                        status=fix_status(status=0, service=1),
                        latitude=30.0,
                        longitude=122.0,
                        altitude=float(k),
                        position_covariance=np.zeros(9),
                        position_covariance_type=0,
                    ),
                )
            )
    return out


def _package_bag(path: Path, n: int = 3000, storage: str = "mcap") -> Path:
    with BagWriter(path, storage=storage) as writer:  # type: ignore[arg-type]
        for topic, msgtype, t, message in _messages(n):
            writer.write(topic, msgtype, t, message)
    return path


def _bare_mcap(path: Path, compression: CompressionType, chunk_size: int, n: int = 2000) -> Path:
    """A bare .mcap of the mcap library's writer: schemas and channels first, then messages."""
    store = typestore()
    messages = _messages(n)
    with path.open("wb") as f:
        writer = McapLibraryWriter(f, chunk_size=chunk_size, compression=compression)
        writer.start(profile="ros2", library="test")
        channels = {}
        for topic, msgtype in dict.fromkeys((m[0], m[1]) for m in messages):
            schema = writer.register_schema(msgtype, "ros2msg", _msg_text(msgtype).encode())
            channels[topic] = writer.register_channel(topic, "cdr", schema)
        for topic, msgtype, t, message in messages:
            writer.add_message(channels[topic], t, bytes(store.serialize_cdr(message, msgtype)), t)
        writer.finish()
    return path


def _msg_text(msgtype: str) -> str:
    """The message definition as ros2 bag records it (the type and its dependencies)."""
    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return text


def test_real_recording(paths: dict[str, int]) -> None:
    """The Husky recording of ros2 bag (rosbag2_storage_mcap, zstd chunks)."""
    path = data_path("robot_localization_test1")
    assert by_chunks(path, 1000) == by_rosbags(path)
    assert paths["indexed"] > 0


def test_this_packages_bags(tmp_path: Path, paths: dict[str, int]) -> None:
    """Topics registered as they first appear: their channel records sit among messages."""
    path = _package_bag(tmp_path / "bag", 12000)  # some 2 MB: three chunks of 768 KiB
    expected = by_rosbags(path)
    assert sum(map(len, expected.values())) > 20000
    for min_records in (1, 100, 10**6):
        assert by_chunks(path, min_records) == expected
    assert paths["indexed"] > 0 and paths["walked"] > 0


@pytest.mark.parametrize("compression", list(CompressionType))
@pytest.mark.parametrize("chunk_size", [200, 4096, 1 << 20])
def test_bare_mcap_of_every_compression(
    tmp_path: Path, compression: CompressionType, chunk_size: int
) -> None:
    path = _bare_mcap(tmp_path / "bag.mcap", compression, chunk_size)
    assert by_chunks(path, 64) == by_rosbags(path)


def test_read_bag_data_is_the_same_either_way(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _package_bag(tmp_path / "bag", 5000)
    fast = read_bag_data(path, need_gps=True)
    monkeypatch.setattr(bag_files, "FAST_READING", False)
    slow = read_bag_data(path, need_gps=True)
    for name in ("theodolite", "attitude", "gps1"):
        a, b = getattr(fast, name), getattr(slow, name)
        for f in dataclasses.fields(a):
            x, y = getattr(a, f.name), getattr(b, f.name)
            if isinstance(x, np.ndarray):
                np.testing.assert_array_equal(x, y, err_msg=f"{name}.{f.name}")
            elif dataclasses.is_dataclass(x):
                assert repr(x) == repr(y), f"{name}.{f.name}"
            else:
                assert x == y, f"{name}.{f.name}"


def _records_from(data: bytes | bytearray, start: int, stop: int) -> list[tuple[int, int, int]]:
    """(offset, opcode, length) of the records in data[start:stop]."""
    out = []
    pos = start
    while pos < stop:
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        out.append((pos, opcode, length))
        pos += 9 + length
    return out


def _summary(path: Path) -> Any:
    with path.open("rb") as f:
        return make_reader(f).get_summary()


def test_a_damaged_message_index_is_walked_instead(tmp_path: Path, paths: dict[str, int]) -> None:
    path = _bare_mcap(tmp_path / "bag.mcap", CompressionType.NONE, 4096)
    expected = by_rosbags(path)
    summary = _summary(path)
    raw = bytearray(path.read_bytes())
    damaged = 0
    for k, chunk in enumerate(sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)):
        if k % 3:
            continue
        at = min(chunk.message_index_offsets.values())
        entry = at + 9 + 2 + 4  # the first (log time, offset) pair of that message index
        if k % 2:
            raw[entry + 8 : entry + 16] = struct.pack("<Q", 7)  # an offset into a record
        else:
            raw[entry : entry + 8] = struct.pack("<Q", 1)  # a log time the record does not have
        damaged += 1
    path.write_bytes(bytes(raw))
    assert by_rosbags(path) == expected  # rosbags does not read the indexes' entries
    assert by_chunks(path, 50) == expected
    assert paths["walked"] >= damaged > 0


def test_messages_outside_the_indexed_time_range_are_left_out_as_rosbags_does(
    tmp_path: Path,
) -> None:
    path = _bare_mcap(tmp_path / "bag.mcap", CompressionType.ZSTD, 4096)
    with path.open("rb") as f:
        f.seek(-8 - 8 - 8 - 4 - 9, 2)  # the footer: opcode, length, summary start, offset, crc
        footer = f.read(9 + 20)
    (summary_start,) = struct.unpack_from("<Q", footer, 9)
    raw = bytearray(path.read_bytes())
    shrunk = 0
    for pos, opcode, _ in _records_from(raw, summary_start, len(raw) - 8 - 29):
        if opcode == 0x08 and shrunk < 3:  # a chunk index: end its time range 5 ms early
            (end,) = struct.unpack_from("<Q", raw, pos + 9 + 8)
            raw[pos + 9 + 8 : pos + 9 + 16] = struct.pack("<Q", end - 5_000_000)
            shrunk += 1
    path.write_bytes(bytes(raw))
    expected = by_rosbags(path)
    assert shrunk == 3
    assert sum(map(len, expected.values())) < len(_messages(2000))  # rosbags left some out
    assert by_chunks(path, 50) == expected


def test_damaged_chunks_fail_as_in_rosbags(tmp_path: Path) -> None:
    path = _package_bag(tmp_path / "bag", 12000)
    data = next(path.glob("*.mcap"))
    summary = _summary(data)
    chunk = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[1]
    raw = bytearray(data.read_bytes())
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    raw[middle : middle + 64] = b"\xab" * 64
    data.write_bytes(bytes(raw))
    with pytest.raises(BagError, match="corrupt or truncated"), BagReader(path) as reader:
        list(reader.connection_messages())
    with BagReader(path) as reader:
        batches = reader.record_batches(list(reader.topics()), 10)
        assert batches is not None
        with pytest.raises(ReaderError, match="checksum"):
            list(batches)
    with pytest.raises(BagError, match="corrupt or truncated"):
        read_bag_data(path)


def test_bags_left_to_rosbags(tmp_path: Path) -> None:
    store = typestore()
    # sqlite3
    assert by_chunks(_package_bag(tmp_path / "sqlite", 300, "sqlite3")) is None
    # chunks overlapping in time: one topic written after the other over the same hour
    path = tmp_path / "overlap"
    with BagWriter(path) as writer:
        for topic in ("/a", "/b"):
            for k in range(15000):  # some 1 MB a topic: chunks of /a, then chunks of /b
                t = 10**18 + 10**6 * k
                message = store.types[ATT](
                    header=_header(store, t, "d"), roll=k, pitch=0.0, heading=0.0
                )
                writer.write(topic, ATT, t, message)
    assert by_chunks(path) is None
    assert by_rosbags(path)["/a"]  # and rosbags reads it
    # no chunk index (an MCAP without a summary)
    bare = tmp_path / "unindexed.mcap"
    with bare.open("wb") as f:
        writer2 = McapLibraryWriter(f, use_chunking=False, use_summary_offsets=False)
        writer2.start(profile="ros2", library="test")
        schema = writer2.register_schema(ATT, "ros2msg", _msg_text(ATT).encode())
        channel = writer2.register_channel("/a", "cdr", schema)
        for k in range(50):
            message = store.types[ATT](header=_header(store, k, "d"), roll=k, pitch=0, heading=0)
            writer2.add_message(channel, k, bytes(store.serialize_cdr(message, ATT)), k)
        writer2.finish()
    assert by_chunks(bare) is None
    assert len(by_rosbags(bare)["/a"]) == 50
