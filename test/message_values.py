"""Distinct, exactly representable values for every field of a message, for round trips.

Each field gets a value derived from its position, so a field swapped or lost
in transit shows as a mismatch. Values are built from the rosbags field
definitions (the .msg text), independently of the rclpy classes under test.
"""

from __future__ import annotations

import importlib
import itertools
from typing import Any

import numpy as np
from rosbags.typesys.store import Typestore

_INT_TYPES = {
    "uint8",
    "int8",
    "uint16",
    "int16",
    "uint32",
    "int32",
    "uint64",
    "int64",
    "byte",
    "char",
}


def _base_value(basetype: str, seed: int) -> Any:
    if basetype == "string":
        return f"value-{seed}-é"  # non-ASCII: checks UTF-8 on the wire
    if basetype == "bool":
        return seed % 2 == 1
    if basetype in _INT_TYPES:
        return seed % 100 + 1
    if basetype in {"float32", "float64"}:
        return seed + 0.25  # exact in float32 too
    msg = f"no test value for base type {basetype}"
    raise AssertionError(msg)


def _fields(store: Typestore, typename: str) -> list[tuple[str, Any]]:
    """(name, rosbags field descriptor) of each field, untyped for easy unpacking."""
    return list(store.fielddefs[typename][1])


def values_for(store: Typestore, typename: str, seed: int = 1) -> dict[str, Any]:
    """Nested dict of field values for `typename` (rosbags name, e.g. pkg/msg/Name)."""
    fields = _fields(store, typename)
    out: dict[str, Any] = {}
    for index, (name, desc) in enumerate(fields):
        field_seed = seed * 31 + index
        kind = desc[0].name
        if kind == "BASE":
            out[name] = _base_value(desc[1][0], field_seed)
        elif kind == "NAME":
            out[name] = values_for(store, desc[1], field_seed)
        elif kind == "ARRAY":
            (_, (basetype, _)), length = desc[1]
            out[name] = [_base_value(basetype, field_seed + k) for k in range(length)]
        elif kind == "SEQUENCE":
            (_, (basetype, _)), _ = desc[1]
            # A length of its own per field (1-4), so that lost or swapped elements show.
            out[name] = [_base_value(basetype, field_seed + k) for k in range(1 + field_seed % 4)]
        else:
            msg = f"no test values for {kind} field {typename}.{name}"
            raise AssertionError(msg)
    return out


def rosbags_message(store: Typestore, typename: str, values: dict[str, Any]) -> Any:
    """A rosbags message object holding `values`."""
    fields = _fields(store, typename)
    kwargs: dict[str, Any] = {}
    for name, desc in fields:
        kind = desc[0].name
        if kind == "NAME":
            kwargs[name] = rosbags_message(store, desc[1], values[name])
        elif kind in ("ARRAY", "SEQUENCE"):
            basetype = desc[1][0][1][0]
            if basetype == "string":
                kwargs[name] = list(values[name])
            else:
                dtype = np.float32 if basetype == "float32" else np.float64
                kwargs[name] = np.array(values[name], dtype=dtype)
        else:
            kwargs[name] = values[name]
    return store.types[typename](**kwargs)


def rclpy_class(typename: str) -> Any:
    """The rclpy message class of a rosbags type name."""
    package, kind, name = typename.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def rclpy_message(store: Typestore, typename: str, values: dict[str, Any]) -> Any:
    """An rclpy message object holding `values`."""
    fields = _fields(store, typename)
    msg = rclpy_class(typename)()
    for name, desc in fields:
        if desc[0].name == "NAME":
            setattr(msg, name, rclpy_message(store, desc[1], values[name]))
        else:
            setattr(msg, name, values[name])
    return msg


def as_values(store: Typestore, typename: str, msg: Any) -> dict[str, Any]:
    """Nested dict of the field values of an rclpy or rosbags message."""
    fields = _fields(store, typename)
    out: dict[str, Any] = {}
    for name, desc in fields:
        value = getattr(msg, name)
        kind = desc[0].name
        if kind == "NAME":
            out[name] = as_values(store, desc[1], value)
        elif kind in ("ARRAY", "SEQUENCE"):
            out[name] = [v.item() if hasattr(v, "item") else v for v in value]
        else:
            out[name] = value.item() if hasattr(value, "item") else value
    return out


def dont_care_positions(store: Typestore, typename: str, raw: bytes) -> set[int]:
    """Byte positions of `raw` whose value changes no decoded field: CDR alignment padding.

    Fast CDR (rclpy) leaves padding bytes as it found them in memory while rosbags
    writes zeros, so byte equality of two encoders means equality outside these.
    """
    reference = as_values(store, typename, store.deserialize_cdr(raw, typename))
    positions = set()
    for index in range(4, len(raw)):  # the 4-byte encapsulation header always counts
        mutated = bytearray(raw)
        mutated[index] ^= 0xFF
        try:
            decoded = as_values(store, typename, store.deserialize_cdr(bytes(mutated), typename))
        except Exception:
            continue
        if decoded == reference:
            positions.add(index)
    return positions


def assert_cdr_equal(store: Typestore, typename: str, ours: bytes, theirs: bytes) -> None:
    """Equal length, equal bytes outside alignment padding, and padding only in small gaps."""
    assert len(ours) == len(theirs), f"{typename}: {len(ours)} != {len(theirs)} bytes"
    padding = dont_care_positions(store, typename, ours) | dont_care_positions(
        store, typename, theirs
    )
    differing = {i for i, (a, b) in enumerate(zip(ours, theirs, strict=True)) if a != b}
    assert differing <= padding, f"{typename}: bytes differ at {sorted(differing - padding)}"
    runs = sorted(padding)
    longest = run = 1
    for a, b in itertools.pairwise(runs):
        run = run + 1 if b == a + 1 else 1
        longest = max(longest, run)
    assert not padding or longest <= 8, f"{typename}: {longest} don't-care bytes in a row"
