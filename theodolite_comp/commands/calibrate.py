"""`theodolite-comp calibrate [--wait]`: ask the running calibration node to calibrate."""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.utilities import try_shutdown

from theodolite_comp.commands.common import arcsec_text, motion_lines
from theodolite_comp.nodes.messages import result_in_force
from theodolite_comp.nodes.qos import RESULT_QOS
from theodolite_comp_msgs.msg import CalibrationResult, CalibrationState
from theodolite_comp_msgs.srv import StartCalibration


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "calibrate",
        help="start a pre-mission calibration on the running calibration node",
        description="Call calibration/start; with --wait, follow calibration/state and print the "
        "result when it arrives (exit 0 accepted/blended/extrapolated, 1 failed or aborted).",
    )
    p.add_argument("--wait", action="store_true", help="wait for the outcome and print it")
    p.add_argument(
        "--warm-up",
        type=float,
        default=None,
        metavar="S",
        help="warm-up after power-on, s; 0 = none, observe at once "
        "(default: the node's warm_up_s parameter)",
    )
    p.add_argument(
        "--observation",
        type=float,
        default=0.0,
        metavar="S",
        help="observation window per attempt, s (default: the node's parameter)",
    )
    p.add_argument(
        "--attempts",
        type=int,
        default=0,
        metavar="N",
        help="attempts before the Eq. 15 blend (default: the node's parameter)",
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=math.inf,
        metavar="S",
        help="give up waiting after this long, s (default: never)",
    )
    p.add_argument(
        "--service-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="how long to look for the calibration node, s",
    )
    p.add_argument("--namespace", default="", help="namespace of the calibration node")
    p.set_defaults(handler=run)


def _topic(namespace: str, name: str) -> str:
    return f"{namespace.rstrip('/')}/{name}" if namespace else name


def run(args: argparse.Namespace) -> int:
    if args.warm_up is not None and not (math.isfinite(args.warm_up) and args.warm_up >= 0):
        msg = f"--warm-up: expected a time >= 0 s (0 = no warm-up), got {args.warm_up:g}"
        raise ValueError(msg)
    if args.observation < 0 or args.attempts < 0:
        msg = "--observation and --attempts must be >= 0"
        raise ValueError(msg)
    # The service's NaN means "the node's default"; 0 is a warm-up of none.
    warm_up = math.nan if args.warm_up is None else args.warm_up
    rclpy.init(args=[])
    node = rclpy.create_node("theodolite_comp_calibrate")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        client = node.create_client(StartCalibration, _topic(args.namespace, "calibration/start"))
        if not client.wait_for_service(timeout_sec=args.service_timeout):
            print(
                f"calibrate: no calibration node answers {client.srv_name} within "
                f"{args.service_timeout:g} s",
                file=sys.stderr,
            )
            return 1
        results: list[Any] = []
        states: list[Any] = []
        if args.wait:
            node.create_subscription(
                CalibrationResult,
                _topic(args.namespace, "calibration/result"),
                results.append,
                RESULT_QOS,
            )
            node.create_subscription(
                CalibrationState, _topic(args.namespace, "calibration/state"), states.append, 50
            )
        future = client.call_async(
            StartCalibration.Request(
                warm_up_s=warm_up, observation_s=args.observation, max_attempts=args.attempts
            )
        )
        executor.spin_until_future_complete(future, timeout_sec=args.service_timeout)
        response = future.result()
        if response is None:
            print("calibrate: the calibration node did not answer", file=sys.stderr)
            return 1
        if not response.accepted:
            print(f"calibrate: refused: {response.message}", file=sys.stderr)
            return 1
        session = response.calibration_id
        print(f"calibration {session} started: {response.message}")
        if not args.wait:
            return 0
        return _wait(executor, session, results, states, args.timeout)
    finally:
        executor.shutdown()
        node.destroy_node()
        try_shutdown()


def _wait(
    executor: Any, session: str, results: list[Any], states: list[Any], timeout: float
) -> int:
    deadline = time.monotonic() + timeout
    last = ""
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.2)
        for msg in results:
            if msg.calibration_id.startswith(session + "-"):
                _print_result(msg)
                return 0
        results.clear()
        for state in states:
            if state.calibration_id != session:
                continue
            line = (
                f"{state.state} (attempt {state.attempt}/{state.max_attempts}, "
                f"{100 * state.progress:.0f} %): {state.message}"
            )
            if line != last:
                print(line, file=sys.stderr)
                last = line
            if state.state in ("failed", "aborted"):
                print(f"calibration {session} {state.state}: {state.message}")
                return 1
        states.clear()
    print(f"calibrate: no outcome within {timeout:g} s", file=sys.stderr)
    return 1


def _print_result(msg: Any) -> None:
    print(
        f"calibration {msg.calibration_id}: {msg.decision}, {msg.samples} samples, "
        f"Ks {msg.sea_state_ks:.3f}"
    )
    print(
        f"  ErrR {arcsec_text(msg.err_roll)} ± {arcsec_text(msg.err_roll_stddev, signed=False)}   "
        f"ErrP {arcsec_text(msg.err_pitch)} ± {arcsec_text(msg.err_pitch_stddev, signed=False)}   "
        f"ErrH {arcsec_text(msg.err_heading)} ± "
        f"{arcsec_text(msg.err_heading_stddev, signed=False)}"
    )
    print(f"  estimator: {msg.estimator or 'n/a'}")
    model = result_in_force(msg)
    for line in motion_lines(model.motion if model else None, model.covariance if model else None):
        print(line)
    print(
        f"  RMS before: A {arcsec_text(msg.rms_azimuth_before, signed=False)}, "
        f"E {arcsec_text(msg.rms_elevation_before, signed=False)}; after: A "
        f"{arcsec_text(msg.rms_azimuth_after, signed=False)}, "
        f"E {arcsec_text(msg.rms_elevation_after, signed=False)}"
    )
    if msg.message:
        print(f"  {msg.message}")
