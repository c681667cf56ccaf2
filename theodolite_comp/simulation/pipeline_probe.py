"""Watch the running nodes under a live load: every output, its status, latency and the inputs.

:class:`PipelineProbe` is the operator's side of a load run (tests and
benchmarks; :mod:`.live` is the sensors' side). It subscribes to the nodes'
outputs — ``theodolite/compensated`` (and any further CompensatedAngles topic,
e.g. a reference echo node's), ``ship_state``, ``calibration/result``,
``calibration/state``, ``/diagnostics`` — and keeps, per output, its header
stamp, its status and the time DDS delivered it to the probe
(``received_timestamp`` of the message info, taken by the middleware, so a
busy probe does not add to the latency it measures). It calls
``calibration/start`` like ``theodolite-comp calibrate`` does.

Latency of an output = its DDS reception time at the probe minus the
publication time of the input it answers (the message with the same header
stamp), as kept by :class:`.live.ScenarioPublisher` with
``record_publication=True``; both are wall-clock ``time_ns``.

The nodes' own input counts come from their /diagnostics (``<input> received``),
so that a loss is located: in the node's input queue, or on the way out.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from theodolite_comp_msgs.msg import (
    CalibrationResult,
    CalibrationState,
    CompensatedAngles,
    ShipState,
)
from theodolite_comp_msgs.srv import StartCalibration

#: Deep enough for a whole run: the probe may fall behind, it must not lose anything.
PROBE_DEPTH = 200_000

_RELIABLE = QoSProfile(
    depth=PROBE_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
)
_BEST_EFFORT = QoSProfile(
    depth=PROBE_DEPTH,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
)
_LATCHED = QoSProfile(
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
)


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


@dataclass
class OutputLog:
    """The messages of one output topic, in arrival order."""

    stamp_ns: list[int] = field(default_factory=list)
    received_ns: list[int] = field(default_factory=list)
    status: list[int] = field(default_factory=list)
    calibration_id: list[str] = field(default_factory=list)
    azimuth: list[float] = field(default_factory=list)  # rad (CompensatedAngles only)
    elevation: list[float] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.stamp_ns)

    def status_counts(self, names: dict[int, str]) -> dict[str, int]:
        """Messages per status, every name listed (0 when none)."""
        values = np.array(self.status, dtype=np.int64)
        counts = {name: int(np.count_nonzero(values == code)) for code, name in names.items()}
        other = len(values) - sum(counts.values())
        if other:
            counts["other"] = other
        return counts

    def latencies_ms(
        self, sent_stamp_ns: np.ndarray, published_ns: np.ndarray, *, strict: bool = True
    ) -> np.ndarray:
        """Reception minus the publication of the input with the same stamp, ms.

        Args:
            sent_stamp_ns: Header stamps of the inputs as sent, increasing.
            published_ns: Their publication times (wall clock, ns).
            strict: Refuse outputs that answer no input (else they are left out: e.g.
                the "attitude stale" states the fusion node sends on its own).

        Raises:
            ValueError: with ``strict``, an output whose stamp no input carried.
        """
        stamps = np.array(self.stamp_ns, dtype=np.int64)
        index = np.searchsorted(sent_stamp_ns, stamps)
        inside = index < sent_stamp_ns.size
        matched = inside & (sent_stamp_ns[np.minimum(index, sent_stamp_ns.size - 1)] == stamps)
        if strict and not bool(np.all(matched)):
            bad = stamps[~matched][:3].tolist()
            raise ValueError(f"{np.count_nonzero(~matched)} output(s) answer no input: {bad}")
        received = np.array(self.received_ns, dtype=np.int64)[matched]
        return np.asarray((received - published_ns[index[matched]]) * 1e-6, dtype=np.float64)

    def duplicates(self) -> int:
        """Outputs beyond the first for the same stamp."""
        return len(self.stamp_ns) - len(set(self.stamp_ns))


@dataclass(frozen=True)
class NodeStatus:
    """The latest /diagnostics status of one node (``stamp_ns``: its header stamp)."""

    level: int
    message: str
    values: dict[str, str]
    stamp_ns: int

    def count(self, key: str) -> int:
        """An integer value of the status (e.g. ``"theodolite received"``), -1 if absent."""
        text = self.values.get(key)
        return int(text) if text is not None else -1


class PipelineProbe:
    """Subscribes to every output of the three nodes; see the module docstring.

    Args:
        context: rclpy context (initialised by the caller).
        compensated_topics: CompensatedAngles topics to log.
        name: Node name.
    """

    def __init__(
        self,
        context: Any = None,
        *,
        compensated_topics: tuple[str, ...] = ("theodolite/compensated",),
        name: str = "pipeline_probe",
    ) -> None:
        self.node = Node(name, context=context)
        self.outputs: dict[str, OutputLog] = {t: OutputLog() for t in compensated_topics}
        self.ship_state = OutputLog()  # status: 1 valid, 0 not
        #: ship_state messages carrying a finite attitude (the compensation node buffers those).
        self.attitude_states = 0
        self.results: list[CalibrationResult] = []
        self.states: list[CalibrationState] = []
        self.nodes: dict[str, NodeStatus] = {}
        #: The largest backlog each node reported per input (``<input> backlog max``).
        self.backlog_max: dict[str, dict[str, int]] = {}
        self._diagnosed_at: dict[str, float] = {}
        # Callbacks of two arguments get the message info (rclpy's stubs know only one).
        self._subscriptions = {
            topic: self.node.create_subscription(
                CompensatedAngles, topic, cast(Any, self._compensated_logger(log)), _RELIABLE
            )
            for topic, log in self.outputs.items()
        }
        self._subscriptions["ship_state"] = self.node.create_subscription(
            ShipState, "ship_state", cast(Any, self._on_state), _BEST_EFFORT
        )
        self.node.create_subscription(
            CalibrationResult, "calibration/result", self.results.append, _LATCHED
        )
        self.node.create_subscription(
            CalibrationState, "calibration/state", self.states.append, 1000
        )
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 100)
        self._start = self.node.create_client(StartCalibration, "calibration/start")

    @staticmethod
    def _compensated_logger(log: OutputLog) -> Any:
        def on_message(msg: CompensatedAngles, info: dict[str, Any]) -> None:
            log.stamp_ns.append(_stamp_ns(msg.header.stamp))
            log.received_ns.append(int(info["received_timestamp"]))
            log.status.append(int(msg.status))
            log.calibration_id.append(msg.calibration_id)
            log.azimuth.append(msg.azimuth)
            log.elevation.append(msg.elevation)

        return on_message

    def _on_state(self, msg: ShipState, info: dict[str, Any]) -> None:
        log = self.ship_state
        log.stamp_ns.append(_stamp_ns(msg.attitude.header.stamp))
        log.received_ns.append(int(info["received_timestamp"]))
        log.status.append(int(bool(msg.valid)))
        log.calibration_id.append("")
        a = msg.attitude
        self.attitude_states += int(all(math.isfinite(v) for v in (a.roll, a.pitch, a.heading)))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        stamp = _stamp_ns(msg.header.stamp)
        for status in msg.status:
            name = status.name.removeprefix("theodolite_comp: ")
            self.nodes[name] = NodeStatus(
                level=int.from_bytes(status.level, "little")
                if isinstance(status.level, bytes)
                else int(status.level),
                message=status.message,
                values={kv.key: kv.value for kv in status.values},
                stamp_ns=stamp,
            )
            self._diagnosed_at[name] = time.monotonic()
            backlogs = self.backlog_max.setdefault(name, {})
            for kv in status.values:
                if kv.key.endswith(" backlog max"):
                    key = kv.key.removesuffix(" backlog max")
                    backlogs[key] = max(backlogs.get(key, 0), int(kv.value))

    def diagnosed_since(self, names: tuple[str, ...], since: float) -> bool:
        """True once every named node has sent /diagnostics after ``since`` (monotonic s)."""
        return all(self._diagnosed_at.get(n, -math.inf) > since for n in names)

    def start_calibration(
        self, warm_up_s: float = math.nan, observation_s: float = 0.0, max_attempts: int = 0
    ) -> Any:
        """Call ``calibration/start`` (asynchronously); the future of the response."""
        return self._start.call_async(
            StartCalibration.Request(
                warm_up_s=warm_up_s, observation_s=observation_s, max_attempts=max_attempts
            )
        )

    def outputs_matched(self) -> bool:
        """True once every output topic the probe logs has a matched publisher."""
        return all(sub.get_publisher_count() > 0 for sub in self._subscriptions.values())

    def service_ready(self) -> bool:
        """True once ``calibration/start`` is served."""
        return bool(self._start.service_is_ready())

    def close(self) -> None:
        """Destroy the probe's node."""
        self.node.destroy_node()


#: The three nodes, as /diagnostics names them.
NODE_NAMES: tuple[str, ...] = ("fusion_node", "calibration_node", "compensation_node")


@dataclass
class FeedTimeline:
    """When a fed run's phases happened (monotonic s) and the operator's calibration call."""

    started: float = math.nan
    published: float = math.nan
    settled: float = math.nan
    calibration_called: float = math.nan
    calibration_response: Any = None
    nodes_before: dict[str, NodeStatus] = field(default_factory=dict)

    def received(self, probe: PipelineProbe, node: str, key: str) -> int:
        """A /diagnostics count of a node over the feed (e.g. ``"theodolite received"``)."""
        before = self.nodes_before.get(node)
        after = probe.nodes[node].count(key)
        return after - (before.count(key) if before is not None else 0)


def feed_and_follow(
    probe: PipelineProbe,
    publisher: Any,
    executor: Any,
    *,
    calibrate_at_s: float | None = None,
    calibration: tuple[float, float, int] = (0.0, 10.0, 1),
    settle_s: float = 5.0,
    output_topic: str = "theodolite/compensated",
    theodolite_topic: str = "theodolite/angles",
) -> FeedTimeline:
    """Publish the whole scenario while spinning the probe; call calibration/start on the way.

    Args:
        probe: The probe (its node already on ``executor``).
        publisher: A :class:`.live.ScenarioPublisher` whose subscribers are matched.
        executor: The executor spinning the probe (and the publisher's node).
        calibrate_at_s: Wall-clock seconds into the feed to call calibration/start (None: no call).
        calibration: Its (warm_up_s, observation_s, max_attempts).
        settle_s: After the last message, how long to wait for the outputs still under way.
        output_topic: The output that must answer every theodolite measurement.
        theodolite_topic: The measurements' topic.

    Returns:
        The timeline; the outputs are in the probe.
    """
    timeline = FeedTimeline(nodes_before=dict(probe.nodes))
    future = None
    timeline.started = time.monotonic()
    publisher.start()
    while not publisher.done:
        executor.spin_once(timeout_sec=0.01)
        now = time.monotonic()
        due = calibrate_at_s is not None and now - timeline.started >= calibrate_at_s
        if future is None and due:
            timeline.calibration_called = now
            future = probe.start_calibration(*calibration)
    publisher.wait(0.0)
    timeline.published = time.monotonic()
    expected = publisher.counts[theodolite_topic]
    deadline = timeline.published + settle_s
    while time.monotonic() < deadline and len(probe.outputs[output_topic]) < expected:
        executor.spin_once(timeout_sec=0.01)
    # The nodes' input counts: a /diagnostics status sent after everything arrived.
    settled = time.monotonic()
    while time.monotonic() < settled + 3.0 and not probe.diagnosed_since(NODE_NAMES, settled):
        executor.spin_once(timeout_sec=0.01)
    timeline.settled = time.monotonic()
    if future is not None:
        timeline.calibration_response = future.result() if future.done() else None
    return timeline
