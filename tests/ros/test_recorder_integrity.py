"""The recorder, the learner and the replayer as separate processes over real DDS, on real
files (issue 14, items 4, 5 and 7).

- The learner does not outrun the recorder: with ``wait_for_recorder`` a rollout counts only
  once the recorder has acknowledged its outcome. A SIGSTOPped recorder holds the learner (no
  rollout recorded meanwhile), a SIGKILLed one too until it is restarted; the restarted one
  appends a file to the same bag (before: it exited on "already exists"). Afterwards the bag
  holds every rollout: ``learn --from-bag`` replays every update exactly and ``bag info`` is
  clean. This test plays the executor and the vision node (tests/ros/test_learner_inputs.py's
  FakeStack, answering at once).
- Messages that arrive before the first /clock are stamped with the clock once it is known
  (before: log time 0, ``Start: Jan 01 1970``).
- A full disk (``RLIMIT_FSIZE`` set on the running recorder with prlimit: EFBIG, errno 27,
  stands for ENOSPC, errno 28: both are the OSError of a write that cannot go to disk) stops
  the recorder with one line, exit code 1, and a bag readable up to its last complete chunk.
- ``drdmp bag play`` does not publish the messages of a damaged chunk and names it.
"""

from __future__ import annotations

import json
import re
import resource
import signal
import time

import numpy as np
import pytest
from bag_processes import finish, start_module
from ros_client import DEADLINE, RosClient
from stack_processes import NodeProcess
from std_msgs.msg import String
from test_learner_inputs import NT, FakeStack

from drdmp_core import RewardTerms, RolloutResult
from drdmp_ros._wire import result_to_msg, reward_terms_to_msg
from drdmp_ros.bag import BagReader, BagWriter, bag_info

pytestmark = [pytest.mark.ros, pytest.mark.slow]

K, UPDATES = 3, 2


class AnsweringStack(FakeStack):
    """The executor and the vision node, answering every request at once with rewards that
    depend only on the rollout id (so any run of the same session gets the same ones)."""

    name = "recorder_integrity_test"

    def setup(self, n):
        super().setup(n)
        self.answered = set()
        n.create_timer(0.05, self._answer)

    @staticmethod
    def acc(rid: str) -> np.ndarray:
        seed = int(rid[1:5]) * 100 + int(rid[-2:])
        return np.random.default_rng(seed).uniform(0.0, 2e-3, NT)

    def _answer(self):
        for req in self.requests[-1:]:
            key = ("result", req.rollout_id, req.attempt)
            if key not in self.answered:
                self.answered.add(key)
                self.result.publish(result_to_msg(RolloutResult(
                    rollout_id=req.rollout_id, attempt=req.attempt, status="done",
                    acc_t=self.acc(req.rollout_id), time_scale=1.0, dt=4.0 / 99,
                    total_ns=4 * 10**9, ik_residual=1e-8, start_ns=3 * 10**9,
                    end_ns=7 * 10**9, joint_states=NT, final_error=1e-3,
                    session=req.session, request_sha256=req.sha256)))
        for sr in self.score_requests[-1:]:
            key = ("score", sr.rollout_id, sr.after_ns)
            if key not in self.answered:
                self.answered.add(key)
                self.reward.publish(reward_terms_to_msg(RewardTerms(
                    rollout_id=sr.rollout_id, status="scored", R_color=0.25, R_depth=0.125,
                    a=0.5, b=0.3, ratio=1.2, valid=True, message="",
                    image_ns=8 * 10**9, session=sr.session,
                    request_sha256=sr.sha256), self.score_attempts[-1]))

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)


def recorded(learner: NodeProcess) -> int:
    return learner.count(r"e\d{4}-k\d{2}: return ")


def test_the_learner_does_not_outrun_a_stalled_or_killed_recorder(tmp_path):
    from drdmp_ros._offline import learn_from_bag

    bag, session = tmp_path / "bag", tmp_path / "session"
    no_clock = {"use_sim_time": False}  # no simulator here: wall-clock time
    recorder = NodeProcess("recorder", {"output": str(bag), **no_clock}, cwd=tmp_path)
    learner = NodeProcess("learner", {
        "checkpoint_dir": str(session), "rollouts": K, "updates": UPDATES, "autostart": True,
        "exit_when_done": True, "wait_scene_ready": False, "retry_period": 2.0,
        "min_progress_subscribers": 1, "wait_for_recorder": True, **no_clock}, cwd=tmp_path)
    fake = AnsweringStack()
    waiting = r"the recorder has not acknowledged its"
    try:
        fake.spin_until(lambda: recorded(learner) >= 1, "the first rollout", node=learner)
        # a stalled recorder: nothing more counts until it runs again
        recorder.proc.send_signal(signal.SIGSTOP)
        n0 = recorded(learner)
        warned = learner.count(waiting)
        fake.spin_until(lambda: learner.count(waiting) >= warned + 2,
                        "the learner waiting for the stalled recorder", node=learner)
        assert recorded(learner) <= n0 + 1  # (at most the one acknowledged just before)
        stalled = recorded(learner)
        fake.spin_for(1.0)
        assert recorded(learner) == stalled
        recorder.proc.send_signal(signal.SIGCONT)
        fake.spin_until(lambda: recorded(learner) >= stalled + 2, "rollouts after SIGCONT",
                        node=learner)
        # a killed recorder: the learner waits, the restarted one appends to the same bag
        recorder.proc.send_signal(signal.SIGKILL)
        recorder.proc.wait(timeout=30)
        killed = recorded(learner)
        warned = learner.count(waiting)
        fake.spin_until(lambda: learner.count(waiting) >= warned + 1,
                        "the learner waiting for the killed recorder", node=learner)
        assert recorded(learner) <= killed + 1
        recorder.start()
        fake.spin_until(lambda: learner.count(r"finished 2 updates") >= 1, "the last update",
                        timeout=3 * DEADLINE, node=learner)
        assert learner.proc.wait(timeout=DEADLINE) == 0, learner.output[-3000:]
    finally:
        fake.close()
        learner.stop()
        code = recorder.stop()
    assert code == 0, recorder.output[-3000:]
    assert "Traceback" not in recorder.output + learner.output
    assert re.search(r"bag_0.mcap was left unfinished .*: finished it", recorder.output), \
        recorder.output[-3000:]
    # the bag holds every rollout: both files, no problem, every update replayed exactly
    info = bag_info(bag)
    assert [f["path"] for f in info["files"]] == ["bag_0.mcap", "bag_1.mcap"]
    assert info["problems"] == [], info["problems"]
    outcomes = {json.loads(m.msg.data)["rollout_id"]
                for m in BagReader(bag).messages("/learner/rollout_outcome")}
    assert outcomes == {f"e{e:04d}-k{k:02d}" for e in range(UPDATES) for k in range(K)}
    from drdmp_core import LearningSession

    final = LearningSession.open(session).learner
    replay = learn_from_bag(bag)
    assert replay["mode"] == "replay" and replay["updates"] == UPDATES
    # (the progress message with the policy mean of an update may be lost with the killed
    # recorder's last chunk: it is sent after the rollout counted; then it is not compared)
    assert replay["policy_max_abs_diff"] and set(replay["policy_max_abs_diff"]) == {0.0}
    assert np.array_equal(replay["final_policy_mean"], final.mu_w)
    assert replay["bag_report"]["skipped_messages"] == []


class ClockAndChatter(RosClient):
    name = "clock_test"

    def setup(self, n):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        self.clock_cls = Clock
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.chatter = n.create_publisher(String, "/chatter", qos)
        self.clock = n.create_publisher(Clock, "/clock", 10)

    def tick(self, t_ns: int) -> None:
        msg = self.clock_cls()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 10**9)
        self.clock.publish(msg)


def test_messages_before_the_first_clock_are_stamped_with_the_clock(tmp_path):
    bag = tmp_path / "bag"
    recorder = NodeProcess("recorder", {"output": str(bag), "topics": ["/chatter"],
                                        "ack_topics": ["/chatter"], "use_sim_time": True},
                           cwd=tmp_path)
    client = ClockAndChatter()
    t_clock = t = 1_234_567_000_000_000_000
    try:
        client.spin_until(lambda: client.chatter.get_subscription_count() > 0
                          and client.clock.get_subscription_count() > 0,
                          "the recorder's subscriptions", node=recorder)
        for i in range(5):
            client.chatter.publish(String(data=f"before the clock {i}"))
        recorder.wait_for(r"holding /chatter and the rest until the first /clock",
                          timeout=DEADLINE)
        deadline = time.monotonic() + DEADLINE
        sent = 0
        while time.monotonic() < deadline:  # until the bag holds all 8 (flushed every 0.5 s)
            client.tick(t)
            t += 10**8
            if sent < 3:
                client.chatter.publish(String(data=f"after the clock {sent}"))
                sent += 1
            client.executor.spin_once(timeout_sec=0.05)
            if any(bag.glob("*.mcap")) and BagReader(bag).message_count >= 8:
                break
    finally:
        client.close()
        code = recorder.stop()
    assert code == 0, recorder.output
    msgs = list(BagReader(bag).messages("/chatter"))
    assert [m.msg.data for m in msgs] == [f"before the clock {i}" for i in range(5)] + [
        f"after the clock {i}" for i in range(3)]
    first = msgs[0].t_ns
    assert t_clock <= first < t, first  # the first clock the recorder saw, not 0
    assert all(m.t_ns == first for m in msgs[:5])
    info = bag_info(bag)
    assert info["start_ns"] == first and info["problems"] == []


def test_a_full_disk_stops_the_recorder_with_one_line_and_a_readable_bag(tmp_path):
    import errno

    bag = tmp_path / "bag"
    recorder = start_module("drdmp_ros.nodes.recorder", "--topics", "/chatter", "--output",
                            str(bag), "--max-chunk-interval", "0.05")
    client = ClockAndChatter()
    limit = 200_000
    sent = 0
    try:
        client.spin_until(lambda: client.chatter.get_subscription_count() > 0,
                          "the recorder's subscription")
        # the disk fills up: the recorder's files may not grow beyond `limit` bytes
        resource.prlimit(recorder.pid, resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
        deadline = time.monotonic() + DEADLINE
        while recorder.poll() is None and time.monotonic() < deadline:
            client.chatter.publish(String(data=f"{sent:06d} " + "z" * 1000))
            sent += 1
            client.executor.spin_once(timeout_sec=0.002)
    finally:
        client.close()
        out = finish(recorder, signal.SIGINT if recorder.poll() is None else None, timeout=60)
    assert recorder.returncode == 1, out
    errors = [line for line in out.splitlines() if line.startswith("recorder: ")]
    assert len(errors) == 1 and f"errno {errno.EFBIG}" in errors[0], out
    assert "stays readable" in errors[0] and "Traceback" not in out
    got = [m.msg.data for m in BagReader(bag).messages()]
    assert got and len(got) < sent
    assert [int(t.split()[0]) for t in got] == sorted({int(t.split()[0]) for t in got})
    info = bag_info(bag)
    assert info["damaged_chunks"] == [] and "without a footer" in info["files"][0]["problem"]


class Listener(RosClient):
    name = "play_listener"

    def setup(self, n):
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.got = []
        n.create_subscription(String, "/chatter", lambda m: self.got.append(m.data),
                              QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))


def test_play_does_not_publish_a_damaged_chunk_and_names_it(tmp_path):
    from test_bag_integrity import cdr_texts, chunks_of, flip

    bag = tmp_path / "bag"
    texts = [f"played {i:03d}" for i in range(60)]
    with BagWriter(bag, chunk_size=300, max_chunk_interval=0) as writer:
        for i, text in enumerate(texts):
            writer.write("/chatter", String(data=text), 10**18 + i * 10**6)
    mcap = next(bag.glob("*.mcap"))
    chunks = chunks_of(mcap)
    offset, length, datas = chunks[2]
    flip(mcap, offset + length - 10, 1)
    lost = cdr_texts(datas)
    listener = Listener()
    player = start_module("drdmp_ros.nodes.replayer", str(bag), "--wait-for-subscribers", "1",
                          "--rate", "10")
    try:
        listener.spin_until(lambda: player.poll() is not None, "the end of the playback",
                            timeout=3 * DEADLINE)
        listener.spin_until(lambda: len(listener.got) >= len(texts) - len(lost),
                            "the played messages")
    finally:
        listener.close()
        out = finish(player, signal.SIGINT if player.poll() is None else None)
    assert player.returncode == 1, out
    assert listener.got == [t for t in texts if t not in lost]
    assert f"skipped the damaged chunk at byte {offset} of {mcap.name}" in out, out
    assert "Traceback" not in out
