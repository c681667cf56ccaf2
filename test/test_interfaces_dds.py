"""Each custom message and service over real DDS (Fast DDS, this machine only)."""

from __future__ import annotations

import time
from typing import Any

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

from theodolite_comp.io.interfaces import MESSAGE_TYPES, typestore

from message_values import as_values, rclpy_class, rclpy_message, values_for

RELIABLE = QoSProfile(
    depth=10,
    reliability=QoSReliabilityPolicy.RELIABLE,
    durability=QoSDurabilityPolicy.TRANSIENT_LOCAL,
)


def _spin_until(executor: SingleThreadedExecutor, done: Any, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)


@pytest.mark.parametrize("typename", MESSAGE_TYPES)
def test_message_publisher_to_subscriber(typename: str, rclpy_context: Any) -> None:
    store = typestore()
    values = values_for(store, typename, seed=3)
    node = rclpy.create_node("iface_pub_sub", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    received: list[Any] = []
    cls = rclpy_class(typename)
    topic = "test_" + typename.rsplit("/", 1)[-1].lower()
    node.create_subscription(cls, topic, received.append, RELIABLE)
    pub = node.create_publisher(cls, topic, RELIABLE)
    pub.publish(rclpy_message(store, typename, values))
    _spin_until(executor, lambda: received)
    executor.shutdown()
    node.destroy_node()
    assert len(received) == 1, f"{typename}: nothing arrived over DDS"
    assert as_values(store, typename, received[0]) == values


def test_services_client_to_server(rclpy_context: Any) -> None:
    from theodolite_comp_msgs.srv import AbortCalibration, StartCalibration

    node = rclpy.create_node("iface_srv", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    seen: list[Any] = []

    def start(request: Any, response: Any) -> Any:
        seen.append((request.warm_up_s, request.observation_s, request.max_attempts))
        response.accepted = True
        response.calibration_id = f"cal-{request.max_attempts}"
        response.message = "started"
        return response

    def abort(request: Any, response: Any) -> Any:
        response.aborted = request.calibration_id == "cal-3"
        response.message = f"aborted {request.calibration_id}"
        return response

    node.create_service(StartCalibration, "calibration/start", start)
    node.create_service(AbortCalibration, "calibration/abort", abort)
    start_client = node.create_client(StartCalibration, "calibration/start")
    abort_client = node.create_client(AbortCalibration, "calibration/abort")
    assert start_client.wait_for_service(timeout_sec=10.0)
    assert abort_client.wait_for_service(timeout_sec=10.0)

    future = start_client.call_async(
        StartCalibration.Request(warm_up_s=120.5, observation_s=600.25, max_attempts=3)
    )
    _spin_until(executor, future.done)
    result = future.result()
    assert seen == [(120.5, 600.25, 3)]
    assert (result.accepted, result.calibration_id, result.message) == (True, "cal-3", "started")

    future = abort_client.call_async(AbortCalibration.Request(calibration_id="cal-3"))
    _spin_until(executor, future.done)
    result = future.result()
    assert (result.aborted, result.message) == (True, "aborted cal-3")
    executor.shutdown()
    node.destroy_node()
