"""The package's message definitions, for tools that do not go through rclpy.

The `.msg` files of `msg_defs/` (ROS package `theodolite_comp_msgs`) are the one
source of truth: rosidl builds the rclpy types from them, and the bag tools
register the very same text in a rosbags typestore, so a message written to a
bag by rosbags and one published by rclpy have the same CDR bytes.
"""

from __future__ import annotations

import os
import sys
from functools import cache
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from theodolite_comp.errors import ConfigError

INTERFACE_PACKAGE = "theodolite_comp_msgs"

#: Message types of the package, by rosbags/rosidl name.
MESSAGE_TYPES = (
    "theodolite_comp_msgs/msg/TheodoliteAngles",
    "theodolite_comp_msgs/msg/ShipAttitude",
    "theodolite_comp_msgs/msg/CompensatedAngles",
    "theodolite_comp_msgs/msg/CalibrationResult",
    "theodolite_comp_msgs/msg/ShipState",
    "theodolite_comp_msgs/msg/CalibrationState",
)


def _candidate_msg_dirs() -> list[Path]:
    # Installed copies first: they are what rclpy was built from.
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    dirs = [Path(p) / "share" / INTERFACE_PACKAGE / "msg" for p in prefixes]
    dirs.append(Path(__file__).resolve().parents[1] / "msg_defs" / "msg")
    return dirs


def find_msg_dir() -> Path:
    """The directory holding the package's `.msg` files.

    Raises:
        ConfigError: No installed `share/theodolite_comp_msgs/msg` nor source `msg_defs/msg`.
    """
    candidates = _candidate_msg_dirs()
    for directory in candidates:
        if (directory / "TheodoliteAngles.msg").is_file():
            return directory
    tried = ", ".join(str(d) for d in candidates)
    msg = f"no {INTERFACE_PACKAGE} message definitions found (looked in: {tried}); run ./setup.sh"
    raise ConfigError(msg)


def message_definition(msgtype: str) -> str:
    """The `.msg` text of one of the package's message types, e.g. `.../msg/ShipAttitude`."""
    if msgtype not in MESSAGE_TYPES:
        msg = f"unknown message type {msgtype!r}; expected one of {', '.join(MESSAGE_TYPES)}"
        raise ConfigError(msg)
    return (find_msg_dir() / f"{msgtype.rsplit('/', 1)[-1]}.msg").read_text(encoding="utf-8")


@cache
def typestore() -> Typestore:
    """A rosbags typestore of ROS 2 Jazzy's standard types plus this package's messages."""
    store = get_typestore(Stores.ROS2_JAZZY)
    for msgtype in MESSAGE_TYPES:
        store.register(get_types_from_msg(message_definition(msgtype), msgtype))
    return store
