"""Replay recorded messages into a node over real DDS, in-process, and collect its output."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile


def spin_for(executor: SingleThreadedExecutor, seconds: float) -> None:
    """Spin for a while (wall clock)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)


def spin_until(executor: SingleThreadedExecutor, done: Callable[[], bool], timeout: float) -> bool:
    """Spin until `done()` or the timeout; returns done()."""
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
    return done()


def wait_for_subscribers(
    executor: SingleThreadedExecutor, publishers: Sequence[Any], timeout: float = 10.0
) -> None:
    """Discovery: every publisher sees at least one subscriber."""
    ok = spin_until(
        executor, lambda: all(p.get_subscription_count() > 0 for p in publishers), timeout
    )
    assert ok, "subscribers not discovered over DDS in time"


def replay(
    executor: SingleThreadedExecutor,
    player: Node,
    messages: Sequence[tuple[float, str, Any]],
    qos: dict[str, QoSProfile],
    speed: float = 10.0,
) -> None:
    """Publish (time s, topic, message) in time order, paced at `speed`× real time."""
    pubs: dict[str, Any] = {}
    for _, topic, msg in messages:
        if topic not in pubs:
            pubs[topic] = player.create_publisher(type(msg), topic, qos[topic])
    wait_for_subscribers(executor, list(pubs.values()))
    t0 = messages[0][0]
    start = time.monotonic()
    for t, topic, msg in messages:
        due = start + (t - t0) / speed
        while time.monotonic() < due:
            executor.spin_once(timeout_sec=max(0.0, min(0.005, due - time.monotonic())))
        pubs[topic].publish(msg)
        executor.spin_once(timeout_sec=0.0)
