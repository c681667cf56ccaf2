"""Hypothesis strategies for whole messages of any type, built from its rosbags field definitions.

A message is drawn as its leaf values (path -> value, e.g. ``header.frame_id``),
then assembled into a rosbags message object; strings include non-ASCII text
and every length from 0 to 16 characters (so every alignment after them).
"""

from __future__ import annotations

from operator import attrgetter
from typing import Any

import numpy as np
from hypothesis import strategies as st
from rosbags.interfaces import Nodetype
from rosbags.typesys.store import Typestore

#: Any text CDR can carry: UTF-8, so no surrogates; NUL characters included.
TEXT = st.text(alphabet=st.characters(exclude_categories=["Cs"]), max_size=16)
#: Text without NUL: what rclpy carries (it cuts a string at its first NUL, C-style).
C_TEXT = st.text(
    alphabet=st.characters(exclude_categories=["Cs"], exclude_characters="\x00"), max_size=16
)


def base_values(basetype: str, text: st.SearchStrategy[str] = TEXT) -> st.SearchStrategy[Any]:
    """Every value a field of `basetype` can take (floats: NaN, infinities, -0.0 included)."""
    if basetype == "string":
        return text
    if basetype == "bool":
        return st.booleans()
    if basetype == "float64":
        return st.floats(width=64)
    if basetype == "float32":
        return st.floats(width=32, allow_nan=False)
    dtype = np.dtype({"byte": "uint8", "char": "uint8"}.get(basetype, basetype))
    info = np.iinfo(dtype)
    return st.integers(int(info.min), int(info.max))


def leaf_values(
    store: Typestore, msgtype: str, text: st.SearchStrategy[str] = TEXT, prefix: str = ""
) -> dict[str, Any]:
    """path -> strategy of every leaf field (fixed arrays: lists of their length)."""
    out: dict[str, Any] = {}
    for name, desc in store.get_msgdef(msgtype).fields:
        path = f"{prefix}{name}"
        if desc[0] == Nodetype.NAME:
            out.update(leaf_values(store, str(desc[1]), text, f"{path}."))
        elif desc[0] == Nodetype.BASE:
            out[path] = base_values(desc[1][0], text)
        else:
            array: Any = desc[1]
            (_, (basetype, _)), length = array
            out[path] = st.lists(base_values(basetype, text), min_size=length, max_size=length)
    return out


def leaves(
    store: Typestore, msgtype: str, text: st.SearchStrategy[str] = TEXT
) -> st.SearchStrategy[dict[str, Any]]:
    """One message as its leaf values."""
    return st.fixed_dictionaries(leaf_values(store, msgtype, text))


def text_array(values: list[str]) -> np.ndarray:
    """Strings as the tools hold them: str_, or object when one ends in NUL (str_ drops it)."""
    exact = any(v.endswith("\x00") for v in values)
    return np.array(values, dtype=object if exact else np.str_).reshape(len(values))


def build(store: Typestore, msgtype: str, values: dict[str, Any], prefix: str = "") -> Any:
    """The rosbags message of `msgtype` holding the leaf `values`."""
    kwargs: dict[str, Any] = {}
    for name, desc in store.get_msgdef(msgtype).fields:
        path = f"{prefix}{name}"
        if desc[0] == Nodetype.NAME:
            kwargs[name] = build(store, str(desc[1]), values, f"{path}.")
        elif desc[0] == Nodetype.ARRAY:
            basetype = desc[1][0][1][0]
            dtype = {"byte": "uint8", "char": "uint8", "bool": "bool"}.get(basetype, basetype)
            kwargs[name] = np.array(values[path], dtype=dtype)
        else:
            kwargs[name] = values[path]
    return store.types[msgtype](**kwargs)


def field_of(message: Any, path: str) -> Any:
    return attrgetter(path)(message)


def same_values(column: np.ndarray, expected: list[Any], basetype: str) -> bool:
    """Exact equality: floats bit for bit (NaN payloads, -0.0), strings and ints as they are."""
    if basetype == "string":
        return bool(column.tolist() == expected)
    reference = np.array(expected, dtype=column.dtype).reshape(column.shape)
    if column.dtype.kind == "f":
        bits = np.uint64 if column.dtype.itemsize == 8 else np.uint32
        return bool(np.array_equal(column.view(bits), reference.view(bits)))
    return bool(np.array_equal(column, reference))
