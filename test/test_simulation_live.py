"""Publishing a simulated scenario live over ROS 2: every message arrives, paced."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from theodolite_comp.errors import InputError
from theodolite_comp.simulation.live import PublishOptions, ScenarioPublisher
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
    publisher = ScenarioPublisher(
        scenario, PublishOptions(rate_factor=8.0, imu=True), context=rclpy_context
    )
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


def test_bad_rate_factor_is_refused() -> None:
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(InputError, match="rate_factor"):
            PublishOptions(rate_factor=bad)


#: 5 s of theodolite at the default 10 Hz, both ends included.
EXPECTED_MEASUREMENTS = 51


def test_simulate_live_command_publishes(tmp_path: Path, rclpy_context: Any) -> None:
    """`theodolite-comp simulate OUT --live` publishes the scenario for the nodes."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import NavSatFix

    from theodolite_comp_msgs.msg import ShipAttitude, TheodoliteAngles

    node = Node("live_cli_listener", context=rclpy_context)
    got: list[Any] = []
    node.create_subscription(TheodoliteAngles, "theodolite/angles", got.append, 1000)
    # --wait-for-subscribers waits for a subscriber on every topic.
    node.create_subscription(ShipAttitude, "attitude", lambda _: None, 1000)
    node.create_subscription(NavSatFix, "gps1/fix", lambda _: None, 1000)
    node.create_subscription(NavSatFix, "gps2/fix", lambda _: None, 1000)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    exe = Path(sys.executable).with_name("theodolite-comp")
    proc = subprocess.Popen(
        [
            str(exe),
            "simulate",
            str(tmp_path / "live"),
            "--kind",
            "pre_mission",
            "--duration",
            "5",
            "--quiet",
            "--live",
            "--rate-factor",
            "10",
            "--wait-for-subscribers",
            "1",
        ],
        env=dict(os.environ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while proc.poll() is None and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    # What is still on its way: taken until all came, or 10 s (a busy machine runs this
    # process late; a count, not a time, decides).
    drained = time.monotonic() + 10.0
    while len(got) < EXPECTED_MEASUREMENTS and time.monotonic() < drained:
        executor.spin_once(timeout_sec=0.05)
    out, err = proc.communicate(timeout=10)
    executor.shutdown()
    node.destroy_node()
    assert proc.returncode == 0, err
    assert "published: " in out
    assert len(got) == EXPECTED_MEASUREMENTS


def test_the_replay_publisher_offers_no_parameter_services(rclpy_context: Any) -> None:
    """It is never spun: a parameter service of its would leave `ros2 param list` hanging."""
    from rclpy.node import Node

    scenario = simulate(duration_s=1.0, rates=Rates(attitude=10.0, gps=1.0, theodolite=5.0))
    publisher = ScenarioPublisher(scenario, context=rclpy_context)
    probe = Node("service_probe", context=rclpy_context)
    try:
        deadline = time.monotonic() + 10.0
        names: set[str] = set()
        while time.monotonic() < deadline and "/service_probe/list_parameters" not in names:
            names = {n for n, _ in probe.get_service_names_and_types()}
            time.sleep(0.1)
        assert "/service_probe/list_parameters" in names  # services are seen at all
        assert not [n for n in names if n.startswith("/scenario_publisher/")], sorted(names)
    finally:
        probe.destroy_node()
        publisher.close()
