"""Learner node: REPS with a (I)DR-DMP method, one rollout at a time, over topics and services.

Per rollout: (optionally) wait for the ``/scene_ready`` service (std_srvs/Trigger; the
simulator answers it at once, a human operator on the real set-up), publish the rollout
request, wait for the executor's result, ask the vision node for the reward terms of that
rollout, combine them into the per-step rewards of Eq. 29 and record them in the
:class:`drdmp_core.LearningSession`, which writes the checkpoint after every rollout and updates
the policy after every K rollouts. Lost messages are re-sent every ``retry_period`` seconds;
results for rollouts nobody asked for are logged, counted and ignored. A rollout whose images
never came (the vision node answers ``status: "timeout"``) is executed again (``attempt + 1``):
it keeps its sample and id, and nothing is recorded for the lost execution.

Services (std_srvs/Trigger): ``~/start``, ``~/pause`` (the rollout in flight completes),
``~/run_epoch`` (complete the current update, then pause), ``~/save`` (checkpoint now; it is
also written after every rollout) and ``~/load`` (re-open the session in ``checkpoint_dir``,
only while paused).

Topics: ``~/rollout_request``, ``~/score_request`` (JSON, docs/ros_stack.md); ``~/progress``
(JSON after every rollout); ``~/policy_mean`` and ``~/omega`` (std_msgs/Float64MultiArray,
latched, at start and after every update).

The method's settings are ROS parameters validated when declared and when set; those that
define the session (method, r, ns, mf, rollouts, reuse, n_basis, seed) cannot change while a
session exists, ``eta`` and ``epsilon`` can (they apply from the next update).
"""

from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np

from drdmp_ros._env import ensure_ros_environment

ensure_ros_environment()

from rcl_interfaces.msg import SetParametersResult  # noqa: E402
from rclpy.clock import Clock, ClockType  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from drdmp_ros._msgs import (  # noqa: E402
    array_to_multiarray,
    json_message,
    parse_json_message,
    require_fields,
)
from drdmp_ros.nodes._params import param_reader  # noqa: E402
from drdmp_ros.nodes._run import guarded, spin_node  # noqa: E402

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
SESSION_KEYS = ("method", "r", "ns", "mf", "rollouts", "reuse", "n_basis", "seed")
TUNABLE = ("eta", "epsilon")


def _opt(v: int):
    return None if v <= 0 else int(v)


class LearnerNode(Node):
    """See the module docstring; parameters are declared in ``__init__``."""

    def __init__(self):
        super().__init__("learner")
        from drdmp_core._methods import MethodConfig

        p = param_reader(self)
        self.settings = {
            "method": p("method", "idr", "dmp | fixed | cmu | idr | em | pdr (Table II)"),
            "r": p("r", 0, "latent dimension for fixed/cmu/em (0 = none)"),
            "ns": p("ns", 1, "number of coordination matrices N_s (> 1: MCMU)"),
            "mf": p("mf", 0, "pDR-DMP parameter dimension M_f (0 = none)"),
            "eta": p("eta", 50.0, "IDR threshold on sigma_1 / sigma_r (> 1)"),
            "epsilon": p("epsilon", 0.5, "REPS KL bound (> 0)"),
            "rollouts": p("rollouts", 12, "rollouts per update K (>= 2)"),
            "reuse": p("reuse", 1, "previous updates whose rollouts are reused (>= 0)"),
            "n_basis": p("n_basis", 20, "Gaussians per DoF N_f"),
            "seed": p("seed", 0, "seed of the learner's sampling"),
        }
        self.updates = p("updates", 0, "stop after this many updates (0 = never)")
        self.autostart = p("autostart", False, "start learning without a ~/start call")
        self.exit_when_done = p("exit_when_done", False, "exit (code 0) after `updates`")
        self.checkpoint_dir = p("checkpoint_dir", "drdmp_session", "session checkpoint directory")
        self.resume = p("resume", True, "continue the session in checkpoint_dir if there is one")
        self.wait_scene = p("wait_scene_ready", True, "call scene_ready before every rollout")
        self.scene_service = p("scene_ready_service", "/scene_ready", "std_srvs/Trigger to call")
        self.retry = p("retry_period", 10.0, "s before a request without answer is re-sent")
        self.penalty = p("reject_penalty", 10.0, "cost of a rollout the executor rejected")
        self.min_progress_subs = p("min_progress_subscribers", 0,
                                   "wait for this many ~/progress subscribers (a recorder) "
                                   "before the first rollout")
        result_topic = p("result_topic", "/executor/rollout_result", "executor results")
        reward_topic = p("reward_topic", "/vision_reward/reward", "vision reward terms")
        try:
            self._method_config(self.settings)
        except ValueError as exc:
            raise ValueError(f"parameters: {exc}") from None
        self._MethodConfig = MethodConfig
        self.unexpected = 0
        self.errors = 0
        self.exit_code = None
        self.running = False
        self.stop_after_epoch = None
        self.stage = "idle"
        self.flight = None  # the rollout in flight: id, result, timestamps

        self.pub_request = self.create_publisher(String, "~/rollout_request", LATCHED)
        self.pub_score = self.create_publisher(String, "~/score_request", RELIABLE)
        self.pub_progress = self.create_publisher(String, "~/progress", RELIABLE)
        self.pub_mean = self.create_publisher(Float64MultiArray, "~/policy_mean", LATCHED)
        self.pub_omega = self.create_publisher(Float64MultiArray, "~/omega", LATCHED)
        self.pub_settings = self.create_publisher(String, "~/settings", LATCHED)
        self.create_subscription(String, result_topic, guarded(self)(self.on_result), RELIABLE)
        self.create_subscription(String, reward_topic, guarded(self)(self.on_reward), RELIABLE)
        for name, cb in (("start", self.srv_start), ("pause", self.srv_pause),
                         ("run_epoch", self.srv_run_epoch), ("save", self.srv_save),
                         ("load", self.srv_load)):
            self.create_service(Trigger, f"~/{name}", guarded(self)(cb))
        self.scene_client = self.create_client(Trigger, self.scene_service)
        self.session = self._open_session()
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self._publish_settings()
        self._publish_policy()
        self.create_timer(0.05, guarded(self)(self.tick),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.running = bool(self.autostart)
        s = self.session
        self.get_logger().info(
            f"learner ready: {s.learner.config.method} r={s.learner.latent_dim} "
            f"ns={s.learner.config.ns}, update {s.epoch}, {s.received}/{len(s.requests)} rollouts "
            f"of this update recorded, checkpoint {self.checkpoint_dir}"
            + ("" if self.running else "; call ~/start"))

    # ------------------------------------------------------------------ set-up
    def _method_config(self, st: dict):
        from drdmp_core._methods import MethodConfig

        if st["rollouts"] < 2:
            raise ValueError(f"rollouts: expected >= 2, got {st['rollouts']}")
        if st["reuse"] < 0 or st["n_basis"] < 1 or st["seed"] < 0:
            raise ValueError("reuse, n_basis, seed: expected reuse >= 0, n_basis >= 1, seed >= 0")
        cfg = MethodConfig(method=st["method"], r=_opt(st["r"]), ns=st["ns"], mf=_opt(st["mf"]),
                           eta=st["eta"], epsilon=st["epsilon"])
        cfg.initial_r(12)
        return cfg

    def _open_session(self):
        from drdmp_core._session import LearningSession
        from drdmp_core.tasks._cloth import ClothFoldTask
        from drdmp_core.tasks._cloth_stages import make_cloth_learner

        st = self.settings
        if self.resume and LearningSession.exists(self.checkpoint_dir):
            session = LearningSession.open(self.checkpoint_dir)
            cfg, lr = session.learner.config, session.learner
            stored = {"method": cfg.method, "ns": cfg.ns, "rollouts": lr.rollouts,
                      "reuse": lr.reuse, "n_basis": lr.dmp.n_basis}
            wrong = {k: v for k, v in stored.items() if st[k] != v}
            if wrong:
                raise ValueError(f"checkpoint_dir {self.checkpoint_dir} holds a session with "
                                 f"{wrong}; use another checkpoint_dir or resume:=false")
            session.learner.config = dataclasses.replace(cfg, eta=st["eta"],
                                                         epsilon=st["epsilon"])
            self.get_logger().info(f"resumed the session in {self.checkpoint_dir}")
            return session
        task = ClothFoldTask()
        learner = make_cloth_learner(task, method=st["method"], ns=st["ns"], r=_opt(st["r"]),
                                     mf=_opt(st["mf"]), rollouts=st["rollouts"],
                                     reuse=st["reuse"], seed=st["seed"], n_basis=st["n_basis"],
                                     eta=st["eta"], epsilon=st["epsilon"])
        return LearningSession(learner, self.checkpoint_dir)

    def on_set_parameters(self, params):
        new = dict(self.settings)
        for prm in params:
            if prm.name in SESSION_KEYS and prm.value != self.settings[prm.name]:
                return SetParametersResult(
                    successful=False,
                    reason=f"{prm.name} defines the session in {self.checkpoint_dir} and cannot "
                           f"change; start another session (checkpoint_dir, resume:=false)")
            if prm.name in TUNABLE:
                new[prm.name] = prm.value
        try:
            self._method_config(new)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.settings = new
        lr = self.session.learner
        lr.config = dataclasses.replace(lr.config, eta=new["eta"], epsilon=new["epsilon"])
        self._publish_settings()
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ services
    def srv_start(self, request, response):
        self.running, self.stop_after_epoch = True, None
        response.success, response.message = True, f"learning from update {self.session.epoch}"
        return response

    def srv_pause(self, request, response):
        self.running = False
        response.success = True
        response.message = ("pausing after the rollout in flight" if self.flight else "paused")
        return response

    def srv_run_epoch(self, request, response):
        self.running, self.stop_after_epoch = True, self.session.epoch + 1
        response.success, response.message = True, f"running until update {self.session.epoch + 1}"
        return response

    def srv_save(self, request, response):
        self.session.save()
        response.success, response.message = True, f"saved to {self.checkpoint_dir}"
        return response

    def srv_load(self, request, response):
        from drdmp_core._session import LearningSession

        if self.running or self.flight is not None:
            response.success, response.message = False, "pause the learner first"
            return response
        try:
            self.session = LearningSession.open(self.checkpoint_dir)
        except (OSError, ValueError) as exc:
            response.success, response.message = False, f"cannot load: {exc}"
            return response
        self._publish_policy()
        response.success, response.message = True, f"loaded update {self.session.epoch}"
        return response

    # ------------------------------------------------------------------ the loop
    def tick(self) -> None:
        if self.flight is None:
            if not self.running:
                return
            if self.updates and self.session.epoch >= self.updates:
                self._done()
                return
            if self.pub_progress.get_subscription_count() < self.min_progress_subs:
                return  # e.g. the recorder has not subscribed yet: nothing may go unrecorded
            self.flight = {"req": self.session.next_request(), "result": None, "sent": 0.0,
                           "scene": None}
            self.stage = "scene" if self.wait_scene else "request"
        f = self.flight
        now = time.monotonic()
        if self.stage == "scene":
            if f["scene"] is None:
                if not self.scene_client.service_is_ready():
                    if now - f["sent"] > self.retry:
                        self.get_logger().info(f"waiting for {self.scene_service}")
                        f["sent"] = now
                    return
                if now - f.get("asked", 0.0) < 1.0:  # "not ready yet": ask again every second
                    return
                f["scene"] = self.scene_client.call_async(Trigger.Request())
                f["scene"].add_done_callback(lambda _: self.tick())
                f["asked"] = now
            elif f["scene"].done():
                res = f["scene"].result()
                f["scene"] = None
                if res is not None and res.success:
                    self.stage, f["sent"] = "request", 0.0
                else:
                    f["asked"] = now
            elif now - f["asked"] > self.retry:  # an answer lost (e.g. a restarted server)
                self.scene_client.remove_pending_request(f["scene"])
                f["scene"] = None
                self.get_logger().warning(f"no answer from {self.scene_service} within "
                                          f"{self.retry:g} s; asking again")
        if self.stage == "request" and now - f["sent"] > self.retry:
            if f["sent"]:
                self.get_logger().warning(f"{f['req'].rollout_id}: no result yet, re-sending")
            self.pub_request.publish(json_message(f["req"].to_dict()))
            f["sent"] = now
        elif self.stage == "score" and now - f["sent"] > self.retry:
            self._ask_score(f)

    @staticmethod
    def _score_after(f) -> dict:
        return f["result"].get("end_stamp") or {"sec": 0, "nanosec": 0}

    def _ask_score(self, f) -> None:
        self.pub_score.publish(json_message({"rollout_id": f["req"].rollout_id,
                                             "after": self._score_after(f)}))
        f["sent"] = time.monotonic()

    def _check_id(self, obj: dict, what: str, stage: str) -> bool:
        rid = obj.get("rollout_id")
        f = self.flight
        if f is None or rid != f["req"].rollout_id or self.stage != stage:
            self.unexpected += 1
            # answers to requests re-sent before are harmless; others are worth a warning
            text = (f"ignored {what} for rollout {rid!r}: not awaited (awaiting "
                    f"{f['req'].rollout_id if f else 'nothing'} in stage {self.stage})")
            if f is not None and rid == f["req"].rollout_id:
                self.get_logger().debug(text)
            else:
                self.get_logger().warning(text)
            return False
        return True

    def on_result(self, msg: String) -> None:
        from drdmp_core.tasks._cloth_stages import rejected_rewards

        try:
            obj = parse_json_message(msg, ("rollout_id", "status"))
        except ValueError as exc:
            self.unexpected += 1
            self.get_logger().warning(f"ignored rollout result: {exc}")
            return
        if not self._check_id(obj, "a rollout result", "request"):
            return
        f = self.flight
        if obj.get("attempt", 0) != f["req"].attempt:
            self.unexpected += 1
            self.get_logger().info(f"ignored the result of attempt {obj.get('attempt')} of "
                                   f"{obj['rollout_id']}: awaiting attempt {f['req'].attempt}")
            return
        status = obj["status"]
        if status == "done":
            acc = obj.get("acc_t")
            if not isinstance(acc, list) or len(acc) != f["req"].dmp.n_steps:
                self.unexpected += 1
                self.get_logger().warning(f"ignored result of {obj['rollout_id']}: acc_t must be "
                                          f"a list of {f['req'].dmp.n_steps} numbers")
                return
            f["result"], self.stage = obj, "score"
            self._ask_score(f)
        elif status == "rejected":
            self.get_logger().warning(f"{obj['rollout_id']} rejected by the executor: "
                                      f"{obj.get('reason', '')}; cost {self.penalty:g}")
            self._record(rejected_rewards(f["req"].dmp.n_steps, self.penalty),
                         {"status": "rejected", "reason": obj.get("reason", "")})
        else:
            self.get_logger().warning(f"{obj['rollout_id']}: {status} "
                                      f"({obj.get('reason', '')}); trying it again")
            self.stage = "scene" if self.wait_scene else "request"
            f["sent"] = time.monotonic()

    def on_reward(self, msg: String) -> None:
        from drdmp_core.tasks._cloth_stages import rollout_rewards

        try:
            obj = parse_json_message(msg, ("rollout_id",))
            timeout = obj.get("status") == "timeout"
            if not timeout:
                require_fields(obj, ("R_color", "R_depth"))
                rc, rd = float(obj["R_color"]), float(obj["R_depth"])
                if not (np.isfinite(rc) and np.isfinite(rd)):
                    raise ValueError("R_color and R_depth must be finite")
        except (ValueError, TypeError) as exc:
            self.unexpected += 1
            self.get_logger().warning(f"ignored reward terms: {exc}")
            return
        if timeout:
            if self._check_id(obj, "a vision timeout", "score"):
                if obj.get("after") == self._score_after(self.flight):
                    self._execute_again(obj.get("message", ""))
                else:  # the answer to a request of an earlier execution
                    self.get_logger().info(f"ignored a stale vision timeout for "
                                           f"{obj['rollout_id']}")
            return
        if not self._check_id(obj, "reward terms", "score"):
            return
        res = self.flight["result"]
        r_t = rollout_rewards(np.asarray(res["acc_t"], float), rc, rd)
        info = {"status": "done", "R_color": rc, "R_depth": rd,
                "R_acc": float(np.sum(res["acc_t"])), "time_scale": res.get("time_scale"),
                "valid": obj.get("valid"), "message": obj.get("message", "")}
        self._record(r_t, info)

    def _execute_again(self, why: str) -> None:
        """The rollout in flight lost its images: execute it again (the executor will not answer
        a higher attempt from its cache); nothing is recorded for the lost execution."""
        f = self.flight
        f["req"] = dataclasses.replace(f["req"], attempt=f["req"].attempt + 1)
        f["result"], f["sent"] = None, 0.0
        self.stage = "scene" if self.wait_scene else "request"
        self.get_logger().warning(f"{f['req'].rollout_id}: no images ({why}); executing it "
                                  f"again (attempt {f['req'].attempt})")
        self.tick()

    def _record(self, r_t, info: dict) -> None:
        rid = self.flight["req"].rollout_id
        update = self.session.record(rid, r_t, info)
        self.flight, self.stage = None, "idle"
        prog = {"rollout_id": rid, "update": self.session.epoch, "return": float(np.sum(r_t)),
                "r_t": r_t,
                "received": self.session.received, "rollouts": len(self.session.requests),
                "latent_dim": self.session.learner.latent_dim, **info}
        self.get_logger().info(f"{rid}: return {prog['return']:.4f}")
        if update is not None:
            prog["update_info"] = update
            prog["policy_mean"] = self.session.learner.mu_w
            self._publish_policy()
            self.get_logger().info(
                f"update {update['update']}: return {update['reward_mean']:.4f} "
                f"± {update['reward_std']:.4f}, r = {update['latent_dim']}")
            if self.stop_after_epoch is not None and self.session.epoch >= self.stop_after_epoch:
                self.running, self.stop_after_epoch = False, None
        self.pub_progress.publish(json_message(prog))
        self.tick()  # start the next rollout now rather than at the next timer tick

    def _publish_settings(self) -> None:
        """The session's settings, latched: what ``drdmp learn --from-bag`` rebuilds it from."""
        self.pub_settings.publish(json_message({"task": "cloth", **self.settings,
                                                "reject_penalty": self.penalty,
                                                "update": self.session.epoch}))

    def _publish_policy(self) -> None:
        lr = self.session.learner
        self.pub_mean.publish(array_to_multiarray(lr.mu_w, ["latent_weight"]))
        self.pub_omega.publish(array_to_multiarray(np.asarray(lr.Omegas),
                                                   ["segment", "dof", "latent"]))

    def _done(self) -> None:
        if self.running:
            self.running = False
            self.get_logger().info(f"finished {self.session.epoch} updates")
            self.pub_progress.publish(json_message({"finished": True,
                                                    "update": self.session.epoch}))
        if self.exit_when_done:
            self.exit_code = 0


def main(args: list[str] | None = None) -> int:
    return spin_node("learner", LearnerNode, args)


if __name__ == "__main__":
    sys.exit(main())
