"""The bulk MCAP writer (io/mcap_writer) writes the mcap library's bytes; so do bulk bag writes."""

from __future__ import annotations

import io
import random
import sqlite3
from pathlib import Path
from typing import Any

import pytest
from mcap.writer import CompressionType
from mcap.writer import Writer as McapLibraryWriter

from theodolite_comp.io.bag_files import BagWriter
from theodolite_comp.io.bag_writing import COMPENSATED_TOPIC, COMPENSATED_TYPE
from theodolite_comp.io.mcap_writer import McapWriter

Op = tuple[Any, ...]


def _operations(rng: random.Random) -> list[Op]:
    """A random sequence of what a writer is asked: schemas, channels, messages, files."""
    ops: list[Op] = [("schema", "a/msg/A", "ros2msg", b"int32 x"), ("channel", "/a", "cdr", 1, {})]
    channels = 1
    for _ in range(rng.randint(1, 10)):
        r = rng.random()
        if r < 0.1:
            ops.append(("schema", f"s{len(ops)}", "ros2msg", b"x" * rng.randint(0, 50)))
        elif r < 0.2:
            channels += 1
            ops.append(("channel", f"/c{channels}", "cdr", 1, {"k": "v" * rng.randint(0, 9)}))
        elif r < 0.25:
            ops.append(("attachment", f"f{len(ops)}", rng.randbytes(rng.randint(0, 100))))
        elif r < 0.3:
            ops.append(("metadata", f"m{len(ops)}", {"a": "b"}))
        else:
            n = rng.randint(1, 2500)
            size = rng.randint(0, 150) if rng.random() < 0.5 else None  # one size, or any
            t0 = rng.randint(0, 10**12)
            times = [abs(t0 + rng.randint(-(10**4), 10**6) * k) for k in range(n)]  # some back
            data = [rng.randbytes(rng.randint(0, 150) if size is None else size) for _ in times]
            ops.append(("messages", rng.randint(1, channels), times, data))
    return ops


def _write(writer: Any, ops: list[Op], bulk: bool) -> None:
    writer.start(profile="ros2", library="test")
    for op in ops:
        kind, *args = op
        if kind == "schema":
            writer.register_schema(*args)
        elif kind == "channel":
            writer.register_channel(*args)
        elif kind == "attachment":
            writer.add_attachment(1, 2, args[0], "text/plain", args[1])
        elif kind == "metadata":
            writer.add_metadata(*args)
        else:
            channel, times, data = args
            if bulk:
                writer.add_messages(channel, times, data, times)
            else:
                for t, d in zip(times, data, strict=True):
                    writer.add_message(channel, t, d, t)
    writer.finish()


@pytest.mark.parametrize("seed", range(12))
def test_same_bytes_as_the_mcap_library(seed: int) -> None:
    rng = random.Random(seed)
    ops = _operations(rng)
    for compression in CompressionType:
        chunk_size = rng.choice([300, 4096, 50_000, 768 * 1024])
        library = io.BytesIO()
        _write(McapLibraryWriter(library, chunk_size, compression), ops, bulk=False)
        for bulk in (False, True):
            ours = io.BytesIO()
            _write(McapWriter(ours, chunk_size, compression), ops, bulk=bulk)
            assert ours.getvalue() == library.getvalue(), (compression, chunk_size, bulk)


def test_bad_times_are_refused() -> None:
    writer = McapWriter(io.BytesIO())
    writer.start()
    channel = writer.register_channel("/a", "cdr", writer.register_schema("a", "ros2msg", b""))
    with pytest.raises(ValueError, match=">= 0"):
        writer.add_messages(channel, [1, -2], [b"", b""], [1, -2])
    with pytest.raises(ValueError, match="2 messages"):
        writer.add_messages(channel, [1], [b"", b""], [1])


def _rows(path: Path) -> list[tuple[int, int, bytes]]:
    (db,) = path.glob("*.db3")
    with sqlite3.connect(db) as conn:
        return list(conn.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id"))


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_write_raw_many_writes_what_write_raw_does(tmp_path: Path, storage: str) -> None:
    rng = random.Random(7)
    records = [rng.randbytes(rng.choice([40, 41, 48])) for _ in range(30000)]
    stamps = sorted(rng.randint(10**18, 2 * 10**18) for _ in records)
    one, many = tmp_path / "one" / "bag", tmp_path / "many" / "bag"
    with BagWriter(one, storage=storage) as writer:  # type: ignore[arg-type]
        for t, r in zip(stamps, records, strict=True):
            writer.write_raw(COMPENSATED_TOPIC, COMPENSATED_TYPE, t, r)
        assert writer.counts == {COMPENSATED_TOPIC: 30000}
    with BagWriter(many, storage=storage) as writer:  # type: ignore[arg-type]
        writer.write_raw_many(COMPENSATED_TOPIC, COMPENSATED_TYPE, stamps[:7], records[:7])
        writer.write_raw_many(COMPENSATED_TOPIC, COMPENSATED_TYPE, stamps[7:], records[7:])
        assert writer.counts == {COMPENSATED_TOPIC: 30000}
    assert (one / "metadata.yaml").read_text() == (many / "metadata.yaml").read_text()
    if storage == "mcap":
        assert (one / "bag_0.mcap").read_bytes() == (many / "bag_0.mcap").read_bytes()
    else:
        assert _rows(one) == _rows(many)
