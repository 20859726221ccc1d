"""The real-robot stack description starts the same nodes without sim_backend, and the
operator node answers the learner's /scene_ready when a human presses Enter."""

from __future__ import annotations

import subprocess
import time

import pytest
from conftest import REPO
from stack_processes import NodeProcess

from drdmp_ros._stack import load_stack

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REAL = REPO / "config" / "stack_real.yaml"


def test_real_stack_has_no_simulator_and_only_parameters_differ():
    sim, real = load_stack(), load_stack(REAL)
    assert "sim_backend" not in {n.name for n in real.nodes}
    by_name = {n.name: n for n in sim.nodes}
    for node in real.nodes:
        assert node.executable == by_name[node.name].executable


def test_real_stack_waits_for_the_operator_then_for_the_robot(tmp_path):
    learner_opts = {"checkpoint_dir": str(tmp_path / "session"), "rollouts": 2,
                    "min_progress_subscribers": 0}  # no recorder here
    nodes = [NodeProcess("executor", {"execution_timeout": 3.0}, cwd=tmp_path, stack_file=REAL),
             NodeProcess("learner", learner_opts, cwd=tmp_path, stack_file=REAL)]
    op = None
    try:
        for n in nodes:
            n.wait_for(r"ready", timeout=90)
        executor, learner = nodes
        assert "acceleration limits [5.0" in executor.output  # config/ros/real.yaml's
        op = NodeProcess("operator", cwd=tmp_path, stack_file=REAL, stdin=subprocess.PIPE)
        op.wait_for(r"operator ready", timeout=90)
        _call_start()
        # the operator is asked; nothing happens until Enter
        op.wait_for(r"Reset the garment", timeout=90)
        assert executor.count(r"e0000-k00") == 0
        # Enter for every prompt: the request goes out; a rollout the envelope admits finds no
        # robot publishing joint states, the executor fails it with a reason and the learner
        # tries it again (after the operator, again)
        failed = r"e\d+-k\d\d: failed \(no (controller subscribed|joint states received)"
        enters, deadline = 0, time.monotonic() + 120
        while not executor.count(failed):
            assert time.monotonic() < deadline, executor.output[-3000:]
            if op.count(r"Reset the garment") > enters:
                op.proc.stdin.write("\n")
                op.proc.stdin.flush()
                enters += 1
            time.sleep(0.05)
        assert enters >= 1
        learner.wait_for(r"e\d+-k\d\d: failed .*trying it again", timeout=90)
        assert all(n.alive() for n in (*nodes, op))
    finally:
        for n in (*nodes, *([op] if op else [])):
            assert n.stop() == 0, n.output[-2000:]


def _call_start():
    from drdmp_ros._env import ensure_ros_environment

    ensure_ros_environment()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_srvs.srv import Trigger

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = Node("real_config_test", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        cli = node.create_client(Trigger, "/learner/start")
        assert cli.wait_for_service(timeout_sec=60)
        fut = cli.call_async(Trigger.Request())
        ex.spin_until_future_complete(fut, timeout_sec=60)
        assert fut.done() and fut.result().success
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
