"""Bags this package writes look like `ros2 bag record`'s, and other tools read every message.

Checked against independent sources: rosidl's own type hashes (the .json files
the interface build installs), the rosbag2 Jazzy metadata fields, the MCAP
records as the mcap library reads them, and Foxglove's ROS 2 decoder
(mcap-ros2-support) for every message of a compensated and a simulated bag.
"""

from __future__ import annotations

import json
import math
import sqlite3
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import StoragePlugin, Writer
from test_calibration_record import make_record

from theodolite_comp.cli import main
from theodolite_comp.io.bag_files import BagReader, BagWriter
from theodolite_comp.io.bag_writing import COMPENSATED_TOPIC, COMPENSATED_TYPE
from theodolite_comp.io.interfaces import typestore
from theodolite_comp.simulation.bag_output import read_truth, write_scenario_bag
from theodolite_comp.simulation.scenario import Rates, ScenarioConfig, simulate

RATES = Rates(attitude=25.0, gps=5.0, theodolite=10.0)
FIELDS = (
    "target_id",
    "azimuth",
    "elevation",
    "raw_azimuth",
    "raw_elevation",
    "correction_azimuth",
    "correction_elevation",
    "calibration_id",
    "status",
)


def calibration_json(bag: Path, target: Path) -> Path:
    """A result JSON holding the scenario's true mean error."""
    doc, _ = read_truth(bag)
    err = doc["truth"]["mean_error"]
    record = make_record(
        calibration_id="truth", err_roll=err[0], err_pitch=err[1], err_heading=err[2]
    )
    target.write_text(json.dumps(record.to_json_dict()), encoding="utf-8")
    return target


def compensate(mission: Path, out: Path, calibration: Path, *extra: str) -> None:
    argv = [
        "compensate",
        str(mission),
        "--config",
        str(mission / "simulation" / "theodolite_comp.yaml"),
    ]
    argv += ["--calibration", str(calibration), "--out", str(out), "--quiet", *extra]
    assert main(argv) == 0


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("conventions")
    config = ScenarioConfig(kind="mission", duration_s=40.0, seed=5, rates=RATES)
    bag = directory / "mission"
    write_scenario_bag(simulate(config), bag, imu=True)
    return bag


@pytest.fixture(scope="module")
def outputs(mission: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The compensated mission in both storages (same calibration)."""
    directory = tmp_path_factory.mktemp("compensated")
    calibration = calibration_json(mission, directory / "cal.json")
    out = {}
    for storage in ("mcap", "sqlite3"):
        out[storage] = directory / f"comp_{storage}"
        compensate(mission, out[storage], calibration, "--storage", storage)
    return out


def metadata_of(bag: Path) -> dict[str, Any]:
    info: dict[str, Any] = yaml.safe_load((bag / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"
    ]
    return info


def rosidl_hash(msgtype: str) -> str:
    """The RIHS01 hash rosidl generated for a type (share/<pkg>/msg/<Type>.json)."""
    package, _, name = msgtype.split("/")
    path = Path(sys.prefix) / "share" / package / "msg" / f"{name}.json"
    hashes = json.loads(path.read_text())["type_hashes"]
    return str(next(h["hash_string"] for h in hashes if h["type_name"] == msgtype))


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_metadata_is_a_jazzy_recordings(outputs: dict[str, Path], storage: str) -> None:
    bag = outputs[storage]
    info = metadata_of(bag)
    # The fields rosbag2 (Jazzy) writes in version 9, no more, no fewer.
    assert set(info) == {
        "version",
        "storage_identifier",
        "duration",
        "starting_time",
        "message_count",
        "topics_with_message_count",
        "compression_format",
        "compression_mode",
        "relative_file_paths",
        "files",
        "custom_data",
        "ros_distro",
    }
    assert info["version"] == 9 and info["storage_identifier"] == storage
    assert info["ros_distro"] == "jazzy"
    assert isinstance(info["custom_data"], dict)  # never null: yaml-cpp reads only a map
    extension = "mcap" if storage == "mcap" else "db3"
    assert info["relative_file_paths"] == [f"{bag.name}_0.{extension}"]
    (topic,) = info["topics_with_message_count"]
    meta = topic["topic_metadata"]
    assert meta["name"] == COMPENSATED_TOPIC == "/theodolite/compensated"
    assert meta["type"] == COMPENSATED_TYPE and meta["serialization_format"] == "cdr"
    assert meta["type_description_hash"] == rosidl_hash(COMPENSATED_TYPE)
    (qos,) = meta["offered_qos_profiles"]
    assert (qos["reliability"], qos["durability"], qos["history"], qos["depth"]) == (
        "reliable",
        "volatile",
        "unknown",
        0,
    )
    infinite = {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE
    assert qos["deadline"] == qos["lifespan"] == qos["liveliness_lease_duration"] == infinite
    assert qos["liveliness"] == "automatic" and qos["avoid_ros_namespace_conventions"] is False


def test_mcap_records_are_rosbag2_storage_mcaps(outputs: dict[str, Path]) -> None:
    bag = outputs["mcap"]
    info = metadata_of(bag)
    with (bag / info["relative_file_paths"][0]).open("rb") as handle:
        reader = make_reader(handle)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None
        (channel,) = summary.channels.values()
        assert channel.topic == "/theodolite/compensated" and channel.message_encoding == "cdr"
        assert channel.metadata["topic_type_hash"] == rosidl_hash(COMPENSATED_TYPE)
        qos = yaml.safe_load(channel.metadata["offered_qos_profiles"])
        assert qos == info["topics_with_message_count"][0]["topic_metadata"]["offered_qos_profiles"]
        schema = summary.schemas[channel.schema_id]
        assert (schema.name, schema.encoding) == (COMPENSATED_TYPE, "ros2msg")
        records = {m.name: m.metadata for m in reader.iter_metadata()}
    # rosbag2_storage_mcap reads the bag's metadata from this record when metadata.yaml is gone.
    inside = yaml.safe_load(records["rosbag2"]["serialized_metadata"])
    assert inside == info


def test_sqlite3_storage_records_the_distribution(outputs: dict[str, Path]) -> None:
    bag = outputs["sqlite3"]
    with sqlite3.connect(bag / f"{bag.name}_0.db3") as db:
        ((version, distro),) = db.execute("SELECT schema_version, ros_distro FROM schema")
        (inside,) = db.execute("SELECT metadata FROM metadata").fetchone()
        ((name, offered),) = db.execute("SELECT name, offered_qos_profiles FROM topics")
    assert (version, distro) == (4, "jazzy")
    assert yaml.safe_load(inside) == metadata_of(bag)
    assert name == "/theodolite/compensated" and yaml.safe_load(offered)[0]["depth"] == 0


def _foxglove_messages(mcap_file: Path) -> list[tuple[str, int, Any]]:
    """(topic, log time, message) of every message, decoded by mcap-ros2-support."""
    with mcap_file.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        return [(c.topic, m.log_time, d) for _, c, m, d in reader.iter_decoded_messages()]


def test_foxglove_decodes_every_compensated_message(
    outputs: dict[str, Path], mission: Path
) -> None:
    bag = outputs["mcap"]
    decoded = _foxglove_messages(bag / f"{bag.name}_0.mcap")
    with BagReader(bag) as reader:
        ours = [(m.topic, m.timestamp_ns, m.message) for m in reader.messages()]
    with BagReader(mission) as reader:
        measurements = reader.topics()["/theodolite/angles"][1]
    assert len(decoded) == len(ours) == measurements  # one output per measurement
    for (topic, stamp, fox), (our_topic, our_stamp, msg) in zip(decoded, ours, strict=True):
        assert (topic, stamp) == (our_topic, our_stamp)
        assert fox.header.stamp.sec * 1_000_000_000 + fox.header.stamp.nanosec == stamp
        assert fox.header.frame_id == msg.header.frame_id
        for name in FIELDS:
            a, b = getattr(fox, name), getattr(msg, name)
            assert a == b or (math.isnan(a) and math.isnan(b)), name


def test_foxglove_decodes_every_simulated_message(mission: Path) -> None:
    decoded = _foxglove_messages(mission / f"{mission.name}_0.mcap")
    with BagReader(mission) as reader:
        counts = {t: n for t, (_, n) in reader.topics().items()}
        ours = list(reader.messages())
    assert set(counts) == {"/attitude", "/imu", "/gps1/fix", "/gps2/fix", "/theodolite/angles"}
    assert len(decoded) == sum(counts.values()) == len(ours)
    for (topic, stamp, fox), msg in zip(decoded, ours, strict=True):
        assert (topic, stamp) == (msg.topic, msg.timestamp_ns)
        assert fox.header.frame_id == msg.message.header.frame_id
        if topic == "/attitude":
            assert (fox.roll, fox.pitch, fox.heading) == (
                msg.message.roll,
                msg.message.pitch,
                msg.message.heading,
            )
        elif topic == "/theodolite/angles":
            assert (fox.target_id, fox.azimuth) == (msg.message.target_id, msg.message.azimuth)
        elif topic == "/imu":
            assert fox.orientation.w == msg.message.orientation.w
        else:
            assert fox.latitude == msg.message.latitude


def test_readers_accept_names_with_or_without_the_leading_slash(tmp_path: Path) -> None:
    """A bag of ours (qualified names) and one recorded with relative names read alike."""
    store = typestore()
    msgtype = "std_msgs/msg/String"
    cls = store.types[msgtype]
    ours = tmp_path / "ours"
    with BagWriter(ours) as writer:
        writer.write("chatter", msgtype, 1, cls(data="a"))
        writer.write("/chatter", msgtype, 2, cls(data="b"))  # the same topic
    assert writer.counts == {"/chatter": 2}
    legacy = tmp_path / "legacy"  # written by rosbags as given: a relative name
    with Writer(legacy, version=9, storage_plugin=StoragePlugin.MCAP) as raw:
        conn = raw.add_connection("chatter", msgtype, typestore=store)
        for k, text in enumerate("ab", start=1):
            raw.write(conn, k, store.serialize_cdr(cls(data=text), msgtype))
    for bag in (ours, legacy):
        with BagReader(bag) as reader:
            reader.require_topics(["chatter", "/chatter"])
            for name in ("chatter", "/chatter"):
                assert [m.message.data for m in reader.messages([name])] == ["a", "b"]
