"""vision_reward's ScoreRollout service (``~/score_rollout``) and its ROS-time-jump answer, with
the node as a separate process over real DDS, fed rendered garment images.

The service takes a request as the ``learner/score_request`` topic does (same queue, cache and
bounds) and answers with the RewardTerms it publishes on ``~/reward``; the terms are compared with
drdmp_core.vision_reward computed here on the same arrays. The helpers (rendering, the node
process, the test's publishers) are tests/ros/test_vision_reward_node.py's.
"""

from __future__ import annotations

import json
import signal
import time

import numpy as np
import pytest
from test_vision_reward_node import (
    T0,
    Client,
    NodeProcess,
    assert_terms,
    crumpled_cloth,
    folded_cloth,
    render,
)

from drdmp_core import load_vision_params, vision_reward
from drdmp_core.sim import PinholeCamera, load_camera_params
from drdmp_ros._msgs import ns_to_stamp
from drdmp_ros._wire import msg_to_reward_terms

pytestmark = pytest.mark.ros

SERVICE = "/vision_reward/score_rollout"


@pytest.fixture(scope="module")
def camera():
    return PinholeCamera(load_camera_params())


class ServiceClient(Client):
    """Client with a ScoreRollout client and a /clock publisher (sim time tests)."""

    name = "score_service_test_client"

    def setup(self, n):
        from drdmp_interfaces.srv import ScoreRollout
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        super().setup(n)
        self.srv = ScoreRollout
        # a history for every answer of the flood test (the default depth is 10)
        self.cli = n.create_client(ScoreRollout, SERVICE, qos_profile=QoSProfile(
            depth=64, reliability=ReliabilityPolicy.RELIABLE))
        self.clock = n.create_publisher(Clock, "/clock", 10)

    def call_async(self, rollout_id: str, after_ns: int, **fields):
        return self.cli.call_async(self.srv.Request(request=self.score_msg(rollout_id, after_ns,
                                                                           **fields)))

    def answer(self, fut, node, what: str, timeout: float = 60.0):
        """The answer of ``fut`` as (success, message, terms as the record's JSON object)."""
        self.spin_until(fut.done, what, timeout=timeout, node=node)
        res = fut.result()
        terms = json.loads(msg_to_reward_terms(res.terms).to_json()) if res.success else None
        return res.success, res.message, terms

    def publish_clock(self, ns: int):
        from rosgraph_msgs.msg import Clock

        self.clock.publish(Clock(clock=ns_to_stamp(ns)))


@pytest.fixture
def client():
    c = ServiceClient()
    yield c
    c.close()


def test_score_rollout_service_answers_scored_cached_timeout_refused_and_replaced(camera, client):
    params = load_vision_params()
    rgb, depth = render(camera, folded_cloth(), seed=5)
    heap_rgb, heap_depth = render(camera, crumpled_cloth(seed=6), seed=6)
    expected = vision_reward(rgb, depth, camera.K, params)
    expected_heap = vision_reward(heap_rgb, heap_depth, camera.K, params)
    assert expected.valid and expected_heap.valid
    t1, t2 = T0 + 10**9, T0 + 3 * 10**9
    node = NodeProcess("request_timeout:=6.0")
    try:
        client.wait_connected(node)
        client.publish_info(camera)
        client.publish_pair(rgb, depth, t1)
        # (rmw_fastrtps drops an answer to a client its server has not discovered yet: once a
        # parameter call came back, calls are answered)
        client.wait_until_answering("vision_reward")
        ok, why, terms = client.answer(client.call_async("s-folded", t1), node, "s-folded")
        assert ok and why == "", why
        assert terms["status"] == "scored" and terms["rollout_id"] == "s-folded"
        assert_terms(terms, expected, t1)
        # the same terms were published on ~/reward (the learner's topic path)
        assert client.reward("s-folded", node) == terms
        # asked again: the cached answer, not scored a second time
        again = client.answer(client.call_async("s-folded", t1), node, "the cached answer")
        assert again == (True, "", terms)
        # a request waiting for its pair does not block the service: a call for a pair that
        # never comes is answered "timeout" after request_timeout, while another call, made
        # after it, is answered first
        never = client.call_async("s-never", T0 + 100 * 10**9)
        heap = client.call_async("s-heap", t2)
        client.publish_pair(heap_rgb, heap_depth, t2)
        ok, _, heap_terms = client.answer(heap, node, "the answer of s-heap")
        assert ok and not never.done()
        assert_terms(heap_terms, expected_heap, t2)
        ok, _, late = client.answer(never, node, "the timeout answer of s-never")
        assert ok and late["status"] == "timeout" and late["valid"] is False
        assert late["message"].startswith("no image pair after") and late["R_color"] is None
        # malformed: refused with the reason, nothing queued, no terms
        bad = client.call_async("s-bad", t2, request_digest="0" * 64)
        ok, why, terms = client.answer(bad, node, "the refusal of s-bad")
        assert not ok and terms is None
        assert why.startswith("refused: ") and "is not the sha256 of the request's content" in why
        # the same rollout asked again with another 'after' replaces the waiting call's request:
        # the first call is told so, the second is scored on the pair after its own 'after'
        first = client.call_async("s-again", T0 + 200 * 10**9)
        t3 = T0 + 5 * 10**9  # (one client, one reliable writer: the node takes them in order)
        second = client.call_async("s-again", t3 - 1)
        client.publish_pair(rgb, depth, t3)
        ok1, why1, _ = client.answer(first, node, "the replaced call's answer")
        ok2, _, terms2 = client.answer(second, node, "the replacing call's answer")
        assert not ok1 and why1.startswith("replaced by a later request for s-again"), why1
        assert ok2 and terms2["status"] == "scored"
        assert_terms(terms2, expected, t3)
        assert node.proc.poll() is None, node.output
    finally:
        code = node.stop(signal.SIGINT)
    out = node.output
    assert code == 0, out
    assert out.count("scored s-folded:") == 1, out
    assert "ScoreRollout call for 's-bad'" in out
    assert "Traceback" not in out and "unexpected" not in out, out


def test_a_pending_request_is_answered_when_ros_time_jumps_back(camera, client):
    """A restarted simulator starts its clock anew: the images a pending request waits for
    will not come, so it is answered "timeout" at once, on the topic and to a waiting call."""
    node = NodeProcess("use_sim_time:=true", "request_timeout:=120.0")
    try:
        client.wait_connected(node)
        client.spin_until(lambda: client.clock.get_subscription_count() > 0, "/clock", node=node)
        client.publish_info(camera)
        now = T0 + 50 * 10**9

        def hold_clock(ns: int, seconds: float):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                client.publish_clock(ns)
                client.executor.spin_once(timeout_sec=0.05)

        hold_clock(now, 2.0)  # the node's ROS time is `now`
        client.wait_until_answering("vision_reward")
        client.request("j-topic", now + 10 * 10**9)  # waits for a pair that will not come
        call = client.call_async("j-call", now + 20 * 10**9)
        hold_clock(now, 2.0)
        assert not call.done() and not [r for r in client.rewards if r["rollout_id"] == "j-topic"]
        client.publish_clock(T0)  # back by 50 s
        client.spin_until(lambda: any(r["rollout_id"] == "j-topic" for r in client.rewards),
                          "the topic request's answer after the jump", node=node,
                          timeout=60)  # (request_timeout is 120 s: answered on the jump)
        ok, why, terms = client.answer(call, node, "the call's answer after the jump")
        topic = client.reward("j-topic", node)
        for t in (topic, terms):
            assert t["status"] == "timeout" and t["valid"] is False
            assert t["message"].startswith("ROS time jumped back"), t["message"]
        assert ok and why == ""
        # the node goes on with the new timeline
        rgb, depth = render(camera, folded_cloth(), seed=7)
        t_new = T0 + 10**9
        client.publish_pair(rgb, depth, t_new)
        ok, _, fresh = client.answer(client.call_async("j-new", t_new), node, "j-new")
        assert ok and fresh["status"] == "scored"
        assert np.isfinite(fresh["R_color"])
    finally:
        code = node.stop(signal.SIGINT)
    out = node.output
    assert code == 0, out
    assert "ROS time jumped back by 50.000 s" in out, out
    assert "Traceback" not in out and ", 0 callback errors" in out, out


def test_a_flood_of_calls_is_bounded_and_answered(client):
    """At most 8 x max_pending calls wait; one more is answered "busy" at once, the waiting ones
    get their answer (here "timeout": no camera) and the node keeps serving."""
    node = NodeProcess("max_pending:=2", "request_timeout:=4.0")
    try:
        client.wait_connected(node)
        client.wait_until_answering("vision_reward")
        client.spin_until(client.cli.service_is_ready, SERVICE, node=node)
        waiting = [client.call_async("f-never", T0 + 10**9) for _ in range(16)]
        end = time.monotonic() + 1.0
        while time.monotonic() < end:  # the 16 reach the node first (one writer, in order)
            client.executor.spin_once(timeout_sec=0.05)
        ok, why, _ = client.answer(client.call_async("f-other", T0), node, "the busy answer")
        assert not ok and why.startswith("busy: 16 ScoreRollout calls wait (at most 8 x "
                                         "max_pending 2)"), why
        assert not any(f.done() for f in waiting)
        answers = [client.answer(f, node, "a waiting call's answer") for f in waiting]
        assert all(ok and t["status"] == "timeout" for ok, _, t in answers)
        # all 16 waited for one request: one timeout on the topic, the same terms in each answer
        assert len({json.dumps(t, sort_keys=True) for _, _, t in answers}) == 1
        assert [r["rollout_id"] for r in client.rewards].count("f-never") == 1
        ok, _, terms = client.answer(client.call_async("f-after", T0), node, "a later call")
        assert ok and terms["status"] == "timeout"  # served again
    finally:
        code = node.stop(signal.SIGINT)
    assert code == 0, node.output
    assert "Traceback" not in node.output, node.output
