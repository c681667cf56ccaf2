"""Encode many messages of one type to CDR at once with numpy, byte for byte as rosbags does.

Values come as columns, one per leaf field of the type's :class:`CdrLayout`
(path -> one value for every message, or one per message), so the fields are
the message definition's: a field added to the `.msg` needs a column, and
nothing else. Messages are grouped by the byte lengths of their strings; each
group is one ``(k, L)`` array filled column by column, then cut into records.

A value rosbags' serializer would refuse (an integer out of its type's range,
a float too large for float32, text where a number belongs) is refused here
too, naming the field: nothing is wrapped or rounded into another value.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.errors import InputError
from theodolite_comp.io.cdr_layout import HEADER_SIZE, ByteOrder, CdrField, CdrLayout, aligned

_FLOAT32_MAX = float(np.finfo(np.float32).max)


@dataclass(frozen=True)
class _Text:
    """A string column: the distinct UTF-8 values and, per message, which one."""

    values: list[bytes]
    index: NDArray[np.intp] | None  # None: values[0] for every message

    def sizes(self) -> NDArray[np.int64] | None:
        """Byte length of each message's value; None when one value serves all."""
        if self.index is None:
            return None
        return np.array([len(v) for v in self.values], dtype=np.int64)[self.index]


def _text(f: CdrField, value: Any, count: int) -> _Text:
    if isinstance(value, str):
        return _Text([value.encode()], None)
    array = np.asarray(value)
    if array.dtype.kind not in "UO" or array.shape != (count,):
        msg = (
            f"field {f.path}: expected a str or {count} strings, got "
            f"{array.dtype} of shape {array.shape}"
        )
        raise InputError(msg)
    if count and (array == array[0]).all():
        return _Text([str(array[0]).encode()], None)
    uniques, index = np.unique(array, return_inverse=True)
    try:
        encoded = [str(u).encode() for u in uniques.tolist()]
    except AttributeError as err:  # an object array holding something else than str
        msg = f"field {f.path}: expected strings, got {err}"
        raise InputError(msg) from err
    return _Text(encoded, index.reshape(count))


def _number(f: CdrField, value: Any, count: int, order: ByteOrder) -> NDArray[Any]:
    """The column as the field's dtype in `order`, shape (count,) or (count, N), checked."""
    array = np.asarray(value)
    shape = (count, f.count) if f.count else (count,)
    want = "biuf" if f.dtype.kind in "bf" else "biu"
    if array.dtype.kind not in want:
        msg = f"field {f.path}: expected {f.basetype} values, got {array.dtype}"
        raise InputError(msg)
    try:
        array = np.broadcast_to(array, shape)
    except ValueError:
        msg = f"field {f.path}: expected shape {shape} (or one value), got {array.shape}"
        raise InputError(msg) from None
    if f.dtype.kind in "iu" and array.size:
        info = np.iinfo(f.dtype.str)
        low, high = array.min(), array.max()
        if low < info.min or high > info.max:
            msg = (
                f"field {f.path}: values {low}..{high} outside {f.basetype} "
                f"[{info.min}, {info.max}]"
            )
            raise InputError(msg)
    if f.basetype == "float32" and array.size:
        with np.errstate(invalid="ignore"):
            too_large = np.isfinite(array) & (np.abs(array) > _FLOAT32_MAX)
        if too_large.any():
            msg = f"field {f.path}: {array[too_large].flat[0]} is too large for float32"
            raise InputError(msg)
    if f.basetype == "bool":
        array = array != 0
    return array.astype(f.dtype.newbyteorder(order))


def _columns(
    layout: CdrLayout, columns: Mapping[str, Any], count: int, order: ByteOrder
) -> dict[str, Any]:
    missing = [p for p in layout.paths if p not in columns]
    unknown = [p for p in columns if p not in layout.paths]
    if missing or unknown:
        detail = "; ".join(
            part
            for part in (
                f"no value for {', '.join(missing)}" if missing else "",
                f"no such field {', '.join(unknown)}" if unknown else "",
            )
            if part
        )
        msg = f"{layout.msgtype}: {detail} (its fields: {', '.join(layout.paths)})"
        raise InputError(msg)
    return {
        f.path: _text(f, columns[f.path], count)
        if f.is_string
        else _number(f, columns[f.path], count, order)
        for f in layout.fields
    }


def _string_groups(
    texts: dict[str, _Text], count: int
) -> tuple[list[NDArray[np.intp]], list[dict[str, int]]]:
    """Messages grouped by their string byte lengths: (indices, path -> length) per group."""
    fixed = {p: len(t.values[0]) for p, t in texts.items() if t.index is None}
    varying = {p: s for p, t in texts.items() if (s := t.sizes()) is not None}
    if not varying:
        return [np.arange(count)], [fixed]
    # One integer key per message (mixed radix of the lengths): a 1-d sort, not unique(axis=0).
    key = np.zeros(count, dtype=np.int64)
    for lengths in varying.values():
        key = key * (int(lengths.max()) + 1) + lengths
    order = np.argsort(key, kind="stable")
    cuts = np.flatnonzero(np.diff(key[order])) + 1
    groups = np.split(order, cuts)
    sizes = [fixed | {p: int(lengths[g[0]]) for p, lengths in varying.items()} for g in groups]
    return groups, sizes


def _fill(
    layout: CdrLayout,
    values: dict[str, Any],
    rows: NDArray[np.intp],
    sizes: dict[str, int],
    little_endian: bool,
    all_rows: bool,
) -> NDArray[np.uint8]:
    """The (len(rows), L) bytes of messages `rows`, whose strings have byte lengths `sizes`."""
    starts: dict[str, int] = {}
    pos = 0
    for f in layout.fields:
        pos = aligned(pos, f.alignment)
        starts[f.path] = HEADER_SIZE + pos
        pos += 4 + sizes[f.path] + 1 if f.is_string else f.size
    grid = np.zeros((rows.size, HEADER_SIZE + pos), dtype=np.uint8)
    grid[:, 1] = int(little_endian)  # representation id CDR_LE (00 01) or CDR_BE (00 00)
    length_dtype = np.dtype(np.uint32).newbyteorder("<" if little_endian else ">")
    for f in layout.fields:
        at = starts[f.path]
        value = values[f.path]
        if not f.is_string:
            column = value if all_rows else value[rows]
            grid[:, at : at + f.size] = column.reshape(rows.size, -1).view(np.uint8)
            continue
        size = sizes[f.path]
        grid[:, at : at + 4] = np.array([size + 1], dtype=length_dtype).view(np.uint8)
        if not size:
            continue
        same = [v for v in value.values if len(v) == size]
        table = np.frombuffer(b"".join(same), dtype=np.uint8).reshape(len(same), size)
        if value.index is None:
            grid[:, at + 4 : at + 4 + size] = table[0]
        else:
            # Index of each message's value among the values of this byte length.
            position = np.full(len(value.values), -1, dtype=np.intp)
            position[[j for j, v in enumerate(value.values) if len(v) == size]] = np.arange(
                len(same)
            )
            grid[:, at + 4 : at + 4 + size] = table[position[value.index[rows]]]
    return grid


def encode_records(
    layout: CdrLayout,
    columns: Mapping[str, Any],
    count: int,
    *,
    little_endian: bool = True,
) -> list[bytes]:
    """CDR records of `count` messages, equal to rosbags' ``serialize_cdr`` of each.

    Args:
        layout: The message type's layout (:func:`cdr_layout`).
        columns: Every leaf field's values by path (e.g. ``header.stamp.sec``):
            one value for all messages, or one per message (a fixed array:
            ``(count, N)``); strings as str or an array of str.
        count: Number of messages.
        little_endian: CDR_LE (rosbags' default on this machine) or CDR_BE.

    Raises:
        InputError: A field without a value, a column for no field, a column
            of the wrong length or kind, or a value its type cannot hold.
    """
    order: ByteOrder = "<" if little_endian else ">"
    values = _columns(layout, columns, count, order)
    if not count:
        return []
    texts = {p: v for p, v in values.items() if isinstance(v, _Text)}
    groups, sizes = _string_groups(texts, count)
    out: list[bytes] = [b""] * count
    for rows, group_sizes in zip(groups, sizes, strict=True):
        if not rows.size:
            continue
        grid = _fill(layout, values, rows, group_sizes, little_endian, rows.size == count)
        data, width = grid.tobytes(), grid.shape[1]
        records = [data[k : k + width] for k in range(0, len(data), width)]
        if len(groups) == 1:
            return records
        for i, record in zip(rows.tolist(), records, strict=True):
            out[i] = record
    return out
