"""The compensation node under 1 kHz theodolite input, beside a plain rclpy echo node.

Three processes on this machine's DDS (LOCALHOST, a domain id of this run's
own): the node under test; a load generator publishing ``ship_state`` at
100 Hz and ``theodolite/angles`` at 1 kHz, each stamped with the wall clock
at publication; and a receiver of ``theodolite/compensated`` that records,
per message, receive time minus stamp. The same load is run against a plain
rclpy echo node (TheodoliteAngles in, CompensatedAngles out, no computation)
and the compensation node, and the figures are printed side by side.

Latency of the compensation node includes waiting for the attitude sample
after each measurement (up to one 10 ms attitude period at 100 Hz): a
measurement cannot be interpolated before the attitude that brackets it.
``--extrapolation S`` sets the node's ``max_extrapolation_s``: it then answers
at once with the attitude extrapolated (the mode that trades that wait for a
stated error). Every output must be COMPENSATED (a calibration is in force and
the attitude stream is complete): the benchmark fails otherwise.

The whole pipeline (fusion, calibration and compensation nodes at a ship's
rates, with the calibration observing) is ``bench/bench_pipeline.py``.

Usage: ``python bench/bench_compensation_node.py [--seconds S] [--rate HZ] [--extrapolation S]``
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import time
from pathlib import Path
from typing import Any, cast

import numpy as np

from theodolite_comp.dds_isolation import isolate_dds
from theodolite_comp.method.compensation import COMPENSATED

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config" / "theodolite_comp.yaml"


def _echo_node() -> Any:
    from rclpy.node import Node

    from theodolite_comp.nodes.qos import output_qos, sensor_qos
    from theodolite_comp_msgs.msg import CompensatedAngles, TheodoliteAngles

    class Echo(Node):
        def __init__(self) -> None:
            super().__init__("echo_node")
            self.pub = self.create_publisher(
                CompensatedAngles, "theodolite/compensated", output_qos(1000)
            )
            self.create_subscription(
                TheodoliteAngles, "theodolite/angles", self.on_msg, sensor_qos(1000)
            )

        def on_msg(self, msg: Any) -> None:
            out = CompensatedAngles(
                target_id=msg.target_id, azimuth=msg.azimuth, elevation=msg.elevation
            )
            out.header = msg.header
            self.pub.publish(out)

    return Echo()


def _compensation_node(extrapolation_s: float, in_mission: bool) -> Any:
    from rclpy.parameter import Parameter

    from theodolite_comp.config import load_parameters
    from theodolite_comp.method.attitude_error import AttitudeErrorModel
    from theodolite_comp.method.covariance import ATTITUDE_PARAMETERS, ParameterCovariance
    from theodolite_comp.nodes.compensation_node import CompensationNode

    params = load_parameters(CONFIG)
    params["load_calibration_from_database"] = False
    params["max_extrapolation_s"] = extrapolation_s
    params["in_mission"] = in_mission
    params["store_mission_terms"] = False
    node = CompensationNode(parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    # A calibration in force, with a covariance (the outputs' σ need the rates), so the node
    # does the whole correction (not a pass-through); with in_mission the estimate runs too.
    covariance = ParameterCovariance.of(ATTITUDE_PARAMETERS, np.diag([1e-12, 1e-12, 4e-12]))
    node._put_in_force(
        AttitudeErrorModel(
            err_roll=1e-4,
            err_pitch=-5e-5,
            err_heading=2e-4,
            calibration_id="bench",
            covariance=covariance,
        ),
        "bench",
    )
    return node


def run_node(
    kind: str, ready: Any, stop: Any, extrapolation_s: float = 0.0, cpu: Any = None
) -> None:
    import resource

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.utilities import try_shutdown

    rclpy.init()
    if kind == "echo":
        node = _echo_node()
    else:
        node = _compensation_node(extrapolation_s, in_mission=kind == "in-mission")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    ready.set()
    start = resource.getrusage(resource.RUSAGE_SELF)
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.05)
    end = resource.getrusage(resource.RUSAGE_SELF)
    if cpu is not None:
        used = (end.ru_utime - start.ru_utime) + (end.ru_stime - start.ru_stime)
        stream = getattr(node, "_stream", None)
        if stream is None:
            cpu.put((used, ""))
        else:
            report = stream.report()
            cpu.put((used, "; ".join(report.describe()[:1] + report.describe()[-3:])))
    node.destroy_node()
    try_shutdown()


def run_receiver(expected: int, ready: Any, done: Any, out: Any, seconds: float) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.utilities import try_shutdown

    from theodolite_comp.nodes.qos import output_qos
    from theodolite_comp_msgs.msg import CompensatedAngles

    rclpy.init()
    node = rclpy.create_node("bench_receiver")
    latencies: list[float] = []
    statuses: list[int] = []

    def on_msg(msg: Any, info: Any) -> None:
        # The middleware's reception time: a busy receiver does not add to the latency.
        now = int(info["received_timestamp"])
        latencies.append((now - (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)) * 1e-6)
        statuses.append(msg.status)

    # A callback of two arguments gets the message info (rclpy's stubs know only one).
    sub = node.create_subscription(
        CompensatedAngles, "theodolite/compensated", cast(Any, on_msg), output_qos(100000)
    )
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    # Ready once matched with the node's output: outputs sent before would be lost.
    deadline = time.monotonic() + 30.0
    while sub.get_publisher_count() < 1 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    ready.set()
    settle = None
    while len(latencies) < expected:
        executor.spin_once(timeout_sec=0.05)
        if done.is_set():
            settle = settle or time.monotonic() + 5.0
            if time.monotonic() > settle:
                break
    out.put((latencies, statuses))
    node.destroy_node()
    try_shutdown()


def _attitude(t: float) -> tuple[float, float, float]:
    """The load's ship attitude at t (s): swinging gently."""
    return 0.05 * math.sin(0.6 * t), 0.02 * math.sin(0.8 * t), 1.0


def _ship_state(cls: Any, t: float) -> Any:
    """A valid ship state stamped now, swinging gently and heaving, placed by two antennas."""
    s = cls(valid=True)
    s.header.stamp.sec, s.header.stamp.nanosec = divmod(time.time_ns(), 10**9)
    s.attitude.header.stamp = s.header.stamp
    s.attitude.roll, s.attitude.pitch, s.attitude.heading = _attitude(t)
    s.latitude, s.longitude, s.height = 30.0, 122.0, 15.0 + 0.5 * math.sin(0.8 * t)
    s.antennas_in_use = 2
    return s


def run_load(seconds: float, rate: float) -> int:
    """Publish ship_state at 100 Hz and theodolite/angles at `rate`; returns measurements sent."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.utilities import try_shutdown

    from theodolite_comp.method.frames import station_to_deck
    from theodolite_comp.nodes.qos import output_qos
    from theodolite_comp_msgs.msg import ShipState, TheodoliteAngles

    rclpy.init()
    node = rclpy.create_node("bench_load")
    theo = node.create_publisher(TheodoliteAngles, "theodolite/angles", output_qos(1000))
    state = node.create_publisher(ShipState, "ship_state", output_qos(200))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + 10.0
    while (
        theo.get_subscription_count() < 1 or state.get_subscription_count() < 1
    ) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    time.sleep(1.0)
    period = 1.0 / rate
    sent = 0
    start = time.perf_counter()
    next_state = start
    k = 0
    while True:
        now = time.perf_counter()
        if now - start >= seconds:
            break
        if now >= next_state:
            state.publish(_ship_state(ShipState, now - start))
            next_state += 0.01
        due = start + k * period
        if now >= due:
            # A tracked object drifting smoothly in the station frame, seen from the deck.
            deck = station_to_deck(1.0 + 1e-3 * k * period, 0.1, *_attitude(now - start))
            m = TheodoliteAngles(
                target_id="", azimuth=float(deck.azimuth), elevation=float(deck.elevation)
            )
            m.header.frame_id = "deck"
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(time.time_ns(), 10**9)
            theo.publish(m)
            sent += 1
            k += 1
        else:
            time.sleep(max(0.0, min(due, next_state) - time.perf_counter() - 0.0002))
    # A last attitude sample after the last measurement, so every measurement is bracketed.
    time.sleep(0.005)
    state.publish(_ship_state(ShipState, seconds))
    node.destroy_node()
    try_shutdown()
    return sent


def measure(kind: str, seconds: float, rate: float, extrapolation_s: float) -> dict[str, Any]:
    ctx = mp.get_context("spawn")
    node_ready, stop, recv_ready, done = ctx.Event(), ctx.Event(), ctx.Event(), ctx.Event()
    out, cpu = ctx.Queue(), ctx.Queue()
    expected = int(seconds * rate)
    node = ctx.Process(target=run_node, args=(kind, node_ready, stop, extrapolation_s, cpu))
    recv = ctx.Process(target=run_receiver, args=(expected, recv_ready, done, out, seconds))
    node.start()
    recv.start()
    node_ready.wait(30)
    recv_ready.wait(30)
    sent = run_load(seconds, rate)
    done.set()
    latencies, statuses = out.get(timeout=60)
    recv.join(10)
    stop.set()
    cpu_s, in_mission = cpu.get(timeout=30)
    node.join(10)
    lat = np.array(latencies)
    return {
        "cpu_s": cpu_s,
        "in_mission": in_mission,
        "sent": sent,
        "received": lat.size,
        "drops": sent - lat.size,
        "p50_ms": float(np.percentile(lat, 50)) if lat.size else math.nan,
        "p99_ms": float(np.percentile(lat, 99)) if lat.size else math.nan,
        "max_ms": float(lat.max()) if lat.size else math.nan,
        "compensated": int(np.count_nonzero(np.array(statuses) == COMPENSATED)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--seconds", type=float, default=60.0, help="length of each run (three trend windows: 60)"
    )
    parser.add_argument("--rate", type=float, default=1000.0, help="theodolite rate, Hz")
    parser.add_argument(
        "--extrapolation", type=float, default=0.0, metavar="S", help="max_extrapolation_s"
    )
    args = parser.parse_args()
    domain = isolate_dds()  # children inherit it: all three processes share this domain
    print(
        f"ROS_DOMAIN_ID={domain}, ROS_AUTOMATIC_DISCOVERY_RANGE="
        f"{os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}; {args.rate:g} Hz for {args.seconds:g} s"
    )
    print(f"load before: {_uptime()}")
    rows = {
        kind: measure(kind, args.seconds, args.rate, args.extrapolation)
        for kind in ("echo", "compensation", "in-mission")
    }
    print(f"load after:  {_uptime()}")
    print(
        f"{'node':<14}{'sent':>8}{'received':>10}{'drops':>7}{'p50 ms':>9}{'p99 ms':>9}"
        f"{'max ms':>9}{'CPU s':>8}{'CPU/echo':>9}"
    )
    e = rows["echo"]
    for kind, r in rows.items():
        print(
            f"{kind:<14}{r['sent']:>8}{r['received']:>10}{r['drops']:>7}{r['p50_ms']:>9.2f}"
            f"{r['p99_ms']:>9.2f}{r['max_ms']:>9.2f}{r['cpu_s']:>8.2f}"
            f"{r['cpu_s'] / e['cpu_s']:>9.2f}"
        )
    c, m = rows["compensation"], rows["in-mission"]
    print(
        f"in_mission on / off: CPU {m['cpu_s'] / c['cpu_s']:.2f}x (target <= 1.20); the "
        f"estimate ended {m['in_mission']!r}"
    )
    for kind in ("compensation", "in-mission"):
        r = rows[kind]
        print(f"{kind}: outputs COMPENSATED {r['compensated']} of {r['sent']}")
        print(
            f"{kind} - echo: p50 {r['p50_ms'] - e['p50_ms']:+.2f} ms, "
            f"p99 {r['p99_ms'] - e['p99_ms']:+.2f} ms; drops {r['drops']} (target 0)"
        )
    for kind in ("compensation", "in-mission"):
        r = rows[kind]
        if r["compensated"] != r["sent"]:
            msg = f"{kind}: {r['sent'] - r['compensated']} of {r['sent']} not COMPENSATED"
            raise SystemExit(msg)


def _uptime() -> str:
    import subprocess

    return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()


if __name__ == "__main__":
    main()
