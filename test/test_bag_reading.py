"""Arrays from bags: header stamps, attitude sorted and de-duplicated, Imu route, missing topics."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from theodolite_comp.errors import BagError
from theodolite_comp.io import bag_reading
from theodolite_comp.io.bag_files import BagReader, BagWriter
from theodolite_comp.io.bag_reading import TopicNames, read_attitude, read_bag_data
from theodolite_comp.io.cdr_decoding import final_nul_note
from theodolite_comp.io.interfaces import typestore

from conftest import data_path

ATT = "theodolite_comp_msgs/msg/ShipAttitude"
THEO = "theodolite_comp_msgs/msg/TheodoliteAngles"


def _header(store, stamp_ns: int, frame: str):  # type: ignore[no-untyped-def]
    Time = store.types["builtin_interfaces/msg/Time"]
    Header = store.types["std_msgs/msg/Header"]
    return Header(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=frame)


def test_stamps_order_and_duplicates(tmp_path: Path) -> None:
    store = typestore()
    path = tmp_path / "bag"
    # One swap, one exact repeat (3 s), one stamp with two different samples (5 s).
    att_stamps = [10**9 + 1, 3 * 10**9, 2 * 10**9 + 5, 3 * 10**9, 4 * 10**9, 5 * 10**9, 5 * 10**9]
    rolls = [0.0, 0.1, 0.2, 0.1, 0.4, 0.5, 0.6]
    with BagWriter(path, storage="sqlite3") as w:
        for k, (s, r) in enumerate(zip(att_stamps, rolls, strict=True)):
            msg = store.types[ATT](
                header=_header(store, s, "deck"), roll=r, pitch=-r / 10, heading=6.0
            )
            w.write("/attitude", ATT, 100 + k, msg)  # receive times differ from stamps
        for k, s in enumerate([2 * 10**9 + 7, 10**9 + 3]):
            msg = store.types[THEO](
                header=_header(store, s, "deck"),
                target_id=f"M{k}",
                azimuth=1.0 + k,
                elevation=0.1 * k,
            )
            w.write("/theodolite/angles", THEO, 200 + k, msg)
    data = read_bag_data(path)
    att = data.attitude
    assert att.stamp_ns.tolist() == [10**9 + 1, 2 * 10**9 + 5, 3 * 10**9, 4 * 10**9]
    assert att.roll.tolist() == pytest.approx([0.0, 0.2, 0.1, 0.4])
    assert (att.duplicates_dropped, att.out_of_order, att.conflicts) == (1, 1, 2)
    # The conflicting pair is excluded, both samples, and counted with the exact repeat.
    assert att.excluded.stamp_ns.tolist() == [5 * 10**9, 5 * 10**9]
    assert att.exclusion_counts() == {
        "/attitude: same stamp as another sample, different values (all excluded)": 2,
        "/attitude: repeated sample (same stamp and values), dropped": 1,
    }
    # Theodolite keeps bag order: one output per input, in input order.
    assert data.theodolite.stamp_ns.tolist() == [2 * 10**9 + 7, 10**9 + 3]
    assert data.theodolite.target_id.tolist() == ["M0", "M1"]
    assert data.theodolite.frame_id.tolist() == ["deck", "deck"]
    assert data.gps1 is None and data.gps2 is None


def test_missing_topics_are_named(tmp_path: Path) -> None:
    with pytest.raises(
        BagError, match=r"lacks topic\(s\) theodolite/angles; it has: /fix, /imu/data"
    ):
        read_bag_data(data_path("robot_localization_test1"), TopicNames(imu="/imu/data"))


def test_real_imu_route() -> None:
    """The real Husky recording: REP-103 orientations become ship attitude."""
    with BagReader(data_path("robot_localization_test1")) as reader:
        att = read_attitude(reader, TopicNames(imu="/imu/data"))
        first = next(reader.messages(["/imu/data"])).message
    assert len(att) + att.duplicates_dropped == 11865
    assert np.all((att.heading >= 0.0) & (att.heading < 2 * math.pi))
    # Heading of the first sample from its quaternion, independently: yaw of ENU
    # orientation about z, then H = pi/2 - yaw (METHOD.md, REP-103 mapping).
    q = first.orientation
    yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y**2 + q.z**2))
    assert att.heading[0] == pytest.approx((math.pi / 2 - yaw) % (2 * math.pi), abs=1e-9)


def _fix(store, stamp_ns: int, k: int):  # type: ignore[no-untyped-def]
    Fix = store.types["sensor_msgs/msg/NavSatFix"]
    Status = store.types["sensor_msgs/msg/NavSatStatus"]
    return Fix(
        header=_header(store, stamp_ns, "gps1_antenna" if k % 2 else "gps"),
        status=Status(status=k % 3 - 1, service=1),
        latitude=30.0 + 1e-6 * k,
        longitude=122.0 - 1e-6 * k,
        altitude=15.0 + 0.01 * k,
        position_covariance=np.arange(9, dtype=np.float64) * k,
        position_covariance_type=2,
    )


def test_chunked_reading_equals_rosbags_message_by_message(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Chunks of 3 records: ids widening from chunk to chunk, stamps out of order, both kinds."""
    monkeypatch.setattr(bag_reading, "CHUNK_RECORDS", 3)
    store = typestore()
    path = tmp_path / "bag"
    with BagWriter(path) as w:
        for k in range(17):
            stamp = 10**9 * ((k ^ 1) + 1) + k  # pairs swapped: attitude out of order
            att = store.types[ATT](
                header=_header(store, stamp, "deck" * (k % 3)),
                roll=0.01 * k,
                pitch=-0.02 * k,
                heading=0.3 * k,
            )
            w.write("/attitude", ATT, 100 + k, att)
            theo = store.types[THEO](
                header=_header(store, stamp + 7, "deck"),
                target_id="é" * (k // 3),  # 0 to 5 characters, 2 bytes each
                azimuth=0.1 * k,
                elevation=-0.01 * k,
            )
            w.write("/theodolite/angles", THEO, 100 + k, theo)
            w.write("/gps1/fix", "sensor_msgs/msg/NavSatFix", 100 + k, _fix(store, stamp, k))
    data = read_bag_data(path)
    with BagReader(path) as reader:
        by_topic: dict[str, list[object]] = {}
        for message in reader.messages():
            by_topic.setdefault(message.topic, []).append(message.message)
    theo_msgs: list[Any] = by_topic["/theodolite/angles"]
    assert data.theodolite.target_id.tolist() == [m.target_id for m in theo_msgs]
    assert data.theodolite.azimuth.tolist() == [m.azimuth for m in theo_msgs]
    assert data.theodolite.stamp_ns.tolist() == [
        m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in theo_msgs
    ]
    att_msgs: list[Any] = sorted(
        by_topic["/attitude"], key=lambda m: (m.header.stamp.sec, m.header.stamp.nanosec)
    )
    assert data.attitude.out_of_order > 0
    assert data.attitude.heading.tolist() == [m.heading for m in att_msgs]
    fix_msgs: list[Any] = sorted(
        by_topic["/gps1/fix"], key=lambda m: (m.header.stamp.sec, m.header.stamp.nanosec)
    )
    assert data.gps1 is not None
    assert data.gps1.status.tolist() == [m.status.status for m in fix_msgs]
    assert data.gps1.altitude.tolist() == [m.altitude for m in fix_msgs]
    np.testing.assert_array_equal(
        data.gps1.covariance, np.array([m.position_covariance for m in fix_msgs])
    )


def _bag_with_definition(path: Path, definition: str, fields: dict[str, Any]) -> None:
    """A bag whose attitude topic's ShipAttitude is `definition` (its own schema in the bag)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(definition, ATT))
    theo_store = typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        att = writer.add_connection("/attitude", ATT, typestore=store)
        theo = writer.add_connection("/theodolite/angles", THEO, typestore=theo_store)
        for k in range(3):
            msg = store.types[ATT](header=_header(store, 10**9 * (k + 1), "deck"), **fields)
            writer.write(att, k, store.serialize_cdr(msg, ATT))
            angles = theo_store.types[THEO](
                header=_header(theo_store, 10**9 * (k + 1), "deck"),
                target_id="M1",
                azimuth=1.0,
                elevation=0.0,
            )
            writer.write(theo, k, theo_store.serialize_cdr(angles, THEO))


def test_the_bags_own_definitions_are_used(tmp_path: Path) -> None:
    """An older or foreign ShipAttitude (a field before roll): its bytes read right, not ours."""
    definition = (
        "std_msgs/Header header\nstring source\nfloat32 quality\n"
        "float64 roll\nfloat64 pitch\nfloat64 heading\n"
    )
    path = tmp_path / "bag"
    fields = {"source": "INS-2", "quality": 0.5, "roll": 0.125, "pitch": -0.25, "heading": 3.0}
    _bag_with_definition(path, definition, fields)
    data = read_bag_data(path)
    assert data.attitude.roll.tolist() == [0.125] * 3
    assert data.attitude.pitch.tolist() == [-0.25] * 3
    assert data.attitude.heading.tolist() == [3.0] * 3


def test_a_definition_without_a_needed_field_is_named(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    definition = "std_msgs/Header header\nfloat64 roll\nfloat64 pitch\n"
    _bag_with_definition(path, definition, {"roll": 0.0, "pitch": 0.0})
    with pytest.raises(
        BagError, match=r"topic /attitude cannot be read: .*ShipAttitude has no field 'heading'"
    ):
        read_bag_data(path)


def test_text_ending_in_nul_is_replaced_and_counted_not_a_refused_bag(tmp_path: Path) -> None:
    """A series of str_ cannot hold "M1\\x00" apart from "M1": its final NUL becomes U+FFFD
    (not the target "M1"), counted; refusing it cost the whole bag (issue 24)."""
    store = typestore()
    path = tmp_path / "bag"
    with BagWriter(path) as w:
        for k, target in enumerate(["M1", "M1", "M1\x00"]):
            theo = store.types[THEO](
                header=_header(store, 10**9 * (k + 1), "deck"),
                target_id=target,
                azimuth=1.0,
                elevation=0.0,
            )
            w.write("/theodolite/angles", THEO, k, theo)
            att = store.types[ATT](
                header=_header(store, 10**9 * (k + 1), "deck"), roll=0.0, pitch=0.0, heading=0.0
            )
            w.write("/attitude", ATT, k, att)
    data = read_bag_data(path)
    assert data.theodolite.target_id.tolist() == ["M1", "M1", "M1\ufffd"]
    assert data.altered == {f"/theodolite/angles: {final_nul_note('target_id')}": 1}
