"""drdmp_interfaces over real DDS between separate processes: every typed message published and
received field for field, and the ScoreRollout service (against a stand-in server: no node of
the stack serves it yet). The helper processes are tests/ros/interface_processes.py. The
ExecuteRollout action is tested against the executor itself and the simulator:
tests/ros/test_execute_action.py."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bag_processes import finish, start_python_file

from drdmp_ros._env import interfaces_install, ros_environment

pytestmark = pytest.mark.ros

HELPER = str(Path(__file__).with_name("interface_processes.py"))
MESSAGES = ["DmpSpec", "RolloutRequest", "RolloutResult", "ScoreRequest", "RewardTerms",
            "UpdateInfo", "LearnerProgress", "LearnerSettings"]


def _start(*args: str) -> subprocess.Popen:
    return start_python_file(HELPER, *args)


def _run(*args: str, timeout: float = 90) -> tuple[int, list[dict], str]:
    out = subprocess.run([sys.executable, "-u", HELPER, *args], env=ros_environment(),
                         capture_output=True, text=True, timeout=timeout)
    return out.returncode, _events(out.stdout), out.stdout + out.stderr


def _events(text: str) -> list[dict]:
    return [json.loads(line) for line in text.splitlines() if line.startswith("{")]


def _stop(proc: subprocess.Popen) -> tuple[list[dict], str]:
    log = finish(proc, signal.SIGTERM, timeout=20)
    return _events(log), log


def _wait_ready(proc: subprocess.Popen, timeout: float = 60) -> None:
    """Read the server's stdout until its ``ready`` event (the rest is read at _stop)."""
    import selectors
    import time

    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if sel.select(timeout=0.5):
            line = proc.stdout.readline()
            if not line:
                break
            if line.startswith("{") and json.loads(line).get("event") == "ready":
                return
    raise AssertionError(f"server not ready: {proc.poll()=}")


def _serve_and_call(server: list[str], client: list[str]):
    """Start the server role, run the client role against it, stop the server; the client's
    exit code, events and log, then the server's events and log."""
    proc = _start(*server)
    try:
        _wait_ready(proc)
        code, ev, log = _run(*client)
    finally:
        server_ev, server_log = _stop(proc)
    return code, ev, log + server_log, server_ev


def test_the_interfaces_are_built_into_the_workspace():
    prefix = interfaces_install()
    assert prefix is not None, "ros2_ws/install/drdmp_interfaces is missing: run make setup"
    share = prefix / "share" / "drdmp_interfaces"
    for name in MESSAGES:
        assert (share / "msg" / f"{name}.msg").is_file()
    assert (share / "srv" / "ScoreRollout.srv").is_file()
    assert (share / "action" / "ExecuteRollout.action").is_file()


def test_every_typed_message_crosses_processes_field_for_field():
    types = [f"drdmp_interfaces/msg/{n}" for n in MESSAGES]
    pub = _start("publish", "--seed", "7", "--types", *types)
    try:
        code, received, log = _run("echo", "--timeout", "60", "--types", *types)
    finally:
        published, pub_log = _stop(pub)
    assert code == 0, log + pub_log
    sent = {e["type"]: e["msg"] for e in published if e["event"] == "published"}
    got = {e["type"]: e["msg"] for e in received if e["event"] == "received"}
    assert sorted(sent) == sorted(types)
    for t in types:
        assert got[t] == sent[t], t
    # the seeded contents are not trivial: arrays, nested messages and strings travelled
    req = got["drdmp_interfaces/msg/RolloutRequest"]
    assert len(req["f"]) >= 1 and len(req["dmp"]["centers"]) >= 1 and req["rollout_id"]
    assert len(req["f_shape"]) == 2
    prog = got["drdmp_interfaces/msg/LearnerProgress"]
    assert prog["update_info"]["reward_mean"] == sent["drdmp_interfaces/msg/LearnerProgress"][
        "update_info"]["reward_mean"]


def test_constants_of_the_status_fields():
    code = ("from drdmp_interfaces.msg import RolloutResult as R, RewardTerms as T\n"
            "from drdmp_interfaces.action import ExecuteRollout as A\n"
            "print(R.STATUS_DONE, R.STATUS_REJECTED, R.STATUS_FAILED, T.STATUS_SCORED, "
            "T.STATUS_TIMEOUT, A.Feedback.STAGE_PLANNING, A.Feedback.STAGE_WAITING, "
            "A.Feedback.STAGE_MOVING, A.Feedback.STAGE_STOPPING)")
    out = subprocess.run([sys.executable, "-c", code], env=ros_environment(),
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    # the JSON documents' values (docs/ros_stack.md), so conversions keep their meaning
    assert out.stdout.split() == ["done", "rejected", "failed", "scored", "timeout",
                                  "planning", "waiting", "moving", "stopping"]


def test_score_service_round_trip():
    code, ev, log, _ = _serve_and_call(["score_server"], ["score_client", "--seed", "11"])
    assert code == 0, log
    calls = [e["request"] for e in ev if e["event"] == "calling"]
    answers = [e["terms"] for e in ev if e["event"] == "answer"]
    assert len(answers) == 2
    for req, terms in zip(calls, answers, strict=True):
        for key in ("session_id", "request_digest", "rollout_id", "attempt", "after"):
            assert terms[key] == req[key]
    timeout, scored = answers
    assert timeout["status"] == "timeout" and timeout["valid"] is False
    assert float.fromhex(timeout["r_color"]) != float.fromhex(timeout["r_color"])  # NaN
    assert scored["status"] == "scored" and scored["valid"] is True
    assert float.fromhex(scored["r_depth"]) == 17.25
    assert scored["image_stamp"] == calls[1]["after"]
