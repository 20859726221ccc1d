"""drdmp_ros._wire: the core's records through the drdmp_interfaces messages and their CDR
serialization (rclpy's, the bytes DDS carries) and back, exactly; malformed messages refused
with the field named."""

from __future__ import annotations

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
