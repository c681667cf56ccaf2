"""A bag's topics a chunk at a time, in bag order: what `compensate` streams.

The same records, decoded the same way, as :func:`~theodolite_comp.io.bag_reading.read_bag_data`
reads (one pass, CHUNK_RECORDS or more per topic at a time), handed on as they come
instead of gathered into whole series: the theodolite measurements of a chunk as a
series in bag order, the attitude as its raw samples (what
:func:`~theodolite_comp.procedure.series.sorted_attitude_series` takes), the GPS
fixes of each antenna sorted within the chunk. Memory is a chunk's.

A tool that goes through the record more than once reads the bag once
(:class:`SpooledBag`): the first pass keeps each decoded batch in an
:class:`~theodolite_comp.array_spool.ArraySpool` on disk, and the later passes read the
batches from there (the same columns: the same chunks), not the bag again.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from theodolite_comp.array_spool import ArraySpool
from theodolite_comp.errors import BagError
from theodolite_comp.io.bag_files import READ_ERRORS, BagReader
from theodolite_comp.io.bag_reading import (
    CHUNK_RECORDS,
    IMU_FIELDS,
    ChosenTopics,
    Progress,
    _fix_series,
    _floats,
    _theodolite_series,
    _TopicColumns,
    filed_records,
    refuse_short_topics,
)
from theodolite_comp.io.cdr_decoding import Column, Record, Records
from theodolite_comp.procedure.attitude_window import AttitudePart
from theodolite_comp.procedure.series import (
    FixSeries,
    TheodoliteSeries,
    quaternion_angles,
)
from theodolite_comp.procedure.stamp_range import StampCounts, StampRange


@dataclass(frozen=True)
class BagChunk:
    """The next records of each topic read (None: none in this chunk, or not read)."""

    theodolite: TheodoliteSeries | None = None
    attitude: AttitudePart | None = None
    fixes: tuple[FixSeries | None, FixSeries | None] = (None, None)


def bag_chunks(
    reader: BagReader,
    chosen: ChosenTopics,
    *,
    theodolite: bool = True,
    gps: bool = True,
    records: int | None = None,
    progress: Progress | None = None,
    altered: dict[str, int] | None = None,
    kept: Mapping[str, StampRange] | None = None,
    stamps: dict[str, StampCounts] | None = None,
    spool: SpooledBag | None = None,
) -> Iterator[BagChunk]:
    """The chosen topics' records of an open bag (the attitude always; the theodolite's
    and the GPS' if asked), `records` (CHUNK_RECORDS) or more of a topic at a time, in bag
    order; each call reads the bag again. ``altered``, when given, gets the messages read
    with something bounded or left out ("topic: what" -> count, as `read_bag_data`'s) once
    the bag is read through. ``kept``: each topic's stamp range (:mod:`.stamp_range`, from
    a first pass), applied to the theodolite's and GPS' parts (the attitude's window takes
    its own). ``stamps``, when given, gets each topic's header stamps as read, counted per
    10 s (what the stamp range takes). ``spool``: the decoded batches are kept in it as
    they are read (:meth:`SpooledBag.chunks` reads them back).

    Raises:
        BagError: The bag is damaged, including when it yields fewer messages of a
            topic than its index declares (as `read_bag_data`).
    """
    wanted = _wanted(chosen, theodolite, gps)
    fields = {t: f for t, f in chosen.fields().items() if t in wanted}
    declared = reader.topics()
    total = sum(declared[t][1] for t in fields)
    columns = {t: _TopicColumns(reader, t, f, chosen.roles.get(t)) for t, f in fields.items()}
    done = 0
    try:
        size = records if records is not None else CHUNK_RECORDS
        for batch in _raw_batches(reader, columns, size):
            decoded = {t: columns[t].decode(r) for t, r in batch.items() if len(r)}
            if spool is not None:
                spool.keep(decoded)
            if stamps is not None:
                for t, cols in decoded.items():
                    stamps.setdefault(t, StampCounts()).add(cols["stamp_ns"])
            done += sum(len(r) for r in batch.values())
            for part in _pieces(decoded, size):
                yield _chunk(chosen, part, kept or {})
            if progress is not None:
                progress(done, total)
    except READ_ERRORS as err:
        msg = f"bag {reader.path} is corrupt or truncated: {err}"
        raise BagError(msg) from err
    refuse_short_topics(reader, columns)
    if altered is not None:
        altered.update({k: v for c in columns.values() for k, v in c.altered.items()})
    if progress is not None:
        progress(total, total)


def _wanted(chosen: ChosenTopics, theodolite: bool, gps: bool) -> set[str]:
    """The topics a pass reads: the attitude always, the theodolite's and the GPS' if asked."""
    wanted = {chosen.attitude} | ({chosen.theodolite} if theodolite else set())
    if gps:
        wanted |= {g for g in chosen.gps if g is not None}
    return wanted


class SpooledBag:
    """An open bag read once, by :func:`bag_chunks` with ``spool=`` this, its decoded
    batches kept on disk for the passes after (:meth:`chunks`).

    If the spool cannot be written (a full disk), that is said on stderr once and the
    later passes read the bag again: slower, the same chunks.

    Args:
        reader: The open bag.
        chosen: Its topics, as the passes read them.
        directory: Where the spool's (unlinked) file goes; None: ``$TMPDIR`` or ``/tmp``.
        tool: The command's name, for the one line on stderr.
    """

    SEP = "\n"  # between a topic's name and its column's in the spool (no ROS name has it)

    def __init__(
        self,
        reader: BagReader,
        chosen: ChosenTopics,
        directory: str | Path | None = None,
        tool: str = "theodolite-comp",
    ) -> None:
        self.reader = reader
        self.chosen = chosen
        self.tool = tool
        self._spool: ArraySpool | None = ArraySpool(directory)
        self._complete = False

    def keep(self, decoded: Mapping[str, Mapping[str, Column]]) -> None:
        """Spool one decoded batch (what :func:`bag_chunks` does with ``spool=``)."""
        if self._spool is None:
            return
        flat = {
            f"{t}{self.SEP}{name}": c for t, cols in decoded.items() for name, c in cols.items()
        }
        try:
            self._spool.append(flat)
        except OSError as err:
            print(
                f"{self.tool}: the decoded records could not be kept on disk ({err}); "
                "the bag is read again for each pass",
                file=sys.stderr,
            )
            self.close()

    def first(
        self,
        *,
        records: int | None = None,
        progress: Progress | None = None,
        altered: dict[str, int] | None = None,
        kept: Mapping[str, StampRange] | None = None,
        stamps: dict[str, StampCounts] | None = None,
    ) -> Iterator[BagChunk]:
        """:func:`bag_chunks` of the bag with these options, every topic chosen read (the
        later passes may ask for any) and spooled."""
        yield from bag_chunks(
            self.reader,
            self.chosen,
            records=records,
            progress=progress,
            altered=altered,
            kept=kept,
            stamps=stamps,
            spool=self,
        )
        self._complete = self._spool is not None

    def chunks(
        self,
        *,
        theodolite: bool = True,
        gps: bool = True,
        records: int | None = None,
        progress: Progress | None = None,
        kept: Mapping[str, StampRange] | None = None,
    ) -> Iterator[BagChunk]:
        """What :func:`bag_chunks` with these options yields, from the spool once the first
        pass went through it whole (from the bag otherwise)."""
        if not self._complete or self._spool is None:
            yield from bag_chunks(
                self.reader,
                self.chosen,
                theodolite=theodolite,
                gps=gps,
                records=records,
                progress=progress,
                kept=kept,
            )
            return
        wanted = _wanted(self.chosen, theodolite, gps)
        size = records if records is not None else CHUNK_RECORDS
        spool, total = self._spool, len(self._spool)
        for i in range(total):
            decoded: dict[str, dict[str, Column]] = {}
            read = spool.batch(i, lambda key: key.split(self.SEP, 1)[0] in wanted)
            for key, column in read.items():
                topic, name = key.split(self.SEP, 1)
                decoded.setdefault(topic, {})[name] = column
            for part in _pieces(decoded, size):
                yield _chunk(self.chosen, part, kept or {})
            if progress is not None:
                progress(i + 1, total)

    def close(self) -> None:
        """Let the spool go (its file is removed)."""
        if self._spool is not None:
            self._spool.close()
            self._spool = None
            self._complete = False


def _raw_batches(
    reader: BagReader, columns: dict[str, _TopicColumns], records: int
) -> Iterator[Mapping[str, Records]]:
    """The raw records of the columns' topics, `records` or more of a topic per batch: an
    indexed MCAP's chunk by chunk, any other bag's record by record (the same records, in
    the same order, those `read_bag_data` leaves out left out and counted)."""
    topics = list(columns)
    batches = reader.record_batches(topics, records)
    if batches is not None:
        yield from batches
        return
    pending: dict[str, list[Record]] = {t: [] for t in topics}
    count = 0
    for topic, raw in filed_records(reader, columns):
        if raw is None:
            continue
        pending[topic].append(raw)
        count += 1
        if count >= records:
            yield pending
            pending, count = {t: [] for t in topics}, 0
    if count:
        yield pending


def _pieces(
    decoded: dict[str, dict[str, Column]], size: int
) -> Iterator[dict[str, dict[str, Column]]]:
    """A batch in pieces of about `size` records of its largest topic (an MCAP chunk may
    hold many more), every topic cut at the same stamps: the pieces follow in time."""
    counts = {t: len(c["stamp_ns"]) for t, c in decoded.items()}
    if not counts or max(counts.values()) <= size:
        yield decoded
        return
    largest = max(counts, key=lambda t: counts[t])
    k = -(-counts[largest] // size)
    # Monotone cuts, so that every record falls in exactly one piece.
    stamps = np.maximum.accumulate(decoded[largest]["stamp_ns"])
    cuts = stamps[[counts[largest] * i // k - 1 for i in range(1, k)]]
    # Cut where each topic passes those stamps (stamps a little out of order stay whole).
    rows = {
        t: [0, *np.searchsorted(np.maximum.accumulate(c["stamp_ns"]), cuts, "right"), counts[t]]
        for t, c in decoded.items()
    }
    for i in range(k):
        yield {
            t: {name: c[rows[t][i] : rows[t][i + 1]] for name, c in cols.items()}
            for t, cols in decoded.items()
        }


def _chunk(
    chosen: ChosenTopics, decoded: dict[str, dict[str, Column]], kept: Mapping[str, StampRange]
) -> BagChunk:
    theodolite = decoded.get(chosen.theodolite)
    attitude = decoded.get(chosen.attitude)
    fixes = tuple(
        _fix_series(decoded[g], g, kept.get(g)) if g is not None and g in decoded else None
        for g in chosen.gps
    )
    return BagChunk(
        _theodolite_series(theodolite, chosen.theodolite, kept.get(chosen.theodolite))
        if theodolite
        else None,
        _attitude_part(attitude, chosen) if attitude else None,
        (fixes[0], fixes[1]),
    )


def _attitude_part(cols: dict[str, Column], chosen: ChosenTopics) -> AttitudePart:
    """A chunk's attitude samples as the bag has them (angles of Imu orientations)."""
    if chosen.imu:
        q = np.column_stack([_floats(cols[p]) for p in IMU_FIELDS[2:]]).reshape(-1, 4)
        r, p, h, found = quaternion_angles(q)
        return AttitudePart(cols["stamp_ns"], r, p, h, found)
    return AttitudePart(
        cols["stamp_ns"], _floats(cols["roll"]), _floats(cols["pitch"]), _floats(cols["heading"])
    )
