"""A node program's own arguments, read without ROS (the `node all` supervisor imports no rclpy)."""

from __future__ import annotations

from collections.abc import Sequence


def wants_help(argv: Sequence[str]) -> bool:
    """``-h``/``--help`` among the program's own arguments (those before ``--ros-args``);
    ``argv`` with the program's name first, as ``sys.argv``."""
    own = list(argv)[1:]
    if "--ros-args" in own:
        own = own[: own.index("--ros-args")]
    return "-h" in own or "--help" in own


def params_files(argv: Sequence[str]) -> list[str]:
    """The files of every ``--params-file FILE`` among the ROS arguments (after ``--ros-args``);
    ``argv`` with the program's name first, as ``sys.argv``."""
    words = list(argv)[1:]
    if "--ros-args" not in words:
        return []
    ros = words[words.index("--ros-args") + 1 :]
    return [ros[i + 1] for i, word in enumerate(ros[:-1]) if word == "--params-file"]
