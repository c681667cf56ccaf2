"""What `ros2 bag record` (Jazzy, metadata version 9) writes, for every bag this package writes.

rosbags' Writer writes a valid rosbag2 but not quite a recording's: relative
topic names go in as given, no QoS is offered, ``ros_distro`` is "rosbags",
``custom_data`` is null when empty (which yaml-cpp, hence ``ros2 bag info``
and ``ros2 bag play``, cannot read as a map), and its MCAP storage records no
``topic_type_hash`` and has no room for attachments. Here:

- topic names are fully qualified (``/theodolite/compensated``), as ros2 bag
  records resolved names; readers accept either form (``same_topic``);
- each topic offers the QoS the package's publishers offer (reliable,
  volatile), in the form ros2 bag records a discovered publisher: history
  "unknown" and depth 0 (DDS does not advertise them), infinite deadline,
  lifespan and lease, automatic liveliness;
- ``type_description_hash`` is the type's RIHS01 (rosbags computes it from the
  same .msg text rosidl hashes);
- ``ros_distro`` is ``$ROS_DISTRO`` or "jazzy", ``custom_data`` always a map;
- files are named ``<bag>_0.mcap`` / ``<bag>_0.db3``, as ros2 bag names the
  first file of a recording;
The writer is :class:`.rosbag2_writer.Rosbag2Writer`:

- MCAP is written with the mcap library (:mod:`.mcap_storage`), profile
  "ros2", with the channel metadata ``offered_qos_profiles`` and
  ``topic_type_hash`` and the ``rosbag2`` metadata record of
  rosbag2_storage_mcap, uncompressed chunks (ros2 bag record's default),
  and attachments and further metadata records on request
  (:mod:`.provenance`);
- sqlite3 is rosbags' storage (schema version 4, as Jazzy's) with the
  ``ros_distro`` recorded.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

#: rmw's RMW_DURATION_INFINITE, as ros2 bag writes it.
INFINITE = QosTime(sec=9223372036, nsec=854775807)

#: The QoS a reliable, volatile publisher offers, as ros2 bag (Jazzy) records it.
RECORDED_QOS = Qos(
    history=QosHistory.UNKNOWN,
    depth=0,
    reliability=QosReliability.RELIABLE,
    durability=QosDurability.VOLATILE,
    deadline=INFINITE,
    lifespan=INFINITE,
    liveliness=QosLiveliness.AUTOMATIC,
    liveliness_lease_duration=INFINITE,
    avoid_ros_namespace_conventions=False,
)


def ros_distro() -> str:
    """The distribution a bag says it was written with: $ROS_DISTRO, else "jazzy"."""
    return os.environ.get("ROS_DISTRO") or "jazzy"


def fully_qualified(topic: str) -> str:
    """``theodolite/angles`` → ``/theodolite/angles`` (the name resolved in the root namespace)."""
    return topic if topic.startswith("/") else f"/{topic}"


def same_topic(a: str, b: str) -> bool:
    """Whether two topic names mean the same topic, with or without the leading slash."""
    return fully_qualified(a) == fully_qualified(b)


def first_file_name(bag: Path, extension: str) -> Path:
    """``<bag>/<bag name>_0.<extension>``: where ros2 bag puts a recording's first file."""
    return bag / f"{bag.name}_0.{extension}"


def as_recorded(bag_information: str) -> str:
    """rosbags' metadata YAML with the fields ros2 bag record fills (module docstring).

    Takes either the whole metadata.yaml or its ``rosbag2_bagfile_information``
    part (what the storages keep inside the file), and returns the same form.
    """
    document: dict[str, Any] = yaml.safe_load(bag_information)
    info = document.get("rosbag2_bagfile_information", document)
    info["ros_distro"] = ros_distro()
    if not info.get("custom_data"):
        info["custom_data"] = {}
    return yaml.dump(
        document, Dumper=_MetadataDumper, default_flow_style=False, sort_keys=True, width=1_000_000
    )


class _MetadataDumper(yaml.SafeDumper):
    """Multi-line strings (custom_data documents) as literal blocks, readable in the file."""

    def represent_str(self, data: str) -> yaml.ScalarNode:
        style = "|" if "\n" in data else None
        return self.represent_scalar("tag:yaml.org,2002:str", data, style=style)


_MetadataDumper.add_representer(str, _MetadataDumper.represent_str)
