"""Executor node: rollout request -> DMP -> IK -> safety envelope -> JointTrajectory per arm.

For each rollout request of the learner (``request_topic``, drdmp_interfaces/msg/RolloutRequest,
docs/ros_stack.md) the node

1. integrates the DMP, solves the IK and checks reachability and the safety envelope
   (:func:`drdmp_core.tasks.plan_rollout`) on the continuous motion a JointTrajectoryController
   makes of the points it is sent: a motion outside the joint velocity or acceleration limits
   is slowed down (``envelope_mode: scale``, up to ``max_time_scale``) or rejected with its
   reason, one leaving a joint's range or a gripper pose out of reach is rejected; nothing
   outside the limits is ever sent (the limits and envelope settings are shared with the
   learner and the simulator: :mod:`drdmp_ros.nodes._limits`);
2. checks that the robot (``/joint_states``) is at the trajectory's start (``start_tolerance``,
   waiting up to ``start_wait`` for joint states that say so; otherwise status ``failed``);
3. publishes one trajectory_msgs/JointTrajectory per arm, on the topics a ros2_control
   joint_trajectory_controller listens on, both stamped with the same start time: the points
   with the velocities the envelope checked (the clamped cubic spline's, exactly zero at the
   last point, as Jazzy's controller requires by default);
4. waits until joint states stamped at or after the trajectory's end have arrived for every
   joint, with the robot within ``goal_tolerance`` of the goal (or ``execution_timeout``
   wall-clock seconds beyond the trajectory's duration: status ``failed``). Stamps are ROS
   time: wall time on real robots, the simulator's /clock with ``use_sim_time`` (the simulator
   runs faster than real time);
5. publishes the executed trajectory (the joint states received, sample-and-hold over joints)
   and the rollout result: status, reason, the per-step acceleration cost, timing.

Requests already answered are answered again from a cache (the learner re-sends a request
whose result it missed). The cache, the queue and every result are keyed by the request's
``session`` and the sha256 of its content (:meth:`drdmp_core.RolloutRequest.sha256`), which
every result echoes (``session``, ``request_sha256``): a request under an id the learner will use
later, another session's request, a higher ``attempt`` (the learner lost the rollout's images
and asks for it to be executed again) are other requests, executed for themselves, and the
learner refuses an answer that names another request. A request arriving while another
executes waits its turn. A request whose DMP lasts longer than ``max_duration`` is answered
``rejected`` with the reason, before anything is planned.

The node also serves the ExecuteRollout action on ``~/execute_rollout``
(:mod:`drdmp_ros.nodes._rollout_action`): a goal is a request that joins the same queue (its
result is also published on the result topic), with feedback of the motion's progress; a
cancel stops the arms (each controller is sent a hold at the latest joint positions).
"""

from __future__ import annotations

import math
import sys
import time
from collections import OrderedDict

import numpy as np
from builtin_interfaces.msg import Duration
from drdmp_interfaces.msg import RolloutRequest as RequestMsg
from drdmp_interfaces.msg import RolloutResult as ResultMsg
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from drdmp_core import RolloutResult
from drdmp_core.tasks import ClothFoldTask, ClothTaskConfig, plan_rollout
from drdmp_ros._msgs import joint_trajectory, ns_to_stamp, stamp_to_ns
from drdmp_ros._qos import LATCHED, RELIABLE, STATE
from drdmp_ros._wire import msg_to_request, result_to_msg
from drdmp_ros.nodes._limits import declare_execution
from drdmp_ros.nodes._params import param_reader
from drdmp_ros.nodes._rollout_action import RolloutAction, not_planned
from drdmp_ros.nodes._run import guarded, spin_node


class Executor(Node):
    """See the module docstring; parameters are declared in ``__init__``."""

    def __init__(self):
        super().__init__("executor")
        p = param_reader(self)
        scene = p("scene_config", "", "dual-arm scene YAML ('' = config/dual_arm.yaml)")
        self.request_topic = p("request_topic", "learner/rollout_request", "rollout requests")
        self.result_topic = p("result_topic", "executor/rollout_result", "rollout results")
        executed = p("executed_topic", "executor/executed_trajectory",
                     "executed joint trajectory of each rollout")
        js_topic = p("joint_states_topic", "joint_states", "sensor_msgs/JointState input")
        topic_fmt = p("trajectory_topic_format",
                      "{arm}/joint_trajectory_controller/joint_trajectory",
                      "per-arm JointTrajectory topic; {arm} is replaced by the arm name")
        names = list(p("joint_names", [""], "robot joint names in scene order (14); [''] = "
                       "the scene's names"))
        self.start_tol = p("start_tolerance", 0.05, "rad: largest start deviation accepted")
        self.goal_tol = p("goal_tolerance", 0.1, "rad: largest final deviation of a done rollout")
        self.start_wait = p("start_wait", 2.0, "s to wait for joint states at the start before "
                            "reporting that the robot is elsewhere")
        self.lead = p("start_lead", 0.1, "s between publishing and the trajectory's start")
        self.timeout = p("execution_timeout", 20.0,
                         "wall-clock s beyond the trajectory's duration before giving up")
        self.max_duration = p("max_duration", 60.0, "s: longest DMP duration accepted (a "
                              "longer request is rejected with the reason)")
        self.task = ClothFoldTask(ClothTaskConfig(), scene_path=scene or None)
        sc = self.task.scene
        self.limits, self.envelope = declare_execution(p, sc)
        self.names = tuple(sc.joint_names) if names == [""] else tuple(names)
        if len(self.names) != sc.nq:
            raise ValueError(f"joint_names: expected {sc.nq} names, got {len(self.names)}")
        self.arms = [(a.name, np.asarray(a.q_idx)) for a in sc.arms]
        self.task.start_configuration()  # solve the start IK now, not in the first rollout

        self.cache: OrderedDict[tuple[str, str], RolloutResult] = OrderedDict()
        self.queue: list = []  # [(key, request)]
        self.active = None  # the rollout being executed
        self.latest = {}    # joint name -> (stamp_ns, position)
        self.rejected = 0
        self.errors = 0
        self.executed = 0

        self.pub_result = self.create_publisher(ResultMsg, self.result_topic, RELIABLE)
        self.pub_exec = self.create_publisher(JointTrajectory, executed, RELIABLE)
        self.pub_arm = {arm: self.create_publisher(JointTrajectory, topic_fmt.format(arm=arm), 10)
                        for arm, _ in self.arms}
        self.create_subscription(RequestMsg, self.request_topic, guarded(self)(self.on_request),
                                 LATCHED)
        self.create_subscription(JointState, js_topic, guarded(self)(self.on_joint_state), STATE)
        self.create_timer(0.05, guarded(self)(self.tick),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.action = RolloutAction(self)  # ~/execute_rollout: goals join the same queue
        self.get_logger().info(
            f"executor ready: arms {[a for a, _ in self.arms]}, envelope "
            f"{self.envelope['mode']}, acceleration limits {self.limits.acceleration.tolist()}")

    # ------------------------------------------------------------------ inputs
    def on_request(self, msg: RequestMsg) -> None:
        try:
            req = msg_to_request(msg)
        except ValueError as exc:
            self.rejected += 1
            self.get_logger().warning(f"rejected rollout request: {exc}")
            return
        rid, key = req.rollout_id, (req.session, req.sha256)  # what was asked, by whom
        if key in self.cache:
            self.get_logger().info(f"{rid}: already executed, sending its result again")
            self.pub_result.publish(result_to_msg(self.cache[key]))
        elif (self.active is None or self.active["key"] != key) and \
                all(k != key for k, _ in self.queue):
            self.queue.append((key, req))
            self.tick()

    def on_joint_state(self, msg: JointState) -> None:
        if len(msg.name) != len(msg.position):
            self.rejected += 1
            self.get_logger().warning(
                f"rejected joint state: {len(msg.name)} names but {len(msg.position)} positions")
            return
        if not all(math.isfinite(q) for q in msg.position):
            self.rejected += 1
            self.get_logger().warning("rejected joint state: NaN or infinite position")
            return
        stamp = stamp_to_ns(msg.header.stamp)
        for n, q in zip(msg.name, msg.position, strict=True):
            self.latest[n] = (stamp, q)
        a = self.active
        if a is not None and a.get("start") is not None and stamp >= a["start"]:
            a["samples"].append((stamp, self._current()))
            self.action.moving(a)
            if stamp >= a["end"]:
                self.tick()

    def _current(self) -> np.ndarray | None:
        if any(n not in self.latest for n in self.names):
            return None
        return np.array([self.latest[n][1] for n in self.names])

    # ------------------------------------------------------------------ the rollout
    def tick(self) -> None:
        if self.active is None and self.queue:
            self._begin(*self.queue.pop(0))
        a = self.active
        if self.action.tick(a) or a is None:  # (a cancelled goal is over)
            return
        waited = time.monotonic() - a["created"]
        if a["start"] is None:  # waiting for joint states and for the arms' controllers
            q = self._current()
            deaf = [arm for arm, pub in self.pub_arm.items() if pub.get_subscription_count() == 0]
            if q is not None and not deaf:
                dev = np.abs(q - a["plan"].q[0])
                if dev.max() <= self.start_tol or waited > self.start_wait:
                    self._send(a, q, dev)
            elif waited > self.timeout:
                self._finish(a, "failed", f"no controller subscribed for {deaf}" if deaf else
                             "no joint states received for every joint")
            return
        at_end = all(n in self.latest and self.latest[n][0] >= a["end"] for n in self.names)
        if at_end:
            # the end time alone could be another motion's (e.g. one a killed executor sent,
            # whose states arrive now): the robot must also be at this trajectory's goal
            miss = np.abs(self._current() - a["plan"].q[-1])
            if miss.max() <= self.goal_tol:
                self._finish(a, "done", "")
                return
        if waited > a["plan"].total_ns * 1e-9 + self.timeout:
            if at_end:
                j = int(np.argmax(miss))
                why = (f"the robot ended {miss[j]:.3f} rad from the goal at joint "
                       f"{self.names[j]} (goal_tolerance {self.goal_tol:g})")
            else:
                why = f"the robot did not report reaching the trajectory's end within " \
                      f"{self.timeout:g} s"
            self._finish(a, "failed", why)

    def _begin(self, key, req) -> None:
        duration = req.dmp.duration
        goal = self.action.take(req)  # an ExecuteRollout goal's request, or None
        if duration > self.max_duration:  # refused before the plan (IK, envelope) is made
            plan = not_planned(req, f"the DMP lasts {duration:g} s, longer than "
                                    f"max_duration {self.max_duration:g} s")
        else:
            plan = plan_rollout(self.task, req, self.limits, **self.envelope)
        self.active = {"id": req.rollout_id, "attempt": req.attempt, "key": key, "plan": plan,
                       "goal": goal,
                       "created": time.monotonic(),
                       "start": None,
                       "end": None, "samples": []}
        if plan.status == "rejected":
            self._finish(self.active, "rejected", plan.reason)
        elif plan.time_scale > 1.0:
            self.get_logger().info(f"{req.rollout_id}: slowed down x{plan.time_scale:.3f} to "
                                   f"stay within the joint limits")

    def _send(self, a, q_now: np.ndarray, dev: np.ndarray) -> None:
        plan = a["plan"]
        if plan.status != "done" or plan.acc_t is None:  # never send what the envelope refused
            self._finish(a, "rejected", plan.reason or "not admissible")
            return
        if dev.max() > self.start_tol:
            j = int(np.argmax(dev))
            self._finish(a, "failed", f"the robot is not at the trajectory's start: joint "
                                      f"{self.names[j]} is {dev[j]:.3f} rad away "
                                      f"(start_tolerance {self.start_tol:g})")
            return
        start = self.get_clock().now().nanoseconds + int(self.lead * 1e9)
        a["start"], a["end"] = start, start + plan.total_ns
        for arm, idx in self.arms:  # the velocities the envelope checked (zero at both ends)
            self.pub_arm[arm].publish(joint_trajectory([self.names[i] for i in idx], plan.q[:, idx],
                                                       plan.total_ns, start, plan.qd[:, idx]))

    def _finish(self, a, status: str, reason: str) -> None:
        if self.active is a:  # first: whatever happens below, this rollout is over
            self.active = None
        plan, samples, done = a["plan"], a["samples"], status == "done"
        final_error = None
        if done:
            self.executed += 1
            final_error = float(np.abs(samples[-1][1] - plan.q[-1]).max()) if samples else None
        result = RolloutResult(
            rollout_id=a["id"], attempt=a["attempt"], status=status, reason=reason,
            acc_t=plan.acc_t if done else None, time_scale=plan.time_scale, dt=plan.dt,
            total_ns=plan.total_ns, ik_residual=plan.ik_residual, start_ns=a["start"],
            end_ns=a["end"], joint_states=len(samples), final_error=final_error,
            session=a["key"][0], request_sha256=a["key"][1])
        if samples:
            self.pub_exec.publish(self._executed(a))
        if status != "failed":  # failures are not cached: a re-sent request is tried again
            self.cache[a["key"]] = result
            while len(self.cache) > 200:
                self.cache.popitem(last=False)
        text = f"{a['id']}: {status}" + (f" ({reason})" if reason else "")
        if status == "done":  # (an rclpy call site must keep one severity)
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)
        self.pub_result.publish(result_to_msg(result))
        self.action.finish(a, result)

    def _executed(self, a) -> JointTrajectory:
        msg = JointTrajectory()
        msg.header.stamp = ns_to_stamp(a["start"])
        msg.joint_names = list(self.names)
        for stamp, q in a["samples"]:
            if q is None:
                continue
            msg.points.append(JointTrajectoryPoint(
                positions=q.tolist(), time_from_start=ns_to_stamp(stamp - a["start"], Duration)))
        return msg


def main(args: list[str] | None = None) -> int:
    return spin_node("executor", Executor, args, events_executor=True)


if __name__ == "__main__":
    sys.exit(main())
