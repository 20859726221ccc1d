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

    p = sub.add_parser(
        "demo",
        help="the main job: the simulated ROS 2 stack learns the cloth fold (make demo)",
        description=(
            "Run config/stack.yaml (the simulated two-WAM backend, executor, vision reward, "
            "IDR-DMP learner and recorder) for a few updates, printing progress, then write the "
            "learning curve, the final coordination matrix and garment images to OUT/plots; the "
            "bag is OUT/bag and the checkpoint OUT/session."
        ),
    )
    p.add_argument("--updates", type=int, default=4, help="policy updates (default 4)")
    p.add_argument("--rollouts", type=int, default=12, help="rollouts per update (default 12)")
    p.add_argument("--seed", type=int, default=0, help="learner seed (default 0)")
    p.add_argument("--out", default="drdmp_run", help="output directory (default drdmp_run)")
    p.add_argument("--config", metavar="FILE", help="stack config (default config/stack.yaml)")
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser(
        "learn",
        help="rerun the policy updates of a recorded learning session from its bag",
        description=(
            "Rebuild the rollouts of a bag recorded by the stack (requests, rewards, settings) "
            "and rerun the updates without a robot. With the recorded settings the updates are "
            "reproduced exactly (checked against the recorded policy means); with another "
            "method or other settings, the updates that method would make from the same "
            "rollouts (off-policy: see docs/bags.md for the limits)."
        ),
    )
    p.add_argument("--from-bag", metavar="DIR", dest="from_bag", help="bag directory")
    p.add_argument("--method", choices=["dmp", "fixed", "cmu", "idr", "em", "pdr"],
                   help="method (default: the recorded one)")
    p.add_argument("--r", type=int, help="latent dimension (fixed, cmu, em)")
    p.add_argument("--ns", type=int, help="number of coordination matrices")
    p.add_argument("--mf", type=int, help="pDR-DMP parameter dimension")
    p.add_argument("--eta", type=float, help="IDR threshold")
    p.add_argument("--epsilon", type=float, help="REPS KL bound")
    p.add_argument("--reuse", type=int, help="previous updates reused")
    p.add_argument("--out", metavar="FILE.json", required=True, help="results JSON")
    p.set_defaults(func=_cmd_learn)


def _cmd_demo(args: argparse.Namespace) -> int:
    from drdmp_ros._demo import run_demo

    return run_demo(args)


def _cmd_learn(args: argparse.Namespace) -> int:
    from drdmp_ros._offline import learn_main

    return learn_main(args)


def _cmd_stack(args: argparse.Namespace) -> int:
    from drdmp_ros._stack import stack_main

    return stack_main(args)
