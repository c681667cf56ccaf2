"""The scenario's messages on the CONTRACT topics, in time order (shared by bag and live output).

Topics and types (CONTRACT.md):

============================  ==========================================
``attitude``                  theodolite_comp_msgs/msg/ShipAttitude
``imu`` (optional)            sensor_msgs/msg/Imu, orientation from
                              :func:`theodolite_comp.method.attitude.attitude_to_quaternion`
``gps1/fix``, ``gps2/fix``    sensor_msgs/msg/NavSatFix, differential fix,
                              diagonal ENU covariance
``theodolite/angles``         theodolite_comp_msgs/msg/TheodoliteAngles,
                              ``target_id`` "" for the mission target
============================  ==========================================

Header stamps are the measurement epochs (theodolite: on its own clock); a
bag's log time equals the header stamp. The Imu's orientation covariance is
diag(σR², σP², σH²) of the attitude noise (an approximation: σH is about the
world vertical, σR and σP about the body axes); angular velocity and linear
acceleration are not simulated (covariance[0] = -1, the Imu convention).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from theodolite_comp.io.bag_reading import TopicNames
from theodolite_comp.method.attitude import attitude_to_quaternion
from theodolite_comp.method.validation import FloatArray
from theodolite_comp.simulation.scenario import (
    COVARIANCE_TYPE_DIAGONAL_KNOWN,
    SERVICE_GPS,
    STATUS_GBAS_FIX,
    Scenario,
)

#: Frame ids (header.frame_id).
DECK_FRAME: str = "deck"
GPS_FRAMES: tuple[str, str] = ("gps1", "gps2")

SHIP_ATTITUDE = "theodolite_comp_msgs/msg/ShipAttitude"
THEODOLITE_ANGLES = "theodolite_comp_msgs/msg/TheodoliteAngles"
NAV_SAT_FIX = "sensor_msgs/msg/NavSatFix"
IMU = "sensor_msgs/msg/Imu"

#: Stream keys, in the order messages of equal stamps are sent.
KEYS: tuple[str, ...] = ("attitude", "imu", "gps1", "gps2", "theodolite")


@dataclass(frozen=True)
class Stream:
    """One topic of the scenario.

    Attributes:
        key: "attitude", "imu", "gps1", "gps2" or "theodolite".
        topic: Topic name.
        msgtype: Message type (rosidl / rosbags name).
        stamp_ns: Header stamps, ns.
    """

    key: str
    topic: str
    msgtype: str
    stamp_ns: np.ndarray


def streams(
    scenario: Scenario,
    *,
    names: TopicNames | None = None,
    attitude: bool = True,
    imu: bool = False,
) -> list[Stream]:
    """The topics a scenario publishes.

    Args:
        scenario: The scenario.
        names: Topic names (CONTRACT defaults).
        attitude: Publish ``attitude`` (ShipAttitude).
        imu: Publish ``imu`` (sensor_msgs/Imu) as well.

    Returns:
        One stream per topic, in :data:`KEYS` order.
    """
    n = names or TopicNames()
    out = []
    if attitude:
        out.append(Stream("attitude", n.attitude, SHIP_ATTITUDE, scenario.attitude.stamp_ns))
    if imu:
        out.append(Stream("imu", n.imu, IMU, scenario.attitude.stamp_ns))
    out.append(Stream("gps1", n.gps1, NAV_SAT_FIX, scenario.gps1.stamp_ns))
    out.append(Stream("gps2", n.gps2, NAV_SAT_FIX, scenario.gps2.stamp_ns))
    out.append(Stream("theodolite", n.theodolite, THEODOLITE_ANGLES, scenario.theodolite.stamp_ns))
    return out


def merged_order(selected: list[Stream]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Interleave streams by stamp (stable: equal stamps keep the stream order).

    Returns:
        ``(stream_index, sample_index, stamp_ns)`` of every message in send order.
    """
    if not selected:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    stamps = np.concatenate([s.stamp_ns for s in selected])
    which = np.concatenate(
        [np.full(s.stamp_ns.size, k, dtype=np.int64) for k, s in enumerate(selected)]
    )
    index = np.concatenate([np.arange(s.stamp_ns.size, dtype=np.int64) for s in selected])
    order = np.argsort(stamps, kind="stable")
    return which[order], index[order], stamps[order]


def split_stamp(stamp_ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a non-negative ROS time in ns."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return sec, nanosec


@dataclass(frozen=True)
class Columns:
    """Per-topic field values as Python lists (fast per-message access)."""

    att_stamp: list[int]
    roll: list[float]
    pitch: list[float]
    heading: list[float]
    quaternion: list[list[float]]
    imu_covariance: FloatArray
    fix_stamp: tuple[list[int], list[int]]
    fix_lat: tuple[list[float], list[float]]
    fix_lon: tuple[list[float], list[float]]
    fix_alt: tuple[list[float], list[float]]
    fix_covariance: tuple[FloatArray, FloatArray]
    theo_stamp: list[int]
    target_id: list[str]
    azimuth: list[float]
    elevation: list[float]


def columns(scenario: Scenario) -> Columns:
    """The field values of every message, vectorized where there is math (quaternions)."""
    a, t = scenario.attitude, scenario.theodolite
    noise = np.array(scenario.config.errors.noise) if scenario.config.noise else np.zeros(3)
    q = attitude_to_quaternion(a.roll, a.pitch, a.heading)
    fixes = (scenario.gps1, scenario.gps2)
    return Columns(
        att_stamp=a.stamp_ns.tolist(),
        roll=a.roll.tolist(),
        pitch=a.pitch.tolist(),
        heading=a.heading.tolist(),
        quaternion=q.tolist(),
        imu_covariance=np.diag(noise**2).ravel(),
        fix_stamp=(fixes[0].stamp_ns.tolist(), fixes[1].stamp_ns.tolist()),
        fix_lat=(fixes[0].latitude_deg.tolist(), fixes[1].latitude_deg.tolist()),
        fix_lon=(fixes[0].longitude_deg.tolist(), fixes[1].longitude_deg.tolist()),
        fix_alt=(fixes[0].altitude_m.tolist(), fixes[1].altitude_m.tolist()),
        fix_covariance=(
            np.array(fixes[0].covariance, dtype=np.float64),
            np.array(fixes[1].covariance, dtype=np.float64),
        ),
        theo_stamp=t.stamp_ns.tolist(),
        target_id=[str(s) for s in t.target_id.tolist()],
        azimuth=t.azimuth.tolist(),
        elevation=t.elevation.tolist(),
    )


#: Unknown-covariance marker of sensor_msgs/Imu for fields not simulated.
IMU_NOT_PROVIDED: FloatArray = np.array([-1.0, 0, 0, 0, 0, 0, 0, 0, 0], dtype=np.float64)

__all__ = [
    "COVARIANCE_TYPE_DIAGONAL_KNOWN",
    "DECK_FRAME",
    "GPS_FRAMES",
    "IMU",
    "IMU_NOT_PROVIDED",
    "KEYS",
    "NAV_SAT_FIX",
    "SERVICE_GPS",
    "SHIP_ATTITUDE",
    "STATUS_GBAS_FIX",
    "THEODOLITE_ANGLES",
    "Columns",
    "Stream",
    "columns",
    "merged_order",
    "split_stamp",
    "streams",
]
