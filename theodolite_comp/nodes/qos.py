"""The QoS profiles of the nodes' topics (docs/nodes.md lists them per topic).

Sensor inputs are best effort with a history of about 5 s of input at the
rates a ship sends (1 kHz theodolite, 200 Hz attitude, 20 Hz GPS): a node that
is held up (a busy machine: on 2 shared cores we saw a node fall 1 s behind)
takes the backlog afterwards instead of losing it. rclpy's
``qos_profile_sensor_data`` keeps only 5 messages, 25 ms at 200 Hz, and is not
used for that reason. ``ship_state``, our own, is reliable: best effort loses
samples in transport when the receiving process is short of CPU.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: History depths of the inputs: about 5 s at the highest rates the nodes are built for.
THEODOLITE_DEPTH = 5000
ATTITUDE_DEPTH = 5000
GPS_DEPTH = 100

RESULT_QOS = QoSProfile(
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
)


def _volatile(depth: int, reliability: ReliabilityPolicy) -> QoSProfile:
    return QoSProfile(
        depth=depth,
        reliability=reliability,
        durability=DurabilityPolicy.VOLATILE,
        history=HistoryPolicy.KEEP_LAST,
    )


def sensor_qos(depth: int) -> QoSProfile:
    """Sensor-data QoS (best effort, volatile) with a given history depth."""
    return _volatile(depth, ReliabilityPolicy.BEST_EFFORT)


def output_qos(depth: int) -> QoSProfile:
    """Reliable, volatile: matches reliable and best-effort subscribers alike."""
    return _volatile(depth, ReliabilityPolicy.RELIABLE)
