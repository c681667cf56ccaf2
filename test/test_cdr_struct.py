"""The one-record CDR codecs (struct): rosbags' bytes and values, the fallback, refusals by name.

Every message type of the package and the standard ones the nodes take, drawn
with any values and strings of every length (so every alignment after them),
in either byte order; and the fusion node's messages against rclpy's own
(de)serialization, below and above the batch size where the node switches
to the column-wise encoder.
"""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np
import pytest
from cdr_messages import C_TEXT, TEXT, build, leaves
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import NavSatFix

from theodolite_comp.errors import InputError
from theodolite_comp.io.cdr_decoding import decode_records
from theodolite_comp.io.cdr_layout import CdrLayout, cdr_layout
from theodolite_comp.io.cdr_struct import RecordDecoder, RecordEncoder, values_of
from theodolite_comp.io.interfaces import typestore
from theodolite_comp.nodes.serialized_state import (
    VECTOR_STATES,
    attitude_samples,
    fix_samples,
    ship_state_records,
)
from theodolite_comp_msgs.msg import ShipAttitude, ShipState

TYPES = [
    "theodolite_comp_msgs/msg/ShipState",
    "theodolite_comp_msgs/msg/ShipAttitude",
    "theodolite_comp_msgs/msg/TheodoliteAngles",
    "theodolite_comp_msgs/msg/CompensatedAngles",
    "sensor_msgs/msg/NavSatFix",
    "sensor_msgs/msg/Imu",
]


def _layout(msgtype: str) -> CdrLayout:
    found = cdr_layout(typestore(), msgtype)
    assert found is not None
    return found


def _refuse(raw: bytes | memoryview) -> tuple[Any, ...]:
    raise AssertionError("the fast path refused a record rosbags accepts")


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


def _float32(layout: CdrLayout, values: dict[str, Any]) -> dict[str, Any]:
    """float32 fields as they come back (rounded to float32)."""
    out = dict(values)
    for f in layout.fields:
        if f.basetype == "float32":
            pack = struct.Struct("<f")
            if f.count:
                out[f.path] = [pack.unpack(pack.pack(v))[0] for v in values[f.path]]
            else:
                out[f.path] = pack.unpack(pack.pack(values[f.path]))[0]
    return out


@pytest.mark.parametrize("msgtype", TYPES)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), little_endian=st.booleans())
def test_records_are_rosbags_bytes_and_decode_to_their_values(
    msgtype: str, data: st.DataObject, little_endian: bool
) -> None:
    store, layout = typestore(), _layout(msgtype)
    values = data.draw(leaves(store, msgtype, TEXT))
    record = RecordEncoder(layout, little_endian=little_endian).encode_mapping(values)
    expected = bytes(
        store.serialize_cdr(build(store, msgtype, values), msgtype, little_endian=little_endian)
    )
    assert record == expected
    decoded = RecordDecoder(layout, _refuse).decode(record)
    want = _float32(layout, values)
    in_order = [want[p] for p in layout.paths]
    assert _same(decoded, tuple(tuple(v) if isinstance(v, list) else v for v in in_order))
    # The column-wise decoder's values, record by record.
    columns = decode_records([record], layout, layout.paths, _refuse).columns
    for f, value in zip(layout.fields, decoded, strict=True):
        column = columns[f.path][0]
        if f.count:
            column = tuple(column.tolist())
        elif hasattr(column, "item"):
            column = column.item()
        assert _same(value, column), f.path


def test_records_rosbags_would_refuse_go_to_the_fallback() -> None:
    layout = _layout("theodolite_comp_msgs/msg/ShipAttitude")
    good = RecordEncoder(layout).encode([1, 2, "deck", 0.1, 0.2, 0.3])
    taken: list[bytes] = []

    def fallback(raw: bytes) -> tuple[Any, ...]:
        taken.append(raw)
        return ("fallback",)

    decoder = RecordDecoder(layout, fallback)
    assert decoder.decode(good) == (1, 2, "deck", 0.1, 0.2, 0.3)
    no_nul = good[:20] + b"X" + good[21:]  # the frame_id's NUL ("deck" at bytes 16-19)
    bad = [
        good[:-1],  # truncated
        good + b"\0" * 4,  # more than 3 bytes after the last field
        b"\x00\x02" + good[2:],  # another encapsulation
        good[:12] + b"\x00\x00\x00\x00" + good[16:],  # a string length of 0
        good[:12] + b"\xff\x00\x00\x00" + good[16:],  # past the record
        no_nul,
        good[:12] + b"\x05\x00\x00\x00\xff\xfe\xfd\xfc\x00" + good[21:],  # not UTF-8
    ]
    assert no_nul != good
    for raw in bad:
        assert decoder.decode(raw) == ("fallback",)
    assert taken == bad


def test_a_value_its_field_cannot_hold_is_refused_by_name() -> None:
    layout = _layout("sensor_msgs/msg/NavSatFix")
    encoder = RecordEncoder(layout)
    values: dict[str, Any] = dict.fromkeys(layout.paths, 0)
    values |= {"header.frame_id": "gps", "position_covariance": [0.0] * 9}
    assert encoder.encode_mapping(values)
    with pytest.raises(InputError, match=r"field status\.status: 300"):
        encoder.encode_mapping(values | {"status.status": 300})
    with pytest.raises(InputError, match="expected 9 values"):
        encoder.encode_mapping(values | {"position_covariance": [0.0] * 8})
    with pytest.raises(InputError, match="no value for latitude"):
        encoder.encode_mapping({k: v for k, v in values.items() if k != "latitude"})
    with pytest.raises(InputError, match="values for"):
        encoder.encode([0])


def _state(i: int, rng: np.random.Generator) -> dict[str, Any]:
    frames = ("station_T", "", "Ω")
    messages = ("both antennas in use", "gps2 lost: one-antenna mode on gps1", "no GPS fix yet")
    return {
        "header.stamp.sec": int(rng.integers(0, 2**31 - 1)),
        "header.stamp.nanosec": int(rng.integers(0, 10**9)),
        "header.frame_id": frames[i % 3],
        "attitude.header.stamp.sec": int(rng.integers(0, 2**31 - 1)),
        "attitude.header.stamp.nanosec": int(rng.integers(0, 10**9)),
        "attitude.header.frame_id": frames[(i + 1) % 3],
        "attitude.roll": float(rng.normal()),
        "attitude.pitch": float(rng.normal()),
        "attitude.heading": float(rng.uniform(0, 6.28)),
        "latitude": float(rng.uniform(-90, 90)),
        "longitude": float(rng.uniform(-180, 180)),
        "height": math.nan if i % 5 == 0 else float(rng.normal(10.0)),
        "position_covariance": rng.normal(size=9).tolist(),
        "antenna_disagreement": math.nan if i % 2 else float(rng.uniform()),
        "antennas_in_use": i % 3,
        "gps1_ok": bool(i % 2),
        "gps2_ok": bool(i % 3),
        "valid": bool(i % 4),
        "status_message": messages[i % 3],
    }


@pytest.mark.parametrize("n", [1, 2, VECTOR_STATES - 1, VECTOR_STATES, VECTOR_STATES + 3])
def test_ship_states_decode_in_rclpy_to_their_values(n: int) -> None:
    rng = np.random.default_rng(n)
    states = [_state(i, rng) for i in range(n)]
    records = ship_state_records(states)
    layout = _layout("theodolite_comp_msgs/msg/ShipState")
    assert records == [RecordEncoder(layout).encode_mapping(s) for s in states]
    for record, state in zip(records, states, strict=True):
        msg = deserialize_message(record, ShipState)
        got = dict(zip(layout.paths, values_of(layout, msg), strict=True))
        want = {k: tuple(v) if isinstance(v, list) else v for k, v in state.items()}
        assert _same(list(got.values()), list(want.values())), (got, want)
        assert len(serialize_message(msg)) == len(record)


@settings(max_examples=40, deadline=None)
@given(frame=C_TEXT, values=st.tuples(*[st.floats(width=64)] * 3))
def test_attitude_and_fixes_from_rclpy_decode_to_the_messages_values(
    frame: str, values: tuple[float, float, float]
) -> None:
    att = ShipAttitude(roll=values[0], pitch=values[1], heading=values[2])
    att.header.stamp.sec, att.header.stamp.nanosec, att.header.frame_id = 17, 999, frame
    (sample,) = attitude_samples([serialize_message(att)])
    assert _same(sample, (17, 999, frame, *values))
    fix = NavSatFix(latitude=values[0], longitude=values[1], altitude=values[2])
    fix.header.stamp.sec, fix.header.stamp.nanosec, fix.header.frame_id = 3, 4, frame
    fix.status.status, fix.position_covariance_type = -1, 2
    fix.position_covariance = [float(k) for k in range(9)]
    (got,) = fix_samples([serialize_message(fix)])
    assert _same(got, (3, 4, -1, *values, tuple(float(k) for k in range(9)), 2))
