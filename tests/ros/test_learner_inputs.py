"""The learner node as a separate process over real DDS, with this test playing the executor
and the vision node: malformed results and reward terms are refused when they arrive (one
logged reason each) and the rollout is asked for again, instead of livelocking the learner
(issue 14); a checkpoint is not resumed with other session-defining settings. The topics carry
drdmp_interfaces messages (issue 15): the malformed answers are typed messages with values the
records refuse (NaN, a wrong length, a time scale below 1, a negative term, an unknown
status)."""

from __future__ import annotations

import math
import re
import subprocess

import numpy as np
import pytest
from drdmp_interfaces.msg import LearnerProgress as ProgressMsg
from drdmp_interfaces.msg import RewardTerms as RewardTermsMsg
from drdmp_interfaces.msg import RolloutRequest as RequestMsg
from drdmp_interfaces.msg import RolloutResult as ResultMsg
from drdmp_interfaces.msg import ScoreRequest as ScoreRequestMsg
from ros_client import DEADLINE, RosClient
from stack_processes import NodeProcess

from drdmp_core import RewardTerms, RolloutResult
from drdmp_ros._qos import LATCHED, RELIABLE
from drdmp_ros._wire import (
    msg_to_progress,
    msg_to_request,
    msg_to_score_request,
    result_to_msg,
    reward_terms_to_msg,
)

pytestmark = [pytest.mark.ros, pytest.mark.slow]

NT = 100  # the cloth task's DMP steps
RID = "e0000-k00"


class FakeStack(RosClient):
    """The executor's and the vision node's side of the learner's topics."""

    name = "learner_inputs_test"

    def setup(self, n):
        self.requests, self.score_requests, self.progress = [], [], []
        self.score_attempts = []  # the attempt each score request names
        n.create_subscription(RequestMsg, "/learner/rollout_request",
                              lambda m: self.requests.append(msg_to_request(m)), LATCHED)
        n.create_subscription(ScoreRequestMsg, "/learner/score_request", self._on_score,
                              RELIABLE)
        n.create_subscription(ProgressMsg, "/learner/progress",
                              lambda m: self.progress.append(msg_to_progress(m)), RELIABLE)
        self.result = n.create_publisher(ResultMsg, "/executor/rollout_result", RELIABLE)
        self.reward = n.create_publisher(RewardTermsMsg, "/vision_reward/reward", RELIABLE)

    def _on_score(self, m) -> None:
        self.score_requests.append(msg_to_score_request(m))
        self.score_attempts.append(int(m.attempt))

    def asked(self, rid: str) -> int:
        return sum(r.rollout_id == rid for r in self.requests)

    def scores_asked(self, rid: str) -> int:
        return sum(r.rollout_id == rid for r in self.score_requests)


def forged(msg, **fields):
    """``msg`` with ``fields`` set to other values (what a faulty or hostile node sends)."""
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


def _learner(tmp_path, **params) -> NodeProcess:
    return NodeProcess("learner", {"checkpoint_dir": str(tmp_path / "session"), **params},
                       cwd=tmp_path)


def test_malformed_answers_are_refused_on_arrival_and_the_rollout_is_retried(tmp_path):
    learner = _learner(tmp_path, rollouts=2, autostart=True, wait_scene_ready=False,
                       retry_period=2.0, min_progress_subscribers=1)
    fake = FakeStack()
    try:
        learner.wait_for("learner ready", timeout=DEADLINE)
        fake.spin_until(lambda: fake.asked(RID) >= 1, "the first request", node=learner)
        fake.spin_until(lambda: fake.result.get_subscription_count() > 0
                        and fake.reward.get_subscription_count() > 0, "learner subscriptions")
        acc = np.linspace(0.0, 2e-3, NT)
        good = RolloutResult(rollout_id=RID, status="done", acc_t=acc, time_scale=1.0,
                             dt=4.0 / 99, total_ns=4 * 10**9, ik_residual=1e-8,
                             start_ns=3 * 10**9, end_ns=7 * 10**9, joint_states=NT,
                             final_error=1e-3, session=fake.requests[-1].session,
                             request_sha256=fake.requests[-1].sha256)
        bad_results = [
            ({"acc_t": [math.nan] * NT}, "result.acc_t: expected finite values"),
            ({"acc_t": [-1e-3] * NT}, "result.acc_t: expected values >= 0"),
            ({"acc_t": [0.001] * (NT - 1)}, "result.acc_t: expected shape (Nt,) = (100,)"),
            ({"time_scale": 0.5}, "result.time_scale: expected a finite number >= 1"),
            ({"request_digest": "not hex"}, "result.request_sha256: expected 64 lowercase hex"),
        ]
        for i, (fields, reason) in enumerate(bad_results):
            sent = fake.asked(RID)
            fake.result.publish(forged(result_to_msg(good), **fields))
            learner.wait_for(re.escape(f"ignored rollout result: {reason}"), timeout=DEADLINE)
            # nothing was taken from it: the request is sent again
            fake.spin_until(lambda s=sent: fake.asked(RID) > s, f"request re-sent after {i}",
                            node=learner)
        assert fake.score_requests == [] and fake.progress == []
        fake.result.publish(result_to_msg(good))
        fake.spin_until(lambda: fake.scores_asked(RID) >= 1, "the score request", node=learner)
        assert fake.score_requests[0].after_ns == 7 * 10**9  # after the motion's end
        terms = RewardTerms(rollout_id=RID, status="scored", R_color=0.25, R_depth=0.125,
                            a=0.5, b=0.3, ratio=1.2, valid=True, message="",
                            image_ns=8 * 10**9, session=fake.score_requests[-1].session,
                            request_sha256=fake.score_requests[-1].sha256)
        assert fake.score_attempts[-1] == fake.requests[-1].attempt == 0
        bad_terms = [
            ({"r_color": -0.25}, "reward.R_color: expected a finite number >= 0"),
            ({"r_depth": math.nan}, "reward.R_depth: expected a finite number >= 0"),
            ({"status": "bogus"}, "reward.status: expected one of 'scored', 'timeout'"),
        ]
        for fields, reason in bad_terms:
            asked = fake.scores_asked(RID)
            fake.reward.publish(forged(reward_terms_to_msg(terms), **fields))
            learner.wait_for(re.escape(f"ignored reward terms: {reason}"), timeout=DEADLINE)
            fake.spin_until(lambda a=asked: fake.scores_asked(RID) > a, "score asked again",
                            node=learner)
        assert fake.progress == []
        fake.reward.publish(reward_terms_to_msg(terms))
        fake.spin_until(lambda: fake.progress, "the recorded rollout", node=learner)
        prog = fake.progress[0]
        assert prog["rollout_id"] == RID and prog["received"] == 1
        # Eq. 29: -R_acc per step, -(R_color + R_depth) at the last step
        assert prog["return"] == pytest.approx(-(acc.sum() + 0.375), rel=1e-12)
        assert prog["r_t"][-1] == pytest.approx(-(acc[-1] + 0.375), rel=1e-12)
        fake.spin_until(lambda: fake.asked("e0000-k01") >= 1, "the next rollout", node=learner)
        assert learner.alive() and "Traceback" not in learner.output
    finally:
        fake.close()
        code = learner.stop()
    assert code == 0, learner.output[-3000:]


@pytest.mark.parametrize(("first", "changed", "why"), [
    ({"method": "fixed", "r": 3}, {"seed": 1}, "seed=0 (asked 1)"),
    ({"method": "fixed", "r": 3}, {"r": 4}, "r=3 (asked 4)"),
    ({"method": "pdr", "mf": 5}, {"mf": 6}, "mf=5 (asked 6)"),
])
def test_a_checkpoint_is_not_resumed_with_other_session_settings(tmp_path, first, changed, why):
    params = {"rollouts": 2, "autostart": False, **first}
    learner = _learner(tmp_path, **params)
    learner.wait_for("learner ready", timeout=DEADLINE)
    assert learner.stop() == 0
    refused = _learner(tmp_path, **{**params, **changed})
    try:
        code = refused.proc.wait(timeout=DEADLINE)
    except subprocess.TimeoutExpired:
        code = None
    finally:
        refused.stop()  # (a learner that resumed anyway is stopped)
    assert code == 2, refused.output[-3000:]
    line = refused.wait_for(r"holds a session with", timeout=30)
    assert why in line and "use another checkpoint_dir or resume:=false" in line, line
    assert "Traceback" not in refused.output
    # the tunables may change: the session resumes
    again = _learner(tmp_path, **{**params, "epsilon": 0.3})
    try:
        again.wait_for("resumed the session", timeout=DEADLINE)
    finally:
        assert again.stop() == 0
