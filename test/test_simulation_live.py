"""Publishing a simulated scenario live over ROS 2: every message arrives, paced."""

from __future__ import annotations

import math
import time
from typing import Any

import pytest

from theodolite_comp.errors import InputError
from theodolite_comp.simulation.live import ScenarioPublisher
from theodolite_comp.simulation.scenario import Rates, simulate


def test_live_publishing_delivers_every_message(rclpy_context: Any) -> None:
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu, NavSatFix

    from theodolite_comp_msgs.msg import ShipAttitude, TheodoliteAngles

    scenario = simulate(
        duration_s=4.0, rates=Rates(attitude=20.0, gps=5.0, theodolite=10.0), seed=2
    )
    listener = Node("listener", context=rclpy_context)
    received: dict[str, list[Any]] = {}
    qos = QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE)
    for topic, cls in (
        ("attitude", ShipAttitude),
        ("imu", Imu),
        ("gps1/fix", NavSatFix),
        ("gps2/fix", NavSatFix),
        ("theodolite/angles", TheodoliteAngles),
    ):
        received[topic] = []
        listener.create_subscription(cls, topic, received[topic].append, qos)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(listener)
    publisher = ScenarioPublisher(scenario, context=rclpy_context, rate_factor=8.0, imu=True)
    try:
        assert publisher.wait_for_subscribers(1, timeout_s=10.0)
        expected = publisher.expected_counts
        started = time.monotonic()
        publisher.start()
        deadline = started + 15.0
        while time.monotonic() < deadline and any(
            len(received[t]) < n for t, n in expected.items()
        ):
            executor.spin_once(timeout_sec=0.05)
        elapsed = time.monotonic() - started
        assert publisher.wait(5.0)
    finally:
        publisher.close()
        executor.shutdown()
        listener.destroy_node()
    assert {t: len(v) for t, v in received.items()} == expected
    assert publisher.counts == expected
    assert expected["attitude"] == len(scenario.attitude) == 81
    # Paced: 4 s of scenario at 8x take about 0.5 s of wall clock.
    assert 0.4 < elapsed < 5.0
    first = received["theodolite/angles"][0]
    assert first.target_id == scenario.theodolite.target_id[0]
    assert first.azimuth == scenario.theodolite.azimuth[0]
    stamp = first.header.stamp.sec * 1_000_000_000 + first.header.stamp.nanosec
    assert stamp == scenario.theodolite.stamp_ns[0]


def test_bad_rate_factor_is_refused(rclpy_context: Any) -> None:
    scenario = simulate(duration_s=2.0)
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(InputError, match="rate_factor"):
            ScenarioPublisher(scenario, context=rclpy_context, rate_factor=bad)
