"""Split a node's command line into its own options and the ``--ros-args`` part."""

from __future__ import annotations

__all__ = ["split_ros_args"]


def split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """``(plain, ros)``: the options outside ``--ros-args ... [--]``, and ``argv[0]`` + the rest.

    rcl also treats any bare ``FROM:=TO`` argument as a (deprecated) remap rule of the whole
    process; the nodes' own ``--remap FROM:=TO`` option must therefore never reach
    ``rclpy.init``, which only gets the ``ros`` list.

    Parameters
    ----------
    argv : list of str
        The full command line, program name first.
    """
    plain: list[str] = []
    ros: list[str] = argv[:1]
    inside = False
    for arg in argv[1:]:
        if arg == "--ros-args":
            inside = True
            ros.append(arg)
        elif inside and arg == "--":
            inside = False
            ros.append(arg)
        elif inside:
            ros.append(arg)
        else:
            plain.append(arg)
    return plain, ros
