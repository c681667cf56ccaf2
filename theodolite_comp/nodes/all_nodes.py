"""All three nodes in one process (a simple deployment): fusion, calibration, compensation."""

from __future__ import annotations

from collections.abc import Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.utilities import try_shutdown

from theodolite_comp.nodes.calibration_node import CalibrationNode
from theodolite_comp.nodes.compensation_node import CompensationNode
from theodolite_comp.nodes.fusion_node import FusionNode


def main(args: Sequence[str] | None = None) -> int:
    """Run fusion, calibration and compensation nodes on one executor until shutdown."""
    rclpy.init(args=list(args) if args is not None else None)
    nodes: list[Node] = []
    try:
        nodes = [FusionNode(), CalibrationNode(), CompensationNode()]
        # Two threads: a long regression in the calibration node must not stall compensation.
        executor = MultiThreadedExecutor(num_threads=2)
        for node in nodes:
            executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            node.destroy_node()
        try_shutdown()
    return 0
