"""CPU per message of an rclpy subscriber under each executor: what the nodes' spin costs.

A feeder process publishes ``--messages`` TheodoliteAngles at ``--rate`` Hz
(best effort, as the theodolite driver); the subject, in this process, spins
one node whose callback does nothing, or answers each message with a
CompensatedAngles (built as an rclpy message, or published as CDR bytes).
Printed per variant: messages taken and the subject's CPU (user + system) per
message, from the first message to a second after the last.

Variants (``--variant``, several allowed): ``stock``/``events`` (the
SingleThreadedExecutor / rclpy.experimental's EventsExecutor, messages
deserialized), ``stock-raw``/``events-raw`` (taken serialized), ``events-answer``
(a CompensatedAngles built and published per message, as the bench's echo node),
``events-raw-answer`` (serialized in, bytes out).

Usage: ``python bench/bench_executor_cost.py [--rate HZ] [--messages N] [--variant V ...]``
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import time
from typing import Any

from theodolite_comp.dds_isolation import isolate_dds

VARIANTS = ("stock", "stock-raw", "events", "events-raw", "events-answer", "events-raw-answer")
TOPIC_IN, TOPIC_OUT = "bench/executor_in", "bench/executor_out"


def feed(rate: float, messages: int) -> None:
    """Publish the measurements at ``rate`` (after 2 s for discovery)."""
    import rclpy
    from rclpy.node import Node

    from theodolite_comp.nodes.qos import sensor_qos
    from theodolite_comp_msgs.msg import TheodoliteAngles

    rclpy.init()
    node = Node("bench_executor_feeder")
    pub = node.create_publisher(TheodoliteAngles, TOPIC_IN, sensor_qos(1000))
    time.sleep(2.0)
    msg = TheodoliteAngles(target_id="T1", azimuth=1.0, elevation=0.1)
    msg.header.frame_id = "deck"
    start = time.monotonic()
    for i in range(messages):
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(i * 1_000_000, 10**9)
        pub.publish(msg)
        time.sleep(max(0.0, start + (i + 1) / rate - time.monotonic()))
    time.sleep(1.0)
    rclpy.shutdown()


def _cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def subject(variant: str) -> tuple[int, float]:
    """Spin the variant until a second without messages; (messages, CPU µs per message)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.node import Node
    from rclpy.serialization import serialize_message

    from theodolite_comp.nodes.qos import output_qos, sensor_qos
    from theodolite_comp_msgs.msg import CompensatedAngles, TheodoliteAngles

    rclpy.init()
    node = Node("bench_executor_subject")
    pub = node.create_publisher(CompensatedAngles, TOPIC_OUT, output_qos(1000))
    blob = serialize_message(CompensatedAngles(target_id="T1"))
    count = [0]
    answer, raw = variant.endswith("answer"), "raw" in variant

    def on_message(msg: Any) -> None:
        count[0] += 1
        if answer and raw:
            pub.publish(blob)
        elif answer:
            out = CompensatedAngles(
                target_id=msg.target_id, azimuth=msg.azimuth, elevation=msg.elevation
            )
            out.header = msg.header
            pub.publish(out)

    node.create_subscription(TheodoliteAngles, TOPIC_IN, on_message, sensor_qos(1000), raw=raw)
    executor = EventsExecutor() if variant.startswith("events") else SingleThreadedExecutor()
    executor.add_node(node)
    while count[0] == 0:
        executor.spin_once(timeout_sec=0.1)
    cpu0, first = _cpu(), count[0]
    last = time.monotonic()
    while time.monotonic() - last < 1.0:
        before = count[0]
        executor.spin_once(timeout_sec=0.1)
        if count[0] != before:
            last = time.monotonic()
    taken = count[0] - first
    per_message = 1e6 * (_cpu() - cpu0) / max(taken, 1)
    node.destroy_node()
    rclpy.shutdown()
    return taken, per_message


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=1000.0)
    parser.add_argument("--messages", type=int, default=5000)
    parser.add_argument("--variant", action="append", choices=VARIANTS)
    parser.add_argument("--feed", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.feed:
        feed(args.rate, args.messages)
        return 0
    domain = isolate_dds()
    print(f"ROS_DOMAIN_ID={domain}; {args.messages} messages at {args.rate:g} Hz per variant")
    for variant in args.variant or list(VARIANTS):
        cmd = [sys.executable, __file__, "--feed", f"--rate={args.rate}"]
        feeder = subprocess.Popen([*cmd, f"--messages={args.messages}"])
        taken, per_message = subject(variant)
        feeder.wait()
        print(f"{variant:<20} {taken:>6} messages  {per_message:7.1f} µs CPU per message")
    return 0


if __name__ == "__main__":
    sys.exit(main())
