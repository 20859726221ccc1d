"""The ``drdmp`` command line (contract: ../shared/DESIGN.md section 5).

Subcommands are registered by functions ``register(subparsers)``: the ROS-free ones here, the ROS
ones by ``drdmp_ros`` through the ``drdmp.cli`` entry-point group, so that this module never
imports rclpy. Errors print one readable line and exit non-zero, without a traceback.
"""

from __future__ import annotations

import argparse
import sys
from importlib.metadata import entry_points

from drdmp_core._version import __version__


class CLIError(Exception):
    """An error to report to the user as one line (exit code 2)."""


def _cmd_demo(args: argparse.Namespace) -> int:
    from drdmp_core._demo import run_demo

    return run_demo(args)


def _register_core(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="the main job: a short simulated learning run (what `make demo` runs)",
        description="Run the main demo and print its progress.",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--quick", action="store_true", help="a shorter run, for smoke tests")
    p.set_defaults(func=_cmd_demo)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drdmp",
        description=(
            "Dimensionality-reduced Dynamic Movement Primitives (Colomé & Torras, T-RO 2018): "
            "benchmarks, reports, the ROS 2 node stack and MCAP bags."
        ),
    )
    parser.add_argument("--version", action="version", version=f"drdmp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _register_core(sub)
    for ep in entry_points(group="drdmp.cli"):
        try:
            register = ep.load()
        except ImportError as exc:  # e.g. the ROS wheels are not installed
            p = sub.add_parser(ep.name, help=f"(unavailable: {exc})")
            p.set_defaults(func=_unavailable(ep.name, exc))
            continue
        register(sub)
    return parser


def _unavailable(name: str, exc: Exception):
    def run(args: argparse.Namespace) -> int:
        raise CLIError(f"the '{name}' commands need the ROS 2 packages: {exc}")

    return run


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except (CLIError, ValueError, FileNotFoundError) as exc:
        print(f"drdmp {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"drdmp {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
