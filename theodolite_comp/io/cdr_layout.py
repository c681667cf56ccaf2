"""Where each field of a ROS 2 message lies in its CDR bytes, for the vectorized codecs.

A message is flattened to its leaf fields in wire order (nested messages
inlined, e.g. ``header.stamp.sec``). The rules are rosbags' (and rmw's) for
classic CDR: after the 4-byte encapsulation header, each primitive is aligned
to its own size (1, 2, 4 or 8 bytes, counted from the end of the header), a
fixed array to its element's size, a string's uint32 length (NUL included) to
4, its bytes follow unaligned. Only strings make the layout vary from one
message to the next.

The layout is read from a typestore's field definitions (the `.msg` text), so
a field added to a message is picked up without code changes. Types with a
part the codecs do not handle (sequences, wstrings, float128, arrays of
strings or of messages) have no layout: their messages go through rosbags.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from rosbags.interfaces import Nodetype
from rosbags.typesys.store import Typestore

#: numpy dtype (native order) of each base type the codecs handle; its size is its alignment.
BASE_DTYPES: dict[str, np.dtype[np.generic]] = {
    "bool": np.dtype(np.bool_),
    "byte": np.dtype(np.uint8),
    "char": np.dtype(np.uint8),
    "int8": np.dtype(np.int8),
    "uint8": np.dtype(np.uint8),
    "int16": np.dtype(np.int16),
    "uint16": np.dtype(np.uint16),
    "int32": np.dtype(np.int32),
    "uint32": np.dtype(np.uint32),
    "int64": np.dtype(np.int64),
    "uint64": np.dtype(np.uint64),
    "float32": np.dtype(np.float32),
    "float64": np.dtype(np.float64),
}

STRING = "string"

#: numpy byte order of little-endian (CDR_LE) or big-endian (CDR_BE) data.
ByteOrder = Literal["<", ">"]

#: The CDR encapsulation header: representation id (CDR_BE 0x0000, CDR_LE 0x0001), options.
HEADER_SIZE = 4


@dataclass(frozen=True)
class CdrField:
    """One leaf field: a primitive, a fixed array of primitives, or a string."""

    path: str  # dotted, e.g. "header.stamp.sec"
    basetype: str  # a key of BASE_DTYPES, or "string"
    count: int = 0  # 0: a scalar; N: a fixed array of N

    @property
    def is_string(self) -> bool:
        return self.basetype == STRING

    @property
    def dtype(self) -> np.dtype[np.generic]:
        """The value's numpy dtype (native byte order); strings have none."""
        return BASE_DTYPES[self.basetype]

    @property
    def alignment(self) -> int:
        """Alignment of the field's first byte (a string's: of its length)."""
        return 4 if self.is_string else self.dtype.itemsize

    @property
    def size(self) -> int:
        """Bytes of a primitive or fixed array (a string's vary)."""
        return self.dtype.itemsize * max(self.count, 1)


@dataclass(frozen=True)
class CdrLayout:
    """The leaf fields of one message type, in wire order."""

    msgtype: str
    fields: tuple[CdrField, ...]

    @property
    def paths(self) -> tuple[str, ...]:
        return tuple(f.path for f in self.fields)

    def field(self, path: str) -> CdrField:
        """The field at `path`.

        Raises:
            KeyError: The message has no such field (the message names the fields it has).
        """
        for f in self.fields:
            if f.path == path:
                return f
        msg = f"{self.msgtype} has no field {path!r}; its fields: {', '.join(self.paths)}"
        raise KeyError(msg)


def aligned(pos: int, alignment: int) -> int:
    """`pos` rounded up to a multiple of `alignment` (a power of two)."""
    return (pos + alignment - 1) & -alignment


def _leaves(store: Typestore, msgtype: str, prefix: str) -> list[CdrField] | None:
    out: list[CdrField] = []
    for name, desc in store.get_msgdef(msgtype).fields:
        path = f"{prefix}{name}"
        kind = desc[0]
        if kind == Nodetype.NAME:
            inner = _leaves(store, str(desc[1]), f"{path}.")
            if inner is None:
                return None
            out.extend(inner)
        elif kind == Nodetype.BASE:
            basetype = desc[1][0]
            if basetype != STRING and basetype not in BASE_DTYPES:
                return None
            out.append(CdrField(path, basetype))
        elif kind == Nodetype.ARRAY:
            array: Any = desc[1]
            (subkind, subdesc), length = array
            # rosbags decodes bool arrays by reinterpreting bytes; leave those to it.
            if subkind != Nodetype.BASE or subdesc[0] not in BASE_DTYPES or subdesc[0] == "bool":
                return None
            out.append(CdrField(path, subdesc[0], int(length)))
        else:  # a sequence: its length varies, and so would the columns
            return None
    return out


def cdr_layout(store: Typestore, msgtype: str) -> CdrLayout | None:
    """The flattened layout of `msgtype` in `store`, or None if the codecs cannot handle it.

    Raises:
        KeyError: `store` does not know `msgtype` (rosbags' error).
    """
    fields = _leaves(store, msgtype, "")
    if not fields:
        return None
    return CdrLayout(msgtype, tuple(fields))
