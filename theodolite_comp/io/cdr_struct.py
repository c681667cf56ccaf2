"""One CDR record at a time with :mod:`struct`: the codecs for a node's usual batch of one.

The column-wise codecs (:mod:`.cdr_encoding`, :mod:`.cdr_decoding`) cost some
150 µs of numpy set-up per batch; a node that keeps up takes one message per
callback (an attitude sample at 200 Hz). These pack or unpack one message of a
:class:`CdrLayout` with a :class:`struct.Struct` made once per shape (the string
lengths for the encoder, the alignment phase after each string for the
decoder), the same bytes and values as the column-wise codecs and rosbags
(tested): 3-6 µs a message.

Values are given and returned in the layout's field order (:attr:`CdrLayout.paths`):
a number, a sequence of ``count`` numbers for a fixed array, a str for a string.
"""

from __future__ import annotations

import operator
import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from theodolite_comp.errors import InputError
from theodolite_comp.io.cdr_decoding import MAX_TRAILING
from theodolite_comp.io.cdr_layout import HEADER_SIZE, CdrField, CdrLayout, aligned

#: struct's code of each base type (its standard size is the CDR size).
_CODES = {
    "bool": "?",
    "byte": "B",
    "char": "B",
    "int8": "b",
    "uint8": "B",
    "int16": "h",
    "uint16": "H",
    "int32": "i",
    "uint32": "I",
    "int64": "q",
    "uint64": "Q",
    "float32": "f",
    "float64": "d",
}
#: The alignments repeat every 8 bytes (the largest primitive's).
_PHASES = 8


def _code(f: CdrField) -> str:
    return f"{f.count}{_CODES[f.basetype]}" if f.count else _CODES[f.basetype]


def _padding(pos: int, f: CdrField) -> tuple[str, int]:
    """The pad bytes before field `f` at offset `pos` (after the header), and its offset."""
    start = aligned(pos, f.alignment)
    return ("x" * (start - pos), start)


class RecordEncoder:
    """CDR records of one message type, one at a time (``encode_records``' bytes for each).

    Raises (:meth:`encode`):
        InputError: A value its field cannot hold (the field named), or the wrong
            number of values.
    """

    def __init__(self, layout: CdrLayout, *, little_endian: bool = True) -> None:
        self.layout = layout
        self._order = "<" if little_endian else ">"
        self._header = bytes([0, int(little_endian), 0, 0])
        self._fields = layout.fields
        self._paths = layout.paths
        self._kinds = tuple(
            2 if f.is_string else (1 if f.count else 0) for f in layout.fields
        )  # 0 a number, 1 a fixed array, 2 a string
        self._structs: dict[tuple[int, ...], struct.Struct] = {}

    def _struct(self, lengths: tuple[int, ...]) -> struct.Struct:
        """The record's struct for strings of these byte lengths (NUL excluded)."""
        codes = [self._order]
        pos = 0
        text = iter(lengths)
        for f in self._fields:
            pad, pos = _padding(pos, f)
            codes.append(pad)
            if f.is_string:
                n = next(text)
                codes.append(f"I{n}sx")
                pos += 4 + n + 1
            else:
                codes.append(_code(f))
                pos += f.size
        made = struct.Struct("".join(codes))
        self._structs[lengths] = made
        return made

    def encode(self, values: Sequence[Any]) -> bytes:
        """One message's CDR record; ``values`` one per field, in the layout's order."""
        if len(values) != len(self._fields):
            msg = f"{self.layout.msgtype}: {len(values)} values for {len(self._fields)} fields"
            raise InputError(msg)
        args: list[Any] = []
        lengths: list[int] = []
        for kind, value in zip(self._kinds, values, strict=True):
            if kind == 0:
                args.append(value)
            elif kind == 1:
                args.extend(value)
            else:
                data = value.encode()
                lengths.append(len(data))
                args.append(len(data) + 1)
                args.append(data)
        key = tuple(lengths)
        packer = self._structs.get(key) or self._struct(key)
        try:
            return self._header + packer.pack(*args)
        except (struct.error, OverflowError, TypeError) as err:
            raise self._refusal(values, err) from err

    def encode_mapping(self, values: Mapping[str, Any]) -> bytes:
        """:meth:`encode` of the values by path (a field without one is named)."""
        try:
            ordered = [values[p] for p in self._paths]
        except KeyError:
            missing = [p for p in self.layout.paths if p not in values]
            msg = f"{self.layout.msgtype}: no value for {', '.join(missing)}"
            raise InputError(msg) from None
        return self.encode(ordered)

    def _refusal(self, values: Sequence[Any], err: Exception) -> InputError:
        """The first field whose value struct refuses, named."""
        for f, value in zip(self._fields, values, strict=True):
            try:
                if f.is_string:
                    value.encode()
                elif f.count:
                    if len(value) != f.count:
                        return InputError(f"field {f.path}: expected {f.count} values")
                    struct.pack(self._order + _code(f), *value)
                else:
                    struct.pack(self._order + _code(f), value)
            except (struct.error, OverflowError, TypeError, AttributeError) as bad:
                return InputError(f"field {f.path}: {value!r} is no {f.basetype} ({bad})")
        return InputError(f"{self.layout.msgtype}: {err}")


@dataclass(frozen=True)
class _Run:
    """Consecutive fields without a string, as one struct per alignment phase."""

    fields: tuple[CdrField, ...]
    structs: tuple[tuple[struct.Struct, int], ...]  # per phase: the struct, bytes it spans


def _runs(layout: CdrLayout, order: str) -> tuple[_Run | None, ...]:
    """The layout as runs of fixed fields and strings (None), in order."""
    out: list[_Run | None] = []
    run: list[CdrField] = []

    def close() -> None:
        if run:
            structs = []
            for phase in range(_PHASES):
                codes, pos = [order], phase
                for f in run:
                    pad, pos = _padding(pos, f)
                    codes += [pad, _code(f)]
                    pos += f.size
                structs.append((struct.Struct("".join(codes)), pos - phase))
            out.append(_Run(tuple(run), tuple(structs)))
            run.clear()

    for f in layout.fields:
        if f.is_string:
            close()
            out.append(None)
        else:
            run.append(f)
    close()
    return tuple(out)


class _RefusedError(Exception):
    """A record the fast path leaves to the fallback."""


def _string(record: bytes, pos: int, end: int, order: str, out: list[Any]) -> int:
    """The string whose length is at ``pos`` (after the header) appended; the next offset.

    Raises:
        _RefusedError: a length below 1 or past the record's ``end``, or no NUL at the end.
    """
    n: int = struct.unpack_from(order + "I", record, HEADER_SIZE + pos)[0]
    start = HEADER_SIZE + pos + 4
    if n < 1 or pos + 4 + n > end or record[start + n - 1] != 0:
        raise _RefusedError
    out.append(record[start : start + n - 1].decode())
    return pos + 4 + n


class RecordDecoder:
    """One message's values from its CDR record (``decode_records``' values for each).

    A record decoded here is one rosbags would accept as it is (the rules of
    :mod:`.cdr_decoding`); any other goes to ``fallback`` (e.g. rclpy's
    deserializer and :func:`values_of`), which decodes it or raises.
    """

    def __init__(self, layout: CdrLayout, fallback: Callable[[bytes], tuple[Any, ...]]) -> None:
        self.layout = layout
        self._fallback = fallback
        self._runs = {order: _runs(layout, order) for order in ("<", ">")}
        self._shapes = tuple(f.count for f in layout.fields)
        self._arrays = any(self._shapes)

    def decode(self, record: bytes) -> tuple[Any, ...]:
        """The record's values in the layout's order (a fixed array as a tuple)."""
        values = self._fast(record)
        return self._fallback(record) if values is None else values

    def _fast(self, record: bytes) -> tuple[Any, ...] | None:
        if len(record) < HEADER_SIZE or record[0] != 0 or record[1] not in (0, 1):
            return None
        order = "<" if record[1] else ">"
        end = len(record) - HEADER_SIZE
        flat: list[Any] = []
        pos = 0
        try:
            for run in self._runs[order]:
                if run is None:
                    pos = _string(record, aligned(pos, 4), end, order, flat)
                    continue
                packer, span = run.structs[pos % _PHASES]
                if pos + span > end:
                    return None
                flat.extend(packer.unpack_from(record, HEADER_SIZE + pos))
                pos += span
        except (struct.error, UnicodeDecodeError, _RefusedError):
            return None
        if end - pos > MAX_TRAILING:
            return None
        if not self._arrays:
            return tuple(flat)
        out: list[Any] = []
        k = 0
        for count in self._shapes:
            if count:
                out.append(tuple(flat[k : k + count]))
                k += count
            else:
                out.append(flat[k])
                k += 1
        return tuple(out)


def values_of(layout: CdrLayout, msg: Any) -> tuple[Any, ...]:
    """A message object's values (rclpy's or rosbags') in the layout's order, as decoded."""
    out: list[Any] = []
    for f in layout.fields:
        value: Any = msg
        for name in f.path.split("."):
            value = getattr(value, name)
        out.append(
            tuple(value.tolist() if hasattr(value, "tolist") else value) if f.count else value
        )
    return tuple(out)


def path_picker(layout: CdrLayout, paths: Sequence[str]) -> Callable[[tuple[Any, ...]], Any]:
    """The values at ``paths``, in that order, of a record's values in the layout's order
    (:meth:`RecordDecoder.decode`); a tuple for two paths or more."""
    return operator.itemgetter(*(layout.paths.index(p) for p in paths))
