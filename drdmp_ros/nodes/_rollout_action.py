"""The executor's ``~/execute_rollout`` action server (drdmp_interfaces/action/ExecuteRollout).

A goal is a rollout request; it joins the executor's one queue with the learner's topic requests
(one motion at a time, never preempting the rollout being executed: a goal waits its turn) and
goes through the same states (:mod:`drdmp_ros.nodes.executor`). The executor calls this class
from a few hooks:

- :meth:`RolloutAction.take` when a request leaves the queue (feedback ``planning``),
- :meth:`RolloutAction.tick` on every tick with the rollout being executed (acts on a cancel
  request; feedback ``waiting`` while the robot is not at the start or a controller is deaf),
- :meth:`RolloutAction.moving` with each joint state of the motion (feedback ``moving``:
  elapsed ROS time since the trajectory's start, its fraction of the planned duration, the
  latest positions),
- :meth:`RolloutAction.finish` with the rollout's result (the goal's result: the
  RolloutResult, also published on the result topic, and the executed trajectory).

Statuses: a goal whose request does not convert (:func:`drdmp_ros._wire.msg_to_request`:
NaN, wrong ``f_shape``, a DMP the core refuses, a wrong ``request_digest``) is rejected at goal
time (GoalResponse.REJECT, one warning line). An accepted goal ends SUCCEEDED when its rollout is
``done``, ABORTED when it is ``rejected`` (the safety envelope refused it: nothing moved; the
result says why) or ``failed``, CANCELED when it was cancelled (result ``failed``, reason
``cancelled``). A goal is always executed: the executor's cache answers only re-sent topic
requests.

Cancel: a queued goal leaves the queue; a goal whose trajectory was not yet sent ends there; a
moving one is stopped by sending each arm's controller what Jazzy's JointTrajectoryController
commands itself when its action goal is cancelled (``set_hold_position``): one point at
``time_from_start`` 0, ``header.stamp`` 0 (start now), the arm's latest joint positions, with
zero velocities. (An empty trajectory would not do: that controller refuses it with "Empty
trajectory received." and keeps moving.)
"""

from __future__ import annotations

import math
import time
from types import SimpleNamespace

import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.task import Future
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from drdmp_core import duration_ns
from drdmp_ros._msgs import ns_to_stamp
from drdmp_ros._wire import msg_to_request, result_to_msg

FEEDBACK_PERIOD = 0.5  # s (wall clock) between repeated planning/waiting feedback messages


def not_planned(req, reason: str) -> SimpleNamespace:
    """A plan stand-in for a request answered before it is planned (no IK, no envelope).

    Parameters
    ----------
    req : drdmp_core.RolloutRequest
    reason : str

    Returns
    -------
    plan : SimpleNamespace
        ``status`` "rejected", ``acc_t`` None, ``time_scale`` 1, ``dt`` and ``total_ns`` of the
        request's DMP, ``ik_residual`` NaN, ``reason``.
    """
    return SimpleNamespace(status="rejected", acc_t=None, time_scale=1.0, dt=req.dmp.dt,
                           total_ns=max(1, duration_ns(req.dmp.duration)),
                           ik_residual=math.nan, reason=reason)


def hold_trajectory(names, q) -> JointTrajectory:
    """One arm's hold command: Jazzy's JointTrajectoryController's own ``set_hold_position``.

    Parameters
    ----------
    names : sequence of str, length n
        The arm's joints.
    q : array_like, shape (n,)
        rad: the positions to hold (the latest joint state).

    Returns
    -------
    msg : JointTrajectory
        ``header.stamp`` 0 (start on arrival), one point at ``time_from_start`` 0 with the
        positions and zero velocities.
    """
    q = np.asarray(q, dtype=np.float64)
    msg = JointTrajectory(joint_names=list(names))
    msg.points.append(JointTrajectoryPoint(positions=q.tolist(),
                                           velocities=[0.0] * q.size))
    return msg


class _Goal:
    """One accepted goal: its handle, its converted request, the future its result completes."""

    def __init__(self, handle, req):
        self.handle, self.req = handle, req
        self.future = Future()
        self.cancel = False      # a cancel request was accepted
        self.stage = ""          # the last feedback stage sent
        self.sent_at = -math.inf  # wall clock of the last feedback


class RolloutAction:
    """The ExecuteRollout action server of an :class:`drdmp_ros.nodes.executor.Executor`.

    Parameters
    ----------
    node : Executor
        Uses its ``queue``, ``active``, ``names``, ``arms``, ``latest``, ``pub_arm``,
        ``errors``, ``tick()``, ``_finish()`` and ``_executed()``.
    name : str
        The action's name (relative: it follows the node's namespace).
    """

    def __init__(self, node, name: str = "~/execute_rollout"):
        from drdmp_interfaces.action import ExecuteRollout

        self.node, self.Action = node, ExecuteRollout
        self.goals: dict[int, _Goal] = {}  # id(request) -> goal, while queued or executing
        self.server = ActionServer(node, ExecuteRollout, name, execute_callback=self._execute,
                                   goal_callback=self._on_goal,
                                   cancel_callback=self._on_cancel)
        self.cancelled = 0

    # ------------------------------------------------------------------ rclpy callbacks
    def _on_goal(self, goal) -> GoalResponse:
        try:
            req = msg_to_request(goal.request)
        except ValueError as exc:
            self.node.rejected += 1
            self.node.get_logger().warning(f"rejected ExecuteRollout goal: {exc}")
            return GoalResponse.REJECT
        self.node.get_logger().info(f"{req.rollout_id}: ExecuteRollout goal accepted")
        return GoalResponse.ACCEPT

    def _on_cancel(self, handle) -> CancelResponse:
        goal = next((g for g in self.goals.values() if g.handle is handle), None)
        if goal is None:  # finished meanwhile
            return CancelResponse.REJECT
        goal.cancel = True  # acted on in tick(), after rclpy has marked the goal canceling
        return CancelResponse.ACCEPT

    async def _execute(self, handle):
        result = self.Action.Result()
        goal = None
        try:
            req = msg_to_request(handle.request.request)  # converted at goal time already
            goal = _Goal(handle, req)
            self.goals[id(req)] = goal
            self.node.queue.append(((req.session, req.sha256), req))
            self._feedback(goal, "waiting")  # its turn comes when the queue reaches it
            self.node.tick()
            status, result = await goal.future
        except Exception as exc:  # never leave a goal without an answer
            if goal is not None and self.goals.pop(id(goal.req), None) is not None:
                self.node.queue[:] = [e for e in self.node.queue if e[1] is not goal.req]
            self.node.errors += 1
            self.node.get_logger().error(f"ExecuteRollout: unexpected {type(exc).__name__}: "
                                         f"{exc}")
            result.result.status, result.result.reason = "failed", f"executor error: {exc}"
            handle.abort()
            return result
        if status == "done":
            handle.succeed()
        elif goal.cancel and handle.is_cancel_requested:
            handle.canceled()
        else:
            handle.abort()
        return result

    # ------------------------------------------------------------------ executor hooks
    def take(self, req) -> _Goal | None:
        """The goal of ``req`` (a request just taken from the queue), if it is one."""
        goal = self.goals.get(id(req))
        if goal is None or goal.req is not req:
            return None
        self._feedback(goal, "planning")
        return goal

    def tick(self, a: dict) -> bool:
        """Act on cancel requests (of queued goals and of ``a``, the rollout being executed)
        and repeat waiting feedback; True if ``a`` is over."""
        for key, req in list(self.node.queue):
            goal = self.goals.get(id(req))
            if goal is not None and goal.cancel:
                self.node.queue.remove((key, req))
                self._cancel_unsent(goal, key)
            elif goal is not None:
                self._feedback(goal, "waiting")
        goal = a.get("goal") if a is not None else None
        if goal is None:
            return False
        if goal.cancel:
            if a["start"] is not None:
                self._hold(a)
            self.node._finish(a, "failed", "cancelled")
            return True
        if a["start"] is None:
            self._feedback(goal, "waiting", a)
        return False

    def moving(self, a: dict) -> None:
        """Feedback ``moving`` for the joint state just appended to ``a["samples"]``."""
        goal = a.get("goal")
        if goal is not None and not goal.cancel:
            self._feedback(goal, "moving", a)

    def finish(self, a: dict, result) -> None:
        """Complete the goal of ``a`` (if it is one) with ``result`` (a RolloutResult)."""
        goal = a.get("goal")
        if goal is None:
            return
        self.goals.pop(id(goal.req), None)
        out = self.Action.Result()
        out.result = result_to_msg(result)
        if a["samples"]:
            out.executed = self.node._executed(a)
        else:
            out.executed.joint_names = list(self.node.names)
        if goal.cancel:
            self.cancelled += 1
        goal.future.set_result((result.status, out))

    # ------------------------------------------------------------------ internals
    def _cancel_unsent(self, goal: _Goal, key) -> None:
        """A queued goal cancelled: answered failed/cancelled without being planned."""
        req = goal.req
        a = {"id": req.rollout_id, "attempt": req.attempt, "key": key, "goal": goal,
             "plan": not_planned(req, ""), "created": time.monotonic(), "start": None,
             "end": None, "samples": []}
        self.node._finish(a, "failed", "cancelled")

    def _hold(self, a: dict) -> None:
        """Stop the arms: each controller is sent a hold at its joints' latest positions."""
        node = self.node
        self._feedback(a["goal"], "stopping", a)
        for arm, idx in node.arms:
            names = [node.names[i] for i in idx]
            if all(n in node.latest for n in names):
                node.pub_arm[arm].publish(hold_trajectory(names,
                                                          [node.latest[n][1] for n in names]))
            else:
                node.get_logger().warning(f"{a['id']}: no joint state of {arm} to hold at")
        node.get_logger().info(f"{a['id']}: cancelled, the arms were sent a hold")

    def _feedback(self, goal: _Goal, stage: str, a: dict | None = None) -> None:
        now = time.monotonic()
        if stage in ("planning", "waiting") and stage == goal.stage and \
                now - goal.sent_at < FEEDBACK_PERIOD:
            return
        goal.stage, goal.sent_at = stage, now
        node, req = self.node, goal.req
        fb = self.Action.Feedback(rollout_id=req.rollout_id, attempt=req.attempt, stage=stage)
        if a is not None:
            total = a["plan"].total_ns
            fb.duration = ns_to_stamp(total, type(fb.duration))
            if a["start"] is not None and a["samples"]:
                elapsed = max(0, a["samples"][-1][0] - a["start"])
                fb.elapsed = ns_to_stamp(elapsed, type(fb.elapsed))
                fb.fraction = min(1.0, elapsed / total)
        q = node._current()
        if q is not None:
            fb.joint_names = list(node.names)
            fb.positions = q.tolist()
        goal.handle.publish_feedback(fb)
