"""The calibration node over real DDS: live pre-mission calibration, database, restart."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from ros_replay import spin_for, spin_until

from theodolite_comp.config import load_parameters, load_settings
from theodolite_comp.database import RegressionDatabase
from theodolite_comp.io.bag_reading import read_bag_data
from theodolite_comp.method.angles import to_arcsec
from theodolite_comp.nodes.calibration_node import CalibrationNode
from theodolite_comp.nodes.qos import RESULT_QOS
from theodolite_comp.procedure.calibration import paired_gps_epochs, regress
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.observations import observe_targets, station_track
from theodolite_comp.simulation.bag_output import read_truth, write_scenario_bag
from theodolite_comp.simulation.live import PublishOptions, ScenarioPublisher
from theodolite_comp.simulation.load_run import calibration_in_force
from theodolite_comp.simulation.scenario import simulate
from theodolite_comp_msgs.msg import CalibrationResult
from theodolite_comp_msgs.srv import StartCalibration


def _overrides(params_file: Path, **extra: Any) -> list[Parameter]:
    params = load_parameters(params_file)
    params.update(extra)
    return [Parameter(k, value=v) for k, v in params.items()]


def test_live_calibration_matches_offline_regress(tmp_path: Path, rclpy_context: Any) -> None:
    scenario = simulate(kind="pre_mission", sea_state=2, duration_s=200.0, seed=31)
    bag = tmp_path / "pre"
    write_scenario_bag(scenario, bag)
    params_file = bag / "simulation" / "theodolite_comp.yaml"
    truth = np.array(read_truth(bag)[0]["truth"]["mean_error_arcsec"])

    # Offline: what `theodolite-comp regress` computes on the same scenario's bag.
    settings = load_settings(params_file)
    data = read_bag_data(bag, need_gps=True)
    offline = regress(
        observe_targets(
            data.theodolite,
            data.attitude,
            station_track(data.gps1, data.gps2, data.attitude, settings),
            settings,
        ),
        settings,
        paired_gps_epochs(data.gps1, data.gps2, data.attitude),
    ).result
    offline_err = to_arcsec(list(offline.errors))

    url = f"sqlite:///{tmp_path / 'regression.db'}"
    node = CalibrationNode(
        context=rclpy_context,
        parameter_overrides=_overrides(
            params_file, database_url=url, min_samples=300, tick_period_s=0.1
        ),
    )
    helper = rclpy.create_node("operator", context=rclpy_context)
    results: list[CalibrationResult] = []
    helper.create_subscription(CalibrationResult, "calibration/result", results.append, RESULT_QOS)
    client = helper.create_client(StartCalibration, "calibration/start")
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    executor.add_node(helper)
    publisher = ScenarioPublisher(
        scenario, PublishOptions(rate_factor=20.0, restamp=True, depth=1000), context=rclpy_context
    )
    executor.add_node(publisher.node)
    assert client.wait_for_service(timeout_sec=10.0)
    assert publisher.wait_for_subscribers(timeout_s=10.0)
    future = client.call_async(
        StartCalibration.Request(warm_up_s=0.01, observation_s=9.5, max_attempts=1)
    )
    assert spin_until(executor, future.done, 10.0)
    response = future.result()
    assert response.accepted, response.message
    session = response.calibration_id
    publisher.start()
    arrived = spin_until(
        executor, lambda: any(r.calibration_id.startswith(session + "-") for r in results), 60.0
    )
    publisher.close()
    spin_for(executor, 0.2)
    executor.shutdown()
    node.destroy_node()
    helper.destroy_node()
    assert arrived, f"no result; state: {node.machine.message if node.machine else None}"
    result = next(r for r in results if r.calibration_id.startswith(session + "-"))
    assert result.decision == "accepted"
    live = to_arcsec([result.err_roll, result.err_pitch, result.err_heading])
    assert np.all(np.abs(offline_err - truth) < 1.5), (offline_err, truth)
    assert np.all(np.abs(live - truth) < 1.5), (live, truth)
    assert np.all(np.abs(live - offline_err) < 1.0), (live, offline_err)
    with RegressionDatabase(url) as db:
        stored = db.get(result.calibration_id)
    assert stored.err_roll == result.err_roll and stored.samples == result.samples
    # Which estimator, with the covariance, as the stored record says (the planned layout
    # gives "segmented"; under load a lost window can leave a segment one-sided).
    assert result.estimator == stored.estimator != ""
    assert stored.covariance is not None
    assert list(result.covariance_parameters) == list(stored.covariance.parameters)
    assert list(result.covariance) == list(stored.covariance.matrix)
    assert math.isfinite(result.condition_number)


def _stored_result(url: str) -> CalibrationRecord:
    record = calibration_in_force("cal-restart")
    with RegressionDatabase(url) as db:
        db.store(record)
    return record


def test_restart_republishes_result_in_force(tmp_path: Path, rclpy_context: Any) -> None:
    url = f"sqlite:///{tmp_path / 'regression.db'}"
    record = _stored_result(url)
    params_file = Path(__file__).resolve().parents[1] / "config" / "theodolite_comp.yaml"
    executor = SingleThreadedExecutor(context=rclpy_context)
    first = CalibrationNode(
        context=rclpy_context, parameter_overrides=_overrides(params_file, database_url=url)
    )
    executor.add_node(first)
    spin_for(executor, 0.2)
    executor.remove_node(first)
    first.destroy_node()  # "killed"

    second = CalibrationNode(
        context=rclpy_context, parameter_overrides=_overrides(params_file, database_url=url)
    )
    executor.add_node(second)
    spin_for(executor, 0.5)
    late = rclpy.create_node("late_joiner", context=rclpy_context)  # joins after the publish
    got: list[CalibrationResult] = []
    late.create_subscription(CalibrationResult, "calibration/result", got.append, RESULT_QOS)
    executor.add_node(late)
    assert spin_until(executor, lambda: bool(got), 10.0), "late joiner got nothing"
    executor.shutdown()
    second.destroy_node()
    late.destroy_node()
    assert got[0].calibration_id == "cal-restart"
    assert got[0].err_heading == record.err_heading and got[0].decision == "accepted"
    assert math.isclose(got[0].err_roll_stddev, float("nan"), rel_tol=0) or math.isnan(
        got[0].err_roll_stddev
    )


def test_unreachable_database_keeps_running(rclpy_context: Any) -> None:
    params_file = Path(__file__).resolve().parents[1] / "config" / "theodolite_comp.yaml"
    node = CalibrationNode(
        context=rclpy_context,
        parameter_overrides=_overrides(
            params_file, database_url="postgresql+psycopg://user:secret@127.0.0.1:1/nowhere"
        ),
    )
    level, message, values = node._report()
    node.destroy_node()
    assert level == b"\x02" and "database" in message
    assert "secret" not in message and all("secret" not in str(v) for v in values.values())
