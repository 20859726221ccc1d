"""The whole simulated stack over real DDS: learning equals the in-process loop, and survives
killed nodes without losing or double-counting a rollout."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from stack_processes import NodeProcess, in_process_session

from drdmp_core import LearningSession
from drdmp_core.tasks import (
    ClothFoldTask,
    ExecutionLimits,
    run_in_process,
)
from drdmp_ros._env import ros_environment

pytestmark = [pytest.mark.ros, pytest.mark.slow]

K, UPDATES = 4, 2
DRDMP = Path(sys.executable).parent / "drdmp"


def _in_process(updates, executor_changes=None, seed=0):
    """The stack's loop in this process: the learner's demonstration and settings of
    config/ros/sim.yaml, its feasibility check and the executor with the limits of
    config/limits.yaml (the executor's with ``executor_changes``); ``seed`` the learner's and
    the simulator's."""
    task, session = in_process_session(K, seed=seed)
    execution = ExecutionLimits.from_yaml()
    executor = dataclasses.replace(execution, **(executor_changes or {}))
    statuses = []
    run_in_process(session, task, updates, sim_seed=seed,
                   limits=executor.joint_limits(task.scene), **executor.options(),
                   reject_penalty=10.0,
                   callback=lambda req, plan, vis, upd: statuses.append(plan.status))
    return session.learner, statuses


@pytest.fixture(scope="module")
def reference():
    """The same learning run in this process (the settings of config/ros/sim.yaml and
    config/limits.yaml)."""
    return _in_process(UPDATES)


def assert_same_policy(learner, ref, updates=UPDATES) -> None:
    assert learner.epoch == ref.epoch == updates
    assert learner.rollouts_used == ref.rollouts_used == K * updates
    for name in ("mu_w", "Sigma_w", "Omegas"):
        a, b = getattr(learner, name), getattr(ref, name)
        assert a.shape == b.shape
        scale = max(1.0, float(np.abs(b).max()))
        assert np.abs(a - b).max() <= 1e-9 * scale, name
    assert [h["reward_mean"] for h in learner.history] == pytest.approx(
        [h["reward_mean"] for h in ref.history], rel=1e-12, abs=1e-12)


def test_drdmp_stack_learns_like_the_in_process_loop_and_records_every_rollout(tmp_path,
                                                                               reference):
    ref, statuses = reference
    session_dir, bag_dir = tmp_path / "session", tmp_path / "bag"
    proc = subprocess.run(
        [str(DRDMP), "stack", "--set", f"learner.rollouts={K}", "--set",
         f"learner.updates={UPDATES}", "--set", f"learner.checkpoint_dir={session_dir}",
         "--set", f"recorder.output={bag_dir}"],
        cwd=tmp_path, env=ros_environment(), capture_output=True, text=True, timeout=900)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    assert "learner exited with code 0" in out
    assert_same_policy(LearningSession.open(session_dir).learner, ref)

    from drdmp_ros._wire import msg_to_request
    from drdmp_ros.bag import BagReader

    with BagReader(bag_dir) as bag:
        msgs = list(bag.messages())
    by_topic: dict[str, list] = {}
    for m in msgs:
        by_topic.setdefault(m.topic, []).append(m.msg)
    # typed messages (drdmp_interfaces, issue 15), each naming its request's content digest
    requests = by_topic["/learner/rollout_request"]
    requested = {m.rollout_id for m in requests}
    assert len(requested) == K * UPDATES
    assert all(msg_to_request(m).sha256 == m.request_digest for m in requests)
    results = {}
    for m in by_topic["/executor/rollout_result"]:
        results[m.rollout_id] = m.status
    assert set(results) == requested
    assert sorted(results.values()) == sorted(statuses)
    done = sum(s == "done" for s in statuses)
    rewards = {m.rollout_id for m in by_topic["/vision_reward/reward"]}
    assert len(rewards) == done
    assert len(by_topic["/executor/executed_trajectory"]) >= done
    assert len(by_topic["/camera/color/image_raw"]) >= done
    assert len(by_topic["/learner/policy_mean"]) == UPDATES + 1  # before, and after each update

    # offline: the recorded updates are reproduced exactly from the bag, without a robot
    replay = tmp_path / "replay.json"
    out = subprocess.run([str(DRDMP), "learn", "--from-bag", str(bag_dir), "--out", str(replay)],
                         env=ros_environment(), capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    res = json.loads(replay.read_text())
    assert res["mode"] == "replay" and res["updates"] == UPDATES
    assert res["policy_max_abs_diff"] == [0.0] * UPDATES
    assert np.array_equal(res["final_policy_mean"], ref.mu_w)
    # another method on the same rollouts: the standard DMP represents every recorded
    # excitation exactly (Omega = I, same basis), and keeps r = d
    other = tmp_path / "dmp.json"
    out = subprocess.run([str(DRDMP), "learn", "--from-bag", str(bag_dir), "--method", "dmp",
                          "--out", str(other)], env=ros_environment(), capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    res = json.loads(other.read_text())
    assert res["mode"] == "off-policy" and res["final_latent_dim"] == 12
    assert max(res["projection_residual"]) < 1e-9
    assert [c["reward_mean"] for c in res["curve"][:-1]] == pytest.approx(
        [h["reward_mean"] for h in ref.history], rel=1e-12)


def test_a_sample_the_executor_still_refuses_is_replaced_as_in_process(tmp_path):
    """The executor stricter than the learner's check (max_time_scale 2 instead of 3): the
    samples it refuses are replaced by new ones, not scored, and the stack still learns what
    the in-process loop with the same executor learns."""
    ref, statuses = _in_process(1, {"max_time_scale": 2.0})
    assert "rejected" in statuses, statuses  # seed 0: e0000-k00 needs a slow-down of 2.26
    session_dir = tmp_path / "session"
    learner_opts = {"rollouts": K, "updates": 1, "checkpoint_dir": str(session_dir),
                    "retry_period": 3.0, "exit_when_done": True, "min_progress_subscribers": 0}
    nodes = {n: NodeProcess(n, cwd=tmp_path) for n in ("sim_backend", "vision_reward")}
    nodes["executor"] = NodeProcess("executor", {"execution_timeout": 5.0,
                                                 "max_time_scale": 2.0}, cwd=tmp_path)
    nodes["learner"] = NodeProcess("learner", learner_opts, cwd=tmp_path)
    try:
        learner = nodes["learner"]
        learner.wait_for(r"finished 1 updates", timeout=600)
        assert learner.proc.wait(timeout=60) == 0
        refused = learner.count(r"rejected by the executor: .*max_time_scale 2.*executing a "
                                r"new sample of the same distribution instead")
        assert refused == statuses.count("rejected")
        final = LearningSession.open(session_dir)
        assert_same_policy(final.learner, ref, updates=1)
        assert final.learner.history[0]["reward_mean"] > -5.0  # no reject_penalty
    except AssertionError:
        for name, n in nodes.items():
            print(f"----- {name}\n{n.output[-6000:]}")
        raise
    finally:
        for n in nodes.values():
            n.stop()


def test_killed_executor_and_learner_lose_and_double_count_nothing(tmp_path, reference):
    ref, _ = reference
    session_dir = tmp_path / "session"
    learner_opts = {"rollouts": K, "updates": UPDATES, "checkpoint_dir": str(session_dir),
                    "retry_period": 3.0, "exit_when_done": True, "min_progress_subscribers": 0}
    nodes = {n: NodeProcess(n, cwd=tmp_path) for n in ("sim_backend", "vision_reward")}
    nodes["executor"] = NodeProcess("executor", {"execution_timeout": 5.0}, cwd=tmp_path)
    nodes["learner"] = NodeProcess("learner", learner_opts, cwd=tmp_path)
    try:
        learner, executor = nodes["learner"], nodes["executor"]
        # kill the executor in the middle of update 0, right after its second rollout
        learner.wait_for(r"e0000-k01: return", timeout=300)
        executor.proc.send_signal(signal.SIGKILL)
        executor.proc.wait(timeout=30)
        executor.start()
        # kill the learner in the middle of update 1, then restart it from its checkpoint
        learner.wait_for(r"e0001-k00: return", timeout=300)
        learner.proc.send_signal(signal.SIGKILL)
        learner.proc.wait(timeout=30)
        before = learner.count(r": return ")
        learner.start()
        learner.wait_for(r"resumed the session", timeout=120)
        learner.wait_for(r"finished 2 updates", timeout=400)
        assert learner.proc.wait(timeout=60) == 0
        # every rollout of the run was recorded exactly once (across the two learner processes)
        recorded = [line.split("]: ")[-1].split(":")[0] for line in learner.lines
                    if ": return " in line and "update" not in line]
        assert len(recorded) == len(set(recorded)), recorded
        assert before >= 1
        final = LearningSession.open(session_dir)
        assert final.duplicates == 0
        try:
            assert_same_policy(final.learner, ref)
        except AssertionError:
            for name, n in nodes.items():
                print(f"----- {name}\n{n.output[-6000:]}")
            raise
        for n in ("sim_backend", "vision_reward", "executor"):
            assert nodes[n].alive(), nodes[n].output[-2000:]
    finally:
        for n in nodes.values():
            n.stop()
    assert "Traceback" not in nodes["sim_backend"].output
    assert os.path.isdir(session_dir)


def test_restarted_simulator_and_vision_reward_change_nothing(tmp_path, reference):
    """The simulator restarted between two rollouts (paused learner): its clock starts anew,
    behind the images still buffered, and none of them may score a new rollout; the
    vision-reward node killed with a rollout in flight: the learner asks again; the simulator
    killed right after a motion, before (most likely) its images: the learner executes that
    rollout again. The policy is the in-process one throughout."""
    from ros_client import RosClient as Client
    from std_srvs.srv import Trigger

    ref, _ = reference
    session_dir = tmp_path / "session"
    learner_opts = {"rollouts": K, "updates": UPDATES, "checkpoint_dir": str(session_dir),
                    "retry_period": 3.0, "exit_when_done": True, "min_progress_subscribers": 0}
    nodes = {"sim_backend": NodeProcess("sim_backend", cwd=tmp_path),
             "vision_reward": NodeProcess("vision_reward", {"request_timeout": 20.0},
                                          cwd=tmp_path),
             "executor": NodeProcess("executor", {"execution_timeout": 5.0}, cwd=tmp_path),
             "learner": NodeProcess("learner", learner_opts, cwd=tmp_path)}
    client = Client()

    def restart(node, ready: str, count: int):
        node.proc.send_signal(signal.SIGKILL)
        node.proc.wait(timeout=30)
        node.start()
        node.wait_for(ready, count=count, timeout=120)

    try:
        learner, sim, vision = nodes["learner"], nodes["sim_backend"], nodes["vision_reward"]
        executor = nodes["executor"]
        learner.wait_for(r"e0000-k02: return", timeout=300)
        assert client.call(Trigger, "/learner/pause", Trigger.Request()).success
        learner.wait_for(r"update 1: return", timeout=300)  # the rollout in flight completed
        restart(sim, r"sim_backend ready", 2)
        vision.wait_for(r"ROS time jumped back", timeout=60)
        assert client.call(Trigger, "/learner/start", Trigger.Request()).success
        learner.wait_for(r"e0001-k00: return", timeout=300)
        restart(vision, r"vision_reward ready", 2)  # with e0001-k01 on its way
        # the first motion executed after e0001-k01 (which sample the envelope refuses depends on
        # the learner's random stream, not on this test)
        executor.wait_for(r"e0001-k0[23]: done", timeout=300)
        restart(sim, r"sim_backend ready", 3)  # the garment of that rollout is still falling
        learner.wait_for(r"finished 2 updates", timeout=400)
        assert learner.proc.wait(timeout=60) == 0
        recorded = [line.split("]: ")[-1].split(":")[0] for line in learner.lines
                    if ": return " in line and "update" not in line]
        assert len(recorded) == len(set(recorded)) == K * UPDATES, recorded
        final = LearningSession.open(session_dir)
        assert final.duplicates == 0
        assert_same_policy(final.learner, ref)
        for n in ("sim_backend", "vision_reward", "executor"):
            assert nodes[n].alive(), nodes[n].output[-2000:]
        again = learner.count(r"e0001-k0[23]: no images .* executing it again \(attempt 1\)")
        print(f"a rollout executed again after its images were lost: {bool(again)}")
        notable = ("jumped back", "no images", "timeout", "asking again")
        print("\n".join(line for n in nodes.values() for line in n.lines
                        if any(s in line for s in notable)))
    except AssertionError:
        for name, n in nodes.items():
            print(f"----- {name}\n{n.output[-8000:]}")
        raise
    finally:
        client.close()
        for n in nodes.values():
            n.stop()
    for n in ("executor", "learner"):
        assert "Traceback" not in nodes[n].output, nodes[n].output[-3000:]


def test_main_job_drdmp_demo_writes_summary_bag_checkpoint_and_plots(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([str(DRDMP), "demo", "--updates", "2", "--rollouts", "3", "--out",
                           str(out)], cwd=tmp_path, env=ros_environment(), capture_output=True,
                          text=True, timeout=900)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text[-4000:]
    assert "update 0: 3 rollouts" in text and "update 1: 3 rollouts" in text
    assert LearningSession.open(out / "session").epoch == 2
    assert (out / "bag" / "metadata.yaml").is_file()
    # the summary, a contract: its numbers are the bag's
    summary = json.loads((out / "summary.json").read_text())
    for key in ("updates", "rollouts_per_update", "executed_return_mean", "executed_return_std",
                "redrawn_per_update", "rejected_per_update", "wall_s"):
        assert key in summary, key
    assert summary["updates"] == 2 and summary["rollouts_per_update"] == [3, 3]
    assert summary["wall_s"] > 0
    from drdmp_ros._wire import msg_to_progress
    from drdmp_ros.bag import BagReader

    progress, commanded, executed = [], [], []
    with BagReader(out / "bag") as bag:
        for m in bag.messages():
            if m.topic == "/learner/progress":
                assert m.type == "drdmp_interfaces/msg/LearnerProgress"
                progress.append(msg_to_progress(m.msg))
            elif m.topic.endswith("/joint_trajectory_controller/joint_trajectory"):
                commanded.append(m.msg)
            elif m.topic == "/executor/executed_trajectory":
                executed.append(m.msg)
    done = [p for p in progress if "return" in p and p.get("status") == "done"]
    for u in range(2):
        returns = [p["return"] for p in done if p["rollout_id"].startswith(f"e{u:04d}")]
        assert summary["executed_return_mean"][u] == pytest.approx(np.mean(returns), abs=1e-12)
        assert summary["executed_return_std"][u] == pytest.approx(np.std(returns), abs=1e-12)
    infos = [p["update_info"] for p in progress if "update_info" in p]
    assert summary["redrawn_per_update"] == [i["redrawn"] for i in infos]
    assert summary["rejected_per_update"] == [i["rejected"] for i in infos] == [0, 0]
    # every trajectory sent to the arms, interpolated as the simulator does (cubic Hermite
    # through the points and velocities: scipy's), at 2 kHz, is within the limits
    assert_within_limits(commanded, executed)
    import cv2

    curve = cv2.imread(str(out / "plots" / "learning_curve.png"))
    assert curve is not None and curve.shape[0] > 100
    assert (out / "plots" / "omega.png").is_file()
    garment = cv2.imread(str(out / "plots" / "garment_before_after.png"))
    assert garment is not None and garment.shape[1] > garment.shape[0]


def assert_within_limits(commanded, executed) -> None:
    """The commanded trajectories of a bag sampled at 2 kHz, and the joint states received,
    against the URDF limits and config/limits.yaml's accelerations; prints the peak ratios."""
    from scipy.interpolate import CubicHermiteSpline

    from drdmp_ros._msgs import stamp_to_ns

    task = ClothFoldTask()
    execution = ExecutionLimits.from_yaml()
    limits = execution.joint_limits(task.scene)
    assert len(commanded) >= 2 and len(commanded) % 2 == 0  # both arms of each rollout
    peak_v = peak_a = 0.0
    for msg in commanded:
        idx = [limits.names.index(n) for n in msg.joint_names]
        t = np.array([stamp_to_ns(p.time_from_start) for p in msg.points]) / 1e9
        q = np.array([p.positions for p in msg.points])
        qd = np.array([p.velocities for p in msg.points])
        assert np.all(qd[-1] == 0.0)  # Jazzy's default end rule
        spline = CubicHermiteSpline(t, q, qd, axis=0)
        ts = np.append(np.arange(0.0, t[-1], 1 / 2000.0), t[-1])
        y, yd, ydd = spline(ts), spline(ts, 1), spline(ts, 2)
        assert np.all(y >= limits.lower[idx]) and np.all(y <= limits.upper[idx])
        peak_v = max(peak_v, float((np.abs(yd) / limits.velocity[idx]).max()))
        peak_a = max(peak_a, float((np.abs(ydd) / limits.acceleration[idx]).max()))
    assert peak_v <= 1 + 1e-9 and peak_a <= 1 + 1e-9, (peak_v, peak_a)
    for msg in executed:  # what the simulated arms did (sampled joint states)
        idx = [limits.names.index(n) for n in msg.joint_names]
        q = np.array([p.positions for p in msg.points])
        assert np.all(q >= limits.lower[idx] - 1e-3) and np.all(q <= limits.upper[idx] + 1e-3)
    print(f"{len(commanded)} commanded trajectories: peak |qd|/v_max {peak_v:.4f}, "
          f"|qdd|/a_max {peak_a:.4f}")
