"""`theodolite-comp calibrate --wait` against a live calibration node (real DDS)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from theodolite_comp.config import load_parameters
from theodolite_comp.nodes.calibration_node import CalibrationNode
from theodolite_comp.simulation.bag_output import write_scenario_bag
from theodolite_comp.simulation.live import PublishOptions, ScenarioPublisher
from theodolite_comp.simulation.scenario import simulate


def _spin_in_thread(executor: SingleThreadedExecutor, stop: threading.Event) -> threading.Thread:
    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    return thread


@contextmanager
def _running_node(params: dict[str, Any], context: Any) -> Iterator[CalibrationNode]:
    """A calibration node with these parameters, spun in a thread of its own."""
    node = CalibrationNode(
        context=context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]
    )
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stop = threading.Event()
    thread = _spin_in_thread(executor, stop)
    try:
        yield node
    finally:
        stop.set()
        thread.join(5)
        executor.shutdown()
        node.destroy_node()


def _calibrate(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).with_name("theodolite-comp")
    return subprocess.run(
        [str(exe), "calibrate", *args],
        env=dict(os.environ),
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def test_calibrate_wait_success_and_failure(tmp_path: Path, rclpy_context: Any) -> None:
    scenario = simulate(kind="pre_mission", sea_state=2, duration_s=200.0, seed=8)
    bag = tmp_path / "pre"
    write_scenario_bag(scenario, bag)
    params = load_parameters(bag / "simulation" / "theodolite_comp.yaml")
    params.update(database_url=f"sqlite:///{tmp_path / 'r.db'}", min_samples=300, tick_period_s=0.1)
    with _running_node(params, rclpy_context) as node:
        # No sensor data: the attempt collects nothing and the procedure fails → exit 1.
        failed = _calibrate(
            "--wait",
            "--warm-up",
            "0.01",
            "--observation",
            "1.0",  # the least the parameter allows
            "--attempts",
            "1",
            "--timeout",
            "30",
        )
        assert failed.returncode == 1, failed.stdout + failed.stderr
        assert " failed: " in failed.stdout

        # Live data: the result arrives and is printed → exit 0.
        publisher = ScenarioPublisher(
            scenario,
            PublishOptions(rate_factor=20.0, restamp=True, depth=1000),
            context=rclpy_context,
        )
        assert publisher.wait_for_subscribers(timeout_s=10.0)
        proc = subprocess.Popen(
            [
                str(Path(sys.executable).with_name("theodolite-comp")),
                "calibrate",
                "--wait",
                "--warm-up",
                "0.01",
                "--observation",
                "9.5",
                "--attempts",
                "1",
                "--timeout",
                "60",
            ],
            env=dict(os.environ),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        # Start the data once the calibration is under way (its window opens at once).
        while node.machine is None or node.machine.state.value in ("idle", "failed"):
            if proc.poll() is not None:
                break
            threading.Event().wait(0.05)
        publisher.start()
        out, err = proc.communicate(timeout=90)
        publisher.close()
        assert proc.returncode == 0, out + err
        assert ": accepted," in out and "ErrR" in out and "RMS before" in out


def test_calibrate_without_node_says_so() -> None:
    result = _calibrate("--service-timeout", "1")
    assert result.returncode == 1
    assert "no calibration node answers" in result.stderr


def test_warm_up_zero_means_none_and_unset_means_the_default(rclpy_context: Any) -> None:
    """`--warm-up 0` observes at once; without it the node's warm_up_s (1800 s) holds; the
    service's NaN or negative value is the default, and a negative option is refused."""
    params_file = Path(__file__).resolve().parents[1] / "config" / "theodolite_comp.yaml"
    params = load_parameters(params_file)
    params.update(tick_period_s=0.1)
    seen: dict[str, tuple[float, str]] = {}
    for label, option in (("zero", ["--warm-up", "0"]), ("unset", [])):
        with _running_node(params, rclpy_context) as node:
            started = _calibrate(*option, "--observation", "60", timeout=30.0)
            assert started.returncode == 0, started.stdout + started.stderr
            # A few ticks later: observing (no warm-up), or still warming up.
            threading.Event().wait(0.5)
            assert node.machine is not None
            seen[label] = (node.machine.config.warm_up_s, node.machine.state.value)
    assert seen["zero"] == (0.0, "observe")
    assert seen["unset"] == (1800.0, "warm_up")
    refused = _calibrate("--warm-up", "-1", "--service-timeout", "1")
    assert refused.returncode == 2 and "--warm-up" in refused.stderr


def test_service_warm_up_nan_or_negative_is_the_default(rclpy_context: Any) -> None:
    from theodolite_comp_msgs.srv import StartCalibration

    params_file = Path(__file__).resolve().parents[1] / "config" / "theodolite_comp.yaml"
    params = load_parameters(params_file)
    params.update(warm_up_s=900.0)
    for wanted, expected in ((math.nan, 900.0), (-5.0, 900.0), (0.0, 0.0), (12.5, 12.5)):
        node = CalibrationNode(
            context=rclpy_context,
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
        )
        try:
            response = node._start(
                StartCalibration.Request(warm_up_s=wanted, observation_s=30.0, max_attempts=1),
                StartCalibration.Response(),
            )
            assert response.accepted, response.message
            assert node.machine is not None
            assert node.machine.config.warm_up_s == expected, wanted
        finally:
            node.destroy_node()
