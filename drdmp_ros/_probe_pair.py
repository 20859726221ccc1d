"""Start a probe server and a probe checker as two processes and report the outcome."""

from __future__ import annotations

import subprocess
import sys

from drdmp_ros._env import ros_environment


def probe_command(*ros_args: str) -> list[str]:
    """The command line that runs the probe node with the current interpreter."""
    return [sys.executable, "-m", "drdmp_ros.nodes.probe", "--ros-args", *ros_args]


def run_probe_pair(timeout: float = 15.0) -> int:
    """Run ``probe`` in serve and check mode; return the checker's exit code.

    Parameters
    ----------
    timeout : float
        Seconds the checker waits for the server's heartbeat and service reply.
    """
    env = ros_environment()
    print(f"ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0 (default)')} "
          f"RMW_IMPLEMENTATION={env['RMW_IMPLEMENTATION']} "
          f"ROS_AUTOMATIC_DISCOVERY_RANGE={env['ROS_AUTOMATIC_DISCOVERY_RANGE']}", flush=True)
    server = subprocess.Popen(probe_command("-p", "mode:=serve"), env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        check = subprocess.run(
            probe_command("-p", "mode:=check", "-p", f"timeout:={float(timeout)}"),
            env=env, capture_output=True, text=True, timeout=timeout + 30)
        sys.stdout.write(check.stdout)
        if check.returncode != 0:
            sys.stderr.write(check.stderr)
        return check.returncode
    finally:
        server.terminate()
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
