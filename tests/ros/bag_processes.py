"""Starting and stopping the bag tests' helper processes (shared by the record and replay tests)."""

from __future__ import annotations

import subprocess
import sys

from drdmp_ros._env import ros_environment


# ---------------------------------------------------------------- process helpers of the tests
def start_python(code: str, *args: str) -> subprocess.Popen:
    """``python -c code args`` in the ROS environment, output captured."""
    return subprocess.Popen([sys.executable, "-c", code, *args], env=ros_environment(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def start_module(module: str, *args: str) -> subprocess.Popen:
    """``python -m module args`` in the ROS environment, output captured."""
    return subprocess.Popen([sys.executable, "-m", module, *args], env=ros_environment(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen, sig: int | None = None, timeout: float = 60) -> str:
    """Optionally signal ``proc``, wait for it (kill after ``timeout`` s); its stdout + stderr."""
    if sig is not None:
        proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return out + err
