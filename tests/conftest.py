"""Test-session set-up: an isolated ROS 2 domain for this run, and shared helpers.

Each pytest run claims a ROS_DOMAIN_ID nobody else on this machine holds (an fcntl lock on a file
per id), so concurrent runs, a demo in another terminal, or CI on a developer's machine never hear
each other. Subprocesses inherit the id through the environment.
"""

from __future__ import annotations

import fcntl
import os
import signal
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
_LOCK_DIR = Path(tempfile.gettempdir()) / "drdmp-ros-domains"
_domain_lock = None


def _claim_domain_id() -> int:
    """Lock and return a free domain id in 1..100 (0 is the default everybody else uses)."""
    global _domain_lock
    _LOCK_DIR.mkdir(exist_ok=True)
    start = os.getpid() % 100
    for i in range(100):
        domain = 1 + (start + i) % 100
        fh = open(_LOCK_DIR / f"{domain}.lock", "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            continue
        _domain_lock = fh
        return domain
    raise RuntimeError(f"no free ROS_DOMAIN_ID in 1..100 (locks in {_LOCK_DIR})")


def pytest_configure(config: pytest.Config) -> None:
    os.environ["ROS_DOMAIN_ID"] = str(_claim_domain_id())
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    # BLAS on one thread, as in the stack's node processes (drdmp_ros._stack.NODE_THREADS):
    # the in-process references compute the same bits as the nodes
    for key in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(key, "1")
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)  # libraries already loaded (environment variables come too late)
    # A suite started with SIGINT ignored (nohup, a background job of a non-interactive shell)
    # passes the ignore on to every child, and the tests that press Ctrl-C on a sweep then see
    # nothing happen (seen: both failed in such a run, pass in a terminal). A Python handler is
    # reset to the default in an exec'd child, which then installs its KeyboardInterrupt.
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_report_header(config: pytest.Config) -> str:
    return f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} (claimed for this run)"
