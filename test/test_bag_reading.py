"""Arrays from bags: header stamps, attitude sorted and de-duplicated, Imu route, missing topics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from theodolite_comp.errors import BagError
from theodolite_comp.io.bag_files import BagReader, BagWriter
from theodolite_comp.io.bag_reading import TopicNames, read_attitude, read_bag_data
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
