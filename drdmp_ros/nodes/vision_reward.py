"""vision_reward node: scores the colour + depth image pair after each rollout (Eqs. 29-30).

``python -m drdmp_ros.nodes.vision_reward [--ros-args -p name:=value ...]``. Colour (rgb8, bgr8,
bgra8 (Azure Kinect), rgba8) and depth (32FC1 m, 16UC1 mm) images are paired by stamp (within
``sync_slop`` s, the last ``buffer_size`` pairs kept); other encodings are refused with the
reason. A request on ``learner/score_request`` takes the first pair stamped at or after
``after + settle_delay``, waiting for it and a CameraInfo up to ``request_timeout`` s, and is
answered on ``~/reward`` (drdmp_interfaces/msg/ScoreRequest in, RewardTerms out;
docs/ros_stack.md) with drdmp_core's vision_reward, after the
pair was undistorted with the CameraInfo's distortion (``plumb_bob`` or ``rational_polynomial``,
:class:`drdmp_ros._images.CameraModel`) onto the same K, the ideal pinhole camera the reward
projects with; a CameraInfo with another model and non-zero coefficients is refused with the
reason.

What is taken and kept (issue 14):

- a request takes only a pair stamped within its window, ``after + settle_delay`` to
  ``max_image_delay`` s later; a pair stamped more than ``max_clock_skew`` s ahead of the node's
  ROS clock is refused with the reason when it arrives (or, received before the clock was
  known, when it is), so a future-stamped (latched) pair cannot answer every later request;
- results are cached by the request's ``session`` and the sha256 of its content (a repeat is
  re-published; another session's request, or one with another ``after``, is scored for
  itself), and every answer names them (``session``, ``request_sha256``); a rollout asked again
  with another ``after`` replaces its pending request (per session and rollout id);
- a flood is bounded in what it can displace: at most ``max_pending`` requests wait (beyond,
  the oldest is dropped, counted, with one warning per second; the learner asks again after
  its ``retry_period``, so a flood holds a request only while it lasts); a pair is scored
  once however many requests take it (a request costs a lookup, not a vision reward); images
  stamped more than ``max_image_age`` s behind the clock when they arrive (a replay, a
  backlog; 0 = no limit, the stack files set 60) are refused before they enter a buffer; both
  buffers (pairs, unpaired images) drop their oldest stamps first. Well-formed pairs from
  another publisher stamped at the current time cannot be told from the camera's:
  ``buffer_size`` of them displace an older pair. ScoreRollout calls (``~/score_rollout``)
  join the same queue; at most ``8 x max_pending`` calls wait at once (more are answered
  ``success: false``, ``busy: ...``), a call already scored is answered from the cache.

A request without images (none
within ``request_timeout``, or ROS time jumped back: a restarted simulator, whose clock starts
behind the request) is answered with ``status: "timeout"`` and no reward terms, and not cached:
the learner executes that rollout again. Bad input is logged, counted in ``rejected`` and
dropped; the node keeps running.
"""

from __future__ import annotations

import bisect
import logging
import math
import sys
import time
import warnings
from collections import OrderedDict

from drdmp_interfaces.msg import RewardTerms as RewardTermsMsg
from drdmp_interfaces.msg import ScoreRequest as ScoreRequestMsg
from drdmp_interfaces.srv import ScoreRollout
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType, JumpThreshold
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import CameraInfo, Image

from drdmp_core import (
    RewardTerms,
    depth_from_16uc1,
    load_vision_params,
    vision_reward,
)
from drdmp_ros import _images as im
from drdmp_ros._msgs import stamp_to_ns
from drdmp_ros._qos import RELIABLE, image_qos
from drdmp_ros._wire import msg_to_score_request, reward_terms_to_msg
from drdmp_ros.nodes._params import param_reader
from drdmp_ros.nodes._run import guarded, spin_node

NODE_NAME = "vision_reward"
# relative names, resolved under the node's namespace (docs/ros_stack.md, "Names")
REQUEST_TOPIC = "learner/score_request"
REWARD_TOPIC = "~/reward"
SCORE_SERVICE = "~/score_rollout"
CACHE_SIZE = 100
CALLS_PER_PENDING = 8  # ScoreRollout calls that may wait, per request of max_pending


class VisionRewardNode(Node):
    """Pairs colour and depth images by stamp and answers score requests (module docstring)."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        param = param_reader(self)
        color = param("color_topic", "camera/color/image_raw",
                      "colour image (rgb8, bgr8, bgra8 or rgba8)")
        depth = param("depth_topic", "camera/depth/image_raw", "depth image (32FC1 or 16UC1)")
        info = param("camera_info_topic", "camera/color/camera_info", "CameraInfo of the images")
        self.slop_ns = round(1e9 * param("sync_slop", 0.02, "max colour/depth stamp gap (s)"))
        self.buffer_size = param("buffer_size", 30, "image pairs (and unpaired images) kept")
        self.settle_ns = round(1e9 * param("settle_delay", 0.0, "s after 'after' to skip"))
        config = param("vision_config", "", "vision reward YAML ('' = drdmp_core's default)")
        self.timeout = param("request_timeout", 120.0, "s a request waits for an image pair")
        self.delay_ns = round(1e9 * param("max_image_delay", 60.0, "s after 'after' + "
                                          "settle_delay within which a pair answers a request"))
        self.skew_ns = round(1e9 * param("max_clock_skew", 60.0, "s an image may be stamped "
                                         "ahead of the node's ROS clock"))
        self.age_ns = round(1e9 * param("max_image_age", 0.0, "s an image may be stamped "
                                        "behind the node's ROS clock when it arrives (0 = any; "
                                        "a camera's images arrive within a fraction of a s)"))
        self.max_pending = param("max_pending", 32, "score requests waiting at most (more are "
                                 "dropped, counted)")
        qos = image_qos(param("image_reliability", "reliable", "reliable | best_effort"),
                        param("image_durability", "volatile", "volatile | transient_local "
                              "(gets the last pair of a transient-local publisher on start)"))
        checks = {"sync_slop": self.slop_ns >= 0, "settle_delay": self.settle_ns >= 0,
                  "buffer_size": self.buffer_size >= 1, "request_timeout": self.timeout > 0,
                  "max_image_delay": self.delay_ns > 0, "max_clock_skew": self.skew_ns > 0,
                  "max_image_age": self.age_ns >= 0,
                  "max_pending": self.max_pending >= 1}
        for name in (n for n, ok in checks.items() if not ok):
            raise ValueError(f"{name}: expected > 0 (>= 0 for the delays), got "
                             f"{self.get_parameter(name).value}")
        self.params = load_vision_params(config or None)
        self.rejected = 0
        self.K = self.info_size = None
        self.camera: im.CameraModel | None = None  # K, distortion, size of the last CameraInfo
        self.unpaired = {"colour": [], "depth": []}  # [(stamp_ns, array)]
        self.pairs: list = []  # sorted by stamp: (stamp_ns, rgb (H, W, 3), depth_m (H, W))
        # (session, request sha256) -> (request, from_ns, deadline, attempt)
        self.pending: OrderedDict[tuple[str, str], tuple] = OrderedDict()
        self.cache: OrderedDict[tuple[str, str], RewardTermsMsg] = OrderedDict()
        # (session, request sha256) -> futures of ScoreRollout calls waiting for its answer
        self.waiting: dict[tuple[str, str], list[Future]] = {}
        self.scores: OrderedDict[int, object] = OrderedDict()  # pair stamp -> its reward
        self.dropped = 0
        self._dropped_told = (0.0, 0)  # (when, how many) the last flood warning
        self.pub = self.create_publisher(RewardTermsMsg, REWARD_TOPIC, RELIABLE)
        self.errors = 0
        g = self._guard
        for kind, topic in (("colour", color), ("depth", depth)):
            cb = g(lambda m, kind=kind: self._on_image(kind, m), kind)
            self.create_subscription(Image, topic, cb, qos)
        self.create_subscription(CameraInfo, info, g(self._on_info, "CameraInfo"), qos)
        self.create_subscription(ScoreRequestMsg, REQUEST_TOPIC, g(self._on_request, "request"),
                                 RELIABLE)
        # a call waits (a coroutine) for its pair; while it waits it holds its callback group,
        # so it needs a group of its own, reentrant so that other calls are taken meanwhile (one
        # thread: no callbacks run at the same time)
        # (the history holds the answers of every call that may wait: with the services'
        # default depth 10, answers completed together beyond 10 were lost)
        self.create_service(ScoreRollout, SCORE_SERVICE, self._on_score_call,
                            qos_profile=QoSProfile(depth=CALLS_PER_PENDING * self.max_pending,
                                                   reliability=ReliabilityPolicy.RELIABLE),
                            callback_group=ReentrantCallbackGroup())
        steady = Clock(clock_type=ClockType.STEADY_TIME)  # request timeouts, even with sim time
        self.create_timer(0.2, g(self._serve, "timer"), clock=steady)
        # ROS time going back (a restarted simulator starts its clock anew): the buffered images
        # belong to the old timeline and would pass as "after" any new request
        back = JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1_000_000),
                             on_clock_change=False)
        self._jump_handle = self.get_clock().create_jump_callback(
            back, post_callback=g(self._on_time_jump, "time jump"))
        vlog = logging.getLogger(vision_reward.__module__)  # VisionWarning goes to the ROS log
        vlog.addHandler(logging.NullHandler())  # (see _score): drop its logging duplicate
        vlog.propagate = False
        name = self.resolve_topic_name
        self.get_logger().info(f"vision_reward ready: pairing {name(color)} + {name(depth)}, K "
                               f"from {name(info)}")

    def _guard(self, fn, what: str):
        return guarded(self, "errors", f"{what} callback")(fn)

    def close(self) -> None:
        """Called by spin_node before the node is destroyed."""
        self.get_logger().info(f"{len(self.cache)} results cached, {self.rejected} rejected, "
                               f"{self.dropped} requests dropped, {self.errors} callback errors")

    def _on_time_jump(self, jump) -> None:
        dropped = len(self.pairs) + sum(len(v) for v in self.unpaired.values())
        self.pairs.clear()
        self.scores.clear()
        for v in self.unpaired.values():
            v.clear()
        self.get_logger().warning(
            f"ROS time jumped back by {-jump.delta.nanoseconds / 1e9:.3f} s (a restarted "
            f"simulator?): dropped {dropped} buffered images of the old timeline")
        for key, (req, _, _, attempt) in list(self.pending.items()):  # the old timeline's
            del self.pending[key]
            self._time_out(req, key, attempt, "ROS time jumped back: the images of this rollout "
                           "will not come")

    def _reject(self, reason: str) -> None:
        self.rejected += 1
        self.get_logger().warning(f"rejected ({self.rejected} so far): {reason}")

    def _on_image(self, kind: str, msg: Image) -> None:
        ok = im.COLOR_ENCODINGS if kind == "colour" else im.DEPTH_ENCODINGS
        stamp = stamp_to_ns(msg.header.stamp)
        try:
            if msg.encoding not in ok:
                raise ValueError(f"encoding {msg.encoding!r}, expected one of {ok}")
            arr, enc = im.image_to_array(msg)  # ValueError on malformed sizes or data
        except ValueError as exc:
            self._reject(f"{kind} image at {stamp} ns: {exc}")
            return
        if (why := self._ahead(stamp) or self._stale(stamp)) is not None:
            self._reject(f"{kind} image at {stamp} ns: {why}")
            return
        other = self.unpaired["depth" if kind == "colour" else "colour"]
        near = [i for i, e in enumerate(other) if abs(e[0] - stamp) <= self.slop_ns]
        arr = depth_from_16uc1(arr) if enc == "16UC1" else arr
        if not near:  # kept by stamp: the oldest go first, whenever they came
            kept = self.unpaired[kind]
            bisect.insort(kept, (stamp, arr), key=lambda e: e[0])
            del kept[: -self.buffer_size]
            return
        match = other.pop(min(near, key=lambda i: abs(other[i][0] - stamp)))  # the closest
        t, rgb, dep = (stamp, arr, match[1]) if kind == "colour" else (*match, arr)
        if rgb.shape[:2] != dep.shape:
            self._reject(f"image pair at {t} ns: colour {rgb.shape[1]}x{rgb.shape[0]} and depth "
                         f"{dep.shape[1]}x{dep.shape[0]} differ in size")
        elif self._fits_info((t, rgb, dep)):
            bisect.insort(self.pairs, (t, rgb, dep), key=lambda p: p[0])
            del self.pairs[: -self.buffer_size]
            self._serve()

    def _ahead(self, stamp: int) -> str | None:
        """Why an image stamped ``stamp`` is refused (too far ahead of the clock), or None
        (also while the ROS clock is unknown: sim time before the first /clock)."""
        now = self.get_clock().now().nanoseconds
        if now <= 0 or stamp - now <= self.skew_ns:
            return None
        return (f"stamped {(stamp - now) / 1e9:.3f} s ahead of the node's clock ({now} ns; "
                f"max_clock_skew {self.skew_ns / 1e9:g} s)")

    def _stale(self, stamp: int) -> str | None:
        """Why an image arriving now stamped ``stamp`` is refused as stale (``max_image_age``:
        a replay, another camera's backlog), or None (also while the clock is unknown)."""
        now = self.get_clock().now().nanoseconds
        if not self.age_ns or now <= 0 or now - stamp <= self.age_ns:
            return None
        return (f"stamped {(now - stamp) / 1e9:.3f} s behind the node's clock ({now} ns; "
                f"max_image_age {self.age_ns / 1e9:g} s)")

    def _fits_info(self, pair) -> bool:
        """Whether a pair has the CameraInfo's size (True while no CameraInfo has arrived)."""
        (h, w), size = pair[1].shape[:2], self.info_size
        if size is None or (h, w) == size:
            return True
        self._reject(f"image pair at {pair[0]} ns: size {w}x{h} differs from the CameraInfo's "
                     f"{size[1]}x{size[0]}")
        return False

    def _on_info(self, msg: CameraInfo) -> None:
        try:
            camera = im.CameraModel.from_camera_info(msg)
        except ValueError as exc:
            self._reject(f"CameraInfo: {exc}")
            return
        if self.K is None:
            dist = (f"{camera.model} D = {camera.D.tolist()} (images undistorted)"
                    if camera.distorted else "no distortion")
            self.get_logger().info(f"CameraInfo {msg.width}x{msg.height}, K = "
                                   f"{camera.K.tolist()}, {dist}")
        elif self.camera is None or not (camera.K == self.K).all() or \
                camera.D.tolist() != self.camera.D.tolist():
            self.scores.clear()  # scored with the old camera
        self.camera, self.K = camera, camera.K
        self.info_size = (camera.height, camera.width)
        self.pairs = [p for p in self.pairs if self._fits_info(p)]
        self._serve()

    def _on_request(self, msg: ScoreRequestMsg) -> None:
        try:
            self._take(msg)
        except ValueError as exc:
            self._reject(f"score request for {msg.rollout_id[:80]!r}: {exc}")

    async def _on_score_call(self, request, response):
        """ScoreRollout: the request is taken as one on the topic (same cache, queue, bounds);
        the answer is the RewardTerms published for it. Refused or dropped: success false."""
        try:
            answer = Future()
            cached = self._take(request.request, answer)
            terms = cached if cached is not None else await answer
        except ValueError as exc:  # malformed: refused, as on the topic
            self._reject(f"ScoreRollout call for {request.request.rollout_id[:80]!r}: {exc}")
            response.success, response.message = False, f"refused: {exc}"
            return response
        except Exception as exc:  # (guarded cannot wrap a coroutine) never leave it unanswered
            self.errors += 1
            self.get_logger().error(f"ScoreRollout callback: unexpected {type(exc).__name__}: "
                                    f"{exc}")
            response.success, response.message = False, f"unexpected {type(exc).__name__}"
            return response
        if isinstance(terms, str):  # dropped before an answer: why
            response.success, response.message = False, terms
        else:
            response.success, response.terms = True, terms
        return response

    def _take(self, msg: ScoreRequestMsg, answer: Future | None = None):
        """Queue a score request (topic or service); ValueError if it does not convert.

        Returns the cached answer for a service call (``answer`` given) of a request already
        scored, else None; a topic request already scored is answered again on ``~/reward``.
        ``answer`` gets the RewardTerms message published for the request, or the reason
        (str) it was dropped.
        """
        req = msg_to_score_request(msg)
        key = (req.session, req.sha256)  # what was asked, by whom
        if key in self.cache:
            if answer is not None:
                return self.cache[key]
            self.get_logger().info(f"re-publishing the cached result of {req.rollout_id}")
            self.pub.publish(self.cache[key])
            return None
        if answer is not None:
            calls = sum(len(v) for v in self.waiting.values())
            if calls >= CALLS_PER_PENDING * self.max_pending:  # a flood of calls: refused
                why = (f"busy: {calls} ScoreRollout calls wait (at most {CALLS_PER_PENDING} x "
                       f"max_pending {self.max_pending})")
                self.get_logger().warning(why, throttle_duration_sec=1.0)
                answer.set_result(why)
                return None
            self.waiting.setdefault(key, []).append(answer)
        if key in self.pending:
            return None
        # the same rollout executed again (another 'after'): the latest request wins
        for k, (other, *_) in list(self.pending.items()):
            if (other.session, other.rollout_id) == (req.session, req.rollout_id):
                del self.pending[k]
                self._answer_calls(k, f"replaced by a later request for {req.rollout_id} "
                                      f"(another 'after')")
        while len(self.pending) >= self.max_pending:  # the oldest go: a flood holds a request
            k, (oldest, *_) = self.pending.popitem(last=False)  # only while it lasts
            self._drop(oldest)
            self._answer_calls(k, f"dropped: more than max_pending {self.max_pending} "
                                  f"requests waited")
        self.pending[key] = (req, req.after_ns + self.settle_ns, time.monotonic() + self.timeout,
                             int(msg.attempt))
        self._serve()
        return None

    def _answer_calls(self, key, answer) -> None:
        """The ScoreRollout calls waiting for ``key`` get ``answer``: the RewardTerms message
        published for it, or why there is none (str)."""
        for fut in self.waiting.pop(key, ()):
            if not fut.done():
                fut.set_result(answer)

    def _drop(self, req) -> None:
        """The oldest request waiting when ``max_pending`` wait: dropped (not answered; the
        learner asks again after its retry_period), counted, told at most once a second."""
        self.dropped += 1
        when, told = self._dropped_told
        if time.monotonic() - when >= 1.0:
            self.get_logger().warning(
                f"dropped {self.dropped - told} waiting score request(s) (the last for "
                f"{req.rollout_id[:40]!r}; {self.dropped} so far): more than max_pending "
                f"{self.max_pending} came")
            self._dropped_told = (time.monotonic(), self.dropped)

    def _prune(self) -> None:
        """Drop buffered pairs stamped too far ahead of the clock (received while the clock
        was unknown, or a clock that jumped back less than the jump callback notices)."""
        keep = []
        for p in self.pairs:
            if (why := self._ahead(p[0])) is None:
                keep.append(p)
            else:
                self._reject(f"image pair at {p[0]} ns: {why}")
        self.pairs = keep

    def _serve(self) -> None:
        """Answer every pending request that has its image pair (or has timed out)."""
        if self.pending and self.pairs and self._ahead(self.pairs[-1][0]) is not None:
            self._prune()
        for key, (req, t, deadline, attempt) in list(self.pending.items()):
            i = bisect.bisect_left(self.pairs, t, key=lambda p: p[0])
            if self.K is not None and i < len(self.pairs) and \
                    self.pairs[i][0] - t <= self.delay_ns:
                del self.pending[key]
                self._score(req, key, self.pairs[i], attempt)
            elif time.monotonic() > deadline:
                del self.pending[key]
                why = "no CameraInfo" if self.K is None else "no image pair"
                after = req.after_ns
                self._time_out(req, key, attempt,
                               f"{why} after {after // 10**9}.{after % 10**9:09d} s + "
                               f"settle_delay {self.settle_ns / 1e9} s (within max_image_delay "
                               f"{self.delay_ns / 1e9:g} s) within request_timeout "
                               f"{self.timeout} s")

    def _time_out(self, req, key, attempt: int, why: str) -> None:
        """Answer the request with ``status: "timeout"`` (its ``after`` echoed)."""
        self.get_logger().warning(f"{req.rollout_id}: {why}")
        nan = math.nan
        self._publish(RewardTerms(rollout_id=req.rollout_id, status="timeout", R_color=nan,
                                  R_depth=nan, a=nan, b=nan, ratio=nan, valid=False,
                                  message=why, after_ns=req.after_ns, session=key[0],
                                  request_sha256=key[1]), attempt)

    def _score(self, req, key, pair, attempt: int) -> None:
        t, rgb, dep = pair
        rid = req.rollout_id
        t0 = time.perf_counter()
        r = self.scores.get(t)
        if r is None:  # each pair is scored once, however many requests take it
            rgb, dep = self.camera.undistort(rgb, dep)  # onto K: the reward's pinhole camera
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                r = vision_reward(rgb, dep, self.K, self.params)
            for w in caught:
                self.get_logger().warning(f"{rid}: {w.category.__name__}: {w.message}")
            self.scores[t] = r
            while len(self.scores) > 2 * self.buffer_size:
                self.scores.popitem(last=False)
        ms = 1e3 * (time.perf_counter() - t0)
        terms = RewardTerms(rollout_id=rid, status="scored", R_color=r.R_color,
                            R_depth=r.R_depth, a=r.a, b=r.b, ratio=r.ratio, valid=r.valid,
                            message=r.message, image_ns=t, session=key[0],
                            request_sha256=key[1])
        self.cache[key] = self._publish(terms, attempt)
        while len(self.cache) > CACHE_SIZE:
            self.cache.popitem(last=False)
        self.get_logger().info(f"scored {rid}: R_color={r.R_color:.6g} R_depth={r.R_depth:.6g} "
                               f"a={r.a:.4g} b={r.b:.4g} valid={r.valid} (image {t} ns, "
                               f"{ms:.1f} ms)")

    def _publish(self, terms: RewardTerms, attempt: int) -> RewardTermsMsg:
        """Publish the reward terms (``attempt``: the score request's, echoed); return the
        message."""
        msg = reward_terms_to_msg(terms, attempt)
        self.pub.publish(msg)
        self._answer_calls((terms.session, terms.request_sha256), msg)
        return msg


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM; 0 on a clean stop, 2 on bad parameters or options."""
    return spin_node(NODE_NAME, VisionRewardNode, args)


if __name__ == "__main__":
    sys.exit(main())
