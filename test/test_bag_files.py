"""rosbag2 files written by rosbags (MCAP, sqlite3) and a real recording by others."""

from __future__ import annotations

from pathlib import Path

import pytest
from rclpy.serialization import deserialize_message

from theodolite_comp.errors import BagError
from theodolite_comp.io.bag_files import BagReader, BagWriter
from theodolite_comp.io.interfaces import MESSAGE_TYPES, typestore

from conftest import data_path
from message_values import as_values, rclpy_class, rosbags_message, values_for


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_written_bag_reads_back_intact(tmp_path: Path, storage: str) -> None:
    store = typestore()
    path = tmp_path / "bag"
    expected: list[tuple[str, int, dict[str, object]]] = []
    with BagWriter(path, storage=storage) as writer:  # type: ignore[arg-type]
        for k in range(30):
            typename = MESSAGE_TYPES[k % len(MESSAGE_TYPES)]
            values = values_for(store, typename, seed=k + 11)
            writer.write(
                f"/t/{typename.rsplit('/', 1)[-1]}",
                typename,
                1_000_000 * k + 5,
                rosbags_message(store, typename, values),
            )
            expected.append((typename, 1_000_000 * k + 5, values))
    suffix = ".mcap" if storage == "mcap" else ".db3"
    assert [p.suffix for p in path.iterdir() if p.name != "metadata.yaml"] == [suffix]
    assert not [p for p in tmp_path.iterdir() if p.name != "bag"], "temporary files left behind"
    with BagReader(path) as reader:
        got = list(reader.messages())
        counts = reader.topics()
    assert len(got) == 30
    assert sum(c for _, c in counts.values()) == 30
    for (typename, stamp, values), msg in zip(expected, got, strict=True):
        assert (msg.msgtype, msg.timestamp_ns) == (typename, stamp)
        assert as_values(store, typename, msg.message) == values
    # The same bytes decode in rclpy too (the bag is usable by `ros2 bag` users).
    with BagReader(path) as reader:
        for (typename, _, values), (_, _, _, raw) in zip(
            expected, reader.raw_messages(), strict=True
        ):
            assert (
                as_values(store, typename, deserialize_message(raw, rclpy_class(typename)))
                == values
            )


def test_real_recording_reads_with_expected_counts() -> None:
    """robot_localization test1: counts and first fix as its PROVENANCE.md states."""
    path = data_path("robot_localization_test1")
    with BagReader(path) as reader:
        topics = reader.topics()
        assert topics == {
            "/imu/data": ("sensor_msgs/msg/Imu", 11865),
            "/fix": ("sensor_msgs/msg/NavSatFix", 989),
        }
        first_fix = next(reader.messages(["/fix"])).message
        imu = [m.message for m, _ in zip(reader.messages(["/imu/data"]), range(50), strict=False)]
    assert (round(first_fix.latitude, 6), round(first_fix.longitude, 6)) == (42.375812, -71.147395)
    assert round(first_fix.altitude, 1) == 7.3
    assert first_fix.status.status == 1
    assert all(m.header.frame_id == "imu_link" for m in imu)
    norms = [
        m.orientation.x**2 + m.orientation.y**2 + m.orientation.z**2 + m.orientation.w**2
        for m in imu
    ]
    assert all(abs(n - 1.0) < 1e-3 for n in norms), "Imu orientations are unit quaternions"


def test_existing_output_refused(tmp_path: Path) -> None:
    (tmp_path / "bag").mkdir()
    with pytest.raises(BagError, match="exists already"):
        BagWriter(tmp_path / "bag")


def test_failed_write_leaves_nothing(tmp_path: Path) -> None:
    store = typestore()
    typename = MESSAGE_TYPES[0]
    with pytest.raises(RuntimeError), BagWriter(tmp_path / "bag") as writer:
        writer.write(
            "/a", typename, 1, rosbags_message(store, typename, values_for(store, typename))
        )
        raise RuntimeError("simulated failure mid-write")
    assert list(tmp_path.iterdir()) == []


def test_truncated_bag_is_a_clear_error(tmp_path: Path) -> None:
    store = typestore()
    typename = MESSAGE_TYPES[0]
    path = tmp_path / "bag"
    with BagWriter(path) as writer:
        for k in range(200):
            writer.write(
                "/a",
                typename,
                k + 1,
                rosbags_message(store, typename, values_for(store, typename, k)),
            )
    data = path / "bag_0.mcap"  # ros2 bag names the first file <bag>_0
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    with pytest.raises(BagError, match="bag"), BagReader(path) as reader:
        list(reader.messages())


def test_missing_topics_are_named(tmp_path: Path) -> None:
    with (
        pytest.raises(BagError, match=r"lacks topic\(s\) theodolite/angles, attitude"),
        BagReader(data_path("robot_localization_test1")) as reader,
    ):
        reader.require_topics(["/fix", "theodolite/angles", "attitude"])
