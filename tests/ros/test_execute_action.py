"""The executor's ExecuteRollout action over real DDS, against the simulator, each in its own
process: a goal is executed (feedback in order, the result and the executed trajectory, the same
result on the result topic), a cancel while moving holds the arms half-way, an invalid goal is
rejected at goal time, a goal the envelope refuses ends rejected with nothing moving, and a goal
waits for the topic request being executed instead of preempting it.

The simulator plays each motion back at ``real_time_factor`` 1 (otherwise the whole motion's
joint states go out at once and no cancel can arrive during it). The test's node finds the
types of the result and request topics in the ROS graph, so it holds whichever the executor uses
(JSON std_msgs/String or the typed drdmp_interfaces messages).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from ros_client import DEADLINE, RosClient
from stack_processes import NodeProcess, stop_cleanly

from drdmp_ros._env import ensure_ros_environment

ensure_ros_environment()

from rclpy.action import ActionClient  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from drdmp_core import dumps, make_requests, parse_result  # noqa: E402
from drdmp_core.tasks import ClothFoldTask, make_cloth_learner  # noqa: E402
from drdmp_ros._msgs import stamp_to_ns  # noqa: E402
from drdmp_ros._qos import LATCHED, RELIABLE, STATE  # noqa: E402
from drdmp_ros._wire import msg_to_result, request_to_msg  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ARMS = ("left_wam", "right_wam")
TOPIC = "/{arm}/joint_trajectory_controller/joint_trajectory"
RESULT_TOPIC, REQUEST_TOPIC = "/executor/rollout_result", "/learner/rollout_request"
# GoalStatus values of action_msgs (fixed by the ROS 2 action design)
SUCCEEDED, CANCELED, ABORTED = 4, 5, 6
STAGE_RANK = {"planning": 0, "waiting": 1, "moving": 2, "stopping": 3}


class Client(RosClient):
    name = "execute_action_test"

    def setup(self, n):
        from drdmp_interfaces.action import ExecuteRollout

        self.Action = ExecuteRollout
        self.action = ActionClient(n, ExecuteRollout, "/executor/execute_rollout")
        self.states: list[tuple[int, np.ndarray]] = []  # /joint_states: (stamp, positions)
        self.names: list[str] = []
        self.sent = {arm: [] for arm in ARMS}  # what the arms' controllers were sent
        self.results = []  # RolloutResult from the result topic
        self.request_pub = None

        def on_state(m):
            self.names = list(m.name)
            self.states.append((stamp_to_ns(m.header.stamp), np.array(m.position)))

        n.create_subscription(JointState, "/joint_states", on_state, STATE)
        for arm in ARMS:
            n.create_subscription(JointTrajectory, TOPIC.format(arm=arm),
                                  lambda m, arm=arm: self.sent[arm].append(m), 10)

    def _type_of(self, topic: str, node) -> str:
        types = {}
        self.spin_until(lambda: types.update(self.node.get_topic_names_and_types()) or
                        topic in types, f"{topic} in the graph", node=node)
        return types[topic][0]

    def wire(self, node) -> None:
        """Subscribe to the results and publish requests with the executor's topic types."""
        if self._type_of(RESULT_TOPIC, node) == "std_msgs/msg/String":
            from std_msgs.msg import String

            self.node.create_subscription(
                String, RESULT_TOPIC, lambda m: self.results.append(parse_result(m.data)),
                RELIABLE)
            pub = self.node.create_publisher(String, REQUEST_TOPIC, LATCHED)
            self.publish_request = lambda req: pub.publish(String(data=dumps(req.to_dict())))
        else:
            from drdmp_interfaces.msg import RolloutRequest, RolloutResult

            self.node.create_subscription(
                RolloutResult, RESULT_TOPIC, lambda m: self.results.append(msg_to_result(m)),
                RELIABLE)
            pub = self.node.create_publisher(RolloutRequest, REQUEST_TOPIC, LATCHED)
            self.publish_request = lambda req: pub.publish(request_to_msg(req))
        self.spin_until(lambda: pub.get_subscription_count() > 0, "the executor's request "
                        "subscription", node=node)
        self.spin_until(lambda: self.action.wait_for_server(timeout_sec=0.05),
                        "the action server", node=node)

    def topic_result(self, rid: str, node):
        self.spin_until(lambda: any(r.rollout_id == rid for r in self.results),
                        f"the topic result of {rid}", timeout=180, node=node)
        return next(r for r in self.results if r.rollout_id == rid)

    def send(self, req, node, cancel_when=None):
        """Send ``req`` (a drdmp_core.RolloutRequest, or a RolloutRequest message) as a goal.

        Returns the goal handle, the feedback received, the result response (None if the
        goal was rejected) and the feedback that triggered ``cancel_when(feedback)``."""
        msg = request_to_msg(req) if hasattr(req, "sha256") else req
        feedback = []
        fut = self.action.send_goal_async(self.Action.Goal(request=msg),
                                          feedback_callback=lambda m: feedback.append(m.feedback))
        self.spin_until(fut.done, "the goal response", node=node)
        handle = fut.result()
        if not handle.accepted:
            return handle, feedback, None, None
        res = handle.get_result_async()
        trigger = []

        def cond():
            if cancel_when is not None and not trigger and feedback and cancel_when(feedback[-1]):
                trigger.append(feedback[-1])
                handle.cancel_goal_async()
            return res.done()

        self.spin_until(cond, "the goal's result", timeout=240, node=node)
        return handle, feedback, res.result(), (trigger[0] if trigger else None)


@pytest.fixture(scope="module")
def task():
    return ClothFoldTask()


@pytest.fixture(scope="module")
def mean_request(task):
    learner = make_cloth_learner(task, method="dmp", rollouts=2, seed=0)
    return make_requests(learner, learner.mean_trajectory())[0]


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("action")
    nodes = {"sim_backend": NodeProcess("sim_backend", {"real_time_factor": 1.0,
                                                        "joint_state_rate": 100.0}, cwd=tmp),
             # the played-back motion starts after its garment is simulated (wall seconds)
             "executor": NodeProcess("executor", {"execution_timeout": 120.0}, cwd=tmp)}
    client = Client()
    try:
        for n in nodes.values():
            n.wait_for(r"ready", timeout=DEADLINE)
        client.wire(nodes["executor"])
        yield client, nodes
    finally:
        client.close()
        stop_cleanly(nodes)


def _reset(client):
    assert client.call(Trigger, "/sim_backend/reset", Trigger.Request()).success


def _stages(feedback) -> list[str]:
    """The stages in the order received, repeats merged."""
    out = []
    for f in feedback:
        if not out or out[-1] != f.stage:
            out.append(f.stage)
    return out


@pytest.fixture(scope="module")
def done_goal(stack, mean_request):
    client, nodes = stack
    _reset(client)
    req = dataclasses.replace(mean_request, rollout_id="goal-done")
    _, feedback, res, _ = client.send(req, nodes["executor"])
    # feedback and result travel apart: the last moving feedback may come after the result
    client.spin_until(lambda: any(f.fraction == 1.0 for f in feedback), "the last feedback",
                      node=nodes["executor"])
    # its episode line is logged after the last joint state went out
    nodes["sim_backend"].wait_for(r"episode \d+:", timeout=DEADLINE)
    return req, feedback, res


def test_a_goal_is_executed_with_feedback_and_result(stack, done_goal):
    client, nodes = stack
    req, feedback, res = done_goal
    assert res.status == SUCCEEDED
    result = msg_to_result(res.result.result, n_steps=req.dmp.n_steps)
    assert result.status == "done" and result.reason == ""
    assert result.acc_t.shape == (req.dmp.n_steps,)
    assert (result.session, result.request_sha256, result.rollout_id) == (
        req.session, req.sha256, "goal-done")
    # the same result on the result topic (what bags record)
    assert client.topic_result("goal-done", nodes["executor"]).to_json() == result.to_json()
    # feedback: the stages in order (a goal that waited its turn starts with 'waiting')
    stages = _stages(feedback)
    if stages[0] == "waiting":
        stages = stages[1:]
    assert stages == ["planning", "waiting", "moving"], stages
    moving = [f for f in feedback if f.stage == "moving"]
    fractions = [f.fraction for f in moving]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0 and fractions[0] < 0.1
    assert all(f.rollout_id == "goal-done" for f in feedback)
    assert stamp_to_ns(moving[-1].duration) == result.total_ns
    # the executed trajectory: the simulator's joint states over the motion, exactly
    ex = res.result.executed
    assert list(ex.joint_names) == client.names and len(ex.points) == result.joint_states
    start = stamp_to_ns(ex.header.stamp)
    assert start == result.start_ns
    by_stamp = {s: q for s, q in client.states}
    for p in ex.points:
        assert np.array_equal(by_stamp[start + stamp_to_ns(p.time_from_start)], p.positions)
    # (the simulator starts a trajectory at its stamp, or on arrival if that is later)
    assert stamp_to_ns(ex.points[-1].time_from_start) >= result.total_ns
    assert np.array_equal(moving[-1].positions, ex.points[-1].positions)
    assert nodes["sim_backend"].count(r"episode \d+:") == 1


def test_cancel_while_moving_holds_the_arms(stack, mean_request, done_goal):
    client, nodes = stack
    sim = nodes["sim_backend"]
    _reset(client)
    goal_end = np.array(done_goal[2].result.executed.points[-1].positions)
    episodes = sim.count(r"episode \d+:")
    held_before = sim.count(r"\]: hold for \w+:")
    refused_before = sim.count(r"rejected hold")
    sent = {arm: len(v) for arm, v in client.sent.items()}
    req = dataclasses.replace(mean_request, rollout_id="goal-cancel")
    _, feedback, res, trigger = client.send(
        req, nodes["executor"], cancel_when=lambda f: f.stage == "moving" and f.fraction >= 0.3)
    assert trigger is not None
    assert res.status == CANCELED
    result = msg_to_result(res.result.result)
    assert (result.status, result.reason) == ("failed", "cancelled")
    assert "stopping" in _stages(feedback)
    # each controller was sent its trajectory, then a hold: one point at 0, zero velocities
    holds = {}
    for arm in ARMS:
        client.spin_until(lambda arm=arm: len(client.sent[arm]) >= sent[arm] + 2,
                          f"the hold of {arm}", node=nodes["executor"])
        hold = client.sent[arm][-1]
        assert stamp_to_ns(hold.header.stamp) == 0 and len(hold.points) == 1
        assert stamp_to_ns(hold.points[0].time_from_start) == 0
        assert list(hold.points[0].velocities) == [0.0] * 7
        holds.update(zip(hold.joint_names, hold.points[0].positions, strict=True))
    # the first hold stops the playback (both arms), the second holds the other arm
    sim.wait_for(r"\]: hold for \w+:", count=held_before + 2, timeout=DEADLINE)
    assert sim.count(r"hold for \w+: the rollout stops") == 1
    assert sim.count(r"rejected hold") == refused_before
    # the arms stay where they were held: idle joint states, the last ten all at the hold
    # (the first ones may have left the simulator before the second hold arrived)
    n0 = len(client.states)
    client.spin_until(lambda: len(client.states) >= n0 + 20, "idle joint states",
                      node=sim)
    held = np.array([holds[n] for n in client.names])
    for _, q in client.states[-10:]:
        assert np.array_equal(q, held)
    # ... half-way: away from the goal the whole motion reaches
    assert np.abs(held - goal_end).max() > 0.05, np.abs(held - goal_end).max()
    ex = res.result.executed
    stopped = stamp_to_ns(ex.points[-1].time_from_start)
    cancel_at = stamp_to_ns(trigger.elapsed)
    assert cancel_at <= stopped < result.total_ns
    print(f"\ncancel sent at {cancel_at / 1e9:.3f} s of the {result.total_ns / 1e9:.3f} s motion "
          f"(sim time); last joint state of the motion received at {stopped / 1e9:.3f} s")
    print(next(line for line in sim.output.splitlines() if "the rollout stops" in line))
    assert sim.count(r"episode \d+:") == episodes  # no episode, no images
    assert client.topic_result("goal-cancel", nodes["executor"]).status == "failed"


def test_an_invalid_goal_is_rejected_at_goal_time(stack, mean_request):
    client, nodes = stack
    ex = nodes["executor"]
    before = ex.count(r"rejected ExecuteRollout goal")
    nan_f = request_to_msg(dataclasses.replace(mean_request, rollout_id="goal-nan"))
    f = list(nan_f.f)
    f[5] = math.nan
    nan_f.f = f
    handle, _, res, _ = client.send(nan_f, ex)
    assert not handle.accepted and res is None
    line = ex.wait_for(r"rejected ExecuteRollout goal", count=before + 1, timeout=DEADLINE)
    assert "request.f" in line, line
    shape = request_to_msg(dataclasses.replace(mean_request, rollout_id="goal-shape"))
    shape.f_shape = [shape.f_shape[1], shape.f_shape[0]]
    handle, _, res, _ = client.send(shape, ex)
    assert not handle.accepted and res is None
    line = ex.wait_for(r"rejected ExecuteRollout goal", count=before + 2, timeout=DEADLINE)
    assert "request.f_shape" in line, line
    nameless = request_to_msg(mean_request)
    nameless.rollout_id = ""
    handle, _, res, _ = client.send(nameless, ex)
    assert not handle.accepted and res is None
    line = ex.wait_for(r"rejected ExecuteRollout goal", count=before + 3, timeout=DEADLINE)
    assert "request.rollout_id" in line, line
    assert ex.count(r"goal-nan|goal-shape") == 0  # neither was queued nor answered


def test_a_goal_the_envelope_refuses_ends_rejected_and_nothing_moves(stack, mean_request):
    client, nodes = stack
    sim = nodes["sim_backend"]
    _reset(client)
    episodes = sim.count(r"episode \d+:")
    sent = {arm: len(v) for arm, v in client.sent.items()}
    huge = dataclasses.replace(mean_request, rollout_id="goal-huge", f=mean_request.f * 1e3)
    _, feedback, res, _ = client.send(huge, nodes["executor"])
    assert res.status == ABORTED
    result = msg_to_result(res.result.result)
    assert result.status == "rejected" and result.reason, result
    assert not res.result.result.sent and len(res.result.executed.points) == 0
    assert "moving" not in _stages(feedback)
    assert client.topic_result("goal-huge", nodes["executor"]).reason == result.reason
    assert {arm: len(v) for arm, v in client.sent.items()} == sent  # nothing was sent
    assert sim.count(r"episode \d+:") == episodes


def test_a_goal_waits_for_the_topic_request_being_executed(stack, mean_request):
    client, nodes = stack
    ex, sim = nodes["executor"], nodes["sim_backend"]
    _reset(client)
    episodes = sim.count(r"episode \d+:")
    n_sent = len(client.sent["left_wam"])
    client.publish_request(dataclasses.replace(mean_request, rollout_id="topic-first"))
    # the goal is sent once the topic request's trajectory is on its way to the arms
    client.spin_until(lambda: len(client.sent["left_wam"]) > n_sent,
                      "the topic request's trajectory", node=ex)
    _, feedback, res, _ = client.send(
        dataclasses.replace(mean_request, rollout_id="goal-second"), ex)
    first = client.topic_result("topic-first", ex)
    assert first.status == "done", first  # not preempted
    sim.wait_for(r"episode \d+:", count=episodes + 1, timeout=DEADLINE)
    stages = _stages(feedback)
    assert stages[:2] == ["waiting", "planning"], stages  # it waited its turn
    # its turn came with the arms at the first rollout's goal, not at its start
    second = msg_to_result(res.result.result)
    assert res.status == ABORTED and second.status == "failed", second
    assert "not at the trajectory's start" in second.reason, second.reason
    assert len(client.sent["left_wam"]) == n_sent + 1  # the goal sent nothing


def test_the_simulator_holds_on_a_one_point_trajectory_as_jazzy_s_controller(stack, task):
    """Sent straight to the simulator: an empty trajectory is refused with the controller's
    text (and nothing changes), a one-point trajectory at time 0 farther than the start
    tolerance is refused, one at the arm's position holds it there; nothing moves."""
    from drdmp_ros.nodes._rollout_action import hold_trajectory

    client, nodes = stack
    sim = nodes["sim_backend"]
    _reset(client)
    pub = client.node.create_publisher(JointTrajectory, TOPIC.format(arm="left_wam"), 10)
    client.spin_until(lambda: pub.get_subscription_count() > 0, "the simulator's subscription")
    episodes = sim.count(r"episode \d+:")
    arm = task.scene.arm("left_wam")
    names = [task.scene.joint_names[i] for i in arm.q_idx]
    q0 = task.start_configuration()[arm.q_idx]
    refused = sim.count(r"rejected trajectory for left_wam: Empty trajectory received\.")
    pub.publish(JointTrajectory(joint_names=names))
    sim.wait_for(r"rejected trajectory for left_wam: Empty trajectory received\.",
                 count=refused + 1, timeout=DEADLINE)
    far = sim.count(r"rejected hold for left_wam: State tolerances failed")
    pub.publish(hold_trajectory(names, q0 + 0.2 * (np.arange(7) == 3)))
    line = sim.wait_for(r"rejected hold for left_wam: State tolerances failed", count=far + 1,
                        timeout=DEADLINE)
    assert "left_wam_j4" in line, line
    holds = sim.count(r"hold for left_wam: the arm holds its position")
    pub.publish(hold_trajectory(names, q0 + 0.01))
    sim.wait_for(r"hold for left_wam: the arm holds its position", count=holds + 1,
                 timeout=DEADLINE)
    n0 = len(client.states)
    client.spin_until(lambda: len(client.states) >= n0 + 5, "joint states", node=sim)
    q = client.states[-1][1]
    idx = [client.names.index(n) for n in names]
    np.testing.assert_array_equal(q[idx], q0 + 0.01)  # held where it was told, within 0.05
    assert sim.count(r"episode \d+:") == episodes
    client.node.destroy_publisher(pub)


def test_the_action_follows_the_node_s_namespace():
    """``~/execute_rollout`` is relative: an executor under /cell_a serves
    /cell_a/executor/execute_rollout (and not the un-namespaced name)."""
    import signal
    import subprocess
    import sys

    from drdmp_interfaces.action import ExecuteRollout

    from drdmp_ros._stack import node_environment

    proc = subprocess.Popen([sys.executable, "-u", "-m", "drdmp_ros.nodes.executor", "--ros-args",
                             "-r", "__ns:=/cell_a"], env=node_environment(),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    client = RosClient()
    try:
        inside = ActionClient(client.node, ExecuteRollout, "/cell_a/executor/execute_rollout")
        client.spin_until(lambda: inside.server_is_ready() or proc.poll() is not None,
                          "the namespaced action server")
        assert proc.poll() is None and inside.server_is_ready()
        client.spin_until(lambda: ("executor", "/cell_a") in
                          client.node.get_node_names_and_namespaces(), "the node in the graph")
        names = dict(client.node.get_service_names_and_types_by_node("executor", "/cell_a"))
        assert "/cell_a/executor/execute_rollout/_action/send_goal" in names
        assert all(n.startswith("/cell_a/executor/") for n in names), sorted(names)
    finally:
        client.close()
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0 and "Traceback" not in out, out[-3000:]
