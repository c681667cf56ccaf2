"""`theodolite-comp node fusion|calibration|compensation|all [--ros-args ...]`."""

from __future__ import annotations

import argparse
import importlib

NODES = {
    "fusion": "theodolite_comp.nodes.fusion_node",
    "calibration": "theodolite_comp.nodes.calibration_node",
    "compensation": "theodolite_comp.nodes.compensation_node",
    "all": "theodolite_comp.nodes.all_nodes",
}


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "node",
        help="run a node (or all three, one process each)",
        description="Run one node, or all three (one process each, supervised), with the usual ROS "
        "arguments "
        "after --ros-args (--params-file FILE, -r from:=to remaps, ...). The DDS settings "
        "(ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE) are taken from the environment.",
    )
    p.add_argument("which", choices=tuple(NODES), help="the node to run")
    p.add_argument("ros_args", nargs=argparse.REMAINDER, help="--ros-args ... (passed to rclpy)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    module = importlib.import_module(NODES[args.which])
    return int(module.main(["theodolite-comp", *args.ros_args]))
