"""The main job run by ``make demo`` / ``drdmp demo``."""

from __future__ import annotations

import argparse


def run_demo(args: argparse.Namespace) -> int:
    """Check the ROS 2 set-up with a probe pair."""
    try:
        from drdmp_ros._probe_pair import run_probe_pair
    except ImportError as exc:
        print(f"demo: ROS 2 packages unavailable ({exc}); skipping the DDS check")
        return 1
    return run_probe_pair(timeout=20.0)
