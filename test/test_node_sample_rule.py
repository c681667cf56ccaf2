"""The nodes apply the sample rule of the offline tools and count what it excludes on /diagnostics.

The callbacks are called directly (the same code DDS calls); their counts are
read from the nodes' /diagnostics reports.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message

from theodolite_comp.config import load_parameters
from theodolite_comp.nodes.calibration_node import _attitude_series
from theodolite_comp.nodes.compensation_node import CompensationNode
from theodolite_comp.nodes.fusion_node import FusionNode
from theodolite_comp_msgs.msg import ShipAttitude, ShipState, TheodoliteAngles

from conftest import REPO

T0 = 1_700_000_000 * 10**9
STEP = 10_000_000  # 100 Hz


def _overrides(**extra: Any) -> list[Parameter]:
    params = load_parameters(REPO / "config" / "theodolite_comp.yaml")
    params.update(extra)
    return [Parameter(k, value=v) for k, v in params.items()]


def _stamp(msg: Any, t_ns: int) -> Any:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 10**9)
    return msg


def _state(t_ns: int, roll: float, pitch: float = 0.01, heading: float = 1.0) -> ShipState:
    att = _stamp(ShipAttitude(roll=roll, pitch=pitch, heading=heading), t_ns)
    return _stamp(ShipState(attitude=att), t_ns)


def test_compensation_node_excludes_bad_ship_states_as_offline(rclpy_context: Any) -> None:
    node = CompensationNode(
        context=rclpy_context,
        parameter_overrides=_overrides(load_calibration_from_database=False, deck_frame_id=""),
    )
    try:
        states = []
        for k in range(20):
            t = T0 + k * STEP
            roll = math.nan if k == 5 else 0.001 * k
            states.append(_state(t, roll))
            if k == 8:
                states.append(_state(t, roll))  # the same sample again: dropped
            if k == 12:
                states.append(_state(t, roll + 0.01))  # other values, same stamp: a conflict
        node._on_states(states[:10])  # two backlogs, taken in order
        node._on_states(states[10:])
        times = (T0 + 5 * STEP, T0 + 4 * STEP + STEP // 2, T0 + 12 * STEP, T0 + 15 * STEP)
        # All covered by the attitude: answered in the callback.
        node._on_measurements(
            [
                serialize_message(_stamp(TheodoliteAngles(target_id="", azimuth=1.0), t))
                for t in times
            ]
        )
        assert not node._pending
        _, _, values = node._report()
    finally:
        node.destroy_node()
    assert values["not used: ship_state: roll not finite"] == 1
    assert values["not used: ship_state: repeated sample (same stamp and values), dropped"] == 1
    conflict = "same stamp as another sample, different values (all excluded)"
    assert values[f"not used: ship_state: {conflict}"] == 2
    # On the NaN sample and beside it: INVALID with its reason; on the conflict too; 15 fine.
    assert (
        values[
            "invalid: interpolated from an excluded attitude sample (ship_state: roll not finite)"
        ]
        == 2
    )
    assert (
        values[f"invalid: interpolated from an excluded attitude sample (ship_state: {conflict})"]
        == 1
    )
    assert values["outputs invalid"] == 3 and values["outputs uncompensated"] == 1


def test_fusion_node_counts_what_the_rule_excludes(rclpy_context: Any) -> None:
    node = FusionNode(context=rclpy_context, parameter_overrides=_overrides())
    try:
        node._on_attitude(_stamp(ShipAttitude(roll=0.0, pitch=0.0, heading=2 * math.pi + 1e-3), T0))
        node._on_attitude(_stamp(ShipAttitude(roll=0.0, pitch=0.0, heading=1.0), T0 + STEP))
        _, _, values = node._diagnostic_report()
    finally:
        node.destroy_node()
    assert values["not used: attitude: heading outside [-2π, 2π] rad"] == 1
    assert values["invalid_attitude"] == 1


def test_calibration_node_series_applies_the_rule() -> None:
    samples = [
        (T0, 0.0, 0.0, 1.0, ""),
        (T0 + STEP, math.nan, math.nan, math.nan, "orientation not finite"),
        (T0 + 2 * STEP, 0.0, 0.0, 7.0, ""),  # heading beyond 2π: no longer wrapped silently
        (T0 + 3 * STEP, 0.0, 0.0, 1.0, ""),
    ]
    att = _attitude_series(samples, "imu")
    assert att.stamp_ns.tolist() == [T0, T0 + 3 * STEP]
    assert att.exclusion_counts() == {
        "imu: orientation not finite": 1,
        "imu: heading outside [-2π, 2π] rad": 1,
    }
    assert np.all(att.heading == 1.0)
