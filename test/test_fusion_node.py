"""The fusion node over real DDS, on the real robot_localization recording (one GPS)."""

from __future__ import annotations

import math
from typing import Any

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from ros_replay import replay, spin_for, spin_until
from sensor_msgs.msg import Imu, NavSatFix

from theodolite_comp.config import load_parameters
from theodolite_comp.io.bag_files import BagReader
from theodolite_comp.nodes.fusion_node import FusionNode
from theodolite_comp_msgs.msg import ShipState

from conftest import REPO, data_path

SECONDS = 40.0


def _overrides(**extra: Any) -> list[Parameter]:
    params = load_parameters(REPO / "config" / "theodolite_comp.yaml")
    params.update(extra)
    return [Parameter(k, value=v) for k, v in params.items()]


def _recorded(seconds: float) -> list[tuple[float, str, Any]]:
    out: list[tuple[float, str, Any]] = []
    with BagReader(data_path("robot_localization_test1")) as reader:
        t0 = None
        for topic, _, stamp, raw in reader.raw_messages(["/imu/data", "/fix"]):
            t0 = stamp if t0 is None else t0
            if (stamp - t0) * 1e-9 > seconds:
                break
            if topic == "/imu/data":
                out.append(((stamp - t0) * 1e-9, "imu", deserialize_message(raw, Imu)))
            else:
                out.append(((stamp - t0) * 1e-9, "gps1/fix", deserialize_message(raw, NavSatFix)))
    return out


def _heading_of(msg: Imu) -> float:
    """H = π/2 - yaw of the REP-103 orientation (METHOD.md), computed here independently."""
    q = msg.orientation
    yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y**2 + q.z**2))
    return (math.pi / 2 - yaw) % (2 * math.pi)


def test_real_recording_one_antenna(rclpy_context: Any) -> None:
    node = FusionNode(context=rclpy_context, parameter_overrides=_overrides(attitude_source="imu"))
    player = rclpy.create_node("player", context=rclpy_context)
    listener = rclpy.create_node("listener", context=rclpy_context)
    states: list[ShipState] = []
    listener.create_subscription(ShipState, "ship_state", states.append, 5000)
    executor = SingleThreadedExecutor(context=rclpy_context)
    for n in (node, player, listener):
        executor.add_node(n)
    recorded = _recorded(SECONDS)
    imu = {
        (m.header.stamp.sec, m.header.stamp.nanosec): m
        for _, topic, m in recorded
        if topic == "imu"
    }
    replay(
        executor,
        player,
        recorded,
        {"imu": qos_profile_sensor_data, "gps1/fix": qos_profile_sensor_data},
        speed=8.0,
    )
    # What is on its way reaches the listener (beside other work it came seconds late).
    spin_until(executor, lambda: len(states) >= node._published["of an attitude"], 10.0)
    executor.shutdown()
    for n in (node, player, listener):
        n.destroy_node()

    assert node.params.problems == []
    matched = [s for s in states if (s.header.stamp.sec, s.header.stamp.nanosec) in imu]
    # Judged by counts, not by this machine's speed: every Imu message the node took (its own
    # count: best-effort delivery in this one busy executor at 8x may lose some) gave one
    # state (the node's count); the listener, in the same executor, may miss some of them,
    # and every one it got is checked.
    taken = node._meters["attitude"].count
    assert node._published["of an attitude"] == taken > 0.5 * len(imu), (taken, len(imu))
    assert len(matched) > 0.5 * taken, f"{len(matched)} of {taken} states reached the listener"
    for state in matched:
        expected = _heading_of(imu[(state.header.stamp.sec, state.header.stamp.nanosec)])
        diff = (state.attitude.heading - expected + math.pi) % (2 * math.pi) - math.pi
        assert abs(diff) < 1e-9, state.status_message
    late = [s for s in matched if s.antennas_in_use > 0]
    assert late, "the real GPS was never fused"
    assert all(s.valid and s.antennas_in_use == 1 and s.gps1_ok and not s.gps2_ok for s in late[5:])
    assert all("one-antenna mode on gps1" in s.status_message for s in late[5:])
    assert all(math.isnan(s.antenna_disagreement) for s in late)
    first_fix = next(m for _, topic, m in recorded if topic == "gps1/fix")
    # T is within the lever arm (≈13 m) of the antenna.
    dlat = (late[-1].latitude - first_fix.latitude) * 111e3
    dlon = (late[-1].longitude - first_fix.longitude) * 111e3 * math.cos(math.radians(42.4))
    assert math.hypot(dlat, dlon) < 100.0


def test_wrong_parameter_type_keeps_running(rclpy_context: Any) -> None:
    node = FusionNode(context=rclpy_context, parameter_overrides=_overrides(attitude_timeout=50))
    assert node.params["attitude_timeout"] == pytest.approx(0.5)
    assert any("attitude_timeout" in p for p in node.params.problems)
    result = node.set_parameters([Parameter("attitude_source", value="gyro")])[0]
    assert not result.successful and "attitude_source must be 'attitude' or 'imu'" in result.reason
    assert node.params["attitude_source"] == "attitude"
    result = node.set_parameters([Parameter("gps_timeout", value=2.5)])[0]
    assert result.successful and node.params["gps_timeout"] == 2.5
    node.destroy_node()


def test_bad_attitude_inputs_are_marked(rclpy_context: Any) -> None:
    """Out-of-order, duplicate and NaN attitude: one invalid state each, with the reason."""
    from theodolite_comp_msgs.msg import ShipAttitude

    node = FusionNode(context=rclpy_context, parameter_overrides=_overrides())
    helper = rclpy.create_node("bad_inputs", context=rclpy_context)
    states: list[ShipState] = []
    helper.create_subscription(ShipState, "ship_state", states.append, 100)
    pub = helper.create_publisher(ShipAttitude, "attitude", 100)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    executor.add_node(helper)
    spin_for(executor, 0.5)
    inputs = [(10, 0.01), (12, 0.02), (11, 0.03), (12, 0.04), (13, math.nan)]
    for sec, roll in inputs:
        msg = ShipAttitude(roll=roll, pitch=0.0, heading=1.0)
        msg.header.stamp.sec = sec
        pub.publish(msg)
        spin_for(executor, 0.02)
    spin_for(executor, 0.3)
    executor.shutdown()
    node.destroy_node()
    helper.destroy_node()
    answers = [s for s in states if s.header.stamp.sec in (10, 11, 12, 13)]
    assert len(answers) == len(inputs)
    # No GPS yet: never valid, but the first two carry the attitude.
    assert [a.valid for a in answers] == [False] * 5
    assert answers[0].attitude.roll == 0.01 and answers[1].attitude.roll == 0.02
    assert "not after the previous one" in answers[2].status_message
    assert "not after the previous one" in answers[3].status_message
    assert "attitude not usable" in answers[4].status_message
    assert node._counts["out_of_order_attitude"] == 2 and node._counts["invalid_attitude"] == 1


def test_each_batch_is_logged_at_debug(
    rclpy_context: Any, capfd: pytest.CaptureFixture[str]
) -> None:
    """`--log-level fusion_node:=debug` shows every batch taken; nothing at INFO."""
    from rclpy.impl.logging_severity import LoggingSeverity

    from theodolite_comp_msgs.msg import ShipAttitude

    node = FusionNode(context=rclpy_context, parameter_overrides=_overrides())
    helper = rclpy.create_node("debug_inputs", context=rclpy_context)
    pub = helper.create_publisher(ShipAttitude, "attitude", 100)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    executor.add_node(helper)
    spin_for(executor, 0.5)
    capfd.readouterr()
    for debug_on in (False, True):
        node.get_logger().set_level(LoggingSeverity.DEBUG if debug_on else LoggingSeverity.INFO)
        msg = ShipAttitude(roll=0.01, pitch=0.0, heading=1.0)
        msg.header.stamp.sec = 20 + int(debug_on)
        pub.publish(msg)
        spin_for(executor, 0.3)
        logged = capfd.readouterr().err
        assert ("sample(s) taken, ship_state published" in logged) == debug_on, logged
    node.get_logger().set_level(LoggingSeverity.INFO)
    executor.shutdown()
    node.destroy_node()
    helper.destroy_node()


def test_batches_publish_the_same_states(rclpy_context: Any) -> None:
    """The node's handlers over a simulated stream, the attitude taken one sample at a time
    and in batches of up to 300 (encoded column-wise from 128): the same ship_state
    records, each decoding in rclpy to a state of the filter's (valid once a fix is in)."""
    from rclpy.serialization import serialize_message

    from theodolite_comp.nodes.serialized_state import VECTOR_STATES
    from theodolite_comp.simulation import wire
    from theodolite_comp.simulation.bag_output import scenario_parameters
    from theodolite_comp.simulation.live import _RclpyMessages
    from theodolite_comp.simulation.load_run import load_scenario
    from theodolite_comp.simulation.scenario import Rates

    scenario = load_scenario(4.0, rates=Rates(attitude=200.0, gps=0.5, theodolite=1.0), seed=3)
    streams = [s for s in wire.streams(scenario) if s.key != "theodolite"]
    which, index, _ = wire.merged_order(streams)
    build = _RclpyMessages(scenario, 0).build
    keys = [s.key for s in streams]
    stream = [
        (keys[k], serialize_message(build(keys[k], i)))
        for k, i in zip(which.tolist(), index.tolist(), strict=True)
    ]
    params = scenario_parameters(scenario)["/**"]["ros__parameters"]
    params["database_url"] = "sqlite:////nonexistent/never-opened.db"

    def published(batch: int) -> list[bytes]:
        node = FusionNode(
            context=rclpy_context,
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
        )
        records: list[bytes] = []
        node._pub = type("Recorder", (), {"publish": staticmethod(records.append)})()
        pending: list[bytes] = []
        for key, raw in [*stream, ("end", b"")]:
            if key == "attitude":
                pending.append(raw)
                if len(pending) < batch:
                    continue
            if pending:
                node._on_attitudes(pending)
                pending = []
            if key in ("gps1", "gps2"):
                node._on_fixes(1 if key == "gps1" else 2, [raw])
        node.destroy_node()
        return records

    one, many = published(1), published(300)
    attitude = sum(1 for key, _ in stream if key == "attitude")
    assert len(one) == attitude and one == many
    assert attitude > 2 * VECTOR_STATES  # some batches went column-wise
    # A fix every 2 s (the first, at the first attitude sample, has none to interpolate),
    # each in use for gps_timeout (1 s): 1 s of valid states at 200 Hz, the rest invalid.
    states = [deserialize_message(r, ShipState) for r in one]
    valid = [s for s in states if s.valid]
    assert 195 <= len(valid) <= 205, len(valid)
    assert all(s.antennas_in_use == 2 and s.status_message == "both antennas in use" for s in valid)
    assert all(math.isfinite(s.latitude) and math.isfinite(s.antenna_disagreement) for s in valid)
    for s in states:
        assert (s.header.stamp.sec, s.header.stamp.nanosec) == (
            s.attitude.header.stamp.sec,
            s.attitude.header.stamp.nanosec,
        )
