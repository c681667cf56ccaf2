"""The three nodes under one namespace with one parameter file.

    ros2 launch theodolite_comp theodolite_comp.launch.py namespace:=ship2 \\
        params_file:=/path/ship2.yaml nodes:=fusion,calibration,compensation

The file's node sections (``/**/fusion_node:`` ...) apply under any
namespace. A node that exits shuts the launch down, as ``node all`` does.
"""

from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchContext, LaunchDescription

#: The nodes this file can start: argument value → executable (setup.py's console scripts).
NODES = {
    "fusion": "fusion_node",
    "calibration": "calibration_node",
    "compensation": "compensation_node",
}


def _nodes(context: LaunchContext) -> list[Node]:
    wanted = [n.strip() for n in LaunchConfiguration("nodes").perform(context).split(",")]
    unknown = [n for n in wanted if n not in NODES]
    if unknown:
        msg = f"nodes: {', '.join(unknown)} unknown; expected some of {', '.join(NODES)}"
        raise RuntimeError(msg)
    namespace = LaunchConfiguration("namespace").perform(context)
    params_file = LaunchConfiguration("params_file").perform(context)
    return [
        Node(
            package="theodolite_comp",
            executable=NODES[name],
            name=NODES[name],
            namespace=namespace,
            parameters=[params_file],
            output="screen",
            on_exit=EmitEvent(event=Shutdown(reason=f"{NODES[name]} exited")),
        )
        for name in wanted
    ]


def generate_launch_description() -> LaunchDescription:
    default_params = os.path.join(
        get_package_share_directory("theodolite_comp"), "config", "theodolite_comp.yaml"
    )
    return LaunchDescription(
        [
            DeclareLaunchArgument("namespace", default_value="", description="e.g. ship2"),
            DeclareLaunchArgument(
                "params_file", default_value=default_params, description="ROS 2 parameter file"
            ),
            DeclareLaunchArgument(
                "nodes",
                default_value="fusion,calibration,compensation",
                description="which nodes, comma-separated: " + ", ".join(NODES),
            ),
            OpaqueFunction(function=_nodes),
        ]
    )
