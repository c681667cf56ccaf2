"""Publish a scenario live over ROS 2 (rclpy), in real time or faster, for the nodes.

The same messages as the bag (:mod:`.wire`), sent in stamp order from a
background thread, paced so that scenario time runs ``rate_factor`` times
faster than the wall clock (``math.inf``: as fast as possible). Stamps are
the scenario's, or, with ``restamp=True``, shifted so that the first message
carries the wall-clock time of :meth:`ScenarioPublisher.start` (nodes that
judge staleness by their clock want that).

Anything that publishes in tests, the demo or benchmarks must call
:func:`theodolite_comp.dds_isolation.isolate_dds` before rclpy is initialised.

QoS: reliable, volatile, keep-last ``depth`` (matches reliable and
best-effort subscribers alike).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Quaternion
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import ok, try_shutdown
from sensor_msgs.msg import Imu, NavSatFix, NavSatStatus
from std_msgs.msg import Header

from theodolite_comp.errors import InputError
from theodolite_comp.io.bag_reading import TopicNames
from theodolite_comp.simulation import wire
from theodolite_comp.simulation.scenario import Scenario
from theodolite_comp_msgs.msg import ShipAttitude, TheodoliteAngles


def _message_classes() -> dict[str, Any]:

    return {
        "Time": Time,
        "Header": Header,
        "Quaternion": Quaternion,
        "Imu": Imu,
        "NavSatFix": NavSatFix,
        "NavSatStatus": NavSatStatus,
        "ShipAttitude": ShipAttitude,
        "TheodoliteAngles": TheodoliteAngles,
    }


class _RclpyMessages:
    """Builds rclpy messages of the scenario, one per (stream, index)."""

    def __init__(self, scenario: Scenario, stamp_shift_ns: int) -> None:
        self.m = _message_classes()
        self.c = wire.columns(scenario)
        self.shift = stamp_shift_ns
        self._imu_cov = self.c.imu_covariance.tolist()
        self._fix_cov = [cov.tolist() for cov in self.c.fix_covariance]
        self._none = wire.IMU_NOT_PROVIDED.tolist()

    def header(self, stamp_ns: int, frame_id: str) -> Any:
        sec, nanosec = wire.split_stamp(stamp_ns + self.shift)
        return self.m["Header"](stamp=self.m["Time"](sec=sec, nanosec=nanosec), frame_id=frame_id)

    def build(self, key: str, i: int) -> Any:
        c, m = self.c, self.m
        if key == "attitude":
            return m["ShipAttitude"](
                header=self.header(c.att_stamp[i], wire.DECK_FRAME),
                roll=c.roll[i],
                pitch=c.pitch[i],
                heading=c.heading[i],
            )
        if key == "imu":
            x, y, z, w = c.quaternion[i]
            msg = m["Imu"](header=self.header(c.att_stamp[i], wire.DECK_FRAME))
            msg.orientation = m["Quaternion"](x=x, y=y, z=z, w=w)
            msg.orientation_covariance = self._imu_cov
            msg.angular_velocity_covariance = self._none
            msg.linear_acceleration_covariance = self._none
            return msg
        if key in ("gps1", "gps2"):
            j = 0 if key == "gps1" else 1
            return m["NavSatFix"](
                header=self.header(c.fix_stamp[j][i], wire.GPS_FRAMES[j]),
                status=m["NavSatStatus"](status=wire.STATUS_GBAS_FIX, service=wire.SERVICE_GPS),
                latitude=c.fix_lat[j][i],
                longitude=c.fix_lon[j][i],
                altitude=c.fix_alt[j][i],
                position_covariance=self._fix_cov[j],
                position_covariance_type=wire.COVARIANCE_TYPE_DIAGONAL_KNOWN,
            )
        return m["TheodoliteAngles"](
            header=self.header(c.theo_stamp[i], wire.DECK_FRAME),
            target_id=c.target_id[i],
            azimuth=c.azimuth[i],
            elevation=c.elevation[i],
        )


@dataclass(frozen=True)
class PublishOptions:
    """What a :class:`ScenarioPublisher` sends, how fast, and as which node.

    Attributes:
        rate_factor: Scenario seconds per wall-clock second (> 0; ``math.inf`` = no pacing).
        attitude: Publish ``attitude`` (ShipAttitude).
        imu: Publish ``imu`` (sensor_msgs/Imu) as well.
        names: Topic names (CONTRACT defaults).
        node_name: Name of the publishing node.
        namespace: Its namespace.
        depth: QoS history depth.
        restamp: Shift the stamps to the wall clock at start.
        record_publication: Keep each message's publication time (wall clock, ns), for
            latency measurements: :meth:`ScenarioPublisher.publication_ns`.

    Raises:
        InputError: a bad rate factor, depth, or no attitude topic.
    """

    rate_factor: float = 1.0
    attitude: bool = True
    imu: bool = False
    names: TopicNames | None = None
    node_name: str = "scenario_publisher"
    namespace: str = ""
    depth: int = 100
    restamp: bool = False
    record_publication: bool = False

    def __post_init__(self) -> None:
        """Check the rate factor, the depth, and that an attitude topic is published."""
        rate_factor, depth = self.rate_factor, self.depth
        if isinstance(rate_factor, bool) or not isinstance(rate_factor, int | float):
            raise InputError(f"rate_factor: expected a number > 0, got {rate_factor!r}")
        if math.isnan(rate_factor) or rate_factor <= 0.0:
            raise InputError(
                f"rate_factor: expected a number > 0 (inf = unpaced), got {rate_factor!r}"
            )
        if isinstance(depth, bool) or not isinstance(depth, int) or depth < 1:
            raise InputError(f"depth: expected an integer >= 1, got {depth!r}")
        if not (self.attitude or self.imu):
            raise InputError("attitude, imu: at least one attitude topic must be published")
        object.__setattr__(self, "rate_factor", float(rate_factor))


class ScenarioPublisher:
    """Publishes a scenario on the CONTRACT topics; ``start()``, ``stop()``, ``wait()``.

    Args:
        scenario: The scenario.
        options: What to publish, how fast, as which node.
        context: rclpy context (initialised by the caller); None = the default context.
    """

    def __init__(
        self,
        scenario: Scenario,
        options: PublishOptions = PublishOptions(),
        *,
        context: Any = None,
    ) -> None:
        self.scenario = scenario
        self.rate_factor = options.rate_factor
        self.restamp = options.restamp
        self._streams = wire.streams(
            scenario, names=options.names, attitude=options.attitude, imu=options.imu
        )
        self._order = wire.merged_order(self._streams)
        # The publisher is not spun (it publishes from its own loop): services
        # nobody answers would hang `ros2 param list` (and type queries) during a replay.
        self.node = Node(
            options.node_name,
            namespace=options.namespace,
            context=context,
            start_parameter_services=False,
            parameter_overrides=[Parameter("start_type_description_service", value=False)],
        )
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=options.depth,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
        classes = _message_classes()
        types = {
            wire.SHIP_ATTITUDE: classes["ShipAttitude"],
            wire.IMU: classes["Imu"],
            wire.NAV_SAT_FIX: classes["NavSatFix"],
            wire.THEODOLITE_ANGLES: classes["TheodoliteAngles"],
        }
        self._publishers = [
            self.node.create_publisher(types[s.msgtype], s.topic, qos) for s in self._streams
        ]
        self.counts: dict[str, int] = {s.topic: 0 for s in self._streams}
        #: Shift added to the scenario's stamps on the wire (ns; 0 unless ``restamp``).
        self.stamp_shift_ns = 0
        self._published: list[np.ndarray] | None = (
            [np.zeros(s.stamp_ns.size, dtype=np.int64) for s in self._streams]
            if options.record_publication
            else None
        )
        self._stop = threading.Event()
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    @property
    def expected_counts(self) -> dict[str, int]:
        """Messages per topic once the whole scenario is published."""
        return {s.topic: int(s.stamp_ns.size) for s in self._streams}

    def stamps_ns(self, topic: str) -> np.ndarray:
        """The header stamps of a topic's messages as sent (with :attr:`stamp_shift_ns`)."""
        return self._stream(topic)[1].stamp_ns + self.stamp_shift_ns

    def publication_ns(self, topic: str) -> np.ndarray:
        """Wall-clock publication time (ns, ``time.time_ns``) of each of a topic's messages.

        0 for a message not (yet) published.

        Raises:
            RuntimeError: the publisher's options have no ``record_publication``.
        """
        if self._published is None:
            raise RuntimeError("PublishOptions(record_publication=True) keeps these times")
        return self._published[self._stream(topic)[0]]

    def _stream(self, topic: str) -> tuple[int, wire.Stream]:
        for k, s in enumerate(self._streams):
            if s.topic == topic:
                return k, s
        known = ", ".join(s.topic for s in self._streams)
        raise KeyError(f"topic {topic!r} is not published (published: {known})")

    @property
    def done(self) -> bool:
        """True once every message is published (or publishing stopped)."""
        return self._done.is_set()

    def wait_for_subscribers(self, count: int = 1, timeout_s: float = 10.0) -> bool:
        """Wait until every topic has at least ``count`` matched subscriptions.

        Returns:
            True if they matched within ``timeout_s``.
        """
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() >= count for p in self._publishers):
                return True
            time.sleep(0.01)
        return False

    def start(self) -> None:
        """Start publishing from a background thread (once).

        Raises:
            RuntimeError: already started.
        """
        if self._thread is not None:
            raise RuntimeError("ScenarioPublisher already started")
        self._thread = threading.Thread(target=self._run, name="scenario_publisher", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop publishing and join the thread (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)

    def wait(self, timeout_s: float | None = None) -> bool:
        """Wait until publishing has finished; True if it has.

        Raises:
            The exception that ended publishing, if any.
        """
        finished = self._done.wait(timeout_s)
        if self.error is not None:
            raise self.error
        return finished

    def close(self) -> None:
        """Stop and destroy the node."""
        self.stop()
        self.node.destroy_node()

    def __enter__(self) -> ScenarioPublisher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _run(self) -> None:
        which, index, stamps = self._order
        try:
            shift = time.time_ns() - int(stamps[0]) if (self.restamp and stamps.size) else 0
            self.stamp_shift_ns = shift
            builder = _RclpyMessages(self.scenario, shift)
            published = self._published
            keys = [s.key for s in self._streams]
            topics = [s.topic for s in self._streams]
            t0 = int(stamps[0]) if stamps.size else 0
            wall0 = time.monotonic()
            paced = math.isfinite(self.rate_factor)
            for k, i, stamp in zip(which.tolist(), index.tolist(), stamps.tolist(), strict=True):
                if paced:
                    delay = wall0 + (stamp - t0) * 1e-9 / self.rate_factor - time.monotonic()
                    if delay > 0.0 and self._stop.wait(delay):
                        break
                if self._stop.is_set():
                    break
                msg = builder.build(keys[k], i)
                if published is not None:
                    published[k][i] = time.time_ns()
                self._publishers[k].publish(msg)
                self.counts[topics[k]] += 1
        except BaseException as err:  # reported by wait()
            self.error = err
        finally:
            self._done.set()


def publish_scenario(
    scenario: Scenario,
    options: PublishOptions = PublishOptions(),
    *,
    context: Any = None,
    wait_for_subscribers: int = 0,
    subscriber_timeout_s: float = 10.0,
) -> dict[str, int]:
    """Publish a whole scenario and return when done.

    Initialises (and shuts down) an rclpy context of its own when ``context``
    is None and rclpy is not initialised.

    Args:
        scenario: The scenario.
        options: What to publish, how fast (``rate_factor``), as which node.
        context: rclpy context, or None.
        wait_for_subscribers: Wait for this many subscriptions on every topic first.
        subscriber_timeout_s: How long to wait for them.

    Returns:
        Messages published per topic.

    Raises:
        TimeoutError: the subscribers did not appear in time.
    """
    own: Context | None = None
    if context is None and not ok():
        own = Context()
        rclpy.init(context=own)
        context = own
    try:
        with ScenarioPublisher(scenario, options, context=context) as pub:
            if wait_for_subscribers and not pub.wait_for_subscribers(
                wait_for_subscribers, subscriber_timeout_s
            ):
                raise TimeoutError(
                    f"no {wait_for_subscribers} subscriber(s) on every topic within "
                    f"{subscriber_timeout_s:g} s"
                )
            pub.start()
            pub.wait()
            return dict(pub.counts)
    finally:
        if own is not None:
            try_shutdown(context=own)
