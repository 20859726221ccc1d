"""drdmp_interfaces over real DDS between separate processes: every typed message published and
received field for field. The helper processes are tests/ros/interface_processes.py. The
ExecuteRollout action is tested against the executor itself and the simulator
(tests/ros/test_execute_action.py), the ScoreRollout service against vision_reward
(tests/ros/test_score_service.py)."""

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
            "UpdateInfo", "LearnerProgress", "FoldScript", "LearnerSettings"]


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
