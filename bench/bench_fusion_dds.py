"""The fusion node's CPU per input message over DDS, beside a relay doing no work.

This process publishes a simulated scenario's attitude (``--attitude-rate``,
200 Hz) and two GPS (``--gps-rate``, 20 Hz each) in real time for
``--seconds``; ``--listeners`` processes (3: the calibration and compensation
nodes and a probe, as in ``node all``) subscribe to ``ship_state`` (reliable).
The subject, its own process spun as the nodes are (``run_node``), is:

  fusion  ``theodolite-comp node fusion`` with the scenario's parameters
  relay   a node taking the same inputs serialized and publishing one fixed
          ShipState record per attitude sample: what DDS, the executor and
          rclpy cost this topology per message, with no fusion at all

Printed per subject: inputs sent, states the first listener got, the subject's
CPU (user + system, all threads) from the first message to 1 s after the last,
as % of a core and µs per input message; ``uptime`` before and after.

Usage: ``python bench/bench_fusion_dds.py [--seconds S] [--subject fusion relay]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

BENCH = Path(__file__).resolve().parent
sys.path.insert(0, str(BENCH))

from bench_pipeline import CLK_TCK, cpu_seconds, uptime  # noqa: E402


def thread_cpu(pid: int) -> dict[int, float]:
    """User + system CPU of each thread of a process, s, by thread id."""
    out: dict[int, float] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        out[int(task.name)] = (int(fields[11]) + int(fields[12])) / CLK_TCK
    return out


def relay_main(argv: list[str]) -> int:
    """Attitude and fixes in (serialized), one fixed ShipState record per attitude out."""
    from bench_fusion_node import fixed_state
    from rclpy.node import Node
    from sensor_msgs.msg import NavSatFix

    from theodolite_comp.nodes.qos import ATTITUDE_DEPTH, GPS_DEPTH, output_qos, sensor_qos
    from theodolite_comp.nodes.ros_support import batch_subscription, run_node
    from theodolite_comp.nodes.serialized_state import ship_state_records
    from theodolite_comp_msgs.msg import ShipAttitude, ShipState

    record = ship_state_records([fixed_state()])[0]

    class Relay(Node):
        def __init__(self) -> None:
            super().__init__("fusion_node")
            self.pub = self.create_publisher(ShipState, "ship_state", output_qos(ATTITUDE_DEPTH))
            batch_subscription(
                self,
                ShipAttitude,
                "attitude",
                self.on_attitude,
                sensor_qos(ATTITUDE_DEPTH),
                raw=True,
            )
            for k in (1, 2):
                batch_subscription(
                    self, NavSatFix, f"gps{k}/fix", self.on_fix, sensor_qos(GPS_DEPTH), raw=True
                )

        def on_attitude(self, batch: list[bytes]) -> None:
            for _ in batch:
                self.pub.publish(record)

        def on_fix(self, batch: list[bytes]) -> None:
            pass

    return run_node(Relay, argv)


def listener_main(argv: list[str]) -> int:
    """Counts ship_state (reliable, as the nodes take it); writes the count at exit."""
    from rclpy.node import Node

    from theodolite_comp.nodes.qos import ATTITUDE_DEPTH, output_qos
    from theodolite_comp.nodes.ros_support import run_node
    from theodolite_comp_msgs.msg import ShipState

    out = Path(argv[argv.index("--count-file") + 1])

    class Listener(Node):
        def __init__(self) -> None:
            super().__init__(f"listener_{os.getpid()}")
            self.count = 0
            self.create_subscription(
                ShipState, "ship_state", self.on_state, output_qos(ATTITUDE_DEPTH), raw=True
            )

        def on_state(self, raw: bytes) -> None:
            self.count += 1
            if self.count % 100 == 0:
                out.write_text(str(self.count))

        def destroy_node(self) -> None:
            out.write_text(str(self.count))
            super().destroy_node()

    return run_node(Listener, [])


def _subject(name: str, params: Path) -> list[str]:
    if name == "fusion":
        exe = str(Path(sys.executable).with_name("theodolite-comp"))
        return [exe, "node", "fusion", "--ros-args", "--params-file", str(params)]
    return [sys.executable, __file__, "--serve-relay"]


def run(name: str, args: Any, workdir: Path) -> None:
    import rclpy

    from theodolite_comp.simulation.bag_output import write_parameters
    from theodolite_comp.simulation.live import PublishOptions, ScenarioPublisher
    from theodolite_comp.simulation.load_run import load_scenario
    from theodolite_comp.simulation.scenario import Rates

    scenario = load_scenario(
        args.seconds,
        rates=Rates(attitude=args.attitude_rate, gps=args.gps_rate, theodolite=1.0),
        seed=5,
    )
    params = workdir / "params.yaml"
    write_parameters(scenario, params)
    counts = [workdir / f"{name}-listener-{k}.count" for k in range(args.listeners)]
    procs = [
        subprocess.Popen(
            [sys.executable, __file__, "--serve-listener", "--count-file", str(c)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        for c in counts
    ]
    log = (workdir / f"{name}.log").open("w")
    subject = subprocess.Popen(_subject(name, params), stdout=log, stderr=subprocess.STDOUT)
    rclpy.init()
    publisher = ScenarioPublisher(scenario, PublishOptions(rate_factor=1.0, restamp=True))
    try:
        publisher.wait_for_subscribers(1, 30.0)
        time.sleep(3.0)  # the subject's import and discovery of the listeners
        before = uptime()
        cpu0, wall0 = cpu_seconds(subject.pid), time.monotonic()
        threads0 = thread_cpu(subject.pid)
        publisher.start()
        publisher.wait()
        time.sleep(1.0)
        cpu, wall = cpu_seconds(subject.pid) - cpu0, time.monotonic() - wall0
        threads = thread_cpu(subject.pid)
        after = uptime()
        sent = dict(publisher.counts)
    finally:
        for p in [subject, *procs]:
            p.send_signal(2)
        for p in [subject, *procs]:
            p.wait(20)
        publisher.close()
        rclpy.shutdown()
    inputs = sum(v for k, v in sent.items() if k in ("attitude", "gps1/fix", "gps2/fix"))
    got = counts[0].read_text() if counts and counts[0].exists() else "?"
    print(
        f"{name:<7} inputs {inputs:>6}  states at listener 1: {got:>6}  "
        f"CPU {100 * cpu / wall:5.1f} % of a core, {1e6 * cpu / inputs:6.1f} µs per input"
    )
    main = threads.get(subject.pid, 0.0) - threads0.get(subject.pid, 0.0)
    print(
        f"        of which the main (Python) thread {1e6 * main / inputs:.1f} µs per input, "
        f"the {len(threads) - 1} others (DDS) {1e6 * (cpu - main) / inputs:.1f}"
    )
    print(f"        before: {before}\n        after:  {after}")


def main() -> int:
    if "--serve-relay" in sys.argv:
        return relay_main([a for a in sys.argv if a != "--serve-relay"])
    if "--serve-listener" in sys.argv:
        return listener_main(sys.argv)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--attitude-rate", type=float, default=200.0)
    parser.add_argument("--gps-rate", type=float, default=20.0)
    parser.add_argument("--listeners", type=int, default=3)
    parser.add_argument("--subject", nargs="+", default=["fusion", "relay"])
    args = parser.parse_args()
    from theodolite_comp.dds_isolation import isolate_dds

    domain = isolate_dds()
    print(f"ROS_DOMAIN_ID={domain}; {os.cpu_count()} CPUs; {args.listeners} listeners")
    with tempfile.TemporaryDirectory(prefix="bench_fusion_dds_") as tmp:
        for name in args.subject:
            run(name, args, Path(tmp))
    return 0


if __name__ == "__main__":
    sys.exit(main())
