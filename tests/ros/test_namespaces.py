"""Two simulated stacks side by side on one ROS domain, each in its own namespace
(``drdmp stack --namespace``; docs/ros_stack.md, "Names").

Before: the learner published ``~/rollout_request`` while the executor subscribed to the absolute
``/learner/rollout_request``, vision_reward hard-coded ``/learner/score_request`` and
``/vision_reward/reward``, the recorder's list was absolute, every simulator published the one
``/clock``, and the parameter file's sections did not reach a namespaced node: a stack pushed
under a namespace was not wired. Now every name between the nodes is relative, so both ends move
together; the un-namespaced stack keeps exactly its names (tests/ros/test_stack.py).
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO
from test_stack import K, _in_process, assert_same_policy

from drdmp_core import LearningSession
from drdmp_ros._env import ros_environment
from drdmp_ros._stack import check_namespace, file_parameters, launch_node_arguments, load_stack

DRDMP = Path(sys.executable).parent / "drdmp"
STACK = REPO / "config" / "stack.yaml"
SEEDS = {"a": 1, "b": 2}  # learner and simulator seed of each stack


def test_namespace_normalised_and_bad_ones_refused():
    assert check_namespace("left_cell") == check_namespace("/left_cell/") == "/left_cell"
    assert check_namespace("lab/cell_2") == "/lab/cell_2"
    assert check_namespace(None) == check_namespace("") == check_namespace("/") == ""
    for bad in ("2cell", "left-cell", "a//b", "a b", "~/x"):
        with pytest.raises(ValueError, match=r"--namespace: expected names of letters"):
            check_namespace(bad)
    proc = subprocess.run([str(DRDMP), "stack", "--namespace", "left-cell"], env=ros_environment(),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "--namespace: expected names of letters" in proc.stderr


def test_namespaced_nodes_get_the_file_parameters_and_their_own_clock(tmp_path):
    plain = load_stack(STACK, run_dir=tmp_path)
    ns = load_stack(STACK, run_dir=tmp_path, namespace="left_cell")
    assert ns.clock_topic == "/left_cell/clock" and plain.clock_topic is None
    for spec, plain_spec in zip(ns.nodes, plain.nodes, strict=True):
        args = spec.ros_args(ns.params_file, ns.namespace, ns.clock_topic)
        # without a namespace: what drdmp stack always ran
        assert plain_spec.ros_args(plain.params_file) == plain_spec.ros_args(
            plain.params_file, plain.namespace, plain.clock_topic)
        assert "--params-file" in plain_spec.ros_args(plain.params_file)
        assert "__ns:=/left_cell" in args and "--params-file" not in args
        assert "/clock:=/left_cell/clock" in args
        for key, value in file_parameters(ns.params_file, spec.name).items():
            assert any(a.startswith(f"{key}:=") for a in args), (spec.name, key, value)
        launch = launch_node_arguments(spec, ns)
        assert launch["namespace"] == "/left_cell"
        assert ("/clock", "/left_cell/clock") in launch["remappings"]
        assert str(ns.params_file) not in launch["parameters"]
        assert "namespace" not in launch_node_arguments(plain_spec, plain)
    learner = next(n for n in ns.nodes if n.name == "learner")
    args = learner.ros_args(ns.params_file, ns.namespace, ns.clock_topic)
    assert "epsilon:=1.0" in args and "demonstration:=demo_fold.yaml" in args  # from sim.yaml
    # the real robots run on wall-clock time: /clock stays as it is under a namespace
    real = load_stack(REPO / "config" / "stack_real.yaml", run_dir=tmp_path, namespace="cell")
    assert real.clock_topic is None


def _run_stack(name: str, tmp_path: Path, results: dict) -> None:
    seed = SEEDS[name]
    run = tmp_path / name
    cmd = [str(DRDMP), "stack", "--namespace", name, "--out", str(run),
           "--set", f"learner.rollouts={K}", "--set", "learner.updates=1",
           "--set", f"learner.seed={seed}", "--set", f"sim_backend.seed={seed}"]
    try:
        proc = subprocess.run(cmd, cwd=tmp_path, env=ros_environment(), capture_output=True,
                              text=True, timeout=1500)
        results[name] = (proc.returncode, proc.stdout + proc.stderr, run)
    except subprocess.TimeoutExpired as exc:
        results[name] = (None, f"timed out: {exc.stdout!s:.4000}", run)


@pytest.mark.ros
@pytest.mark.slow
def test_two_namespaced_stacks_on_one_domain_learn_what_each_learns_alone(tmp_path):
    refs = {name: _in_process(1, seed=seed)[0] for name, seed in SEEDS.items()}
    results: dict = {}
    threads = [threading.Thread(target=_run_stack, args=(n, tmp_path, results)) for n in SEEDS]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for name in SEEDS:
        code, out, _ = results[name]
        assert code == 0, f"stack {name}:\n{out[-5000:]}"
        # one /clock for both simulators: each stack's nodes would see time jump back and forth
        assert "ROS time jumped back" not in out, out[-5000:]
        assert f"[stack] namespace /{name} (clock /{name}/clock)" in out
        assert "learner exited with code 0" in out

    from drdmp_ros._wire import msg_to_settings
    from drdmp_ros.bag import BagReader

    requests = {}
    for name in SEEDS:
        _, _, run = results[name]
        final = LearningSession.open(run / "session")
        # bit for bit the in-process loop with this stack's seed: nothing of the other stack
        # (requests, results, rewards, images, clock) reached it
        assert_same_policy(final.learner, refs[name], updates=1)
        with BagReader(run / "bag") as bag:
            topics = set(bag.topics())
            msgs = list(bag.messages())
        assert topics and all(t.startswith(f"/{name}/") for t in topics), topics
        assert f"/{name}/learner/rollout_request" in topics
        assert f"/{name}/camera/color/image_raw" in topics
        by_topic: dict[str, list] = {}
        for m in msgs:
            by_topic.setdefault(m.topic, []).append(m.msg)
        settings = [msg_to_settings(m) for m in by_topic[f"/{name}/learner/settings"]]
        assert {s["settings"].seed for s in settings} == {SEEDS[name]}
        recorded = by_topic[f"/{name}/learner/rollout_request"]  # drdmp_interfaces messages
        requests[name] = {m.request_digest for m in recorded}
        assert len({m.rollout_id for m in recorded}) >= K
        # the bag maps back: learn --from-bag reproduces this stack's update exactly
        replay = tmp_path / f"replay-{name}.json"
        out = subprocess.run([str(DRDMP), "learn", "--from-bag", str(run / "bag"), "--out",
                              str(replay)], env=ros_environment(), capture_output=True,
                             text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        res = json.loads(replay.read_text())
        assert res["mode"] == "replay" and res["updates"] == 1
        assert res["policy_max_abs_diff"] == [0.0]
        assert np.array_equal(res["final_policy_mean"], refs[name].mu_w)
    # different seeds: different samples; no request of one stack is in the other's bag
    assert not requests["a"] & requests["b"]
