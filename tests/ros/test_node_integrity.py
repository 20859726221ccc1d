"""The executor and the simulator under forged, stale and oversized input (issue 14), each
node its own process over real DDS, the test publishing what a learner or a forger would.

- The executor's cache is keyed by the request's session and the sha256 of its content: a
  forged request under an id the learner uses later is executed for itself, and the learner's
  own request is executed too (before: "already executed, sending its result again" with the
  forged request's result); a request of another session is executed for that session.
- A DMP longer than ``max_duration`` is refused with the reason, by the executor before it
  plans it and by the simulator before it simulates it (before: 3600 s was accepted and kept
  the simulator busy for minutes).
- A request that does not convert (issue 15: the topic carries drdmp_interfaces/msg/
  RolloutRequest, so JSON's failure modes, deep nesting among them, cannot reach the node any
  more; a typed message can still hold an excitation of the wrong shape, a digest that is not
  its content's, a DMP the core refuses) is refused in one line as bad input, and the
  executor keeps answering.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import test_sim_limits as _limits
from ros_client import DEADLINE

from drdmp_ros._env import ensure_ros_environment

ensure_ros_environment()

from drdmp_interfaces.msg import RolloutRequest as RequestMsg  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from drdmp_core import DMP, LearningSession, make_requests  # noqa: E402
from drdmp_core.tasks import make_cloth_learner  # noqa: E402
from drdmp_ros._msgs import joint_trajectory  # noqa: E402
from drdmp_ros._wire import request_to_msg  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ARMS = _limits.ARMS
# the sim_backend + executor processes and the client of test_sim_limits (module-scoped here)
stack, task = _limits.stack, _limits.task


def _results_for(client, rid):
    return [r for r in client.results if r["rollout_id"] == rid]


def _execute(client, req, node, count):
    """Publish ``req``; its ``count``-th result (1-based) for its rollout id."""
    client.request.publish(request_to_msg(req))
    client.spin_until(lambda: len(_results_for(client, req.rollout_id)) >= count,
                      f"result {count} of {req.rollout_id}", timeout=240, node=node)
    return _results_for(client, req.rollout_id)[count - 1]


@pytest.fixture(scope="module")
def base_request(task):
    """The mean policy's request of a cloth-task learner (executable: done)."""
    learner = LearningSession(make_cloth_learner(task, method="dmp", rollouts=2, seed=0)).learner
    return make_requests(learner, learner.mean_trajectory())[0]


def _reset(client):
    assert client.call(Trigger, "/sim_backend/reset", Trigger.Request(),
                       resend_after=5.0).success


def test_a_forged_request_under_a_later_id_does_not_answer_the_learners_request(stack,
                                                                                base_request):
    client, nodes = stack
    ex = nodes["executor"]
    rid = "e0000-k00"
    mine = dataclasses.replace(base_request, rollout_id=rid, session="learner-b")
    forged = dataclasses.replace(mine, f=0.5 * mine.f, session="forger")
    assert forged.sha256 != mine.sha256
    done = ex.count(rf"{rid}: done")
    _reset(client)
    first = _execute(client, forged, ex, 1)
    assert first["status"] == "done", first
    _reset(client)
    second = _execute(client, mine, ex, 2)  # the learner's own request, same id and attempt
    # it was executed for itself (not answered with the forged request's cached result)
    assert (second.get("session"), second.get("request_sha256")) == ("learner-b", mine.sha256)
    assert second["status"] == "done", second
    assert not np.array_equal(second["acc_t"], first["acc_t"])
    ex.wait_for(rf"{rid}: done", count=done + 2, timeout=DEADLINE)
    # the same request again is answered from the cache (the learner re-sends a request
    # whose result it missed), with the same result
    cached = ex.count(rf"{rid}: already executed, sending its result again")
    third = _execute(client, mine, ex, 3)
    assert third == second
    assert ex.count(rf"{rid}: already executed") == cached + 1
    # the same content for another session (a learner restarted with a new checkpoint) is
    # executed for that session
    _reset(client)
    other = dataclasses.replace(mine, session="learner-c")
    fourth = _execute(client, other, ex, 4)
    assert (fourth.get("session"), fourth.get("request_sha256")) == ("learner-c", other.sha256)
    ex.wait_for(rf"{rid}: done", count=done + 3, timeout=DEADLINE)


def test_a_dmp_longer_than_max_duration_is_refused_by_the_executor(stack, base_request):
    client, nodes = stack
    ex = nodes["executor"]
    dmp = DMP.from_dict({**base_request.dmp.to_dict(), "duration": 3600.0})
    long = dataclasses.replace(base_request, dmp=dmp, rollout_id="hour-long")
    assert long.dmp.duration == 3600.0
    res = _execute(client, long, ex, 1)
    assert res["status"] == "rejected", res
    assert "lasts 3600 s, longer than max_duration 60 s" in res["reason"], res
    assert res.get("request_sha256") == long.sha256


def test_a_trajectory_longer_than_max_duration_is_refused_by_the_simulator(stack, task):
    client, nodes = stack
    sim = nodes["sim_backend"]
    _reset(client)
    q0 = task.start_configuration()
    for arm in ARMS:  # hold still for an hour: within every joint limit
        idx = task.scene.arm(arm).q_idx
        names = [task.scene.joint_names[i] for i in idx]
        q = np.repeat(q0[idx][None], 2, axis=0)
        client.traj[arm].publish(joint_trajectory(names, q, 3600 * 10**9, 0, np.zeros((2, 7))))
    for arm in ARMS:
        line = sim.wait_for(rf"rejected trajectory for {arm}: it lasts 3600 s", timeout=DEADLINE)
        assert "longer than max_duration 180 s" in line, line
    # still answering at once, and nothing moved: no episode of the hour-long trajectory (the
    # episode count itself is not compared: an earlier test's episode is logged after its
    # motion's result, and may reach this process's reader after the count was taken)
    _reset(client)
    assert not sim.count(r"episode \d+: .* over 3600\.000 s"), sim.output[-2000:]


def _forged(req, **fields) -> RequestMsg:
    msg = request_to_msg(req)
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


def test_a_request_that_does_not_convert_is_refused_in_one_line_by_the_executor(
        stack, base_request):
    client, nodes = stack
    ex = nodes["executor"]
    assert "unexpected" not in ex.output
    req = dataclasses.replace(base_request, rollout_id="malformed")
    nt, d = req.f.shape
    bad_dmp = request_to_msg(req).dmp
    bad_dmp.widths = [-1.0] * len(bad_dmp.widths)
    for msg, reason in [
        (_forged(req, f_shape=[nt, d + 1]),
         rf"request.f_shape: expected \(Nt, d\) = \({nt}, {d}\), got \({nt}, {d + 1}\)"),
        (_forged(req, f=req.f.ravel()[:-1].tolist()), r"request.f: expected .* values"),
        (_forged(req, request_digest="0" * 64), r"request.request_digest: 000000000000\.\.\. "
                                               r"is not the sha256 of the request's content"),
        (_forged(req, dmp=bad_dmp), r"request.dmp: "),
    ]:
        before = ex.count(rf"rejected rollout request: {reason}")
        client.request.publish(msg)
        ex.wait_for(rf"rejected rollout request: {reason}", count=before + 1, timeout=DEADLINE)
    assert "malformed: " not in ex.output  # none was planned or answered
    assert "Traceback" not in ex.output and "unexpected" not in ex.output
    # and it still executes a good request
    _reset(client)
    assert _execute(client, req, ex, 1)["status"] == "done"
