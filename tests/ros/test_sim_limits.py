"""Limits over real DDS, nodes in their own processes: what the executor sends is what it
checked, and the simulator refuses anything beyond the arms' limits or a Jazzy
JointTrajectoryController's rules, whoever publishes it.

The trajectories the executor publishes are captured by the test's own node and interpolated
by scipy's CubicHermiteSpline (what the controller does with positions and velocities), at
2 kHz, against the URDF limits and the configured accelerations.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from ros_client import DEADLINE, RosClient
from stack_processes import NodeProcess

from drdmp_ros._env import ensure_ros_environment

ensure_ros_environment()

from drdmp_interfaces.msg import RolloutRequest as RequestMsg  # noqa: E402
from drdmp_interfaces.msg import RolloutResult as ResultMsg  # noqa: E402
from scipy.interpolate import CubicHermiteSpline  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from drdmp_core import (  # noqa: E402
    LearningSession,
    finite_differences,
    integrate_request,
    make_requests,
    sent_velocities,
)
from drdmp_core.tasks import (  # noqa: E402
    ClothFoldTask,
    joint_limits,
    make_cloth_learner,
    plan_rollout,
)
from drdmp_ros._msgs import joint_trajectory, stamp_to_ns, trajectory_arrays  # noqa: E402
from drdmp_ros._qos import LATCHED, RELIABLE  # noqa: E402
from drdmp_ros._wire import msg_to_result, request_to_msg  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]

TOPIC = "/{arm}/joint_trajectory_controller/joint_trajectory"
ARMS = ("left_wam", "right_wam")


class Client(RosClient):
    """Publishes what the learner and the arms' controllers receive; captures what the
    executor sends to the controllers."""

    name = "sim_limits_test"

    def setup(self, n):
        self.traj = {arm: n.create_publisher(JointTrajectory, TOPIC.format(arm=arm), 10)
                     for arm in ARMS}
        self.request = n.create_publisher(RequestMsg, "/learner/rollout_request", LATCHED)
        self.results, self.sent = [], {arm: [] for arm in ARMS}
        # each result as the record's JSON object (what the node sent before issue 15)
        n.create_subscription(ResultMsg, "/executor/rollout_result",
                              lambda m: self.results.append(json.loads(msg_to_result(m)
                                                                       .to_json())), RELIABLE)
        for arm in ARMS:
            n.create_subscription(JointTrajectory, TOPIC.format(arm=arm),
                                  lambda m, arm=arm: self.sent[arm].append(m), 10)

    def result(self, rid, node):
        self.spin_until(lambda: any(r["rollout_id"] == rid for r in self.results),
                        f"the result of {rid}", timeout=180, node=node)
        return next(r for r in self.results if r["rollout_id"] == rid)


@pytest.fixture(scope="module")
def task():
    return ClothFoldTask()


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("limits")
    nodes = {"sim_backend": NodeProcess("sim_backend", cwd=tmp),
             "executor": NodeProcess("executor", cwd=tmp)}
    client = Client()
    try:
        for n in nodes.values():
            n.wait_for(r"ready", timeout=DEADLINE)
        client.spin_until(lambda: all(p.get_subscription_count() > 0
                                      for p in client.traj.values())
                          and client.request.get_subscription_count() > 0, "subscriptions")
        yield client, nodes
    finally:
        client.close()
        codes = {name: n.stop() for name, n in nodes.items()}
    assert codes == {"sim_backend": 0, "executor": 0}, codes
    for n in nodes.values():
        assert "Traceback" not in n.output, n.output[-3000:]


def _reset(client):
    assert client.call(Trigger, "/sim_backend/reset", Trigger.Request()).success


def _send_left(client, sim, q, total_ns, qd, count):
    """Publish a left-arm trajectory to the simulator; the line of its ``count``-th refusal."""
    arm = "left_wam"
    names = [f"left_wam_j{i}" for i in range(1, 8)]
    client.traj[arm].publish(joint_trajectory(names, q, total_ns, 0, qd))
    return sim.wait_for(r"rejected trajectory for left_wam", count=count, timeout=DEADLINE)


def _zig_zag_request(task, growth_rad):
    """The mean policy's request with a slowly growing zig-zag added to the excitation of the
    left gripper's rotation about the vertical ('L rz'), scaled so that its Cartesian
    zig-zag grows to ``growth_rad`` at the middle of the motion."""
    learner = make_cloth_learner(task, method="dmp", rollouts=2, seed=0)
    base = make_requests(learner, learner.mean_trajectory())[0]
    nt = base.f.shape[0]
    k = np.arange(nt)
    zig = np.zeros_like(base.f)
    zig[:, 5] = np.minimum(k, nt - 1 - k) * (-1.0) ** k
    unit = (integrate_request(dataclasses.replace(base, f=base.f + zig)).y[0]
            - integrate_request(base).y[0])[:, 5]
    f = base.f + zig * growth_rad / np.abs(unit).max()
    return dataclasses.replace(base, f=f, rollout_id=f"zigzag-{growth_rad:g}")


def test_the_executor_refuses_a_zig_zag_the_finite_differences_smoothed_away(stack, task):
    client, nodes = stack
    ex = nodes["executor"]
    limits = joint_limits(task.scene, [10.0] * 7)
    req = _zig_zag_request(task, 0.05)
    plan = plan_rollout(task, req, limits)
    # the old envelope's view: central differences of the IK samples, slowed <= 3x
    _, qdd_fd = finite_differences(plan.q, plan.dt)
    qd_fd, _ = finite_differences(plan.q, plan.dt)
    old_scale = max(1.0, (np.abs(qd_fd) / limits.velocity).max(),
                    np.sqrt((np.abs(qdd_fd) / limits.acceleration).max()))
    assert old_scale < 3.0, old_scale  # it passed the sample-point check
    client.request.publish(request_to_msg(req))
    res = client.result(req.rollout_id, ex)
    assert res["status"] == "rejected", res
    assert "exceeds its" in res["reason"] and "max_time_scale 3" in res["reason"]
    ex.wait_for(rf"{req.rollout_id}: rejected", timeout=DEADLINE)
    assert client.sent == {arm: [] for arm in ARMS}  # nothing was sent to the arms


def test_the_simulator_refuses_what_exceeds_the_limits_or_the_controller_rules(stack, task):
    client, nodes = stack
    sim = nodes["sim_backend"]
    _reset(client)
    before = sim.count(r"rejected trajectory for left_wam")
    episodes = sim.count(r"episode \d+:")
    arm = task.scene.arm("left_wam")
    q0 = task.start_configuration()[arm.q_idx]
    # 1. 0.4 rad in 20 ms, at rest at both ends (30 rad/s at the peak)
    q = np.stack([q0, q0 + 0.4 * (np.arange(7) == 1)])
    line = _send_left(client, sim, q, 20_000_000, np.zeros((2, 7)), before + 1)
    assert "the interpolated motion exceeds the arm's limits: joint left_wam_j2" in line, line
    # 2. the same without velocities: the controller interpolates linearly, the velocity jumps
    line = _send_left(client, sim, q, 20_000_000, None, before + 2)
    assert "changes velocity instantly" in line, line
    # 3. a growing zig-zag on joint 7: the spline through it swings between the samples
    nt, k = 100, np.arange(100)
    zig = np.repeat(q0[None], nt, axis=0)
    zig[:, 6] += 0.002 * np.minimum(k, nt - 1 - k) * (-1.0) ** k
    line = _send_left(client, sim, zig, 4_000_000_000, sent_velocities(zig, 4_000_000_000),
                      before + 3)
    assert "joint left_wam_j7 exceeds its" in line, line
    # 4. a smooth, slow trajectory whose last point is not at rest (np.gradient's one-sided
    # difference, what the executor used to send): the controller's rule refuses it
    s = np.linspace(0.0, 1.0, 50)[:, None]
    smooth = q0 + 0.1 * (3 * s**2 - 2 * s**3) * (np.arange(7) == 0)
    qd_fd, _ = finite_differences(smooth, 4.0 / 49)
    assert qd_fd[-1, 0] > 1e-3
    line = _send_left(client, sim, smooth, 4_000_000_000, qd_fd, before + 4)
    assert "Velocity of last trajectory point of joint left_wam_j1 is not zero: " in line, line
    assert sim.count(r"episode \d+:") == episodes  # nothing moved
    assert sim.alive()


def test_the_executor_s_trajectories_are_accepted_and_within_the_limits(stack, task):
    client, nodes = stack
    sim, ex = nodes["sim_backend"], nodes["executor"]
    _reset(client)
    limits = joint_limits(task.scene, [10.0] * 7)
    session = LearningSession(make_cloth_learner(task, method="dmp", rollouts=2, seed=0))
    learner = session.learner
    req = make_requests(learner, learner.mean_trajectory())[0]
    req = dataclasses.replace(req, rollout_id="mean-policy")
    episodes = sim.count(r"episode \d+:")
    refused = sim.count(r"rejected trajectory")
    n_sent = {arm: len(v) for arm, v in client.sent.items()}
    client.request.publish(request_to_msg(req))
    res = client.result(req.rollout_id, ex)
    assert res["status"] == "done", res
    sim.wait_for(r"episode \d+:", count=episodes + 1, timeout=DEADLINE)
    client.spin_until(lambda: all(len(client.sent[a]) > n_sent[a] for a in ARMS), "capture")
    for arm in ARMS:
        msg = client.sent[arm][-1]
        names = [n for n in task.scene.joint_names if n.startswith(arm)]
        q, t_ns = trajectory_arrays(msg, names)
        qd = np.array([p.velocities for p in msg.points])
        assert np.all(qd[-1] == 0.0) and np.all(qd[0] == 0.0)  # Jazzy's end-velocity rule
        assert stamp_to_ns(msg.points[-1].time_from_start) == res["total_ns"]
        t = t_ns / 1e9
        spline = CubicHermiteSpline(t, q, qd, axis=0)
        ts = np.append(np.arange(0.0, t[-1], 1 / 2000.0), t[-1])
        idx = [task.scene.joint_names.index(n) for n in names]
        lim = limits.subset(idx)
        assert np.all(spline(ts) >= lim.lower) and np.all(spline(ts) <= lim.upper)
        assert np.all(np.abs(spline(ts, 1)) <= lim.velocity * (1 + 1e-9))
        assert np.all(np.abs(spline(ts, 2)) <= lim.acceleration * (1 + 1e-9))
    assert sim.count(r"rejected trajectory") == refused
