"""The vectorized CDR decoder against rosbags' deserializer, field by field, bit for bit.

Messages are drawn by hypothesis from the types' own definitions (odd and
non-ASCII frame_id / target_id lengths, NaN, infinities, -0.0, extreme
integers), serialized by rosbags in either byte order, or by rclpy (Fast CDR,
whose padding bytes are not zero), and damaged at random: whatever the
decoder accepts must equal rosbags, and what rosbags refuses must fail.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from cdr_messages import C_TEXT, TEXT, build, field_of, leaves, same_values
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from theodolite_comp.io.bag_files import BagReader
from theodolite_comp.io.cdr_decoding import Record, decode_records
from theodolite_comp.io.cdr_layout import CdrLayout, cdr_layout
from theodolite_comp.io.interfaces import typestore

from conftest import data_path
from message_values import rclpy_class, rclpy_message

#: The types the offline tools read in bulk.
BULK_TYPES = (
    "theodolite_comp_msgs/msg/ShipAttitude",
    "theodolite_comp_msgs/msg/TheodoliteAngles",
    "sensor_msgs/msg/NavSatFix",
    "sensor_msgs/msg/Imu",
)


def _layout(store: Typestore, msgtype: str) -> CdrLayout:
    layout = cdr_layout(store, msgtype)
    assert layout is not None
    return layout


def _never(raw: Record) -> Any:
    raise AssertionError(f"the fallback was called for a record the decoder should take: {raw!r}")


def _rosbags(store: Typestore, msgtype: str) -> Any:
    return lambda raw: store.deserialize_cdr(bytes(raw), msgtype)


def _assert_equal(
    layout: CdrLayout, columns: dict[str, np.ndarray], messages: list[Any], what: str
) -> None:
    for f in layout.fields:
        expected = [field_of(m, f.path) for m in messages]
        assert same_values(columns[f.path], expected, f.basetype), f"{what}: {f.path}"


Drawn = list[tuple[dict[str, Any], bool]]  # (leaf values, little-endian) per message


def _draw(
    data: st.DataObject, msgtype: str, text: st.SearchStrategy[str] = TEXT
) -> tuple[Typestore, CdrLayout, Drawn, list[bytes]]:
    """The package's typestore, the type's layout, messages drawn, and rosbags' bytes of them."""
    store = typestore()
    drawn = data.draw(
        st.lists(st.tuples(leaves(store, msgtype, text), st.booleans()), min_size=1, max_size=24)
    )
    records = [
        bytes(store.serialize_cdr(build(store, msgtype, values), msgtype, little_endian=le))
        for values, le in drawn
    ]
    return store, _layout(store, msgtype), drawn, records


@pytest.mark.parametrize("msgtype", BULK_TYPES)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_every_field_equals_rosbags_and_the_values_written(
    msgtype: str, data: st.DataObject
) -> None:
    store, layout, drawn, records = _draw(data, msgtype)
    # Either byte order, mixed in one batch; every record by the vectorized path.
    decoded = decode_records(records, layout, layout.paths, _never)
    assert decoded.fallback_count == 0 and decoded.count == len(records)
    by_rosbags = [store.deserialize_cdr(r, msgtype) for r in records]
    _assert_equal(layout, decoded.columns, by_rosbags, "vs rosbags")
    for f in layout.fields:
        assert same_values(decoded.columns[f.path], [v[f.path] for v, _ in drawn], f.basetype)


def _nested(values: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for path, value in values.items():
        *parents, name = path.split(".")
        node = out
        for parent in parents:
            node = node.setdefault(parent, {})
        node[name] = value
    return out


@pytest.mark.parametrize("msgtype", BULK_TYPES)
@settings(max_examples=30, deadline=None)
@given(data=st.data())
def test_rclpy_serialized_messages_decode_to_their_values(
    msgtype: str, data: st.DataObject
) -> None:
    """Fast CDR (what a ROS 2 recorder stores) leaves garbage in padding: it must not matter."""
    store, layout, drawn, _ = _draw(data, msgtype, C_TEXT)
    records = [
        serialize_message(rclpy_message(store, msgtype, _nested(values))) for values, _ in drawn
    ]
    decoded = decode_records(records, layout, layout.paths, _never)
    assert decoded.fallback_count == 0
    for f in layout.fields:
        assert same_values(decoded.columns[f.path], [v[f.path] for v, _ in drawn], f.basetype)
    assert rclpy_class(msgtype)  # the type exists in rclpy as well


@st.composite
def _damaged(draw: st.DrawFn, record: bytes) -> bytes:
    """`record` truncated, extended, or with a byte or a 4-byte word overwritten."""
    raw = bytearray(record)
    how = draw(st.sampled_from(["truncate", "extend", "byte", "word", "header"]))
    if how == "truncate":
        return bytes(raw[: draw(st.integers(0, len(raw) - 1))])
    if how == "extend":
        return bytes(raw) + draw(st.binary(min_size=1, max_size=9))
    if how == "header":
        raw[draw(st.integers(0, 3))] = draw(st.integers(0, 255))
        return bytes(raw)
    at = draw(st.integers(4, len(raw) - 1))
    if how == "byte":
        raw[at] = draw(st.integers(0, 255))
    else:  # hits string lengths, terminators, text bytes and values alike
        raw[at : at + 4] = draw(st.integers(0, 2**32 - 1)).to_bytes(4, "little")[: len(raw) - at]
    return bytes(raw)


@pytest.mark.parametrize("msgtype", BULK_TYPES)
@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_damaged_records_decode_as_rosbags_does_or_fail_as_it_does(
    msgtype: str, data: st.DataObject
) -> None:
    store, layout, _, written = _draw(data, msgtype)
    records = [data.draw(_damaged(r)) for r in written]
    fallback = _rosbags(store, msgtype)
    accepted: list[bytes] = []
    for record in records:
        try:
            message = store.deserialize_cdr(record, msgtype)
        except SerdeError:
            with pytest.raises(SerdeError):
                decode_records([record], layout, layout.paths, fallback)
            continue
        accepted.append(record)
        _assert_equal(
            layout,
            decode_records([record], layout, layout.paths, fallback).columns,
            [message],
            f"damaged record {record!r}",
        )
    # All the records rosbags accepts, in one batch (mixed lengths, byte orders, parts).
    if accepted:
        decoded = decode_records(accepted, layout, layout.paths, fallback)
        by_rosbags = [store.deserialize_cdr(r, msgtype) for r in accepted]
        _assert_equal(layout, decoded.columns, by_rosbags, "batch")


@pytest.mark.parametrize("extra", [0, 1, 2, 3])
def test_up_to_three_trailing_bytes_are_padding_and_four_are_an_error(extra: int) -> None:
    """rosbags' rule: at most 3 bytes after the last field (CDR padding to 4)."""
    store = typestore()
    msgtype = BULK_TYPES[1]
    layout = _layout(store, msgtype)
    message = build(
        store,
        msgtype,
        {
            "header.stamp.sec": 7,
            "header.stamp.nanosec": 9,
            "header.frame_id": "deck",
            "target_id": "T1",
            "azimuth": 1.5,
            "elevation": -0.25,
        },
    )
    record = bytes(store.serialize_cdr(message, msgtype)) + b"\x00" * extra
    decoded = decode_records([record], layout, layout.paths, _never)
    assert decoded.columns["target_id"].tolist() == ["T1"]
    assert decoded.columns["elevation"].tolist() == [-0.25]
    with pytest.raises(SerdeError, match="size mismatch"):
        decode_records(
            [record + b"\x00" * (4 - extra)], layout, layout.paths, _rosbags(store, msgtype)
        )


def _attitude_records(store: Typestore, n: int) -> list[bytes]:
    msgtype = BULK_TYPES[0]
    return [
        bytes(
            store.serialize_cdr(
                build(
                    store,
                    msgtype,
                    {
                        "header.stamp.sec": k,
                        "header.stamp.nanosec": 0,
                        "header.frame_id": "deck",
                        "roll": 0.1 * k,
                        "pitch": 0.0,
                        "heading": 1.0,
                    },
                ),
                msgtype,
            )
        )
        for k in range(n)
    ]


@pytest.mark.parametrize(
    "damage",
    [
        lambda r: r[:20] + b"x" + r[21:],  # no NUL after "deck" (header, stamp, length, deck)
        lambda r: r + b"\x00" * 5,  # 5 bytes after the last field
        lambda r: b"\x00\x07" + r[2:],  # an encapsulation rosbags does not read (XCDR2)
        lambda r: r[:-1],  # truncated
    ],
    ids=["unterminated", "over-long", "xcdr2", "truncated"],
)
def test_only_the_records_the_decoder_refuses_go_to_rosbags(damage: Any) -> None:
    """And rosbags' error comes out: no value is made up for a record it refuses."""
    store = typestore()
    msgtype = BULK_TYPES[0]
    layout = _layout(store, msgtype)
    good = _attitude_records(store, 4)
    bad = damage(good[2])
    calls: list[bytes] = []

    def counting(raw: Record) -> Any:
        calls.append(bytes(raw))
        return store.deserialize_cdr(bytes(raw), msgtype)

    with pytest.raises(SerdeError):
        decode_records([good[0], good[1], bad, good[3]], layout, layout.paths, counting)
    assert calls == [bad]


def test_header_options_are_ignored_as_rosbags_ignores_them() -> None:
    store = typestore()
    msgtype = BULK_TYPES[0]
    layout = _layout(store, msgtype)
    records = [r[:2] + b"\x00\x03" + r[4:] for r in _attitude_records(store, 3)]
    decoded = decode_records(records, layout, layout.paths, _never)
    _assert_equal(layout, decoded.columns, [store.deserialize_cdr(r, msgtype) for r in records], "")


def _store_with(msgtype: str, definition: str) -> Typestore:
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(definition, msgtype))
    return store


def test_a_type_without_a_layout_is_decoded_by_rosbags_every_record() -> None:
    """Sequences make the columns ragged: the whole type goes through rosbags, values intact."""
    msgtype = "bench_msgs/msg/WithSequence"
    store = _store_with(msgtype, "std_msgs/Header header\nfloat64[] values\nfloat64 roll\n")
    assert cdr_layout(store, msgtype) is None
    cls, header, stamp = (
        store.types[t] for t in (msgtype, "std_msgs/msg/Header", "builtin_interfaces/msg/Time")
    )
    records = [
        bytes(
            store.serialize_cdr(
                cls(
                    header=header(stamp=stamp(sec=k, nanosec=1), frame_id="f" * k),
                    values=np.arange(k, dtype=np.float64),
                    roll=0.5 * k,
                ),
                msgtype,
            )
        )
        for k in range(6)
    ]
    decoded = decode_records(
        records, None, ["header.stamp.sec", "header.frame_id", "roll"], _rosbags(store, msgtype)
    )
    assert decoded.fallback_count == 6
    assert decoded.columns["header.stamp.sec"].tolist() == list(range(6))
    assert decoded.columns["header.frame_id"].tolist() == ["f" * k for k in range(6)]
    assert decoded.columns["roll"].tolist() == [0.5 * k for k in range(6)]


def test_unknown_field_is_named_with_the_fields_there_are() -> None:
    store = typestore()
    layout = _layout(store, BULK_TYPES[0])
    with pytest.raises(KeyError, match=r"ShipAttitude has no field 'yaw'; its fields: .*heading"):
        decode_records([], layout, ["yaw"], _never)


@pytest.mark.parametrize("topic", ["/imu/data", "/fix"])
def test_real_recording_decodes_as_rosbags_on_every_field(topic: str) -> None:
    """Messages written by others (robot_localization, converted by rosbags): the bag's types."""
    with BagReader(data_path("robot_localization_test1")) as reader:
        msgtype = reader.topics()[topic][0]
        layout = reader.cdr_layout(msgtype)
        assert layout is not None
        records = [raw for _, _, raw in reader.connection_messages([topic])]
        deserialize = reader.deserializer()
        by_rosbags = [deserialize(r, msgtype) for r in records]
    decoded = decode_records(records, layout, layout.paths, _never)
    assert decoded.count == len(records) > 900
    _assert_equal(layout, decoded.columns, by_rosbags, topic)


def test_text_ending_in_nul_is_kept_exactly() -> None:
    """A str_ array would drop a final NUL: such a column holds the exact strings instead."""
    store = typestore()
    msgtype = BULK_TYPES[1]
    layout = _layout(store, msgtype)
    ids = ["M1\x00", "a\x00b", "M1"]
    records = [
        bytes(
            store.serialize_cdr(
                build(
                    store,
                    msgtype,
                    {
                        "header.stamp.sec": 1,
                        "header.stamp.nanosec": 2,
                        "header.frame_id": "deck",
                        "target_id": target,
                        "azimuth": 0.0,
                        "elevation": 0.0,
                    },
                ),
                msgtype,
            )
        )
        for target in ids
    ]
    decoded = decode_records(records, layout, ["target_id", "header.frame_id"], _never)
    assert decoded.columns["target_id"].dtype == object
    assert decoded.columns["target_id"].tolist() == ids
    assert decoded.columns["header.frame_id"].dtype.kind == "U"
