"""Malformed inputs to sim_backend, executor and learner are rejected with a logged reason, and
every node keeps working (it still executes, answers and validates afterwards). The learner's,
executor's and vision node's topics carry drdmp_interfaces messages (issue 15): their malformed
inputs are typed messages with values that do not convert."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from ros_client import DEADLINE, RosClient
from stack_processes import NodeProcess

from drdmp_ros._env import ensure_ros_environment

ensure_ros_environment()

from drdmp_interfaces.msg import RewardTerms as RewardTermsMsg  # noqa: E402
from drdmp_interfaces.msg import RolloutRequest as RequestMsg  # noqa: E402
from drdmp_interfaces.msg import RolloutResult as ResultMsg  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from drdmp_core import LearningSession, RewardTerms, RolloutResult  # noqa: E402
from drdmp_core.tasks import ClothFoldTask, make_cloth_learner  # noqa: E402
from drdmp_ros._msgs import joint_trajectory  # noqa: E402
from drdmp_ros._qos import LATCHED, RELIABLE  # noqa: E402
from drdmp_ros._wire import (  # noqa: E402
    msg_to_result,
    request_to_msg,
    result_to_msg,
    reward_terms_to_msg,
)

pytestmark = [pytest.mark.ros, pytest.mark.slow]

LEFT = "/left_wam/joint_trajectory_controller/joint_trajectory"


class Client(RosClient):
    """Publishers of what the executor, the vision node and the arms' controllers send."""

    name = "stack_inputs_test"

    def setup(self, n):
        self.traj = n.create_publisher(JointTrajectory, LEFT, 10)
        self.js = n.create_publisher(JointState, "/joint_states", 10)
        self.request = n.create_publisher(RequestMsg, "/learner/rollout_request", LATCHED)
        self.result = n.create_publisher(ResultMsg, "/executor/rollout_result", RELIABLE)
        self.reward = n.create_publisher(RewardTermsMsg, "/vision_reward/reward", RELIABLE)
        self.results = []  # each as the record's JSON object
        n.create_subscription(ResultMsg, "/executor/rollout_result", lambda m: self.results
                              .append(json.loads(msg_to_result(m).to_json())), RELIABLE)


def with_fields(msg, **fields):
    """``msg`` with ``fields`` set to other values (what a faulty node sends)."""
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


def set_param(client, node: str, name: str, value):
    v = ParameterValue()
    if isinstance(value, str):
        v.type, v.string_value = ParameterType.PARAMETER_STRING, value
    else:
        v.type, v.double_value = ParameterType.PARAMETER_DOUBLE, float(value)
    req = SetParameters.Request(parameters=[Parameter(name=name, value=v)])
    return client.call(SetParameters, f"/{node}/set_parameters", req).results[0]


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("inputs")
    nodes = {"sim_backend": NodeProcess("sim_backend", cwd=tmp),
             "executor": NodeProcess("executor", cwd=tmp),
             "learner": NodeProcess("learner", {"autostart": False, "rollouts": 4,
                                                "checkpoint_dir": str(tmp / "session")}, cwd=tmp)}
    client = Client()
    try:
        for n in nodes.values():
            n.wait_for(r"ready", timeout=DEADLINE)
        yield client, nodes
    finally:
        client.close()
        codes = {name: n.stop() for name, n in nodes.items()}
    assert codes == {"sim_backend": 0, "executor": 0, "learner": 0}, codes
    for n in nodes.values():
        assert "Traceback" not in n.output, n.output[-3000:]


def test_bad_trajectories_are_rejected_by_the_simulator(stack):
    client, nodes = stack
    sim = nodes["sim_backend"]
    client.spin_until(lambda: client.traj.get_subscription_count() > 0, "sim subscription")
    task = ClothFoldTask()
    arm = task.scene.arm("left_wam")
    q0 = task.start_configuration()[arm.q_idx]
    q = np.repeat(q0[None], 10, axis=0)
    cases = {
        "wrong joint names": joint_trajectory([f"x{i}" for i in range(7)], q, 10**9, 0),
        "one joint missing": joint_trajectory(arm.joint_names[:6], q[:, :6], 10**9, 0),
        "NaN": joint_trajectory(arm.joint_names, np.where(np.arange(7) == 2, np.nan, q), 10**9, 0),
        "far from the arm": joint_trajectory(arm.joint_names, q + 0.3 * (np.arange(7) == 0),
                                             10**9, 0),
        "beyond a joint limit": joint_trajectory(  # from the arm's position, later beyond
            arm.joint_names, q + 10.0 * (np.arange(10) >= 5)[:, None] * (np.arange(7) == 0),
            10**9, 0),
    }
    bad_count = joint_trajectory(arm.joint_names, q, 10**9, 0)
    bad_count.points[3].positions = bad_count.points[3].positions[:5]
    cases["5 positions for 7 joints"] = bad_count
    backwards = joint_trajectory(arm.joint_names, q, 10**9, 0)
    backwards.points[4].time_from_start = backwards.points[3].time_from_start
    cases["times not increasing"] = backwards
    # the reasons a JointTrajectoryController gives (joint_trajectory_controller.cpp), then
    # the simulator's own: non-finite values, the arm's limits
    reasons = ["Incoming joint x0 doesn't match the controller's joints.",
               "Joints on incoming trajectory don't match the controller joints.",
               "is not a finite number", "State tolerances failed for joint 0",
               "leaves its position range",
               "Mismatch between joint_names size (7) and positions (5) at point #3.",
               "Time between points 3 and 4 is not strictly increasing"]
    for i, (msg, reason) in enumerate(zip(cases.values(), reasons, strict=True)):
        client.traj.publish(msg)
        line = sim.wait_for(r"rejected trajectory for left_wam", count=i + 1, timeout=DEADLINE)
        assert reason in line, (reason, line)
    # a valid trajectory for one arm only: the simulated garment needs both, nothing moves
    client.traj.publish(joint_trajectory(arm.joint_names, q, 10**9, 0))
    line = sim.wait_for(r"rejected the trajectory of \['left_wam'\]", timeout=DEADLINE)
    assert "no trajectory for ['right_wam']" in line
    assert sim.count(r"episode \d+:") == 0  # nothing moved
    res = client.call(Trigger, "/sim_backend/reset", Trigger.Request())
    assert res.success and sim.alive()


def test_bad_requests_and_states_are_rejected_by_the_executor_which_still_executes(stack):
    client, nodes = stack
    ex = nodes["executor"]
    client.spin_until(lambda: client.request.get_subscription_count() > 0, "executor subscription")
    task = ClothFoldTask()
    session = LearningSession(make_cloth_learner(task, method="dmp", rollouts=2, seed=3), None)
    good = session.next_request()
    nt, d = good.f.shape
    nan = good.f.ravel().tolist()
    nan[5 * d + 2] = math.nan
    for i, (msg, reason) in enumerate([
            (with_fields(request_to_msg(good), f=nan), "request.f: expected finite values"),
            (with_fields(request_to_msg(good), f_shape=[nt - 1, d]),
             "request.f_shape: expected (Nt, d)"),
            (with_fields(request_to_msg(good), f=nan[:-1]), "request.f: expected"),
            (with_fields(request_to_msg(good), request_digest="0" * 64),
             "is not the sha256 of the request's content")]):
        client.request.publish(msg)
        line = ex.wait_for(r"rejected rollout request", count=i + 1, timeout=DEADLINE)
        assert reason in line, (reason, line)
    bad_js = JointState(name=["left_wam_j1", "left_wam_j2"], position=[0.1])
    client.js.publish(bad_js)
    ex.wait_for(r"rejected joint state: 2 names but 1 positions", timeout=DEADLINE)
    # still working: a valid request is planned, executed on the simulator and reported
    client.call(Trigger, "/scene_ready", Trigger.Request())
    client.request.publish(request_to_msg(good))
    client.spin_until(lambda: any(r["rollout_id"] == good.rollout_id for r in client.results),
                      "the result of the valid request", timeout=180)
    res = next(r for r in client.results if r["rollout_id"] == good.rollout_id)
    assert res["status"] in ("done", "rejected"), res
    if res["status"] == "done":
        assert len(res["acc_t"]) == task.n_steps and np.all(np.isfinite(res["acc_t"]))
    assert ex.alive()


def test_learner_ignores_unasked_rollouts_and_validates_parameters(stack):
    client, nodes = stack
    learner = nodes["learner"]
    client.spin_until(lambda: client.result.get_subscription_count() > 0
                      and client.reward.get_subscription_count() > 0, "learner subscriptions")
    unasked = RolloutResult(rollout_id="e0042-k99", status="done", acc_t=np.zeros(100),
                            time_scale=1.0, dt=0.04, total_ns=4 * 10**9, ik_residual=0.0,
                            start_ns=10**9, end_ns=5 * 10**9, joint_states=100, final_error=0.0)
    client.result.publish(result_to_msg(unasked))
    learner.wait_for(r"ignored a rollout result for rollout 'e0042-k99'", timeout=DEADLINE)
    terms = RewardTerms(rollout_id="e0042-k99", status="scored", R_color=0.1, R_depth=0.1,
                        a=0.5, b=0.3, ratio=1.1, valid=True, message="", image_ns=6 * 10**9)
    client.reward.publish(reward_terms_to_msg(terms))
    learner.wait_for(r"ignored reward terms for rollout 'e0042-k99'", timeout=DEADLINE)
    client.reward.publish(with_fields(reward_terms_to_msg(terms), status="maybe"))
    learner.wait_for(r"ignored reward terms: reward.status: expected one of", timeout=DEADLINE)
    client.reward.publish(with_fields(reward_terms_to_msg(terms), rollout_id="x",
                                      r_color=math.nan))
    learner.wait_for(r"ignored reward terms: reward.R_color: expected a finite number",
                     timeout=DEADLINE)
    # parameters: the session's method is fixed, eta is validated, epsilon can change
    res = set_param(client, "learner", "method", "dmp")
    assert not res.successful and "cannot change" in res.reason
    res = set_param(client, "learner", "epsilon", -1.0)
    assert not res.successful and "epsilon" in res.reason
    res = set_param(client, "learner", "epsilon", 0.3)
    assert res.successful, res.reason
    # nothing was recorded, and the learner still answers its services
    saved = client.call(Trigger, "/learner/save", Trigger.Request())
    assert saved.success
    session = LearningSession.open(saved.message.removeprefix("saved to "))
    assert session.received == 0 and session.epoch == 0
    assert session.learner.config.epsilon == 0.3
    assert learner.alive()


@pytest.mark.parametrize("name, params, word", [
    ("learner", {"method": "xyz"}, "method: expected one of"),
    ("learner", {"rollouts": "abc"}, "expecting type 'INTEGER'"),
    ("learner", {"epsilon": -1.0}, "epsilon"),
    ("executor", {"envelope_mode": "fast"}, "envelope_mode"),
    ("executor", {"limits_config": "/nonexistent/limits.yaml"}, "limits_config: "),
    ("learner", {"acceleration_limits": [0.0, 1.0]}, "acceleration_limits: acceleration: "
                                                     "expected 7 or 14 values > 0"),
    ("sim_backend", {"max_time_scale": 0.5}, "max_time_scale"),
    ("sim_backend", {"depth_encoding": "8UC1"}, "depth_encoding"),
])
def test_bad_parameters_stop_a_node_with_one_readable_line(tmp_path, name, params, word):
    node = NodeProcess(name, {**params, "checkpoint_dir": str(tmp_path / "s")}
                       if name == "learner" else params, cwd=tmp_path)
    assert node.proc.wait(timeout=120) == 2
    node.wait_for(word, timeout=30)
    assert "Traceback" not in node.output, node.output
