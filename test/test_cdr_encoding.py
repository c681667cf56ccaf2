"""The vectorized CDR encoder: the very bytes of rosbags' serializer, and refusals by name.

CompensatedAngles as the package defines it, and as it may grow (float64
fields added in the middle or after the final uint8), from the message
definition alone: the encoder knows no field list of its own.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cdr_messages import TEXT, build, leaf_values, text_array
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from theodolite_comp.errors import InputError
from theodolite_comp.io import bag_writing
from theodolite_comp.io.bag_files import BagReader, BagWriter
from theodolite_comp.io.bag_writing import (
    COMPENSATED_TOPIC,
    COMPENSATED_TYPE,
    compensated_columns,
    write_compensated,
)
from theodolite_comp.io.cdr_encoding import encode_records
from theodolite_comp.io.cdr_layout import CdrLayout, cdr_layout
from theodolite_comp.io.interfaces import message_definition, typestore
from theodolite_comp.method.compensation import CompensationResult
from theodolite_comp.procedure.series import TheodoliteSeries
from theodolite_comp.procedure.stream_compensation import CompensatedBatch

#: Two float64 fields a later CompensatedAngles may gain (as it gained its stddev ones).
NEW_FIELDS = "float64 extra_azimuth\nfloat64 extra_elevation\n"


def _layout(store: Typestore, msgtype: str) -> CdrLayout:
    layout = cdr_layout(store, msgtype)
    assert layout is not None
    return layout


def _grown_store(where: str) -> Typestore:
    """A typestore whose CompensatedAngles has NEW_FIELDS `where` ("middle", "end")."""
    text = message_definition(COMPENSATED_TYPE)
    if where == "middle":
        text = text.replace("string calibration_id", NEW_FIELDS + "string calibration_id")
    else:
        text = text.rstrip("\n") + "\n" + NEW_FIELDS
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(text, COMPENSATED_TYPE))
    return store


def _columns_of(store: Typestore, drawn: list[dict[str, Any]]) -> dict[str, Any]:
    """Column per leaf path; strings as the tools hold them (str_, or object with a final NUL)."""
    layout = _layout(store, COMPENSATED_TYPE)
    columns: dict[str, Any] = {}
    for f in layout.fields:
        values = [d[f.path] for d in drawn]
        columns[f.path] = text_array(values) if f.is_string else np.array(values, dtype=f.dtype)
    return columns


STORES: dict[str, Callable[[], Typestore]] = {
    "package": typestore,
    "fields added in the middle": lambda: _grown_store("middle"),
    "fields added after the end": lambda: _grown_store("end"),
}


@pytest.mark.parametrize("which", list(STORES))
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_bytes_equal_rosbags_serializer(which: str, data: st.DataObject) -> None:
    store = STORES[which]()
    layout = _layout(store, COMPENSATED_TYPE)
    if which != "package":
        assert {"extra_azimuth", "extra_elevation"} <= set(layout.paths)
    drawn = data.draw(
        st.lists(st.fixed_dictionaries(leaf_values(store, COMPENSATED_TYPE)), max_size=24)
    )
    little_endian = data.draw(st.booleans())
    records = encode_records(
        layout, _columns_of(store, drawn), len(drawn), little_endian=little_endian
    )
    assert len(records) == len(drawn)
    for values, record in zip(drawn, records, strict=True):
        message = build(store, COMPENSATED_TYPE, values)
        expected = store.serialize_cdr(message, COMPENSATED_TYPE, little_endian=little_endian)
        assert record == bytes(expected)


@settings(max_examples=30, deadline=None)
@given(frame=TEXT, calibration=TEXT, n=st.integers(0, 9))
def test_single_values_serve_every_message(frame: str, calibration: str, n: int) -> None:
    """A str or a number for a whole column: the same bytes as that value in every message."""
    store = typestore()
    layout = _layout(store, COMPENSATED_TYPE)
    columns: dict[str, Any] = dict.fromkeys(layout.paths, 0.25)
    columns.update(
        {
            "header.stamp.sec": np.arange(n),
            "header.stamp.nanosec": 7,
            "header.frame_id": frame,
            "target_id": np.array([f"T{k}" * k for k in range(n)], dtype=np.str_),
            "calibration_id": calibration,
            "status": np.uint8(2),
        }
    )
    records = encode_records(layout, columns, n)
    for k, record in enumerate(records):
        values = dict(columns)
        values.update(
            {
                "header.stamp.sec": k,
                "target_id": f"T{k}" * k,
                "status": 2,
                "header.stamp.nanosec": 7,
            }
        )
        assert record == bytes(
            store.serialize_cdr(build(store, COMPENSATED_TYPE, values), COMPENSATED_TYPE)
        )


def _valid_columns(n: int = 3) -> dict[str, Any]:
    layout = _layout(typestore(), COMPENSATED_TYPE)
    columns: dict[str, Any] = dict.fromkeys(layout.paths, np.zeros(n))
    columns.update(
        {
            "header.stamp.sec": np.zeros(n, dtype=np.int64),
            "header.stamp.nanosec": np.zeros(n, dtype=np.int64),
            "header.frame_id": "station",
            "target_id": np.array(["a"] * n),
            "calibration_id": "",
            "status": np.zeros(n, dtype=np.uint8),
        }
    )
    return columns


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"azimuth": None}, r"no value for azimuth \(its fields: header.stamp.sec, "),
        ({"azimuth_sigma": np.zeros(3)}, r"no such field azimuth_sigma"),
        (
            {"status": np.array([0, 1, 256])},
            r"field status: values 0..256 outside uint8 \[0, 255\]",
        ),
        ({"header.stamp.sec": np.array([0, 2**31, 0])}, r"field header.stamp.sec: values .* int32"),
        (
            {"status": np.array([0.0, 1.0, 2.0])},
            r"field status: expected uint8 values, got float64",
        ),
        ({"azimuth": np.zeros(4)}, r"field azimuth: expected shape \(3,\)"),
        ({"target_id": np.array([1, 2, 3])}, r"field target_id: expected a str or 3 strings"),
    ],
    ids=["missing", "unknown", "uint8 range", "int32 range", "float for int", "length", "not text"],
)
def test_values_rosbags_would_refuse_are_refused_by_name(
    change: dict[str, Any], message: str
) -> None:
    columns = _valid_columns()
    for path, value in change.items():
        if value is None:
            del columns[path]
        else:
            columns[path] = value
    with pytest.raises(InputError, match=message):
        encode_records(_layout(typestore(), COMPENSATED_TYPE), columns, 3)


@dataclass(frozen=True)
class _ResultWithExtra(CompensationResult):
    """What the result may become: two more per-measurement attributes."""

    extra_azimuth: np.ndarray
    extra_elevation: np.ndarray


def _batch(n: int, result_type: type[CompensationResult] = CompensationResult) -> CompensatedBatch:
    """A batch of `n` distinct values per field; any per-sample field not named here: k * 1e-7."""
    k = np.arange(n, dtype=np.float64)
    values: dict[str, Any] = {
        "azimuth": 0.1 * k,
        "elevation": 0.01 * k,
        "raw_azimuth": 0.1 * k + 1e-5,
        "raw_elevation": 0.01 * k - 1e-5,
        "correction_azimuth": np.full(n, 1e-5),
        "correction_elevation": np.full(n, -1e-5),
        "status": (np.arange(n) % 3).astype(np.uint8),
        "calibration_id": "cal-7",
        "method": "linearized",
        "extra_azimuth": 1e-6 * k,
        "extra_elevation": 2e-6 * k,
    }
    names = [f.name for f in fields(result_type)]
    result = result_type(**{name: values.get(name, 1e-7 * k) for name in names})
    return CompensatedBatch(result=result, invalid_reason=np.zeros(n, dtype=np.uint8))


def _measurements(n: int) -> TheodoliteSeries:
    return TheodoliteSeries(
        stamp_ns=1_700_000_000_000_000_000 + 20_000_000 * np.arange(n, dtype=np.int64),
        target_id=np.array(["", "M1", "GPS-é"] * n, dtype=np.str_)[:n],
        azimuth=np.zeros(n),
        elevation=np.zeros(n),
        frame_id=np.full(n, "deck"),
    )


def test_new_result_fields_reach_the_message_without_code() -> None:
    """A field of the .msg gets the result's attribute of the same name; missing: refused."""
    store = _grown_store("middle")
    layout = _layout(store, COMPENSATED_TYPE)
    n = 5
    columns = compensated_columns(layout, _measurements(n), _batch(n, _ResultWithExtra), "st")
    records = encode_records(layout, columns, n)
    decoded: list[Any] = [store.deserialize_cdr(r, COMPENSATED_TYPE) for r in records]
    assert [m.extra_azimuth for m in decoded] == pytest.approx(1e-6 * np.arange(n), abs=0)
    assert [m.extra_elevation for m in decoded] == pytest.approx(2e-6 * np.arange(n), abs=0)
    assert [m.header.frame_id for m in decoded] == ["st"] * n
    plain = compensated_columns(layout, _measurements(n), _batch(n), "st")
    with pytest.raises(InputError, match="no value for extra_azimuth, extra_elevation"):
        encode_records(layout, plain, n)


def test_written_bag_holds_what_rosbags_would_have_serialized(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """write_compensated in chunks of 4: every record, stamp and order as the naive loop's."""
    monkeypatch.setattr(bag_writing, "CHUNK_MESSAGES", 4)
    n = 11
    measurements, batch = _measurements(n), _batch(n)
    with BagWriter(tmp_path / "out") as writer:
        assert write_compensated(writer, measurements, batch, station_frame_id="station") == n
    store = typestore()
    layout = _layout(store, COMPENSATED_TYPE)
    r = batch.result
    with BagReader(tmp_path / "out") as reader:
        written = list(reader.raw_messages([COMPENSATED_TOPIC]))
    assert len(written) == n
    for k, (topic, msgtype, stamp, raw) in enumerate(written):
        stamp_k = int(measurements.stamp_ns[k])
        # Every field of the definition: the header and target_id from the measurement,
        # the others from the result's attribute of the same name, serialized by rosbags.
        values: dict[str, Any] = {
            "header.stamp.sec": stamp_k // 10**9,
            "header.stamp.nanosec": stamp_k % 10**9,
            "header.frame_id": "station",
            "target_id": str(measurements.target_id[k]),
            "calibration_id": "cal-7",
        }
        for path in layout.paths:
            if path not in values:
                values[path] = getattr(r, path)[k].item()
        expected = build(store, COMPENSATED_TYPE, values)
        assert (topic, msgtype, stamp) == (COMPENSATED_TOPIC, COMPENSATED_TYPE, stamp_k)
        assert raw == bytes(store.serialize_cdr(expected, COMPENSATED_TYPE))
