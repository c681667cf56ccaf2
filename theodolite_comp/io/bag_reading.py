"""The CONTRACT topics of a rosbag2 as arrays, for the offline tools.

Stamps are the messages' header stamps (the measurement epochs), not the bag's
receive times. Attitude is sorted by stamp and exact duplicates are dropped
(counted), so it can be interpolated to each theodolite epoch; theodolite
measurements keep their order, since each one must lead to one output.

The raw records are read in one pass and decoded CHUNK_RECORDS per topic at a
time by :func:`theodolite_comp.io.cdr_decoding.decode_records` with the
bag's own message definitions (rosbags for any record it does not take), into
columns that grow with the records read (never allocated for the count the
bag declares alone). Strings are bounded (:data:`BAG_TEXT`: cut to 256
characters, undecodable bytes replaced), counted in `BagData.altered`. An
indexed MCAP bag is read a chunk at a time
(:mod:`theodolite_comp.io.mcap_chunks`), any other with rosbags' reader,
record by record: the same records in the same order. Of a bag in several
storage files, a message repeated in a later file (same topic, log time and
bytes) is a copy, left out and counted; a sqlite3 `data` that is not a BLOB
is no record, left out and counted.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.errors import BagError
from theodolite_comp.io.bag_files import READ_ERRORS, BagReader
from theodolite_comp.io.cdr_decoding import (
    BAG_TEXT,
    Column,
    Fallback,
    Record,
    Records,
    decode_records,
)
from theodolite_comp.procedure.series import (
    AttitudeSeries,
    FixSeries,
    FloatArray,
    TheodoliteSeries,
    attitude_series_from_quaternions,
    sorted_attitude_series,
    sorted_fix_series,
)
from theodolite_comp.procedure.stamp_range import StampRange


@dataclass(frozen=True)
class TopicNames:
    """Topic names to read (CONTRACT defaults; a leading '/' in the bag is accepted)."""

    theodolite: str = "theodolite/angles"
    attitude: str = "attitude"
    imu: str = "imu"
    gps1: str = "gps1/fix"
    gps2: str = "gps2/fix"


@dataclass(frozen=True)
class BagData:
    """What the offline tools read from one bag."""

    path: Path
    theodolite: TheodoliteSeries
    attitude: AttitudeSeries
    gps1: FixSeries | None = None
    gps2: FixSeries | None = None
    topics: dict[str, tuple[str, int]] = field(default_factory=dict)
    #: Messages read with something bounded or left out, "topic: what" -> count (strings cut
    #: or not UTF-8: :data:`BAG_TEXT`; records that are not bytes).
    altered: dict[str, int] = field(default_factory=dict)


Progress = Callable[[int, int], None]

#: How often (messages) the progress callback is called while reading.
_PROGRESS_EVERY = 20000

#: Records of one topic decoded at once (at least; fewer than 20000 more): bounds the
#: raw bytes held while reading.
CHUNK_RECORDS = 65536

#: Why a record of a sqlite3 bag is left out when its `data` is not a BLOB.
NOT_BYTES = "left out: data not bytes (a sqlite3 data column of another type)"

#: Why a message of a bag in several storage files is left out when an earlier file has it.
COPY_IN_ANOTHER_FILE = (
    "left out: copies of messages of an earlier storage file of the bag (same time and bytes)"
)

_STAMP = ("header.stamp.sec", "header.stamp.nanosec")
#: The fields read from each kind of message (leaf paths of its definition).
THEODOLITE_FIELDS = (*_STAMP, "header.frame_id", "target_id", "azimuth", "elevation")
ATTITUDE_FIELDS = (*_STAMP, "roll", "pitch", "heading")
IMU_FIELDS = (*_STAMP, "orientation.x", "orientation.y", "orientation.z", "orientation.w")
FIX_FIELDS = (
    *_STAMP,
    "latitude",
    "longitude",
    "altitude",
    "status.status",
    "position_covariance",
)
#: Fields `regress` does not use, not read by a lean read (`read_bag_data`): 72 bytes a fix
#: (and as many again while the fixes are sorted) that a long recording held (issue 25).
#: The measurements' frame ids are read (what bounds them is said) but not kept.
UNUSED_BY_REGRESSION = frozenset({"position_covariance"})
#: The type each topic of `TopicNames` is read as, for the message when a topic lacks its
#: fields (a topic of another type is read if it has them: the bag's definitions decide).
EXPECTED_TYPES: dict[str, str] = {
    "theodolite": "theodolite_comp_msgs/msg/TheodoliteAngles",
    "attitude": "theodolite_comp_msgs/msg/ShipAttitude",
    "imu": "sensor_msgs/msg/Imu",
    "gps1": "sensor_msgs/msg/NavSatFix",
    "gps2": "sensor_msgs/msg/NavSatFix",
}


def _with_room(column: Column, needed: int, like: Column, declared: int) -> Column:
    """`column`, grown to hold `needed` rows and promoted to hold `like`'s values.

    It doubles, but not past the `declared` count when that is enough: an honest count
    gives a column of exactly its size, a false one costs at most twice what was read.
    """
    dtype = np.promote_types(column.dtype, like.dtype)  # e.g. a longer string than so far
    if dtype != column.dtype:
        column = column.astype(dtype)
    if needed > len(column):
        size = max(needed, 2 * len(column))
        if declared >= needed:
            size = min(size, declared)
        column = np.concatenate([column, np.empty((size - len(column), *column.shape[1:]), dtype)])
    return column


class _TopicColumns:
    """One topic's raw records, decoded CHUNK_RECORDS at a time into its field columns.

    The columns grow with the records read, doubling up to the message count
    the bag declares (never allocated for the count alone: metadata claiming
    10^12 messages asked for terabytes), and are filled chunk by chunk; the
    header stamp becomes one int64 ``stamp_ns`` column. No message object and
    no raw record outlives its chunk.
    """

    def __init__(
        self, reader: BagReader, topic: str, paths: tuple[str, ...], role: str | None = None
    ) -> None:
        self.path = reader.path
        self.topic = topic
        self.msgtype, self.declared = reader.topics()[topic]
        self.paths = paths
        self.layout = reader.cdr_layout(self.msgtype)
        if self.layout is not None:
            try:
                for p in paths:
                    self.layout.field(p)
            except KeyError as err:
                read_as = (
                    f" (read as the {role} topic: expected {EXPECTED_TYPES[role]})"
                    if role in EXPECTED_TYPES
                    else ""
                )
                msg = f"bag {self.path}: topic {topic} cannot be read: {err.args[0]}{read_as}"
                raise BagError(msg) from None
        deserialize, msgtype = reader.deserializer(), self.msgtype
        self.fallback: Fallback = lambda raw: deserialize(bytes(raw), msgtype)
        self.pending: list[Record] = []
        self.filled: dict[str, Column] = {}
        self.read = 0
        self.fallback_count = 0
        self.altered: dict[str, int] = {}
        self.skipped = 0

    def flush(self) -> None:
        """Decode the pending records (READ_ERRORS: a record not even rosbags can decode)."""
        self.add(self.pending)
        self.pending.clear()  # the same list: the reading loop holds its append

    def decode(self, records: Records) -> dict[str, Column]:
        """The columns of `records`, the next ones of the topic (counted as read)."""
        try:
            decoded = decode_records(records, self.layout, self.paths, self.fallback, BAG_TEXT)
        except AttributeError as err:  # a type without a layout, lacking a field
            msg = f"bag {self.path}: topic {self.topic} ({self.msgtype}) cannot be read: {err}"
            raise BagError(msg) from err
        columns = decoded.columns  # text ending in NUL comes bounded (U+FFFD), counted
        sec, nanosec = (columns.pop(p) for p in _STAMP)
        columns["stamp_ns"] = sec.astype(np.int64) * 1_000_000_000 + nanosec.astype(np.int64)
        self.read += decoded.count
        self.fallback_count += decoded.fallback_count
        for note, count in decoded.altered.items():
            self.note(note, count)
        return columns

    def add(self, records: Records) -> None:
        """Decode `records`, the next ones of the topic, into the columns."""
        start = self.read
        columns = self.decode(records)
        stop = self.read
        for name, part in columns.items():
            column = self.filled.get(name)
            if column is None:
                column = np.empty((0, *part.shape[1:]), part.dtype)
            column = _with_room(column, stop, part, self.declared)
            column[start:stop] = part
            self.filled[name] = column

    def skip(self, why: str) -> None:
        """Leave one record out, counted (it is not a message of the topic)."""
        self.skipped += 1
        self.note(why)

    def note(self, what: str, count: int = 1) -> None:
        """Count messages read with something bounded or left out."""
        key = f"{self.topic}: {what}"
        self.altered[key] = self.altered.get(key, 0) + count

    def columns(self) -> dict[str, Column]:
        """Every column, in bag order."""
        if self.pending or not self.filled:
            self.flush()
        return {name: column[: self.read] for name, column in self.filled.items()}


def _read_topics(
    reader: BagReader,
    topics: dict[str, tuple[str, ...]],
    progress: Progress | None = None,
    total: int = 0,
    roles: dict[str, str] | None = None,
) -> tuple[dict[str, dict[str, Column]], dict[str, int]]:
    """The columns of every topic (name -> its fields), in one pass over the bag, and the
    messages read with something bounded or left out ("topic: what" -> count).

    ``roles`` names what each topic is read as (a key of `EXPECTED_TYPES`), for messages.

    Raises:
        BagError: The bag is damaged, including when it yields fewer messages
            of a topic than its index declares (damage the storage did not flag).
    """
    roles = roles or {}
    readers = {t: _TopicColumns(reader, t, paths, roles.get(t)) for t, paths in topics.items()}
    try:
        batches = reader.record_batches(list(topics), CHUNK_RECORDS)
        if batches is not None:
            done = 0
            for batch in batches:
                for topic, records in batch.items():
                    readers[topic].add(records)
                    done += len(records)
                if progress is not None:
                    progress(done, total)
        else:
            _read_one_by_one(reader, readers, progress, total)
        out = {t: c.columns() for t, c in readers.items()}
    except READ_ERRORS as err:
        msg = f"bag {reader.path} is corrupt or truncated: {err}"
        raise BagError(msg) from err
    refuse_short_topics(reader, readers)
    return out, {k: v for c in readers.values() for k, v in c.altered.items()}


def refuse_short_topics(reader: BagReader, readers: dict[str, _TopicColumns]) -> None:
    """Raise BagError when a topic gave fewer messages than the bag's index declares
    (damage the storage did not flag)."""
    declared = reader.topics()
    short = [
        f"{t} ({c.read} of {declared[t][1]} messages)"
        for t, c in readers.items()
        if c.read + c.skipped < declared[t][1]
    ]
    if short:
        msg = f"bag {reader.path} is corrupt or truncated: read only {', '.join(short)}"
        raise BagError(msg)


def _read_one_by_one(
    reader: BagReader,
    readers: dict[str, _TopicColumns],
    progress: Progress | None,
    total: int,
) -> None:
    """Read the topics' records with rosbags, one by one, decoded CHUNK_RECORDS at a time."""
    appends = {t: c.pending.append for t, c in readers.items()}
    # The loop runs once per message: it only files the record; every `step`
    # messages, full chunks are decoded and progress is reported.
    step = min(CHUNK_RECORDS, _PROGRESS_EVERY)
    check = step
    for done, (topic, raw) in enumerate(filed_records(reader, readers), start=1):
        if raw is not None:
            appends[topic](raw)
        if done == check:
            check += step
            for columns in readers.values():
                if len(columns.pending) >= CHUNK_RECORDS:
                    columns.flush()
            if progress is not None:
                progress(done, total)


def filed_records(
    reader: BagReader, readers: dict[str, _TopicColumns]
) -> Iterator[tuple[str, Record | None]]:
    """Each message of the readers' topics, one by one in bag order, as (topic, its CDR
    record); None for one left out and counted (`_TopicColumns.skip`): no CDR record, or a
    copy of a message of an earlier file of the bag."""
    # Of a bag in several files: (topic, time, size, hash of the bytes) -> the first file
    # holding such a message; the same message in a later file is a copy.
    first_file: dict[tuple[str, int, int, int], int] | None = (
        {} if reader.storage_files() > 1 else None
    )
    for file, conn, timestamp, data in reader.file_messages(list(readers)):
        raw: object = data  # typed bytes by rosbags; sqlite3 returns what the column holds
        if not isinstance(raw, bytes | memoryview):
            # A sqlite3 `data` of another type (TEXT, a number, NULL): no CDR record.
            readers[conn.topic].skip(NOT_BYTES)
            yield conn.topic, None
        elif first_file is not None and (
            first_file.setdefault((conn.topic, timestamp, len(raw), hash(bytes(raw))), file) != file
        ):
            readers[conn.topic].skip(COPY_IN_ANOTHER_FILE)
            yield conn.topic, None
        else:
            yield conn.topic, raw


def _resolve(present: Iterable[str], name: str) -> str | None:
    names = set(present)
    for candidate in (name, "/" + name.lstrip("/"), name.lstrip("/")):
        if candidate in names:
            return candidate
    return None


def _floats(column: Column) -> FloatArray:
    return column.astype(np.float64, copy=False)


def _theodolite_series(
    cols: dict[str, Column], topic: str, kept: StampRange | None = None, frames: bool = True
) -> TheodoliteSeries:
    """The measurements of a topic's columns (`frames`: their frame ids kept)."""
    return TheodoliteSeries(
        stamp_ns=cols["stamp_ns"],
        target_id=cols["target_id"].astype(np.str_, copy=False),
        azimuth=_floats(cols["azimuth"]),
        elevation=_floats(cols["elevation"]),
        frame_id=_frame_ids(cols, frames),
        source_topic=topic,
        kept=kept,
    )


def _fix_covariance(cols: dict[str, Column]) -> FloatArray:
    """The fixes' covariance, (n, 9); zero, as a view of one row, when not read (lean)."""
    if "position_covariance" in cols:
        return _floats(cols["position_covariance"]).reshape(-1, 9)
    return np.broadcast_to(np.zeros(9), (len(cols["stamp_ns"]), 9))


def _frame_ids(cols: dict[str, Column], kept: bool) -> NDArray[np.str_]:
    """The measurements' frame ids; "", as a view of one, when not `kept` (lean)."""
    if kept:
        return cols["header.frame_id"].astype(np.str_, copy=False)
    return np.broadcast_to(np.array("", dtype=np.str_), (len(cols["stamp_ns"]),))


def _attitude_series(cols: dict[str, Column], topic: str) -> AttitudeSeries:
    return sorted_attitude_series(
        cols["stamp_ns"],
        _floats(cols["roll"]),
        _floats(cols["pitch"]),
        _floats(cols["heading"]),
        topic,
    )


def _imu_series(cols: dict[str, Column], topic: str) -> AttitudeSeries:
    q = np.column_stack([_floats(cols[p]) for p in IMU_FIELDS[2:]]).reshape(-1, 4)
    return attitude_series_from_quaternions(cols["stamp_ns"], q, topic)


def _fix_series(cols: dict[str, Column], topic: str, kept: StampRange | None = None) -> FixSeries:
    return sorted_fix_series(
        cols["stamp_ns"],
        _floats(cols["latitude"]),
        _floats(cols["longitude"]),
        _floats(cols["altitude"]),
        _fix_covariance(cols),
        cols["status.status"].astype(np.int8, copy=False),
        topic,
        kept,
    )


def _roles(reader: BagReader, **topics: str | None) -> dict[str, str]:
    """What each topic is read as; one topic named for two (``--attitude-topic /gps1/fix``
    beside the default GPS topic) is refused, naming its type and each one expected.

    Raises:
        BagError: A topic named for two roles.
    """
    roles: dict[str, str] = {}
    for role, topic in topics.items():
        if topic is None:
            continue
        if topic in roles:
            first = roles[topic]
            msg = (
                f"bag {reader.path}: topic {topic} ({reader.topics()[topic][0]}) is named both "
                f"as the {first} topic "
                f"(expected {EXPECTED_TYPES[first]}) and as the {role} topic (expected "
                f"{EXPECTED_TYPES[role]}); name each with its own topic option"
            )
            raise BagError(msg)
        roles[topic] = role
    return roles


def read_attitude(reader: BagReader, names: TopicNames | None = None) -> AttitudeSeries:
    """Attitude from the ShipAttitude topic, or else from the Imu topic (REP-103)."""
    names = names or TopicNames()
    present = reader.topics()
    att = _resolve(present, names.attitude)
    if att is not None:
        return _attitude_series(_read_topics(reader, {att: ATTITUDE_FIELDS})[0][att], att)
    imu = _resolve(present, names.imu)
    if imu is not None:
        return _imu_series(_read_topics(reader, {imu: IMU_FIELDS})[0][imu], imu)
    msg = (
        f"bag {reader.path} lacks topic(s) {names.attitude} (or {names.imu}); it has: "
        f"{', '.join(sorted(present)) or 'none'}"
    )
    raise BagError(msg)


@dataclass(frozen=True)
class ChosenTopics:
    """The topics of a bag the tools read: the theodolite's, the attitude's (ShipAttitude,
    or else Imu) and the GPS fixes' (None: absent or not read)."""

    theodolite: str
    attitude: str
    imu: bool
    gps: tuple[str | None, str | None]
    roles: dict[str, str]  # topic -> what it is read as (a key of EXPECTED_TYPES)
    #: Leave out the fields a regression does not use (:data:`UNUSED_BY_REGRESSION`).
    lean: bool = False

    def fields(self) -> dict[str, tuple[str, ...]]:
        """Topic → the fields read of it."""
        fields: dict[str, tuple[str, ...]] = {
            self.theodolite: THEODOLITE_FIELDS,
            self.attitude: IMU_FIELDS if self.imu else ATTITUDE_FIELDS,
        }
        fields.update({g: FIX_FIELDS for g in self.gps if g is not None})
        if not self.lean:
            return fields
        return {t: tuple(f for f in v if f not in UNUSED_BY_REGRESSION) for t, v in fields.items()}


def chosen_topics(
    reader: BagReader,
    path: Path,
    topics: TopicNames | None = None,
    *,
    need_gps: bool = False,
    read_gps: bool = True,
    lean: bool = False,
) -> ChosenTopics:
    """The topics `read_bag_data` reads (its arguments).

    Raises:
        BagError: The bag lacks a needed topic (named, with the topics it has).
    """
    names = topics or TopicNames()
    present = reader.topics()
    # Only topics with messages count: an empty one is missing for the tools.
    usable = {t: v for t, v in present.items() if v[1] > 0}
    theo = _resolve(usable, names.theodolite)
    att = _resolve(usable, names.attitude)
    imu = _resolve(usable, names.imu)
    gps = (_resolve(usable, names.gps1), _resolve(usable, names.gps2))
    missing = []
    if theo is None:
        missing.append(names.theodolite)
    if att is None and imu is None:
        missing.append(f"{names.attitude} (or {names.imu})")
    if need_gps and gps[0] is None and gps[1] is None:
        missing.append(f"{names.gps1} or {names.gps2}")
    if missing:
        empty = sorted(set(present) - set(usable))
        msg = (
            f"bag {path} lacks topic(s) {', '.join(missing)}; it has: "
            f"{', '.join(sorted(usable)) or 'none'}"
            + (f" (and, without messages: {', '.join(empty)})" if empty else "")
        )
        raise BagError(msg)
    assert theo is not None
    att_topic = att if att is not None else imu
    assert att_topic is not None
    if not read_gps:
        gps = (None, None)
    roles = _roles(
        reader,
        theodolite=theo,
        attitude=att,
        imu=None if att is not None else imu,
        gps1=gps[0],
        gps2=gps[1],
    )
    return ChosenTopics(theo, att_topic, att is None, gps, roles, lean)


def read_bag_data(
    path: Path | str,
    topics: TopicNames | None = None,
    *,
    need_gps: bool = False,
    read_gps: bool = True,
    lean: bool = False,
    progress: Progress | None = None,
) -> BagData:
    """Read the theodolite, attitude (or Imu) and GPS topics of a bag.

    Args:
        path: The bag (directory, or its .mcap/.db3 file).
        topics: Topic names (CONTRACT defaults).
        need_gps: Refuse a bag with neither GPS topic.
        read_gps: Read the GPS topics (compensation does not need them).
        lean: Leave out what a regression does not use (:data:`UNUSED_BY_REGRESSION`):
            the fixes' covariance is then zero and the measurements' frame ids "",
            neither taking memory.
        progress: Called as ``progress(messages_read, total)``.

    Raises:
        BagError: The bag is unreadable, or lacks a needed topic (named, with
            the topics it does have); a topic declared without any message
            counts as missing (said so).
    """
    with BagReader(path) as reader:
        present = reader.topics()
        chosen = chosen_topics(
            reader, Path(path), topics, need_gps=need_gps, read_gps=read_gps, lean=lean
        )
        theo, att_topic, gps = chosen.theodolite, chosen.attitude, chosen.gps
        fields = chosen.fields()
        total = sum(present[t][1] for t in fields)
        # One pass over the bag for every topic (the storage decodes each chunk once).
        columns, altered = _read_topics(reader, fields, progress, total, chosen.roles)
        # Each topic's columns let go once its series is made (sorting copies them).
        attitude = (
            _imu_series(columns.pop(att_topic), att_topic)
            if chosen.imu
            else _attitude_series(columns.pop(att_topic), att_topic)
        )
        data = BagData(
            path=Path(path),
            theodolite=_theodolite_series(columns.pop(theo), theo, frames=not lean),
            attitude=attitude,
            gps1=_fix_series(columns.pop(gps[0]), gps[0]) if gps[0] else None,
            gps2=_fix_series(columns.pop(gps[1]), gps[1]) if gps[1] else None,
            topics=present,
            altered=altered,
        )
        if progress is not None:
            progress(total, total)
        return data
