"""The compensation node over real DDS: same numbers as the offline path, one output per input."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from in_mission_scenarios import flexure_errors
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from ros_replay import spin_for, spin_until

from theodolite_comp.config import load_parameters, load_settings
from theodolite_comp.database import RegressionDatabase
from theodolite_comp.io.bag_reading import read_bag_data
from theodolite_comp.method.angles import ARCSEC, to_arcsec, wrap_pi
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.compensation import COMPENSATED, INVALID, UNCOMPENSATED
from theodolite_comp.method.covariance import ATTITUDE_PARAMETERS, ParameterCovariance
from theodolite_comp.method.motion_terms import MotionModel
from theodolite_comp.nodes.compensation_node import CompensationNode, _station_track
from theodolite_comp.nodes.fusion_node import FusionNode
from theodolite_comp.nodes.qos import RESULT_QOS
from theodolite_comp.procedure.compensation_options import (
    CompensationOptions,
    InMissionEstimation,
    measurement_noise,
)
from theodolite_comp.procedure.in_mission import CAUSAL, settings_stream
from theodolite_comp.procedure.series import AttitudeSeries
from theodolite_comp.procedure.stream_compensation import compensate_measurements
from theodolite_comp.simulation.bag_output import write_scenario_bag
from theodolite_comp.simulation.error_model import ErrorModel
from theodolite_comp.simulation.live import PublishOptions, ScenarioPublisher
from theodolite_comp.simulation.scenario import simulate
from theodolite_comp_msgs.msg import (
    CalibrationResult,
    CompensatedAngles,
    ShipAttitude,
    ShipState,
    TheodoliteAngles,
)

COVARIANCE = ParameterCovariance.of(
    ATTITUDE_PARAMETERS,
    np.array([[0.04, 0.01, 0.0], [0.01, 0.09, -0.02], [0.0, -0.02, 0.25]]) * ARCSEC**2,
)
CAL = AttitudeErrorModel(
    err_roll=11.0 * ARCSEC,
    err_pitch=-9.0 * ARCSEC,
    err_heading=40.0 * ARCSEC,
    calibration_id="cal-test",
    covariance=COVARIANCE,
    time_offset=0.003,  # the attitude stamped 3 ms later is the measurements' (METHOD.md §9)
)


def _overrides(params_file: Path, **extra: Any) -> list[Parameter]:
    params = load_parameters(params_file)
    params.update(extra)
    return [Parameter(k, value=v) for k, v in params.items()]


#: A calibration with motion terms (issue 15) in the swing, a rate and an acceleration: the
#: node evaluates them from its own attitude buffer, the rates by the same local fit.
MOTION = MotionModel(
    ("roll:roll_accel", "heading:roll_rate", "pitch:pitch"),
    (-9e-4, 3e-4, 2e-4),
    (0.0, 0.0, 1e-4),
    (0.0, 0.0),
)
MOTION_NAMES = (*ATTITUDE_PARAMETERS, "time_offset", *MOTION.terms)
MOTION_COVARIANCE = ParameterCovariance.of(
    MOTION_NAMES,
    np.diag([0.04 * ARCSEC**2, 0.09 * ARCSEC**2, 0.25 * ARCSEC**2, 1e-10, 1e-10, 1e-11, 1e-11]),
)
CAL_MOTION = AttitudeErrorModel(
    err_roll=CAL.err_roll,
    err_pitch=CAL.err_pitch,
    err_heading=CAL.err_heading,
    calibration_id="cal-test",
    covariance=MOTION_COVARIANCE,
    time_offset=CAL.time_offset,
    motion=MOTION,
)


def _result_msg(cal: AttitudeErrorModel = CAL) -> CalibrationResult:
    assert cal.covariance is not None
    msg = CalibrationResult(
        calibration_id=cal.calibration_id,
        decision="accepted",
        err_roll=cal.err_roll,
        err_pitch=cal.err_pitch,
        err_heading=cal.err_heading,
        samples=100,
        estimator="joint",
        time_offset=cal.time_offset,
        covariance_parameters=list(cal.covariance.parameters),
        covariance=list(cal.covariance.matrix),
    )
    if cal.motion is not None:
        msg.motion_terms = list(cal.motion.terms)
        msg.motion_coefficients = list(cal.motion.coefficients)
        msg.motion_centres = list(cal.motion.centres)
        msg.motion_reference = list(cal.motion.reference)
    return msg


@pytest.mark.parametrize(
    ("cal", "in_mission", "rate_filter"),
    [
        (CAL, False, None),
        (CAL_MOTION, False, None),
        (CAL_MOTION, False, "centred"),
        (CAL, True, None),
        (CAL_MOTION, True, None),
    ],
    ids=[
        "constants",
        "motion-terms",
        "motion-terms-centred",
        "constants-in-mission",
        "motion-terms-in-mission",
    ],
)
def test_live_equals_offline(
    tmp_path: Path,
    rclpy_context: Any,
    cal: AttitudeErrorModel,
    in_mission: bool,
    rate_filter: str | None,
) -> None:
    """The node and the offline path on the same stream: the same numbers (0.01″), also
    while the in-mission estimate moves the terms (a flexure error: issue 20). The node on
    its default rate filter (causal) against the offline path asked for it
    (`compensate --rate-filter causal`), and both on the centred one."""
    errors = flexure_errors(4) if in_mission else ErrorModel()
    duration = 70.0 if in_mission else 30.0  # three trend windows close: the estimate moves
    scenario = simulate(kind="mission", sea_state=3, duration_s=duration, seed=21, errors=errors)
    bag = tmp_path / "mission"
    write_scenario_bag(scenario, bag)
    params_file = bag / "simulation" / "theodolite_comp.yaml"

    data = read_bag_data(bag, read_gps=False)
    settings = replace(load_settings(params_file), in_mission=in_mission)
    noise = measurement_noise(settings)

    # Live: fusion → compensation over DDS, the calibration from calibration/result.
    # A generous wait: under load a late ship_state must not turn an answer INVALID.
    # The whole attitude kept, to compute offline with what the node received.
    overrides = _overrides(
        params_file,
        load_calibration_from_database=False,
        max_wait_s=2.0,
        attitude_buffer_s=600.0,
        in_mission=in_mission,
        mission_record_interval_s=0.0,
        database_url=f"sqlite:///{tmp_path / 'regression.db'}",
        **({"rate_filter": rate_filter} if rate_filter else {}),
    )
    # The fusion node keeps the whole attitude too, and an antenna in use for 5 s: in this
    # busy process (every node in one executor, 6x real time) a fix comes up to a second
    # of scenario time late, and must still find its attitude and place the station.
    fusion = FusionNode(
        context=rclpy_context,
        parameter_overrides=_overrides(params_file, attitude_buffer_s=600.0, gps_timeout=5.0),
    )
    comp = CompensationNode(context=rclpy_context, parameter_overrides=overrides)
    helper = rclpy.create_node("test_helper", context=rclpy_context)
    outputs: list[CompensatedAngles] = []
    helper.create_subscription(CompensatedAngles, "theodolite/compensated", outputs.append, 10000)
    result_pub = helper.create_publisher(CalibrationResult, "calibration/result", RESULT_QOS)
    executor = SingleThreadedExecutor(context=rclpy_context)
    for n in (fusion, comp, helper):
        executor.add_node(n)
    result_pub.publish(_result_msg(cal))
    assert spin_until(executor, lambda: comp.calibration is not None, 10.0)
    assert comp.calibration is not None and comp.calibration.motion == cal.motion

    # 6x real time; 3x with the in-mission estimate, whose GPS must reach the fusion node.
    rate = 3.0 if in_mission else 6.0
    publisher = ScenarioPublisher(
        scenario, PublishOptions(rate_factor=rate, depth=1000), context=rclpy_context
    )
    executor.add_node(publisher.node)
    assert publisher.wait_for_subscribers(timeout_s=10.0)
    spin_for(executor, 0.5)
    publisher.start()
    expected = publisher.expected_counts["theodolite/angles"]
    spin_until(executor, lambda: publisher.done and len(outputs) >= expected, 60.0)
    spin_for(executor, 0.3)
    publisher.close()
    executor.shutdown()
    for n in (fusion, comp, helper):
        n.destroy_node()

    # Offline: the bag tool's path, on the ship states the node received. (Best-effort
    # sensor QoS may lose a few under load; the node then interpolates across them, as
    # compensate would across a missing sample.)
    rph = np.array(comp._att_rph, dtype=np.float64).reshape(-1, 3)
    received = AttitudeSeries(
        np.array(comp._att_t, dtype=np.int64), rph[:, 0], rph[:, 1], rph[:, 2], "ship_state"
    )
    assert len(received) >= 0.5 * len(data.attitude), f"ship states lost: {comp._excluded}"
    at = np.searchsorted(data.attitude.stamp_ns, received.stamp_ns)
    assert np.array_equal(data.attitude.stamp_ns[at], received.stamp_ns)
    assert np.array_equal(data.attitude.roll[at], received.roll)  # the bag's values, unchanged
    stream = settings_stream(cal, settings, keep_windows=True)
    station = _station_track(received.stamp_ns, np.array(comp._att_pos).reshape(-1, 3))
    offline = compensate_measurements(
        data.theodolite,
        received,
        cal,
        CompensationOptions(deck_frame_id="deck", noise=noise, rate_filter=rate_filter or "causal"),
        InMissionEstimation(stream, station, CAUSAL) if stream is not None else None,
    )
    if in_mission:
        assert stream is not None
        report = stream.report(CAUSAL)
        assert report.windows_used >= 2 and report.estimate.in_use, report.describe()
        assert comp._stream is not None
        assert comp._stream.report(CAUSAL).estimate.freed == report.estimate.freed
        # At shutdown the node stored what the mission measured, as an in_mission record.
        with RegressionDatabase(f"sqlite:///{tmp_path / 'regression.db'}") as db:
            (stored,) = db.list(decision="in_mission")
        assert stored.samples == report.samples_used and stored.conditions.source == "mission"
        assert stored.motion is not None and set(report.estimate.freed) <= set(stored.motion.terms)

    assert len(outputs) == expected == len(data.theodolite), "one output per input"
    live = {(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m.target_id): m for m in outputs}
    assert len(live) == expected
    status = np.array(
        [
            live[(int(s), str(t))].status
            for s, t in zip(data.theodolite.stamp_ns, data.theodolite.target_id, strict=True)
        ]
    )
    assert np.array_equal(status, offline.result.status)
    ok = status == COMPENSATED
    assert ok.mean() > 0.95, f"only {ok.mean():.0%} compensated"
    keys = list(
        zip(data.theodolite.stamp_ns.tolist(), data.theodolite.target_id.tolist(), strict=True)
    )
    # The same numbers to 0.01″, with the in-mission estimate too (about 3″ of noise per
    # output): its windows take the rates the node computes on its buffer's slices, the
    # same as the whole record's.
    tolerance = 0.01
    for field, ours in (
        ("azimuth", offline.result.azimuth),
        ("elevation", offline.result.elevation),
        ("correction_azimuth", offline.result.correction_azimuth),
        ("azimuth_stddev", offline.result.azimuth_stddev),
        ("elevation_stddev", offline.result.elevation_stddev),
    ):
        theirs = np.array([getattr(live[k], field) for k in keys])
        diff = to_arcsec(wrap_pi(theirs[ok] - ours[ok]))
        assert np.max(np.abs(diff)) < tolerance, (
            f"{field}: live and offline differ by {diff.max()}″"
        )
    assert all(m.calibration_id == "cal-test" for m in outputs if m.status == COMPENSATED)


def test_bad_measurements_are_answered_invalid(tmp_path: Path, rclpy_context: Any) -> None:
    """Wrong frame, NaN, no attitude: each gets one INVALID output; the node keeps running."""
    scenario = simulate(kind="pre_mission", sea_state=2, duration_s=5.0, seed=2)
    bag = tmp_path / "b"
    write_scenario_bag(scenario, bag)
    comp = CompensationNode(
        context=rclpy_context,
        parameter_overrides=_overrides(
            bag / "simulation" / "theodolite_comp.yaml",
            load_calibration_from_database=False,
            max_wait_s=0.05,
        ),
    )
    helper = rclpy.create_node("test_helper2", context=rclpy_context)
    outputs: list[CompensatedAngles] = []
    helper.create_subscription(CompensatedAngles, "theodolite/compensated", outputs.append, 100)
    pub = helper.create_publisher(TheodoliteAngles, "theodolite/angles", 100)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(comp)
    executor.add_node(helper)
    spin_until(executor, lambda: pub.get_subscription_count() > 0, 10.0)
    spin_for(executor, 0.3)
    cases = [("deck", 1.0, 0.2), ("camera", 1.0, 0.2), ("deck", math.nan, 0.2), ("deck", 1.0, 0.2)]
    for k, (frame, az, el) in enumerate(cases):
        m = TheodoliteAngles(target_id="M1" if k else "X9", azimuth=az, elevation=el)
        m.header.frame_id = frame
        m.header.stamp.sec = 100 + k
        pub.publish(m)
    assert spin_until(executor, lambda: len(outputs) == len(cases), 10.0)
    spin_for(executor, 0.2)
    executor.shutdown()
    comp.destroy_node()
    helper.destroy_node()
    assert len(outputs) == len(cases)
    assert all(o.status == INVALID for o in outputs)  # no attitude at all yet
    assert all(math.isnan(o.azimuth) and math.isnan(o.elevation) for o in outputs)
    assert comp._invalid["frame_id is not the deck frame"] == 1
    assert comp._invalid["azimuth not finite"] == 1
    assert comp._unknown_targets["X9"] == 1
    assert UNCOMPENSATED not in {o.status for o in outputs}


def test_unreachable_database_at_start_up(rclpy_context: Any) -> None:
    params_file = Path(__file__).resolve().parents[1] / "config" / "theodolite_comp.yaml"
    node = CompensationNode(
        context=rclpy_context,
        parameter_overrides=_overrides(
            params_file, database_url="postgresql+psycopg://ops:hunter2@127.0.0.1:1/none"
        ),
    )
    level, message, values = node._report()
    node.destroy_node()
    assert node.calibration is None
    assert level == b"\x02" and "database" in message
    assert "hunter2" not in message and all("hunter2" not in str(v) for v in values.values())


def _ship_state(t_ns: int, roll: float) -> ShipState:
    att = ShipAttitude(roll=roll, pitch=0.01, heading=1.0)
    att.header.stamp.sec, att.header.stamp.nanosec = divmod(t_ns, 10**9)
    state = ShipState(attitude=att, valid=True)
    state.header.stamp = att.header.stamp
    return state


def _measurement(t_ns: int) -> bytes:
    """A TheodoliteAngles as the node's raw subscription hands it over: serialized."""
    m = TheodoliteAngles(target_id="", azimuth=1.0, elevation=0.2)
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(t_ns, 10**9)
    return serialize_message(m)


def test_extrapolation_is_to_the_clock_offset_epoch_and_keeps_the_sample_rule(
    rclpy_context: Any,
) -> None:
    """Extrapolating with a clock offset τ: a measurement is ready when stamp + τ is at most
    max_extrapolation_s past the latest attitude; an epoch past an excluded ship state is
    INVALID with its reason; the fusion node's stale state (no attitude epoch) is no sample.
    The callbacks are called directly (the code DDS calls)."""
    params_file = Path(__file__).resolve().parents[1] / "config" / "theodolite_comp.yaml"
    node = CompensationNode(
        context=rclpy_context,
        parameter_overrides=_overrides(
            params_file,
            load_calibration_from_database=False,
            deck_frame_id="",
            max_extrapolation_s=0.005,
            max_wait_s=10.0,
        ),
    )
    ms = 1_000_000
    t0 = 1_700_000_000 * 10**9
    try:
        node._on_result(_result_msg())  # τ = 3 ms
        assert node.calibration is not None and node._time_offset_ns() == 3 * ms
        node._on_states([_ship_state(t0 + k * 5 * ms, 0.001 * k) for k in range(20)])
        latest = t0 + 95 * ms
        # Epochs (stamp + 3 ms): L-7, L (interpolated), L+2, L+4 (extrapolated), L+6 (waits).
        node._on_measurements([_measurement(latest + d * ms) for d in (-10, -3, -1, 1, 3)])
        assert len(node._pending) == 1
        assert node._status["compensated"] == 4 and node._extrapolation.count == 2
        # A stale state (no attitude epoch) changes nothing; the next sample answers L+6.
        stale = ShipState(attitude=ShipAttitude(roll=math.nan, pitch=math.nan, heading=math.nan))
        stale.header.stamp.sec = latest // 10**9 + 1
        node._on_states([stale, _ship_state(latest + 5 * ms, 0.02)])
        assert not node._pending
        assert node._status["compensated"] == 5 and node._extrapolation.count == 3
        # A NaN ship state after the latest sample: the epochs extrapolated past the latest
        # usable sample are INVALID with its reason, as the ones interpolated from it would be.
        # Epochs L+5.5 (before it), L+7 and L+9 (past it), all within 5 ms of L+5.
        node._on_states([_ship_state(latest + 6 * ms, math.nan)])
        node._on_measurements([_measurement(latest + d) for d in (2_500_000, 4 * ms, 6 * ms)])
        assert not node._pending
        _, _, values = node._report()
    finally:
        node.destroy_node()
    reason = "interpolated from an excluded attitude sample (ship_state: roll not finite)"
    assert node._invalid == {reason: 3}, node._invalid
    assert values["outputs compensated"] == 5 and values["outputs invalid"] == 3
    assert values["not used: ship_state: roll not finite"] == 1
    assert values["not used: ship_state: no attitude epoch (a stale state, not a sample)"] == 1


def test_attitude_waiting_in_the_queue_is_taken_before_a_measurement_expires(
    rclpy_context: Any,
) -> None:
    """A starved process runs its expiry timer before its ship_state callback: the attitude
    already in the queue covers the measurement, which must not be answered INVALID.
    The expiry (the node's 10 ms timer) is called directly, with the states sent over DDS
    but not yet taken."""
    import time

    params_file = Path(__file__).resolve().parents[1] / "config" / "theodolite_comp.yaml"
    node = CompensationNode(
        context=rclpy_context,
        parameter_overrides=_overrides(
            params_file, load_calibration_from_database=False, deck_frame_id="", max_wait_s=0.05
        ),
    )
    helper = rclpy.create_node("late_states", context=rclpy_context)
    pub = helper.create_publisher(ShipState, "ship_state", 100)
    ms = 1_000_000
    t0 = 1_700_000_000 * 10**9
    try:
        node._on_result(_result_msg())
        node._on_states([_ship_state(t0 + k * 5 * ms, 0.001 * k) for k in range(20)])
        node._on_measurements([_measurement(t0 + 97 * ms)])  # after the latest state: waits
        assert len(node._pending) == 1
        executor = SingleThreadedExecutor(context=rclpy_context)
        executor.add_node(helper)
        spin_until(executor, lambda: pub.get_subscription_count() > 0, 10.0)
        for k in range(20, 24):  # the states after it, in the node's queue, not taken
            pub.publish(_ship_state(t0 + k * 5 * ms, 0.001 * k))
        time.sleep(0.5)  # delivered by DDS; and past max_wait_s
        node._flush_expired()
        assert not node._pending
        assert node._status["compensated"] == 1 and node._status["invalid"] == 0, node._status
        executor.shutdown()
    finally:
        helper.destroy_node()
        node.destroy_node()
