"""drdmp_ros._wire: the core's records through the drdmp_interfaces messages and their CDR
serialization (rclpy's, the bytes DDS carries) and back, exactly; malformed messages refused
with the field named."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from drdmp_ros._env import ensure_ros_environment

ensure_ros_environment()

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from drdmp_core import DMP, RewardTerms, RolloutRequest, RolloutResult, ScoreRequest  # noqa: E402
from drdmp_ros import _wire  # noqa: E402

pytestmark = pytest.mark.ros


def _cdr(m):
    """The message after a trip through its CDR bytes."""
    return deserialize_message(serialize_message(m), type(m))


@pytest.fixture
def request_record():
    rng = np.random.default_rng(3)
    dmp = DMP(n_dims=12, n_basis=6, n_steps=40, duration=2.5)
    # values whose decimal forms are long: a lossy float path would change the digest
    return RolloutRequest(rollout_id="e0004-k09", epoch=4, index=9, params=rng.normal(size=17),
                          dmp=dmp, y0=rng.normal(size=12), g=rng.normal(size=12) / 3,
                          f=rng.normal(size=(40, 12)) * 1e-7, attempt=2, session="s-1")


def test_request_round_trip_keeps_the_digest(request_record):
    m = _cdr(_wire.request_to_msg(request_record))
    assert m.request_digest == request_record.sha256
    assert list(m.f_shape) == [40, 12]
    back = _wire.msg_to_request(m)
    assert back.to_json() == request_record.to_json()
    assert back.sha256 == request_record.sha256
    np.testing.assert_array_equal(back.f, request_record.f)  # row-major, f[t * d + j]
    assert m.f[1 * 12 + 5] == request_record.f[1, 5]


def test_request_with_another_digest_is_refused(request_record):
    m = _wire.request_to_msg(request_record)
    m.params[0] += 1e-12  # content changed after the digest was computed
    with pytest.raises(ValueError, match="request_digest"):
        _wire.msg_to_request(m)
    m.request_digest = ""  # no digest: accepted, nothing to compare
    assert _wire.msg_to_request(m).params[0] == request_record.params[0] + 1e-12


@pytest.mark.parametrize("change, field", [
    (lambda m: setattr(m, "f_shape", [12, 40]), "f_shape"),
    (lambda m: setattr(m, "f", list(m.f)[:-1]), "request.f"),
    (lambda m: setattr(m.dmp, "duration", -1.0), "request.dmp"),
    (lambda m: setattr(m, "y0", list(m.y0)[:11]), "y0"),
    (lambda m: m.g.__setitem__(0, math.nan), "request.g"),
    (lambda m: setattr(m, "rollout_id", ""), "rollout_id"),
])
def test_malformed_request_messages_are_refused_naming_the_field(request_record, change, field):
    m = _wire.request_to_msg(request_record)
    m.request_digest = ""
    change(m)
    with pytest.raises(ValueError, match=field):
        _wire.msg_to_request(m)


def test_results_round_trip_for_every_status(request_record):
    rng = np.random.default_rng(5)
    common = dict(rollout_id="e0004-k09", attempt=2, time_scale=1.25, dt=2.5 * 1.25 / 39,
                  total_ns=3_125_000_001, session="s-1", request_sha256=request_record.sha256)
    done = RolloutResult(status="done", acc_t=rng.random(40) / 7, ik_residual=math.nan,
                         start_ns=1_700_000_000_123_456_789, end_ns=1_700_000_003_248_456_790,
                         joint_states=311, final_error=0.0123, **common)
    rejected = RolloutResult(status="rejected", acc_t=None, ik_residual=2e-4,
                             reason="right_wam_j3: 3.1x its velocity limit", **common)
    failed = RolloutResult(status="failed", acc_t=None, ik_residual=1e-6, reason="cancelled",
                           start_ns=5, end_ns=3_125_000_006, joint_states=4, **common)
    for res in (done, rejected, failed):
        m = _cdr(_wire.result_to_msg(res))
        assert m.sent == (res.start_ns is not None)
        back = _wire.msg_to_result(m, 40 if res.status == "done" else None)
        assert back.to_json() == res.to_json(), res.status
    m = _wire.result_to_msg(done)
    with pytest.raises(ValueError, match="acc_t"):
        _wire.msg_to_result(m, 41)  # the learner's N_t differs
    m = _wire.result_to_msg(rejected)
    m.acc_t = [0.1] * 40
    with pytest.raises(ValueError, match="acc_t"):
        _wire.msg_to_result(m)
    m.acc_t, m.status = [], "finished"
    with pytest.raises(ValueError, match="status"):
        _wire.msg_to_result(m)


def test_score_request_and_reward_terms_round_trip():
    sr = ScoreRequest(rollout_id="e0000-k01", after_ns=1_700_000_000_999_999_999, session="s")
    m = _cdr(_wire.score_request_to_msg(sr, attempt=3))
    assert m.attempt == 3 and m.request_digest == sr.sha256
    assert _wire.msg_to_score_request(m).to_json() == sr.to_json()
    m.after.sec += 1
    with pytest.raises(ValueError, match="request_digest"):
        _wire.msg_to_score_request(m)

    nan = math.nan
    scored = RewardTerms(rollout_id="e0000-k01", status="scored", R_color=0.31, R_depth=1 / 3,
                         a=0.42, b=nan, ratio=0.9, valid=True, message="", image_ns=17,
                         session="s", request_sha256=sr.sha256)
    timeout = RewardTerms(rollout_id="e0000-k01", status="timeout", R_color=nan, R_depth=nan,
                          a=nan, b=nan, ratio=nan, valid=False, message="no image pair came",
                          after_ns=sr.after_ns, session="s", request_sha256=sr.sha256)
    for terms in (scored, timeout):
        m = _cdr(_wire.reward_terms_to_msg(terms, attempt=3))
        assert m.attempt == 3
        assert _wire.msg_to_reward_terms(m).to_json() == terms.to_json()
    m = _wire.reward_terms_to_msg(scored)
    m.r_color = -1.0
    with pytest.raises(ValueError, match="R_color"):
        _wire.msg_to_reward_terms(m)
    m = _wire.reward_terms_to_msg(timeout)
    m.r_depth = 0.5  # a timeout has no terms
    with pytest.raises(ValueError, match="R_depth"):
        _wire.msg_to_reward_terms(m)


# ---------------------------------------------------------------------------- issue 15: learner
@pytest.fixture(scope="module")
def progress_records():
    """The learner node's progress records of a real session (K = 2, one update): a done
    rollout, a rejected one that completes the update, a replaced sample and the end."""
    from drdmp_core import LearnerSettings, LearningSession, dumps
    from drdmp_core.tasks import ClothFoldTask, rejected_rewards

    session = LearningSession(LearnerSettings(method="idr", rollouts=2, seed=4)
                              .make_learner(ClothFoldTask()), None)
    rng = np.random.default_rng(8)
    a = session.next_request()
    r_a = -rng.uniform(0, 0.01, a.dmp.n_steps) / 3  # long decimal forms
    info_a = {"status": "done", "R_color": 0.1 / 3, "R_depth": 0.2 / 7, "R_acc": 1 / 9,
              "time_scale": 1.25, "valid": True, "message": "ok é"}
    assert session.record(a.rollout_id, r_a, info_a) is None
    b = session.next_request()
    common = {"received": 1, "rollouts": 2, "latent_dim": session.learner.latent_dim,
              "redrawn": 3, "replaced": 0}
    done = {"rollout_id": a.rollout_id, "update": 0, "return": float(r_a.sum()),
            "r_t": r_a, **common, **info_a}
    info_b = {"status": "rejected", "reason": "right_wam_j3: 3.1x its velocity limit"}
    update = session.record(b.rollout_id, rejected_rewards(b.dmp.n_steps, 10.0), info_b)
    assert update is not None and set(update) >= {"redrawn", "rejected", "omega_overlap"}
    rejected = {"rollout_id": b.rollout_id, "update": 1, "return": -10.0,
                "r_t": rejected_rewards(b.dmp.n_steps, 10.0), **common, "received": 2,
                "replaced": 5, **info_b, "update_info": update,
                "policy_mean": session.learner.mu_w}
    replaced = {"event": "replaced", "rollout_id": "e0001-k00", "update": 1,
                "reason": "ik residual 0.02 m", "replaced": 2, "attempt": 4}
    finished = {"finished": True, "update": 1}
    # the JSON form (what older bags hold), for comparison: exact floats, NaN as null
    return [(r, json.loads(dumps(r))) for r in (done, rejected, replaced, finished)]


def test_progress_records_round_trip_exactly_for_every_kind(progress_records):
    from drdmp_core import dumps

    kinds = []
    for record, as_json in progress_records:
        m = _cdr(_wire.progress_to_msg(record, session_id="s-2"))
        assert m.session_id == "s-2"
        kinds.append(int(m.kind))
        back = _wire.msg_to_progress(m)
        assert json.loads(dumps(back)) == as_json  # every key, every float exactly
        if "r_t" in record:
            assert np.array_equal(back["r_t"], record["r_t"])
    Msg = type(m)
    assert kinds == [Msg.KIND_ROLLOUT, Msg.KIND_ROLLOUT, Msg.KIND_REPLACED, Msg.KIND_FINISHED]
    record, rejected = progress_records[1]
    m = _wire.progress_to_msg(record)
    assert m.updated and m.update_info.rejected == rejected["update_info"]["rejected"]
    assert math.isnan(m.r_color) and not m.valid  # no vision terms for a rejected rollout
    # the recorded forms read alike: typed, and the JSON text of older bags
    from std_msgs.msg import String

    assert _wire.progress_record(m) == _wire.msg_to_progress(m)
    assert _wire.progress_record(String(data=json.dumps(rejected))) == rejected


@pytest.mark.parametrize("change, field", [
    (lambda m: setattr(m, "kind", 7), "progress.kind"),
    (lambda m: setattr(m, "status", "finished"), "progress.status"),
    (lambda m: setattr(m, "r_t", []), "progress.r_t"),
    (lambda m: m.r_t.__setitem__(3, math.inf), "progress.r_t"),
    (lambda m: setattr(m, "rollout_id", ""), "progress.rollout_id"),
    (lambda m: setattr(m, "policy_mean", []), "progress.policy_mean"),
])
def test_malformed_progress_messages_are_refused_naming_the_field(progress_records, change,
                                                                  field):
    m = _wire.progress_to_msg(progress_records[1][0])
    change(m)
    with pytest.raises(ValueError, match=field):
        _wire.msg_to_progress(m)
    with pytest.raises(ValueError, match="'reason' missing"):
        _wire.progress_to_msg({"event": "replaced", "rollout_id": "x", "update": 0,
                               "replaced": 1, "attempt": 1})


def test_settings_round_trip_with_the_demonstration_exactly():
    from std_msgs.msg import String

    from drdmp_core import LearnerSettings, dumps
    from drdmp_core.tasks import load_fold_script

    settings = LearnerSettings(method="cmu", r=4, ns=3, mf=0, eta=1 / 3 + 7, epsilon=0.1 / 3,
                               rollouts=5, reuse=2, n_basis=9, seed=2**40 + 3)
    script = load_fold_script("demo_fold.yaml")  # config/ros/sim.yaml's demonstration
    m = _cdr(_wire.settings_to_msg(settings, fold_script=script, reject_penalty=10 / 3,
                                   update=6, session_id="s-3"))
    back = _wire.msg_to_settings(m)
    assert back == {"settings": settings, "fold_script": script, "task": "cloth",
                    "reject_penalty": 10 / 3, "update": 6, "session_id": "s-3"}
    # the dictionary form is the JSON object of older bags (plus the session's id)
    json_form = {"task": "cloth", **settings.to_dict(), "fold_script": dataclasses.asdict(script),
                 "reject_penalty": 10 / 3, "update": 6}
    assert json.loads(dumps(_wire.settings_record(m))) == {**json.loads(dumps(json_form)),
                                                           "session_id": "s-3"}
    assert _wire.settings_record(String(data=dumps(json_form))) == json.loads(dumps(json_form))
    none = _wire.msg_to_settings(_cdr(_wire.settings_to_msg(
        LearnerSettings(), fold_script=script, reject_penalty=1.0, update=0)))["settings"]
    assert none == LearnerSettings() and none.r is None and none.mf is None  # 0: not set


@pytest.mark.parametrize("change, field", [
    (lambda m: setattr(m, "method", "bogus"), "method"),
    (lambda m: setattr(m, "rollouts", 1), "rollouts"),
    (lambda m: setattr(m, "epsilon", -1.0), "epsilon"),
    (lambda m: setattr(m, "reject_penalty", math.nan), "settings.reject_penalty"),
    (lambda m: m.fold_script.laid.__setitem__(2, math.nan), "settings.fold_script.laid"),
])
def test_malformed_settings_messages_are_refused_naming_the_field(change, field):
    from drdmp_core import LearnerSettings
    from drdmp_core.tasks import FoldScript

    m = _wire.settings_to_msg(LearnerSettings(), fold_script=FoldScript(), reject_penalty=10.0,
                              update=0)
    change(m)
    with pytest.raises(ValueError, match=field):
        _wire.msg_to_settings(m)
