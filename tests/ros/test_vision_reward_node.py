"""The vision_reward node as a separate process over real DDS, fed rendered garment images.

The test process is an rclpy node: it publishes a CameraInfo and colour + depth images rendered
by drdmp_core's pinhole camera (a cloth folded in half, a crumpled one), sends score requests and
compares the published reward terms with drdmp_core.vision_reward computed here on the same
arrays. Nothing sleeps a fixed time: every wait spins until a condition, with a deadline.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest

from drdmp_ros._env import ensure_ros_environment, ros_environment

ensure_ros_environment()

from builtin_interfaces.msg import Time  # noqa: E402
from drdmp_interfaces.msg import RewardTerms as RewardTermsMsg  # noqa: E402
from drdmp_interfaces.msg import ScoreRequest as ScoreRequestMsg  # noqa: E402
from ros_client import RosClient  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image  # noqa: E402

from drdmp_core import (  # noqa: E402
    ScoreRequest,
    depth_from_16uc1,
    load_vision_params,
    vision_reward,
)
from drdmp_core.sim import Cloth, PinholeCamera, load_camera_params, load_cloth_params  # noqa: E402
from drdmp_ros._images import array_to_image, camera_info_from_K  # noqa: E402
from drdmp_ros._msgs import ns_to_stamp  # noqa: E402
from drdmp_ros._qos import RELIABLE as QOS  # noqa: E402
from drdmp_ros._wire import msg_to_reward_terms, score_request_to_msg  # noqa: E402

pytestmark = pytest.mark.ros

DEADLINE = 60.0  # s, generous: discovery plus a loaded 2-core machine
T0 = 1_700_000_000 * 10**9  # image stamps (ns); the node only compares stamps


# ------------------------------------------------------------------------------ scenes
def folded_cloth(yaw: float = 0.0):
    """A flat cloth folded in half along its length: two layers, 0.5 x 0.35 m (the reference)."""
    cp = load_cloth_params()
    cloth = Cloth.flat(cp)
    x = cloth.x.copy()
    top = x[:, 1] > 1e-9
    x[top, 1] *= -1.0
    x[top, 2] += cp.thickness
    x[:, 1] += cp.length / 4
    c, s = math.cos(yaw), math.sin(yaw)
    x[:, :2] = x[:, :2] @ np.array([[c, s], [-s, c]])
    return x, cloth.triangles


def crumpled_cloth(seed: int):
    """The flat cloth pushed together to 60 % with random bumps up to a few cm: a crumpled heap."""
    rng = np.random.default_rng(seed)
    cloth = Cloth.flat(load_cloth_params(), yaw=0.3)
    x = cloth.x.copy()
    x[:, :2] = 0.6 * x[:, :2] + rng.normal(0.0, 0.01, (len(x), 2))
    for _ in range(10):
        c, s = rng.uniform(-0.15, 0.15, 2), rng.uniform(0.03, 0.06)
        r2 = ((x[:, :2] - c) ** 2).sum(axis=1)
        x[:, 2] += rng.uniform(0.01, 0.04) * np.exp(-r2 / (2 * s * s))
    return x, cloth.triangles


@pytest.fixture(scope="module")
def camera():
    return PinholeCamera(load_camera_params())


def render(camera, mesh, seed):
    """rgb uint8 (H, W, 3), depth float32 (H, W) metres, with Kinect-like noise."""
    return camera.render(*mesh, rng=np.random.default_rng(seed), noise=True)


# ------------------------------------------------------------------------------ processes
class NodeProcess:
    """``python -m drdmp_ros.nodes.vision_reward`` with its output collected line by line."""

    def __init__(self, *ros_params: str):
        args = ["--ros-args", *[a for p in ros_params for a in ("-p", p)]] if ros_params else []
        env = dict(ros_environment(), PYTHONUNBUFFERED="1", RCUTILS_LOGGING_BUFFERED_STREAM="0")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "drdmp_ros.nodes.vision_reward", *args], env=env,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line)

    @property
    def output(self) -> str:
        return "".join(self.lines)

    def stop(self, sig=signal.SIGINT, timeout: float = 30.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._reader.join(timeout=10)
        return self.proc.returncode


class Client(RosClient):
    """The test's rclpy node: publishers matching the node's QoS, and the reward subscriber."""

    name = "vision_reward_test_client"

    def setup(self, n):
        self.color = n.create_publisher(Image, "/camera/color/image_raw", QOS)
        self.depth = n.create_publisher(Image, "/camera/depth/image_raw", QOS)
        self.info = n.create_publisher(CameraInfo, "/camera/color/camera_info", QOS)
        self.request_pub = n.create_publisher(ScoreRequestMsg, "/learner/score_request", QOS)
        self.rewards: list[dict] = []  # each as the record's JSON object
        n.create_subscription(RewardTermsMsg, "/vision_reward/reward", lambda m: self.rewards
                              .append(json.loads(msg_to_reward_terms(m).to_json())), QOS)

    def spin_until(self, condition, what: str, timeout: float = DEADLINE, node=None):
        # (an AssertionError on a timeout, as RosClient's: its ``call`` resends on one)
        super().spin_until(condition, what, timeout, node)

    def wait_connected(self, node):
        pubs = (self.color, self.depth, self.info, self.request_pub)
        self.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs)
                        and self.node.count_publishers("/vision_reward/reward") > 0,
                        "the node's subscriptions and reward publisher", node=node)

    def publish_pair(self, rgb, depth, stamp_ns, color_enc="rgb8", depth_enc="32FC1"):
        self.color.publish(array_to_image(rgb, color_enc, stamp=stamp_ns, frame_id="cam"))
        self.depth.publish(array_to_image(depth, depth_enc, stamp=stamp_ns, frame_id="cam"))

    def publish_info(self, camera, width=None, height=None):
        self.info.publish(camera_info_from_K(camera.K, width or camera.width,
                                             height or camera.height, "cam"))

    @staticmethod
    def score_msg(rollout_id: str, after_ns: int, **fields) -> ScoreRequestMsg:
        """A score request (``fields``: message fields set to other values)."""
        msg = score_request_to_msg(ScoreRequest(rollout_id=rollout_id, after_ns=after_ns))
        for name, value in fields.items():
            setattr(msg, name, value)
        return msg

    def request(self, rollout_id: str, after_ns: int, **fields):
        """Publish a score request (see :meth:`score_msg`)."""
        self.request_pub.publish(self.score_msg(rollout_id, after_ns, **fields))

    def reward(self, rollout_id: str, node, count: int = 1) -> dict:
        """Wait for the ``count``-th reward of ``rollout_id``; return it."""
        mine = lambda: [r for r in self.rewards if r["rollout_id"] == rollout_id]  # noqa: E731
        self.spin_until(lambda: len(mine()) >= count, f"the reward of {rollout_id}", node=node)
        return mine()[count - 1]


@pytest.fixture
def client():
    c = Client()
    yield c
    c.close()


def assert_terms(reward: dict, expected, stamp_ns: int):
    assert reward["valid"] is expected.valid and reward["message"] == expected.message
    for key in ("R_color", "R_depth", "a", "b", "ratio"):
        assert reward[key] == getattr(expected, key), key  # JSON floats round-trip exactly
    t = ns_to_stamp(stamp_ns)
    assert reward["image_stamp"] == {"sec": t.sec, "nanosec": t.nanosec}


# ------------------------------------------------------------------------------ tests
def test_node_scores_rendered_pairs_like_drdmp_core(camera, client):
    params = load_vision_params()
    K = camera.K
    folded_rgb, folded_depth = render(camera, folded_cloth(), seed=1)
    heap_rgb, heap_depth = render(camera, crumpled_cloth(seed=2), seed=2)
    heap_mm = np.rint(heap_depth * 1000.0).astype(np.uint16)
    turned_rgb, turned_depth = render(camera, folded_cloth(yaw=0.6), seed=3)
    expected = {
        "folded": vision_reward(folded_rgb, folded_depth, K, params),
        "heap": vision_reward(heap_rgb, depth_from_16uc1(heap_mm), K, params),
        "turned": vision_reward(turned_rgb, turned_depth, K, params),
    }
    assert all(r.valid for r in expected.values()), expected
    t1, t2, t3 = T0, T0 + 2 * 10**9, T0 + 4 * 10**9

    node = NodeProcess()
    try:
        client.wait_connected(node)
        # pair and request before the CameraInfo: the node waits for it, then scores
        client.publish_pair(folded_rgb, folded_depth, t1)
        client.request("r-folded", t1 - 10**8)  # the first pair stamped at or after: t1
        client.publish_info(camera)
        folded = client.reward("r-folded", node)
        client.publish_pair(heap_rgb, heap_mm, t2, depth_enc="16UC1")
        client.request("r-heap", t2)  # stamped exactly at t2
        heap = client.reward("r-heap", node)
        assert_terms(folded, expected["folded"], t1)
        assert_terms(heap, expected["heap"], t2)
        # a flat, well-shaped garment beats the crumpled one on both terms
        assert folded["R_color"] < heap["R_color"] and folded["R_depth"] < heap["R_depth"]
        assert folded["R_color"] + folded["R_depth"] < 0.5 * (heap["R_color"] + heap["R_depth"])
        # a request for a pair not there yet waits; bgr8 colour is converted to RGB
        client.request("r-turned", t3)
        client.publish_pair(turned_rgb, turned_depth, t3, color_enc="bgr8")
        assert_terms(client.reward("r-turned", node), expected["turned"], t3)
        # a repeated request re-publishes the cached result
        client.request("r-folded", t1 - 10**8)  # (the same request: same 'after')
        assert client.reward("r-folded", node, count=2) == folded
    finally:
        code = node.stop(signal.SIGINT)
    out = node.output
    assert code == 0, out
    assert out.count("scored r-folded:") == 1, out
    assert "re-publishing the cached result of r-folded" in out
    assert "stopping on SIGINT" in out
    for line in out.splitlines():
        if "scored " in line:
            print(line)  # the node's own timing of each scored pair (pytest -s shows it)


def test_malformed_input_is_rejected_and_the_node_keeps_running(camera, client):
    rgb, depth = render(camera, folded_cloth(), seed=4)
    good = vision_reward(rgb, depth, camera.K, load_vision_params())
    small_rgb, small_depth = rgb[::2, ::2].copy(), depth[::2, ::2].copy()
    node = NodeProcess("request_timeout:=5.0")
    try:
        client.wait_connected(node)
        client.publish_info(camera)
        # colour encoding the node does not score
        client.color.publish(array_to_image(rgb[..., 0].copy(), "mono8", stamp=T0 + 1))
        # colour and depth of different sizes at the same stamp
        client.color.publish(array_to_image(rgb, "rgb8", stamp=T0 + 2))
        client.depth.publish(array_to_image(small_depth, "32FC1", stamp=T0 + 2))
        # a pair of the wrong size for the CameraInfo
        client.publish_pair(small_rgb, small_depth, T0 + 10**9)
        # truncated data
        short = array_to_image(rgb, "rgb8", stamp=T0 + 2 * 10**9)
        short.data = short.data[: len(short.data) - 100]
        client.color.publish(short)
        # malformed requests
        client.request("y", T0, after=Time(sec=1, nanosec=2 * 10**9))
        client.request("z", T0, request_digest="0" * 64)
        reasons = ["encoding 'mono8'", "differ in size", "differs from the CameraInfo's 320x240",
                   "ns: data: expected height * step",
                   "score request for 'y': score_request.after.nanosec: expected an integer in "
                   "[0, 1e9), got 2000000000",
                   "score request for 'z': score_request.request_digest: 000000000000... is "
                   "not the sha256 of the request's content"]
        client.spin_until(lambda: all(r in node.output for r in reasons),
                          "a logged reason for each malformed input", node=node)
        assert node.output.count("rejected (") >= len(reasons)
        # still answering
        t_ok = T0 + 3 * 10**9
        client.publish_pair(rgb, depth, t_ok)
        client.request("ok", t_ok)
        assert_terms(client.reward("ok", node), good, t_ok)
        # no garment in view: a valid pair, scored invalid; the VisionWarning goes to the ROS log
        empty_rgb, empty_depth = camera.render(np.zeros((0, 3)), np.zeros((0, 3), int))
        t_empty = T0 + 4 * 10**9
        client.publish_pair(empty_rgb, empty_depth, t_empty)
        client.request("empty", t_empty)
        empty = client.reward("empty", node)
        assert empty["valid"] is False and empty["message"].startswith("no garment in view")
        assert empty["R_color"] == empty["R_depth"] == load_vision_params().penalty_max
        assert empty["a"] is None and empty["ratio"] is None
        client.spin_until(lambda: "empty: VisionWarning: no garment" in node.output,
                          "the VisionWarning in the ROS log", node=node)
        assert empty["status"] == "scored"  # a real outcome: the learner records it
        # a request no pair ever arrives for is answered "timeout" (no reward terms, the learner
        # executes the rollout again) after request_timeout, naming the request's 'after'
        client.request("never", T0 + 100 * 10**9)
        late = client.reward("never", node)
        assert late["status"] == "timeout" and late["valid"] is False
        assert late["message"].startswith("no image pair after")
        assert late["R_color"] is None and late["R_depth"] is None
        assert late["a"] is None and late["image_stamp"] is None
        t_far = ns_to_stamp(T0 + 100 * 10**9)
        assert late["after"] == {"sec": t_far.sec, "nanosec": t_far.nanosec}
        # the same rollout asked again with another 'after' (executed again) replaces the
        # pending request at once: it is scored on the pair after its own 'after'
        client.request("again", T0 + 200 * 10**9)
        t_again = T0 + 5 * 10**9
        client.publish_pair(rgb, depth, t_again)
        client.request("again", t_again - 1)
        again = client.reward("again", node)
        assert again["status"] == "scored" and again["valid"] is True
        assert_terms(again, good, t_again)
        assert node.proc.poll() is None, node.output
    finally:
        code = node.stop(signal.SIGINT)
    assert code == 0, node.output
    out = node.output
    assert "Traceback" not in out and "unexpected" not in out, out
    assert "warnings.warn" not in out and "vision reward rejected" not in out, out  # no spam
