"""ROS subcommands of ``drdmp``, registered through the ``drdmp.cli`` entry point."""

from __future__ import annotations

import argparse


def _cmd_probe(args: argparse.Namespace) -> int:
    """Run a probe pair in this process tree to check DDS between two processes."""
    from drdmp_ros._probe_pair import run_probe_pair

    return run_probe_pair(timeout=args.timeout)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ROS subcommands to the ``drdmp`` parser."""
    p = sub.add_parser(
        "doctor",
        help="check that two processes exchange a message and a service call over DDS",
        description=(
            "Start a probe server and a probe checker as two processes on the current "
            "ROS_DOMAIN_ID and report whether they found each other, and how fast."
        ),
    )
    p.add_argument("--timeout", type=float, default=15.0, help="seconds to wait (default 15)")
    p.set_defaults(func=_cmd_probe)

    from drdmp_ros._bag_cli import register_bag

    register_bag(sub)

    p = sub.add_parser(
        "stack",
        help="run the ROS 2 node stack described in a stack config (simulated learning demo)",
        description=(
            "Start every node of the stack config (default config/stack.yaml: sim_backend, "
            "executor, vision_reward, learner, recorder) as its own process, print their "
            "output prefixed by node name, restart nodes marked respawn, and stop everything "
            "cleanly on Ctrl-C or when the required node (the learner) exits. The same config "
            "is read by `ros2 launch drdmp_ros sim_learning.launch.py`. See docs/ros_stack.md."
        ),
    )
    p.add_argument("--config", metavar="FILE", help="stack config YAML (default config/stack.yaml)")
    p.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE",
                   help="override a node parameter, e.g. --set learner.updates=2 (repeatable)")
    p.set_defaults(func=_cmd_stack)


def _cmd_stack(args: argparse.Namespace) -> int:
    from drdmp_ros._stack import stack_main

    return stack_main(args)
