"""The learner node as a separate process over real DDS, this test playing the executor and
the vision node (issue 14): an answer that does not name the request in flight (another
session's, a forged request's under the same id, a score request with an earlier ``after``,
or one naming nothing) is refused with the reason and the rollout asked for again; malformed
results for the awaited id (NaN, a stamp out of range) are refused when they arrive, and the
rollout still completes; the session id is kept by a resumed session and new for a new one.
The answers are drdmp_interfaces messages (issue 15), forged here with the fields a faulty or
hostile node would send; JSON's own failure modes (strings for numbers, deep nesting) cannot
be sent on a typed topic any more."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest
from ros_client import DEADLINE
from stack_processes import NodeProcess
from test_learner_inputs import NT, RID, FakeStack
from test_learner_inputs import forged as with_fields

from drdmp_core import RewardTerms, RolloutResult, ScoreRequest
from drdmp_ros._wire import result_to_msg, reward_terms_to_msg

pytestmark = [pytest.mark.ros, pytest.mark.slow]

def _learner(tmp_path, session="session", **params) -> NodeProcess:
    return NodeProcess("learner", {"checkpoint_dir": str(tmp_path / session), "rollouts": 2,
                                   "autostart": True, "wait_scene_ready": False,
                                   "retry_period": 2.0, "min_progress_subscribers": 1,
                                   **params}, cwd=tmp_path)


def _refused_then_asked_again(pub, fake, learner, msg, reason, asked):
    """Publish ``msg`` with ``pub``; wait for ``reason`` in the log and for ``asked()`` to
    grow (the request, or the score request, sent again)."""
    n, before = learner.count(re.escape(reason)), asked()
    pub.publish(msg)
    learner.wait_for(re.escape(reason), count=n + 1, timeout=DEADLINE)
    fake.spin_until(lambda: asked() > before, f"asked again after {reason!r}", node=learner)


def test_answers_that_do_not_name_the_request_in_flight_are_refused(tmp_path):
    learner = _learner(tmp_path)
    fake = FakeStack()
    try:
        listening = (fake.result, fake.reward)
        fake.spin_until(lambda: fake.asked(RID) >= 1
                        and all(p.get_subscription_count() > 0 for p in listening),
                        "the first request and the learner's subscriptions", node=learner)
        req = fake.requests[-1]
        sid = json.loads((tmp_path / "session" / "session.json").read_text())["session_id"]
        assert req.session == sid and len(sid) >= 16
        acc = np.linspace(0.0, 2e-3, NT)
        good = RolloutResult(rollout_id=RID, status="done", acc_t=acc, time_scale=1.0,
                             dt=4.0 / 99, total_ns=4 * 10**9, ik_residual=1e-8,
                             start_ns=3 * 10**9, end_ns=7 * 10**9, joint_states=NT,
                             final_error=1e-3, session=sid, request_sha256=req.sha256)
        forged = dataclasses.replace(req, params=req.params + 0.1)  # same id, other content
        asked = lambda: fake.asked(RID)  # noqa: E731
        for answer, reason in [
            (dataclasses.replace(good, request_sha256=forged.sha256),
             f"refused rollout result for {RID}: it answers request sha256 "
             f"{forged.sha256[:12]}..., not this request's {req.sha256[:12]}..."),
            (dataclasses.replace(good, session="an-old-session"),
             f"refused rollout result for {RID}: it answers session 'an-old-session'"),
            (dataclasses.replace(good, session="", request_sha256=""),
             f"refused rollout result for {RID}: it answers session '(none)'"),
        ]:
            _refused_then_asked_again(fake.result, fake, learner, result_to_msg(answer),
                                      reason, asked)
        # malformed results for the awaited id (issue 14: NaN; a stamp out of range)
        late = result_to_msg(good).end_stamp
        late.nanosec = 2 * 10**9
        for msg, reason in [
            (with_fields(result_to_msg(good), acc_t=[math.nan, *acc[1:].tolist()]),
             "result.acc_t: expected finite values, got 1 NaN/inf entries"),
            (with_fields(result_to_msg(good), end_stamp=late),
             "result.end_stamp.nanosec: expected an integer in [0, 1e9), got 2000000000"),
        ]:
            _refused_then_asked_again(fake.result, fake, learner, msg,
                                      f"ignored rollout result: {reason}", asked)
        assert fake.score_requests == [] and fake.progress == []
        fake.result.publish(result_to_msg(good))
        fake.spin_until(lambda: fake.scores_asked(RID) >= 1, "the score request", node=learner)
        score = fake.score_requests[-1]
        assert (score.session, score.after_ns) == (sid, 7 * 10**9)
        terms = RewardTerms(rollout_id=RID, status="scored", R_color=0.25, R_depth=0.125,
                            a=0.5, b=0.3, ratio=1.2, valid=True, message="",
                            image_ns=8 * 10**9, session=sid, request_sha256=score.sha256)
        early = ScoreRequest(rollout_id=RID, after_ns=0, session=sid)  # a forged pre-score
        scores = lambda: fake.scores_asked(RID)  # noqa: E731
        for answer, reason in [
            (dataclasses.replace(terms, request_sha256=early.sha256, image_ns=10**9),
             f"refused reward terms for {RID}: it answers request sha256 {early.sha256[:12]}"),
            (dataclasses.replace(terms, session="", request_sha256=""),
             f"refused reward terms for {RID}: it answers session '(none)'"),
        ]:
            _refused_then_asked_again(fake.reward, fake, learner, reward_terms_to_msg(answer),
                                      reason, scores)
        _refused_then_asked_again(fake.reward, fake, learner,
                                  with_fields(reward_terms_to_msg(terms), r_color=math.inf),
                                  "ignored reward terms: reward.R_color: expected a finite "
                                  "number >= 0, got inf", scores)
        assert fake.progress == []
        fake.reward.publish(reward_terms_to_msg(terms))
        fake.spin_until(lambda: fake.progress, "the recorded rollout", node=learner)
        prog = fake.progress[0]
        assert prog["rollout_id"] == RID and prog["R_color"] == 0.25
        assert prog["return"] == pytest.approx(-(acc.sum() + 0.375), rel=1e-12)
        fake.spin_until(lambda: fake.asked("e0000-k01") >= 1, "the next rollout", node=learner)
        assert learner.alive() and "Traceback" not in learner.output
        assert "unexpected" not in learner.output
    finally:
        fake.close()
        code = learner.stop()
    assert code == 0, learner.output[-3000:]
    # resumed: the same session id; a new checkpoint (and seed): another one
    for session, seed, same in (("session", 0, True), ("other", 1, False)):
        again = _learner(tmp_path, session=session, seed=seed)
        fake = FakeStack()
        try:
            fake.spin_until(lambda f=fake: f.requests, f"a request of {session}", node=again)
            assert (fake.requests[-1].session == sid) is same, (fake.requests[-1].session, sid)
        finally:
            fake.close()
            assert again.stop() == 0, again.output[-3000:]
