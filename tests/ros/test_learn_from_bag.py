"""``drdmp learn --from-bag`` on bags holding junk, forged and damaged records (issue 14,
item 7), on real bag files.

Before: the first message that was not JSON (or a JSON list, or deeply nested JSON) ended the
command with a JSONDecodeError or a TypeError, and an earlier forged request under a rollout's
id replaced the genuine one (the first one won). Now every such message is skipped and counted
with its reason; a rollout's request is the one its outcome names (sha256); a rollout whose
records conflict is not used, and says so; damaged chunks are skipped and named. The session
bags here are written with the recording layout of the learner node (its settings, requests,
outcomes and progress messages, docs/ros_stack.md) from a real :class:`LearningSession`; the
expected result is that session's own policy.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drdmp_ros._env import ensure_ros_environment, ros_environment

ensure_ros_environment()

from std_msgs.msg import Float64MultiArray, String  # noqa: E402

from drdmp_core import LearnerSettings, LearningSession, dumps  # noqa: E402
from drdmp_core.tasks import ClothFoldTask, FoldScript  # noqa: E402
from drdmp_ros._offline import learn_from_bag  # noqa: E402
from drdmp_ros._wire import progress_to_msg, request_to_msg, settings_to_msg  # noqa: E402
from drdmp_ros.bag import BagWriter  # noqa: E402

pytestmark = pytest.mark.ros

K, UPDATES = 3, 2
SETTINGS = LearnerSettings(method="idr", ns=1, rollouts=K, reuse=1, seed=0)
DRDMP = [sys.executable, "-m", "drdmp_core.experiments.cli"]


def sha(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


class SessionBag:
    """A recorded session: what the stack's recorder writes of the learner's topics."""

    def __init__(self, path, *, outcomes: bool = True, forge=None, typed: bool = False):
        """``typed``: the requests, progress and settings as drdmp_interfaces/msg/
        RolloutRequest, LearnerProgress and LearnerSettings (what the learner publishes since
        issue 15), else as JSON in std_msgs/String (bags of earlier versions)."""
        self.path = path
        self.session = LearningSession(SETTINGS.make_learner(ClothFoldTask()), None)
        self.t = 10**18
        rng = np.random.default_rng(3)
        with BagWriter(path, chunk_size=20_000, max_chunk_interval=0) as self.bag:
            if typed:
                self.typed("/learner/settings", settings_to_msg(
                    SETTINGS, fold_script=FoldScript(), reject_penalty=10.0, update=0))
            else:
                self.put("/learner/settings", dumps({"task": "cloth", **SETTINGS.to_dict(),
                                                     "reject_penalty": 10.0, "update": 0}))
            while self.session.epoch < UPDATES:
                req = self.session.next_request()
                r_t = -rng.uniform(0.0, 0.01, req.dmp.n_steps)
                if forge is not None:
                    forge(self, req, r_t)
                if typed:
                    self.typed("/learner/rollout_request", request_to_msg(req))
                else:
                    self.put("/learner/rollout_request", req.to_json())
                if outcomes:
                    self.put("/learner/rollout_outcome", self.outcome(req, r_t))
                update = self.session.record(req.rollout_id, r_t)
                prog = {"rollout_id": req.rollout_id, "update": self.session.epoch,
                        "r_t": r_t, "return": float(r_t.sum())}
                if update is not None:
                    prog.update(update_info=update, policy_mean=self.session.learner.mu_w)
                if typed:  # the learner node's whole record
                    prog.update(received=self.session.received, rollouts=K,
                                latent_dim=self.session.learner.latent_dim, status="done",
                                R_color=0.0, R_depth=0.0, R_acc=float(-r_t.sum()),
                                time_scale=1.0, valid=True, message="", redrawn=0, replaced=0)
                    self.typed("/learner/progress", progress_to_msg(prog))
                else:
                    self.put("/learner/progress", dumps(prog))

    def typed(self, topic: str, msg) -> None:
        self.bag.write(topic, msg, self.t)
        self.t += 10**6

    def put(self, topic: str, text: str) -> None:
        self.bag.write(topic, String(data=text), self.t)
        self.t += 10**6

    @staticmethod
    def outcome(req, r_t) -> str:
        return dumps({"rollout_id": req.rollout_id, "attempt": req.attempt, "epoch": req.epoch,
                      "index": req.index, "request_sha256": sha(req.to_json()), "r_t": r_t,
                      "info": {}})


def check_replay(out: dict, session: LearningSession, updates: int = UPDATES) -> None:
    assert out["mode"] == "replay" and out["updates"] == updates
    assert out["policy_max_abs_diff"] == [0.0] * updates
    if updates == session.epoch:
        assert np.array_equal(out["final_policy_mean"], session.learner.mu_w)


def test_a_clean_session_bag_replays_exactly(tmp_path):
    rec = SessionBag(tmp_path / "bag")
    out = learn_from_bag(tmp_path / "bag")
    check_replay(out, rec.session)
    assert out["bag_report"] == {"skipped_messages": [], "rollouts": [], "damaged_chunks": []}


def _junk(rec: SessionBag, req, r_t) -> None:
    if req.index != 1:
        return
    rec.put("/learner/progress", "not JSON {")
    rec.put("/learner/progress", "[1, 2, 3]")
    rec.put("/learner/progress", "[" * 100_000 + "]" * 100_000)  # RecursionError
    rec.put("/learner/progress", dumps({"rollout_id": "e0000-k00", "r_t": "abc"}))
    rec.put("/learner/rollout_request", dumps({"rollout_id": req.rollout_id, "params": 7}))
    rec.put("/learner/rollout_outcome", dumps({"rollout_id": 5}))
    rec.put("/learner/settings", dumps({"method": "idr", "bogus": 1}))


def test_junk_on_the_topics_is_skipped_and_counted_with_its_reason(tmp_path):
    rec = SessionBag(tmp_path / "bag", forge=_junk)
    # a message of another type on a recorded topic (another file of the same bag)
    with BagWriter(tmp_path / "bag", append=True) as bag:
        msg = Float64MultiArray(data=[1.0, 2.0])
        bag.add_topic("/learner/progress", "std_msgs/msg/Float64MultiArray")
        bag.write("/learner/progress", msg, 2 * 10**18)
    out = learn_from_bag(tmp_path / "bag")
    check_replay(out, rec.session)
    skipped = {(s["topic"], s["reason"]): s["count"] for s in out["bag_report"]["skipped_messages"]}
    assert skipped == {
        ("/learner/progress", "not JSON"): 2 * UPDATES,  # (the deep one: RecursionError)
        ("/learner/progress", "not a JSON object"): UPDATES,
        ("/learner/progress", "progress: r_t is not a list of numbers"): UPDATES,
        ("/learner/progress", "of type std_msgs/msg/Float64MultiArray, not "
                              "std_msgs/msg/String"): 1,
        ("/learner/rollout_request", "invalid request"): UPDATES,
        ("/learner/rollout_outcome", "outcome without rollout_id and request_sha256"): UPDATES,
        ("/learner/settings", "invalid settings"): UPDATES,
    }, skipped
    # the command line says so, one line per reason, and writes the result
    res = subprocess.run([*DRDMP, "learn", "--from-bag", str(tmp_path / "bag"), "--out",
                          str(tmp_path / "replay.json")], capture_output=True, text=True,
                         env=ros_environment(), timeout=300)
    assert res.returncode == 0, res.stderr
    assert "skipped 4 messages on /learner/progress: not JSON" in res.stderr
    assert "Traceback" not in res.stderr and (tmp_path / "replay.json").is_file()


def _forged_request(rec: SessionBag, req, r_t) -> None:
    if req.rollout_id == "e0000-k01":  # published before the learner's own, same id
        forged = json.loads(req.to_json())
        forged["params"] = [p + 0.5 for p in forged["params"]]
        forged["f"] = [[v * 2 for v in row] for row in forged["f"]]
        rec.put("/learner/rollout_request", dumps(forged))


def test_an_earlier_forged_request_does_not_change_the_result(tmp_path):
    rec = SessionBag(tmp_path / "bag", forge=_forged_request)
    out = learn_from_bag(tmp_path / "bag")
    check_replay(out, rec.session)  # the request the outcome names, not the first one
    assert out["bag_report"]["rollouts"] == [
        "rollout e0000-k01: 1 other request with this id and other content ignored (not the "
        "one the learner's outcome names)"]
    # another method on the same rollouts is not changed by it either
    other = learn_from_bag(tmp_path / "bag", {"method": "dmp"})
    clean = learn_from_bag(SessionBag(tmp_path / "clean").path, {"method": "dmp"})
    assert other["final_policy_mean"] == clean["final_policy_mean"]


def test_without_outcomes_a_conflicting_request_is_not_used_and_said(tmp_path):
    """A bag recorded before outcomes existed: which of two requests is genuine cannot be
    told, so the rollout is not used, and the updates from its one on are not replayed."""
    SessionBag(tmp_path / "bag", outcomes=False, forge=_forged_request)
    with pytest.raises(ValueError, match="rollout e0000-k01: 2 different requests recorded"):
        learn_from_bag(tmp_path / "bag")


def _forged_outcome(rec: SessionBag, req, r_t) -> None:
    if req.rollout_id == "e0001-k02":
        rec.put("/learner/rollout_outcome", rec.outcome(req, r_t + 1.0))


def test_a_conflicting_outcome_stops_the_replay_at_its_update_and_says_so(tmp_path):
    rec = SessionBag(tmp_path / "bag", forge=_forged_outcome)
    out = learn_from_bag(tmp_path / "bag")
    check_replay(out, rec.session, updates=1)
    assert out["bag_report"]["rollouts"] == [
        "rollout e0001-k02: 2 different outcomes recorded (one is not the learner's); not used",
        "update 1 is incomplete (no usable record of e0001-k02): it and the 0 updates recorded "
        "after it are not replayed"]


def test_a_damaged_chunk_is_skipped_and_named(tmp_path):
    from test_bag_integrity import cdr_texts, chunks_of, flip

    rec = SessionBag(tmp_path / "bag")
    mcap = next((tmp_path / "bag").glob("*.mcap"))
    # the chunk holding the outcome of the last rollout of update 1
    offset, length, _ = next(c for c in chunks_of(mcap) if any(
        '"rollout_id":"e0001-k02"' in t and "request_sha256" in t for t in cdr_texts(c[2])))
    flip(mcap, offset + length // 2, 6)
    out = learn_from_bag(tmp_path / "bag")
    check_replay(out, rec.session, updates=1)
    (damaged,) = out["bag_report"]["damaged_chunks"]
    assert damaged["offset"] == offset and damaged["messages"] > 0


# ---------------------------------------------------------------------------- issue 15
FIXTURE = Path(__file__).resolve().parents[1] / "data" / "json_session_bag"


def test_a_bag_of_typed_requests_replays_exactly_and_a_forged_one_is_ignored(tmp_path):
    rec = SessionBag(tmp_path / "bag", typed=True)
    out = learn_from_bag(tmp_path / "bag")
    check_replay(out, rec.session)
    assert out["bag_report"] == {"skipped_messages": [], "rollouts": [], "damaged_chunks": []}

    def forge(rec: SessionBag, req, r_t) -> None:  # a typed forged request under the same id
        if req.rollout_id == "e0000-k01":
            msg = request_to_msg(dataclasses.replace(req, params=req.params + 0.5))
            rec.bag.write("/learner/rollout_request", msg, rec.t)
            bad = request_to_msg(req)
            bad.f_shape = [1, 1]  # and one that does not convert
            rec.bag.write("/learner/rollout_request", bad, rec.t + 1)
            rec.t += 10**6

    rec = SessionBag(tmp_path / "forged", typed=True, forge=forge)
    out = learn_from_bag(tmp_path / "forged")
    check_replay(out, rec.session)
    assert out["bag_report"]["rollouts"] == [
        "rollout e0000-k01: 1 other request with this id and other content ignored (not the "
        "one the learner's outcome names)"]
    (skipped,) = out["bag_report"]["skipped_messages"]
    assert (skipped["topic"], skipped["reason"], skipped["count"]) == (
        "/learner/rollout_request", "invalid request", 1)
    assert skipped["example"].startswith("request.f_shape: expected (Nt, d) = (100, 12)")


def test_typed_progress_and_settings_are_read_and_malformed_ones_skipped(tmp_path):
    """The policy means compared come from the typed progress messages, the settings from the
    typed settings message; one of each that does not convert is skipped, with its field."""
    def forge(rec: SessionBag, req, r_t) -> None:
        if req.rollout_id == "e0000-k01":
            bad = progress_to_msg({"finished": True, "update": 0})
            bad.kind = 9
            rec.typed("/learner/progress", bad)
            bad = settings_to_msg(SETTINGS, fold_script=FoldScript(), reject_penalty=10.0,
                                  update=0)
            bad.fold_script.start = [0.0, 0.0, float("nan")]
            rec.typed("/learner/settings", bad)

    rec = SessionBag(tmp_path / "bag", typed=True, forge=forge)
    out = learn_from_bag(tmp_path / "bag")
    check_replay(out, rec.session)  # (compares the policy means of the typed progress)
    skipped = {(s["topic"], s["reason"]): s["example"]
               for s in out["bag_report"]["skipped_messages"]}
    assert skipped.keys() == {("/learner/progress", "invalid progress"),
                              ("/learner/settings", "invalid settings")}
    assert skipped[("/learner/progress", "invalid progress")].startswith("progress.kind")
    assert skipped[("/learner/settings", "invalid settings")].startswith(
        "settings.fold_script.start")


def test_the_json_bag_of_the_previous_version_still_replays_its_updates():
    """tests/data/json_session_bag (tests/data/README.md): recorded by the stack before the
    nodes sent typed messages. Its two updates are reproduced exactly: the policy means and
    the update returns the learner recorded in it."""
    from drdmp_ros.bag import BagReader

    recorded = {}
    with BagReader(FIXTURE) as bag:
        types = {name: t.type for name, t in bag.topics().items()}
        for m in bag.messages(["/learner/progress"]):
            prog = json.loads(m.msg.data)
            if "update_info" in prog:
                recorded[prog["update_info"]["update"]] = prog["update_info"]["reward_mean"]
    assert types["/learner/rollout_request"] == types["/executor/rollout_result"] == \
        "std_msgs/msg/String"
    assert sorted(recorded) == [1, 2]
    out = learn_from_bag(FIXTURE)
    assert out["mode"] == "replay" and out["updates"] == 2
    assert out["policy_max_abs_diff"] == [0.0, 0.0]
    assert [c["reward_mean"] for c in out["curve"][:2]] == [recorded[1], recorded[2]]
    assert out["bag_report"] == {"skipped_messages": [], "rollouts": [], "damaged_chunks": []}


def test_a_typed_bag_replays_where_the_interfaces_are_not_installed(tmp_path):
    """Another computer, without drdmp_interfaces built: the requests are decoded from the
    bag's own definitions (mcap_ros2) and converted by attribute; the replay is the same."""
    from test_bag_typed import BLOCK

    rec = SessionBag(tmp_path / "bag", typed=True)
    (tmp_path / "sitecustomize.py").write_text(BLOCK)
    env = ros_environment()
    env["PYTHONPATH"] = str(tmp_path)
    res = subprocess.run([*DRDMP, "learn", "--from-bag", str(tmp_path / "bag"), "--out",
                          str(tmp_path / "replay.json")], capture_output=True, text=True,
                         env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    check = subprocess.run([sys.executable, "-c", "import drdmp_interfaces"], env=env,
                           capture_output=True, text=True, timeout=60)
    assert check.returncode != 0 and "blocked for this test" in check.stderr  # (the block works)
    out = json.loads((tmp_path / "replay.json").read_text())
    check_replay(out, rec.session)
    assert out["bag_report"]["skipped_messages"] == []


@pytest.mark.parametrize("threads", [None, "2"])
def test_the_stack_bag_replays_whatever_the_blas_threads_of_the_shell(tmp_path, threads):
    """The bug: without OPENBLAS_NUM_THREADS=1, ``drdmp learn --from-bag`` on the stack's bag
    failed ("the rebuilt learner's samples differ", max 282: multi-threaded BLAS changed the
    last bits of a sample and the feasibility check redrew another). The nodes run BLAS on one
    thread (drdmp_ros._stack.NODE_THREADS); the replay now does so itself."""
    env = {k: v for k, v in ros_environment().items()
           if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    if threads is not None:
        env["OPENBLAS_NUM_THREADS"] = env["OMP_NUM_THREADS"] = threads
    res = subprocess.run([*DRDMP, "learn", "--from-bag", str(FIXTURE), "--out",
                          str(tmp_path / "replay.json")], capture_output=True, text=True,
                         env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    out = json.loads((tmp_path / "replay.json").read_text())
    assert out["mode"] == "replay" and out["policy_max_abs_diff"] == [0.0, 0.0]
