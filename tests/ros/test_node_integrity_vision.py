"""The vision_reward node under forged, future-stamped and flooding input (issue 14), the node
a separate process over real DDS (on the wall clock), the test publishing the camera's images
and the learner's score requests, a flood coming from another process.

- A score request with an earlier ``after`` (a forger's pre-score) does not answer the
  learner's later request for the same rollout: results are cached by the request's session
  and the sha256 of its content (before: by rollout id, so the learner got the pre-score).
- A future-stamped (latched) image pair is refused, also when a restarted node receives it
  again, and cannot answer later requests (before: every later rollout was scored on it).
- A 10 s flood of score requests and images from another process does not displace the real
  image pair: the learner's request is scored on it (before: lost, answered by a timeout).
- A score request that does not convert (a stamp out of range, a digest that is not its
  content's) is refused in one line (issue 15: the topic carries drdmp_interfaces/msg/
  ScoreRequest, so JSON's deep nesting cannot reach the node any more).

``python tests/ros/test_node_integrity_vision.py flood SECONDS`` is the flood.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from drdmp_ros._env import ensure_ros_environment, ros_environment

ensure_ros_environment()

from drdmp_interfaces.msg import RewardTerms as RewardTermsMsg  # noqa: E402
from drdmp_interfaces.msg import ScoreRequest as ScoreRequestMsg  # noqa: E402
from ros_client import DEADLINE, RosClient  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image  # noqa: E402

from drdmp_core import ScoreRequest  # noqa: E402
from drdmp_core.sim import PinholeCamera, load_camera_params  # noqa: E402
from drdmp_ros._images import array_to_image, camera_info_from_K  # noqa: E402
from drdmp_ros._msgs import ns_to_stamp  # noqa: E402
from drdmp_ros._qos import CAMERA_INFO, LATCHED, RELIABLE  # noqa: E402
from drdmp_ros._wire import msg_to_reward_terms, score_request_to_msg  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]

COLOR, DEPTH = "/camera/color/image_raw", "/camera/depth/image_raw"
INFO, REQUEST, REWARD = ("/camera/color/camera_info", "/learner/score_request",
                         "/vision_reward/reward")
FUTURE = (2**31 - 1) * 10**9  # the largest stamp a ROS Time holds
SESSION = "0123456789abcdef"


def _images(seed: int):
    """A garment-coloured patch on a table, rgb8 (H, W, 3) and 32FC1 depth (H, W)."""
    cam = load_camera_params()
    rng = np.random.default_rng(seed)
    rgb = np.full((cam.height, cam.width, 3), 40, np.uint8)
    depth = np.full((cam.height, cam.width), 1.2, np.float32)
    h, w = cam.height // 4, cam.width // 4
    y, x = rng.integers(0, cam.height - h), rng.integers(0, cam.width - w)
    rgb[y:y + h, x:x + w] = (200, 30, 30)
    depth[y:y + h, x:x + w] = 1.15
    return rgb, depth


class Camera(RosClient):
    """The camera (latched, as sim_backend's) and the learner's score requests."""

    name = "vision_integrity_test"

    def setup(self, n):
        self.color = n.create_publisher(Image, COLOR, LATCHED)
        self.depth = n.create_publisher(Image, DEPTH, LATCHED)
        self.info = n.create_publisher(CameraInfo, INFO, CAMERA_INFO)
        self.request = n.create_publisher(ScoreRequestMsg, REQUEST, RELIABLE)
        self.rewards = []  # each as the record's JSON object (what the node sent before)
        n.create_subscription(RewardTermsMsg, REWARD, lambda m: self.rewards.append(
            json.loads(msg_to_reward_terms(m).to_json())), RELIABLE)
        self.K = PinholeCamera(load_camera_params()).K

    def publish_pair(self, stamp_ns: int, seed: int = 0) -> None:
        rgb, depth = _images(seed)
        when = ns_to_stamp(stamp_ns)
        self.depth.publish(array_to_image(depth, "32FC1", when, "camera"))
        self.color.publish(array_to_image(rgb, "rgb8", when, "camera"))
        self.info.publish(camera_info_from_K(self.K, rgb.shape[1], rgb.shape[0], "camera",
                                             when))

    def ask(self, rid: str, after_ns: int, session: str = SESSION):
        """Publish the score request the learner would; its id, message and sha256."""
        req = ScoreRequest(rollout_id=rid, after_ns=after_ns, session=session)
        msg = score_request_to_msg(req)
        self.request.publish(msg)
        return SimpleNamespace(rollout_id=rid, msg=msg, sha256=req.sha256)

    def answer(self, req, node, count: int = 1, timeout: float = DEADLINE):
        """The ``count``-th reward terms for ``req``'s rollout id."""
        mine = lambda: [r for r in self.rewards if r["rollout_id"] == req.rollout_id]  # noqa: E731
        self.spin_until(lambda: len(mine()) >= count, f"the answer to {req.rollout_id}",
                        timeout=timeout, node=node)
        return mine()[count - 1]

    def wait_connected(self, node) -> None:
        self.spin_until(lambda: all(p.get_subscription_count() > 0 for p in
                                    (self.color, self.depth, self.info, self.request))
                        and self.node.count_publishers(REWARD) > 0, "the node's endpoints",
                        node=node)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)


def _node(tmp_path, **params):
    from stack_processes import NodeProcess

    return NodeProcess("vision_reward", {"use_sim_time": False,
                                         "image_durability": "transient_local", **params},
                       cwd=tmp_path)


def _stamp(ns: int) -> dict:
    return {"sec": ns // 10**9, "nanosec": ns % 10**9}


@pytest.fixture
def camera():
    cam = Camera()
    yield cam
    cam.close()


def test_an_earlier_score_request_does_not_answer_the_learners_request(tmp_path, camera):
    node = _node(tmp_path)
    try:
        node.wait_for("vision_reward ready", timeout=DEADLINE)
        camera.wait_connected(node)
        rid = "e0003-k01"
        before = time.time_ns()  # an image taken before the rollout ran
        camera.publish_pair(before, seed=1)
        forged = camera.ask(rid, before - 10**6)
        pre = camera.answer(forged, node)
        assert pre["image_stamp"] == _stamp(before)
        after = time.time_ns() + 10**8  # the rollout ran; its image
        camera.spin_for(0.2)
        mine = camera.ask(rid, after - 10**6)
        camera.publish_pair(after, seed=2)
        got = camera.answer(mine, node, count=2)
        assert got["status"] == "scored" and got["image_stamp"] == _stamp(after), got
        assert (got.get("session"), got.get("request_sha256")) == (SESSION, mine.sha256)
        assert pre.get("request_sha256") == forged.sha256
        # the learner's request again: from the cache, the same answer
        camera.ask(rid, after - 10**6)
        assert camera.answer(mine, node, count=3) == got
        # requests that do not convert: one line each, as bad input
        bad = score_request_to_msg(ScoreRequest(rollout_id="bad", after_ns=after))
        bad.after.nanosec = 2 * 10**9
        camera.request.publish(bad)
        node.wait_for(re.escape("score request for 'bad': score_request.after.nanosec: "
                                "expected an integer in [0, 1e9), got 2000000000"),
                      timeout=DEADLINE)
        bad = score_request_to_msg(ScoreRequest(rollout_id="forged", after_ns=after))
        bad.request_digest = mine.sha256  # another request's digest
        camera.request.publish(bad)
        node.wait_for(re.escape(f"score request for 'forged': score_request.request_digest: "
                                f"{mine.sha256[:12]}... is not the sha256"), timeout=DEADLINE)
        assert not [r for r in camera.rewards if r["rollout_id"] in ("bad", "forged")]
    finally:
        code = node.stop()
    assert code == 0, node.output[-3000:]
    assert "Traceback" not in node.output and "unexpected" not in node.output, node.output


def test_a_future_stamped_pair_is_refused_also_after_a_restart(tmp_path, camera):
    node = _node(tmp_path)
    refused = r"image at 2147483647000000000 ns: stamped [\d.]+ s ahead of the node's clock"
    try:
        node.wait_for("vision_reward ready", timeout=DEADLINE)
        camera.wait_connected(node)
        for attempt in range(2):  # the second time in a restarted node
            if attempt:
                node.kill()
                node.start()
                node.wait_for("vision_reward ready", count=2, timeout=DEADLINE)
            # latched, published until the node has it (a killed node's endpoints linger in
            # discovery: a sample sent before the new one matched may not reach it)
            seen = node.count(refused)
            deadline = time.monotonic() + DEADLINE
            while node.count(refused) < seen + 2 and time.monotonic() < deadline:
                camera.publish_pair(FUTURE, seed=3)
                camera.spin_for(1.0)
            now = time.time_ns()
            req = camera.ask(f"e000{attempt}-k00", now)  # before the rollout's image came
            camera.spin_for(0.5)
            camera.publish_pair(now + 10**8, seed=4)
            got = _answer_asking_again(camera, req, node)
            assert got["status"] == "scored", got
            assert got["image_stamp"] == _stamp(now + 10**8), got  # not the future pair
            assert node.count(refused) >= seen + 2, node.output[-3000:]  # colour and depth
    finally:
        code = node.stop()
    assert code == 0, node.output[-3000:]


def _answer_asking_again(camera, req, node, timeout: float = 300.0):
    """The answer to ``req``, sent again every 2 s as the learner does every retry_period
    (a request lost in a flood, or sent before a restarted node matched, comes again)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            return camera.answer(req, node, timeout=2.0)
        except AssertionError:
            camera.request.publish(req.msg)
    raise AssertionError(f"no answer to {req.rollout_id}:\n{node.output[-3000:]}")


def test_a_flood_does_not_displace_the_real_image_pair(tmp_path, camera):
    node = _node(tmp_path)
    flood = None
    try:
        node.wait_for("vision_reward ready", timeout=DEADLINE)
        camera.wait_connected(node)
        camera.publish_pair(time.time_ns() - 10**9, seed=5)  # an earlier rollout's pair
        flood = subprocess.Popen([sys.executable, "-u", str(Path(__file__)), "flood", "10"],
                                 env=ros_environment(), stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True)
        assert flood.stdout.readline().startswith("flooding"), flood.stdout.read()
        camera.spin_for(3.0)  # in the middle of the flood
        now = time.time_ns()
        req = camera.ask("e0007-k03", now)
        camera.publish_pair(now + 10**8, seed=6)
        # a request lost in the flood (the subscription's queue keeps the last 10) comes again
        got = _answer_asking_again(camera, req, node)
        out, _ = flood.communicate(timeout=120)
        print(out)  # how much the flood sent
        assert got["status"] == "scored", got
        assert got["image_stamp"] == _stamp(now + 10**8), got
        assert got.get("request_sha256") == req.sha256
        assert node.alive()
    finally:
        if flood is not None and flood.poll() is None:
            flood.kill()
            flood.wait()
        code = node.stop()
    assert code == 0, node.output[-3000:]
    assert "Traceback" not in node.output, node.output[-3000:]
    print("\n".join(line for line in node.output.splitlines() if "dropped" in line))


def flood(seconds: float) -> int:
    """Publish, as fast as one process can for ``seconds``: score requests for made-up
    rollouts, half of which any buffered pair answers, half waiting for a pair an hour ahead
    (none comes), and image pairs of the camera's size stamped
    1.5 to 5 min in the past (a replayed bag: older than max_image_age, 60 s in the stack's
    parameter file)."""
    cam = Camera()
    rng = np.random.default_rng(7)
    rgb, depth = _images(8)
    junk = (array_to_image(rgb, "rgb8", ns_to_stamp(0), "camera"),
            array_to_image(depth, "32FC1", ns_to_stamp(0), "camera"))
    try:
        cam.spin_until(lambda: cam.request.get_subscription_count() > 0, "the node")
        print("flooding", flush=True)
        end, n_req, n_img = time.monotonic() + seconds, 0, 0
        while time.monotonic() < end:
            for i in range(20):  # answered by any pair there is, or waiting for one
                after = time.time_ns() + (-5 if i % 2 else 3600) * 10**9
                cam.ask(f"junk-{rng.integers(1 << 40):x}", after,
                        session=f"{rng.integers(1 << 40):x}")
                n_req += 1
            stamp = ns_to_stamp(time.time_ns() - int(rng.uniform(90, 300) * 1e9))
            for msg in junk:
                msg.header.stamp = stamp
            cam.depth.publish(junk[1])
            cam.color.publish(junk[0])
            n_img += 2
            cam.executor.spin_once(timeout_sec=0)
        print(f"sent {n_req} score requests and {n_img} images in {seconds:g} s", flush=True)
    finally:
        cam.close()
    return 0


if __name__ == "__main__":
    if sys.argv[1:2] == ["flood"]:
        sys.exit(flood(float(sys.argv[2])))
