"""Two separate processes exchange a message and a service call over real DDS."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.ros

PROBE = [sys.executable, "-m", "drdmp_ros.nodes.probe", "--ros-args"]


def _start_server(*extra: str) -> subprocess.Popen:
    return subprocess.Popen([*PROBE, "-p", "mode:=serve", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _stop(proc: subprocess.Popen) -> str:
    proc.terminate()
    try:
        out, _ = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out


def test_message_and_service_between_two_processes():
    server = _start_server()
    try:
        check = subprocess.run([*PROBE, "-p", "mode:=check", "-p", "timeout:=30.0"],
                               capture_output=True, text=True, timeout=90)
    finally:
        server_log = _stop(server)
    assert check.returncode == 0, check.stdout + check.stderr + server_log
    assert check.stdout.startswith("ok: heartbeat after")
    assert "pong from /drdmp_probe" in check.stdout
    # the server shut down cleanly on SIGTERM (rclpy's signal handler), not by a crash
    assert server.returncode in (0, -15), server_log


def test_checker_fails_cleanly_when_nobody_serves():
    """No server on this domain: the checker must give up after its timeout with exit code 1."""
    check = subprocess.run([*PROBE, "-p", "mode:=check", "-p", "timeout:=1.5",
                            "-p", "topic:=drdmp/probe/nobody_here"],
                           capture_output=True, text=True, timeout=60)
    assert check.returncode == 1
    assert "no heartbeat on 'drdmp/probe/nobody_here'" in check.stdout


def test_domains_are_isolated():
    """A server on another ROS_DOMAIN_ID is not heard: our per-run domain id really isolates."""
    other = str((int(os.environ["ROS_DOMAIN_ID"]) + 50) % 100 + 101)  # 101..200, unused by runs
    env = dict(os.environ, ROS_DOMAIN_ID=other)
    server = subprocess.Popen([*PROBE, "-p", "mode:=serve", "-p", "topic:=drdmp/probe/iso"],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        check = subprocess.run([*PROBE, "-p", "mode:=check", "-p", "timeout:=3.0",
                                "-p", "topic:=drdmp/probe/iso"],
                               capture_output=True, text=True, timeout=60)
    finally:
        _stop(server)
    assert check.returncode == 1, check.stdout


def test_bad_parameter_is_rejected_with_a_message():
    out = subprocess.run([*PROBE, "-p", "mode:=shout"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "mode: expected 'serve' or 'check', got 'shout'" in out.stderr
