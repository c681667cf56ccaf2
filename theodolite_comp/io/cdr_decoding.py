"""Decode many CDR records of one message type at once with numpy; rosbags for the rest.

Records are grouped by length; a group's bytes form a ``(k, L)`` array and each
field is a column of it, once the lengths of the strings before the field are
known (rows are split by them, so every part has fixed offsets).

A record is decoded here only when rosbags' deserializer would accept it as
it is: classic CDR in either byte order (header bytes 0-1 ``00 01`` or
``00 00``), every string length at least 1 and within the record, every string
NUL-terminated and valid UTF-8, at most 3 bytes after the last field (rosbags'
allowance for padding). Every other record (another encapsulation, truncated,
over-long, a type without a :func:`cdr_layout`) goes to the fallback, rosbags'
deserializer, one record at a time, which decodes it or raises: the two paths
never give different values.

Strings come out as numpy ``str_`` arrays, or, when a value ends in a NUL
character (which a str_ array would drop), as an object array of the exact
Python strings. Given a :class:`TextLimit` (the bag readers give
:data:`BAG_TEXT`), strings are bounded instead of exact: a string that is not
UTF-8 is decoded with replacement characters (U+FFFD) on the fast path, not
sent to rosbags, which refuses it; one longer than the limit is cut to it;
one ending in NUL has each final NUL replaced by U+FFFD (a str_ column would
drop them, making "M1\\0" the target "M1"; refusing it cost the whole bag);
all counted per field (`DecodedColumns.altered`). A str_ column is as wide as
its longest value, so one 1 MB target id widened every row of its chunk to
4 MB.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from operator import attrgetter
from typing import Any

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.io.cdr_layout import HEADER_SIZE, ByteOrder, CdrField, CdrLayout, aligned
from theodolite_comp.io.packed_records import PackedRecords

Column = NDArray[Any]
Record = bytes | memoryview
#: Records one by one, or packed in one buffer (as the fast bag readers give them).
Records = Sequence[Record] | PackedRecords
#: rosbags' deserializer of the records' type: raw CDR bytes -> message.
Fallback = Callable[[Record], Any]
Rows = NDArray[np.intp]

#: Bytes rosbags accepts after the last field (CDR padding to a multiple of 4).
MAX_TRAILING = 3
_LENGTH = CdrField("(string length)", "uint32")
#: Byte 1 of the header (the representation id, CDR_LE 1 or CDR_BE 0) -> byte order.
_BYTE_ORDERS: tuple[tuple[int, ByteOrder], ...] = ((1, "<"), (0, ">"))


@dataclass(frozen=True)
class TextLimit:
    """Bounded strings: at most `max_chars` characters, undecodable bytes replaced."""

    max_chars: int

    def cut_note(self, path: str) -> str:
        """How a string cut to the limit is counted."""
        return f"{path} cut to {self.max_chars} characters (longer)"


#: The bag readers' limit: longer than any frame or target id in use, short enough that a
#: column of them stays small (256 characters are 1 KiB per row in a str_ array).
BAG_TEXT = TextLimit(256)


def replaced_note(path: str) -> str:
    """How a string that is not UTF-8, decoded with replacement characters, is counted."""
    return f"{path} not UTF-8: undecodable bytes replaced by U+FFFD"


def final_nul_note(path: str) -> str:
    """How a string ending in NUL, its final NULs replaced, is counted."""
    return f"{path} ended in NUL: final NUL characters replaced by U+FFFD"


def _final_nuls_replaced(text: str) -> str:
    kept = text.rstrip("\x00")
    return kept + "\ufffd" * (len(text) - len(kept))


@dataclass(frozen=True)
class DecodedColumns:
    """The wanted fields of every record, in record order."""

    columns: dict[str, Column]  # path -> (n,) or, for a fixed array, (n, count)
    count: int
    fallback_count: int  # records decoded one by one by the fallback
    #: What was done to bounded strings (TextLimit), "field note" -> records.
    altered: dict[str, int] = field(default_factory=dict)


@dataclass
class _Part:
    """Rows of one length group that share every field offset."""

    rows: Rows  # rows of the group's (k, L) grid
    pos: int  # offset of the next field, counted after the header
    start: dict[str, int] = field(default_factory=dict)  # grid column of each wanted field
    text_bytes: dict[str, int] = field(default_factory=dict)  # wanted strings, NUL excluded


def _block(grid: NDArray[np.uint8], rows: Rows, start: int, size: int) -> NDArray[np.uint8]:
    """Bytes `start` to `start + size` of `rows` (a view when `rows` is the whole grid)."""
    if rows.size == grid.shape[0]:  # rows are all rows, in order (flatnonzero of a mask)
        return grid[:, start : start + size]
    return grid[rows, start : start + size]


def _read(grid: NDArray[np.uint8], rows: Rows, start: int, f: CdrField, order: ByteOrder) -> Column:
    """Field `f` of `rows`, its first byte at grid column `start`, in native byte order."""
    block = _block(grid, rows, start, f.size)
    if f.basetype == "bool":  # rosbags: struct '?', any non-zero byte is True
        values: Column = block != 0
    else:
        # A contiguous copy: a view would keep the chunk's bytes alive with the column.
        values = np.ascontiguousarray(block.view(f.dtype.newbyteorder(order)), dtype=f.dtype)
    return values.reshape(rows.size, f.count) if f.count else values.reshape(rows.size)


@dataclass
class _TextCounts:
    """Records whose strings were bounded, by note."""

    counts: dict[str, int] = field(default_factory=dict)

    def add(self, note: str, n: int) -> None:
        if n:
            self.counts[note] = self.counts.get(note, 0) + n


def _texts(
    grid: NDArray[np.uint8],
    rows: Rows,
    start: int,
    size: int,
    limit: TextLimit | None,
    path: str,
    altered: _TextCounts,
) -> tuple[Column, Rows]:
    """The UTF-8 strings of `size` bytes at column `start`, and the rows that are not UTF-8
    (none under a `limit`: those are decoded with replacement, and long ones cut, counted)."""
    if size == 0:
        return np.full(rows.size, "", dtype="<U1"), rows[:0]
    block = _block(grid, rows, start, size)
    if (block == block[0]).all():  # one value for all rows: the usual frame_id
        uniques: list[bytes] = [block[0].tobytes()]
        inverse = np.zeros(rows.size, dtype=np.intp)
    else:
        keys, inverse = np.unique(
            np.ascontiguousarray(block).view(f"V{size}").ravel(), return_inverse=True
        )
        uniques = [k.tobytes() for k in keys]
    texts: list[str] = []
    undecodable: list[int] = []
    replaced: list[int] = []
    cut: list[int] = []
    nul: list[int] = []
    for j, raw in enumerate(uniques):
        try:
            text = raw.decode()
        except UnicodeDecodeError:
            if limit is None:
                texts.append("")
                undecodable.append(j)
                continue
            text = raw.decode(errors="replace")
            replaced.append(j)
        if limit is not None and len(text) > limit.max_chars:
            text = text[: limit.max_chars]
            cut.append(j)
        if limit is not None and text.endswith("\x00"):
            text = _final_nuls_replaced(text)
            nul.append(j)
        texts.append(text)
    if limit is not None:
        altered.add(replaced_note(path), int(np.isin(inverse, replaced).sum()) if replaced else 0)
        altered.add(limit.cut_note(path), int(np.isin(inverse, cut).sum()) if cut else 0)
        altered.add(final_nul_note(path), int(np.isin(inverse, nul).sum()) if nul else 0)
    bad = rows[np.isin(inverse, undecodable)] if undecodable else rows[:0]
    return text_column(texts)[inverse], bad


def _bounded(texts: list[str], limit: TextLimit | None, path: str, altered: _TextCounts) -> Column:
    """Strings decoded by the fallback (valid UTF-8) as a column, cut to `limit` (counted)."""
    if limit is not None:
        long = [i for i, t in enumerate(texts) if len(t) > limit.max_chars]
        for i in long:
            texts[i] = texts[i][: limit.max_chars]
        altered.add(limit.cut_note(path), len(long))
        ending = [i for i, t in enumerate(texts) if t.endswith("\x00")]
        for i in ending:
            texts[i] = _final_nuls_replaced(texts[i])
        altered.add(final_nul_note(path), len(ending))
    return text_column(texts)


def text_column(texts: list[str]) -> Column:
    """`texts` as a str_ array, or as an object array if one ends in NUL (str_ would drop it)."""
    exact = any(t.endswith("\x00") for t in texts)
    return np.array(texts, dtype=object if exact else np.str_).reshape(len(texts))


def _parts(
    grid: NDArray[np.uint8], rows: Rows, layout: CdrLayout, wanted: set[str], order: ByteOrder
) -> tuple[list[_Part], list[Rows]]:
    """Walk the layout over `rows`: parts with every offset fixed, and the rows rejected."""
    body = grid.shape[1] - HEADER_SIZE
    parts = [_Part(rows, 0)]
    rejected: list[Rows] = []
    for f in layout.fields:
        walked: list[_Part] = []
        for part in parts:
            pos = aligned(part.pos, f.alignment)
            if not f.is_string:
                if pos + f.size > body:
                    rejected.append(part.rows)
                    continue
                if f.path in wanted:
                    part.start[f.path] = HEADER_SIZE + pos
                part.pos = pos + f.size
                walked.append(part)
                continue
            if pos + 4 > body:
                rejected.append(part.rows)
                continue
            length = _read(grid, part.rows, HEADER_SIZE + pos, _LENGTH, order).astype(np.int64)
            ok = (length >= 1) & (length <= body - pos - 4)
            terminator = HEADER_SIZE + pos + 4 + length[ok] - 1
            ok[ok] = grid[part.rows[ok], terminator] == 0
            rejected.append(part.rows[~ok])
            rows_ok, length_ok = part.rows[ok], length[ok]
            for size in np.unique(length_ok).tolist():
                rows_n = rows_ok[length_ok == size]
                child = _Part(rows_n, pos + 4 + size, dict(part.start), dict(part.text_bytes))
                if f.path in wanted:
                    child.start[f.path] = HEADER_SIZE + pos + 4
                    child.text_bytes[f.path] = size - 1
                walked.append(child)
        parts = walked
    done: list[_Part] = []
    for part in parts:
        if body - part.pos <= MAX_TRAILING:
            done.append(part)
        else:
            rejected.append(part.rows)
    return done, rejected


class _Columns:
    """Output columns filled part by part (numeric in place, strings collected)."""

    def __init__(self, fields: list[CdrField], n: int) -> None:
        self.n = n
        self.fields = fields
        self.numeric: dict[str, Column] = {
            f.path: np.empty((n, f.count) if f.count else n, dtype=f.dtype)
            for f in fields
            if not f.is_string
        }
        self.text: dict[str, list[tuple[Rows, Column]]] = {
            f.path: [] for f in fields if f.is_string
        }

    def put(self, path: str, rows: Rows, values: Column) -> None:
        if path in self.numeric:
            if rows.size == self.n:  # all records in one part: rows is 0..n-1
                self.numeric[path] = values
            else:
                self.numeric[path][rows] = values
        else:
            self.text[path].append((rows, values))

    def finish(self) -> dict[str, Column]:
        out = dict(self.numeric)
        for path, pieces in self.text.items():
            dtype = np.dtype("<U1")
            for _, values in pieces:
                dtype = np.promote_types(dtype, values.dtype)  # the widest str_, or object
            column = np.empty(self.n, dtype=dtype)
            for rows, values in pieces:
                column[rows] = values
            out[path] = column
        return {f.path: out[f.path] for f in self.fields}


def _decode_part(
    grid: NDArray[np.uint8],
    part: _Part,
    fields: list[CdrField],
    order: ByteOrder,
    limit: TextLimit | None,
    altered: _TextCounts,
) -> tuple[dict[str, Column], Rows]:
    """The wanted columns of one part, and its rows whose strings are not UTF-8."""
    values: dict[str, Column] = {}
    bad: list[Rows] = []
    for f in fields:
        if f.is_string:
            values[f.path], undecodable = _texts(
                grid,
                part.rows,
                part.start[f.path],
                part.text_bytes[f.path],
                limit,
                f.path,
                altered,
            )
            bad.append(undecodable)
        else:
            values[f.path] = _read(grid, part.rows, part.start[f.path], f, order)
    return values, np.concatenate(bad) if bad else part.rows[:0]


def _length_groups(lengths: NDArray[np.int64]) -> list[tuple[int, Rows]]:
    """(record length, indices of the records of that length)."""
    if lengths.size == 0:
        return []
    if lengths.min() == lengths.max():
        return [(int(lengths[0]), np.arange(lengths.size))]
    order = np.argsort(lengths, kind="stable")
    ordered = lengths[order]
    cuts = np.flatnonzero(np.diff(ordered)) + 1
    return [(int(ordered[rows[0]]), order[rows]) for rows in np.split(np.arange(order.size), cuts)]


def _lengths(records: Records) -> NDArray[np.int64]:
    if isinstance(records, PackedRecords):
        return records.lengths
    return np.fromiter(map(len, records), dtype=np.int64, count=len(records))


def _grid(records: Records, rows: Rows, length: int) -> NDArray[np.uint8]:
    """The records `rows`, all of `length` bytes, as a ``(rows.size, length)`` array."""
    if isinstance(records, PackedRecords):
        return records.grid(rows, length)
    group = records if rows.size == len(records) else [records[i] for i in rows.tolist()]
    return np.frombuffer(b"".join(group), dtype=np.uint8).reshape(rows.size, length)


def _fallback_columns(
    records: Records, rows: Rows, paths: Sequence[str], fallback: Fallback
) -> list[list[Any]]:
    """Field values of `rows` from the fallback's messages, one list per path."""
    getters = [attrgetter(p) for p in paths]
    values: list[list[Any]] = [[] for _ in paths]
    for i in rows.tolist():
        message = fallback(records[i])
        for column, get in zip(values, getters, strict=True):
            column.append(get(message))
    return values


def decode_records(
    records: Records,
    layout: CdrLayout | None,
    paths: Sequence[str],
    fallback: Fallback,
    limit: TextLimit | None = None,
) -> DecodedColumns:
    """The fields `paths` (e.g. ``header.stamp.sec``) of every record.

    Args:
        records: Raw CDR records of one message type, with its 4-byte header
            (a sequence of bytes, or :class:`PackedRecords`).
        layout: The type's layout (:func:`cdr_layout` of the typestore the
            records were written with); None: every record by `fallback`.
        paths: Leaf fields wanted.
        fallback: rosbags' deserializer for the records' type.
        limit: Bound the strings (module docstring); None: exact, as rosbags.

    Returns:
        The columns, in record order: numeric ones in the field's dtype
        (native byte order; a fixed array as ``(n, count)``), strings as str_.

    Raises:
        KeyError: `layout` has no such field (named, with the ones it has).
        Whatever `fallback` raises on a record it cannot decode either
        (rosbags: SerdeError), or AttributeError for a field its message lacks.
    """
    n = len(records)
    altered = _TextCounts()
    if layout is None:
        everything = _fallback_columns(records, np.arange(n), paths, fallback)
        columns = {
            p: _bounded(v, limit, p, altered) if v and isinstance(v[0], str) else np.array(v)
            for p, v in zip(paths, everything, strict=True)
        }
        return DecodedColumns(columns, n, n, altered.counts)
    fields = [layout.field(p) for p in paths]
    wanted = set(paths)
    out = _Columns(fields, n)
    rejected: list[Rows] = []
    for length, rows in _length_groups(_lengths(records)):
        if length < HEADER_SIZE:
            rejected.append(rows)
            continue
        grid = _grid(records, rows, length)
        representation = grid[:, 1].astype(np.int64) | (grid[:, 0].astype(np.int64) << 8)
        rejected.append(rows[(representation != 0) & (representation != 1)])
        for rep, order in _BYTE_ORDERS:
            local = np.flatnonzero(representation == rep)
            if not local.size:
                continue
            parts, refused = _parts(grid, local, layout, wanted, order)
            rejected.extend(rows[r] for r in refused)
            for part in parts:
                values, undecodable = _decode_part(grid, part, fields, order, limit, altered)
                keep = ~np.isin(part.rows, undecodable) if undecodable.size else None
                rejected.append(rows[undecodable])
                for path, column in values.items():
                    target = rows[part.rows]
                    if keep is None:
                        out.put(path, target, column)
                    else:
                        out.put(path, target[keep], column[keep])
    fallback_rows = np.sort(np.concatenate(rejected)) if rejected else np.empty(0, np.intp)
    if fallback_rows.size:
        by_rosbags = _fallback_columns(records, fallback_rows, paths, fallback)
        for f, items in zip(fields, by_rosbags, strict=True):
            column = (
                _bounded(items, limit, f.path, altered)
                if f.is_string
                else np.array(items, dtype=f.dtype)
            )
            out.put(f.path, fallback_rows, column.reshape(fallback_rows.size, *column.shape[1:]))
    return DecodedColumns(out.finish(), n, int(fallback_rows.size), altered.counts)
