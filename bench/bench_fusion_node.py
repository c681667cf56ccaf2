"""The fusion node's CPU per input message without DDS: its batch handlers driven directly.

A simulated pre-mission scenario (attitude at ``--attitude-rate``, 200 Hz, two
GPS at ``--gps-rate``, 20 Hz each, for ``--seconds``) is handed to a
:class:`~theodolite_comp.nodes.fusion_node.FusionNode` in stamp order, as its
subscriptions would (attitude in batches of ``--batch`` samples, each fix alone;
serialized when the subscription takes its messages serialized), as fast as it
takes them; its publisher is the real one (no subscriber). Printed: the node's
CPU (this thread's) per input message, and with ``--profile`` cProfile's top
functions. What DDS and the executor cost per message comes on top (the rclpy
echo node's figure in ``bench/bench_pipeline.py`` includes both).

``--save FILE`` keeps every ship_state published (CDR bytes, in order) and
``--compare FILE`` checks them against a kept run: the same statuses and
strings, every float within ``--rtol`` (1e-12) relative.

Usage: ``python bench/bench_fusion_node.py [--seconds S] [--batch N] [--profile]
[--save FILE | --compare FILE]``
"""

from __future__ import annotations

import argparse
import cProfile
import functools
import pickle
import pstats
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np


def _inputs(
    seconds: float, attitude_rate: float, gps_rate: float, seed: int
) -> tuple[list[tuple[str, Any]], dict[str, Any]]:
    """(key, rclpy message) in stamp order, and the scenario's node parameters."""
    from theodolite_comp.simulation import wire
    from theodolite_comp.simulation.bag_output import scenario_parameters
    from theodolite_comp.simulation.live import _RclpyMessages
    from theodolite_comp.simulation.load_run import load_scenario
    from theodolite_comp.simulation.scenario import Rates

    scenario = load_scenario(
        seconds, rates=Rates(attitude=attitude_rate, gps=gps_rate, theodolite=1.0), seed=seed
    )
    streams = [s for s in wire.streams(scenario) if s.key != "theodolite"]
    which, index, _ = wire.merged_order(streams)
    builder = _RclpyMessages(scenario, 0)
    keys = [s.key for s in streams]
    messages = [
        (keys[k], builder.build(keys[k], i))
        for k, i in zip(which.tolist(), index.tolist(), strict=True)
    ]
    params = scenario_parameters(scenario)["/**"]["ros__parameters"]
    return messages, params


def _calls(node: Any, messages: list[tuple[str, Any]], batch: int) -> list[Callable[[], None]]:
    """The node's handler calls for the stream: attitude grouped by ``batch``."""
    from rclpy.serialization import serialize_message

    att_raw = bool(getattr(node._att_sub, "raw", False))
    calls: list[Callable[[], None]] = []
    pending: list[Any] = []

    def flush() -> None:
        if pending:
            taken = list(pending)
            calls.append(lambda: node._att_batch(taken))
            pending.clear()

    for key, msg in messages:
        if key == "attitude":
            pending.append(serialize_message(msg) if att_raw else msg)
            if len(pending) >= batch:
                flush()
            continue
        flush()
        antenna = 1 if key == "gps1" else 2
        fix_raw = bool(node._fix_subs[0].raw) if hasattr(node, "_fix_subs") else False
        item = serialize_message(msg) if fix_raw else msg
        calls.append(functools.partial(node._on_fixes, antenna, [item]))
    flush()
    return calls


def fixed_state() -> dict[str, Any]:
    """A valid two-antenna ShipState's values (bench_fusion_dds's relay publishes it)."""
    return {
        "header.stamp.sec": 1_700_000_000,
        "header.stamp.nanosec": 5_000_000,
        "header.frame_id": "station",
        "attitude.header.stamp.sec": 1_700_000_000,
        "attitude.header.stamp.nanosec": 5_000_000,
        "attitude.header.frame_id": "deck",
        "attitude.roll": 0.01,
        "attitude.pitch": -0.02,
        "attitude.heading": 1.5,
        "latitude": 30.0,
        "longitude": 122.0,
        "height": 10.0,
        "position_covariance": [1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4],
        "antenna_disagreement": 0.02,
        "antennas_in_use": 2,
        "gps1_ok": True,
        "gps2_ok": True,
        "valid": True,
        "status_message": "both antennas in use",
    }


class _Recorder:
    """Stands in for the publisher while outputs are kept: each as CDR bytes."""

    def __init__(self) -> None:
        self.records: list[bytes] = []

    def publish(self, msg: Any) -> None:
        from rclpy.serialization import serialize_message

        self.records.append(
            bytes(msg) if isinstance(msg, bytes | bytearray) else serialize_message(msg)
        )


def _fields(record: bytes) -> dict[str, Any]:
    from rclpy.serialization import deserialize_message

    from theodolite_comp_msgs.msg import ShipState

    s = deserialize_message(record, ShipState)
    a = s.attitude
    return {
        "stamp": (s.header.stamp.sec, s.header.stamp.nanosec),
        "frame": s.header.frame_id,
        "attitude": (a.header.stamp.sec, a.header.stamp.nanosec, a.header.frame_id),
        "floats": np.array(
            [
                a.roll,
                a.pitch,
                a.heading,
                s.latitude,
                s.longitude,
                s.height,
                *s.position_covariance,
                s.antenna_disagreement,
            ]
        ),
        "flags": (s.antennas_in_use, s.gps1_ok, s.gps2_ok, s.valid, s.status_message),
    }


def compare(kept: list[bytes], now: list[bytes], rtol: float) -> list[str]:
    """What differs between two runs' ship_states (empty: the same within ``rtol``)."""
    if len(kept) != len(now):
        return [f"{len(now)} states, {len(kept)} kept"]
    problems: list[str] = []
    worst = 0.0
    for k, (a, b) in enumerate(zip(kept, now, strict=True)):
        fa, fb = _fields(a), _fields(b)
        for name in ("stamp", "frame", "attitude", "flags"):
            if fa[name] != fb[name]:
                problems.append(f"state {k}: {name} {fb[name]!r}, kept {fa[name]!r}")
        x, y = fa["floats"], fb["floats"]
        if not np.array_equal(np.isnan(x), np.isnan(y)):
            problems.append(f"state {k}: NaN where the kept has none, or the reverse")
            continue
        finite = np.isfinite(x)
        rel = np.abs(x[finite] - y[finite]) / np.maximum(np.abs(x[finite]), 1e-300)
        rel[(x[finite] == y[finite])] = 0.0
        worst = max(worst, float(rel.max(initial=0.0)))
    if worst > rtol:
        problems.append(f"largest relative difference {worst:.3g} > {rtol:g}")
    print(f"compared {len(now)} states: largest relative difference {worst:.3g}")
    return problems[:20]


def _kept(fresh: Callable[[], Any], messages: list[tuple[str, Any]], args: Any) -> bool:
    """Run once more keeping the states; save them or compare them (True: they differ)."""
    node = fresh()
    recorder = _Recorder()
    node._pub = recorder
    for call in _calls(node, messages, args.batch):
        call()
    node.destroy_node()
    if args.save:
        args.save.write_bytes(pickle.dumps(recorder.records))
        print(f"kept {len(recorder.records)} states in {args.save}")
    if not args.compare:
        return False
    problems = compare(pickle.loads(args.compare.read_bytes()), recorder.records, args.rtol)
    for p in problems:
        print(f"DIFFERS: {p}")
    return bool(problems)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--attitude-rate", type=float, default=200.0)
    parser.add_argument("--gps-rate", type=float, default=20.0)
    parser.add_argument("--batch", type=int, default=1, help="attitude samples per callback")
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--repeat", type=int, default=3, help="timed runs (the best is shown)")
    parser.add_argument("--profile", action="store_true")
    parser.add_argument("--save", type=Path)
    parser.add_argument("--compare", type=Path)
    parser.add_argument("--rtol", type=float, default=1e-12)
    args = parser.parse_args()

    import rclpy
    from rclpy.parameter import Parameter

    from theodolite_comp.dds_isolation import isolate_dds
    from theodolite_comp.nodes.fusion_node import FusionNode

    isolate_dds()
    messages, params = _inputs(args.seconds, args.attitude_rate, args.gps_rate, args.seed)
    rclpy.init()
    params["database_url"] = "sqlite:////tmp/bench_fusion_node_unused.db"  # never opened
    overrides = [Parameter(k, value=v) for k, v in params.items()]

    def fresh() -> Any:
        return FusionNode(parameter_overrides=overrides)

    best = float("inf")
    for _ in range(args.repeat):
        node = fresh()
        calls = _calls(node, messages, args.batch)
        t0 = time.thread_time()
        for call in calls:
            call()
        best = min(best, time.thread_time() - t0)
        node.destroy_node()
    n = len(messages)
    print(
        f"{n} inputs ({args.seconds:g} s at {args.attitude_rate:g} Hz attitude, "
        f"2 x {args.gps_rate:g} Hz GPS, attitude batches of {args.batch}): "
        f"{1e6 * best / n:.1f} µs CPU per input (best of {args.repeat})"
    )
    if args.profile:
        node = fresh()
        calls = _calls(node, messages, args.batch)
        profile = cProfile.Profile()
        profile.enable()
        for call in calls:
            call()
        profile.disable()
        node.destroy_node()
        pstats.Stats(profile).sort_stats("tottime").print_stats(25)
        pstats.Stats(profile).sort_stats("cumulative").print_stats(30)
    failed = bool((args.save or args.compare) and _kept(fresh, messages, args))
    rclpy.shutdown()
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
