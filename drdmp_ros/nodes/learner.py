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

Every sample is checked before it is executed, with the executor's own plan (IK reachability
and the safety envelope, :class:`drdmp_core.tasks.RolloutFeasibility`) and the limits and
envelope settings the executor reads (:mod:`drdmp_ros.nodes._limits`): refused samples are
drawn again from the same distribution by :meth:`drdmp_core.Learner.ask` (counted, in
``~/progress`` as ``redrawn``). A sample the executor still rejects (a robot state, a limit
changed on the executor only) keeps its logged reason and is replaced by a new sample
(:meth:`drdmp_core.LearningSession.replace`, ``attempt + 1``; counted as ``replaced``), up to
``max_replacements`` times; only then is it recorded with ``reject_penalty``.

Services (std_srvs/Trigger): ``~/start``, ``~/pause`` (the rollout in flight completes),
``~/run_epoch`` (complete the current update, then pause), ``~/save`` (checkpoint now; it is
also written after every rollout) and ``~/load`` (re-open the session in ``checkpoint_dir``,
only while paused).

Topics: ``~/rollout_request`` (drdmp_interfaces/msg/RolloutRequest, latched),
``~/score_request`` (drdmp_interfaces/msg/ScoreRequest); it listens to ``result_topic``
(drdmp_interfaces/msg/RolloutResult) and ``reward_topic`` (drdmp_interfaces/msg/RewardTerms)
(docs/ros_stack.md; conversions: :mod:`drdmp_ros._wire`); ``~/progress``
(drdmp_interfaces/msg/LearnerProgress after every recorded rollout, every replaced sample and
at the end), ``~/settings`` (drdmp_interfaces/msg/LearnerSettings with the demonstration,
latched); ``~/policy_mean`` and ``~/omega`` (std_msgs/Float64MultiArray,
latched, at start and after every update).

The method's settings are ROS parameters, a :class:`drdmp_core.LearnerSettings` validated
against the task when declared and when set; those that define the session (method, r, ns, mf,
rollouts, reuse, n_basis, seed) cannot change while a session exists, neither by a parameter
change nor on resume (the checkpoint keeps them: a node started with others on it exits with
the reason), ``eta`` and ``epsilon`` can (they apply from the next update).

Every result and every set of reward terms is validated when it arrives
(:func:`drdmp_ros._wire.msg_to_result`, :func:`drdmp_ros._wire.msg_to_reward_terms`): a
malformed one is
logged with its reason, counted in ``unexpected`` and ignored, and the rollout is asked for
again after ``retry_period``. So is an answer that does not answer the request in flight
(:func:`drdmp_core.answer_mismatch`): every request carries the session's id
(:attr:`drdmp_core.LearningSession.session_id`) and every answer names the session and the
sha256 of the request it answers; a result or reward terms for another session, another
execution of the rollout, a forged request under its id, or without these names, are refused.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import sys
import time

import numpy as np
from drdmp_interfaces.msg import LearnerProgress as ProgressMsg
from drdmp_interfaces.msg import LearnerSettings as SettingsMsg
from drdmp_interfaces.msg import RewardTerms as RewardTermsMsg
from drdmp_interfaces.msg import RolloutRequest as RequestMsg
from drdmp_interfaces.msg import RolloutResult as ResultMsg
from drdmp_interfaces.msg import ScoreRequest as ScoreRequestMsg
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from drdmp_core import (
    SESSION_KEYS,
    TUNABLE_KEYS,
    LearnerSettings,
    LearningSession,
    ScoreRequest,
    answer_mismatch,
    dumps,
    task_dims,
)
from drdmp_core.tasks import (
    ClothFoldTask,
    ClothTaskConfig,
    RolloutFeasibility,
    load_fold_script,
    rejected_rewards,
    rollout_rewards,
)
from drdmp_ros._msgs import array_to_multiarray
from drdmp_ros._qos import LATCHED, RELIABLE
from drdmp_ros._wire import (
    msg_to_result,
    msg_to_reward_terms,
    progress_to_msg,
    request_to_msg,
    score_request_to_msg,
    settings_to_msg,
)
from drdmp_ros.bag import message_sha256
from drdmp_ros.nodes._limits import declare_execution
from drdmp_ros.nodes._params import param_reader
from drdmp_ros.nodes._run import guarded, spin_node


class LearnerNode(Node):
    """See the module docstring; parameters are declared in ``__init__``."""

    def __init__(self):
        super().__init__("learner")
        p = param_reader(self)
        params = {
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
        self.scene_service = p("scene_ready_service", "scene_ready", "std_srvs/Trigger to call")
        self.retry = p("retry_period", 10.0, "s before a request without answer is re-sent")
        self.penalty = p("reject_penalty", 10.0, "cost of a rollout the executor rejected "
                         "max_replacements + 1 times")
        self.max_replacements = p("max_replacements", 5, "new samples for a rollout the "
                                  "executor rejects before it is recorded with reject_penalty")
        if self.max_replacements < 0:
            raise ValueError(f"max_replacements: expected an integer >= 0, got "
                             f"{self.max_replacements}")
        scene = p("scene_config", "", "dual-arm scene YAML ('' = config/dual_arm.yaml): the "
                  "executor's, for the feasibility check")
        demonstration = p("demonstration", "", "YAML with a fold_script: section, the scripted "
                          "demonstration learned from ('' = the task's default)")
        self.min_progress_subs = p("min_progress_subscribers", 0,
                                   "wait for this many ~/progress subscribers (a recorder) "
                                   "before the first rollout")
        result_topic = p("result_topic", "executor/rollout_result", "executor results")
        reward_topic = p("reward_topic", "vision_reward/reward", "vision reward terms")
        try:
            script = load_fold_script(demonstration)
        except (ValueError, FileNotFoundError) as exc:
            raise ValueError(f"demonstration: {exc}") from None
        self.task = ClothFoldTask(ClothTaskConfig(script=script), scene_path=scene or None)
        limits, options = declare_execution(p, self.task.scene)
        self.feasible = RolloutFeasibility(self.task, limits, **options)
        self.n_dims = task_dims(self.task)
        try:
            self.settings = LearnerSettings.from_dict(params)
            self.settings.method_config(self.n_dims)
        except ValueError as exc:
            raise ValueError(f"parameters: {exc}") from None
        self.unexpected = 0
        self.errors = 0
        self.exit_code = None
        self.running = False
        self.stop_after_epoch = None
        self.stage = "idle"
        self.flight = None  # the rollout in flight: id, result, timestamps

        self.pub_request = self.create_publisher(RequestMsg, "~/rollout_request", LATCHED)
        self.pub_score = self.create_publisher(ScoreRequestMsg, "~/score_request", RELIABLE)
        self.pub_progress = self.create_publisher(ProgressMsg, "~/progress", RELIABLE)
        self.pub_mean = self.create_publisher(Float64MultiArray, "~/policy_mean", LATCHED)
        self.pub_omega = self.create_publisher(Float64MultiArray, "~/omega", LATCHED)
        self.pub_settings = self.create_publisher(SettingsMsg, "~/settings", LATCHED)
        self.create_subscription(ResultMsg, result_topic, guarded(self)(self.on_result),
                                 RELIABLE)
        self.create_subscription(RewardTermsMsg, reward_topic, guarded(self)(self.on_reward),
                                 RELIABLE)
        for name, cb in (("start", self.srv_start), ("pause", self.srv_pause),
                         ("run_epoch", self.srv_run_epoch), ("save", self.srv_save),
                         ("load", self.srv_load)):
            self.create_service(Trigger, f"~/{name}", guarded(self)(cb))
        self.scene_client = self.create_client(Trigger, self.scene_service)
        self._init_integrity(p)  # issue 14: recorder acknowledgement, disk full (section below)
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
    def _open_session(self) -> LearningSession:
        if self.resume and LearningSession.exists(self.checkpoint_dir):
            try:
                session = LearningSession.open(self.checkpoint_dir, self.settings,
                                               feasible=self.feasible)
            except ValueError as exc:
                raise ValueError(f"checkpoint_dir: {exc}; use another checkpoint_dir or "
                                 f"resume:=false") from None
            if session.settings is None:
                self.get_logger().warning(
                    f"{self.checkpoint_dir} records no settings (written before settings.json): "
                    f"method, r, ns, mf, rollouts, reuse and n_basis were compared, the seed "
                    f"could not be")
            self.get_logger().info(f"resumed the session in {self.checkpoint_dir}")
            return session
        return LearningSession(self.settings.make_learner(self.task), self.checkpoint_dir,
                               settings=self.settings, feasible=self.feasible)

    def on_set_parameters(self, params):
        changes = {}
        for prm in params:
            if prm.name in SESSION_KEYS and prm.value != self.settings.to_dict()[prm.name]:
                return SetParametersResult(
                    successful=False,
                    reason=f"{prm.name} defines the session in {self.checkpoint_dir} and cannot "
                           f"change; start another session (checkpoint_dir, resume:=false)")
            if prm.name in TUNABLE_KEYS:
                changes[prm.name] = prm.value
        try:
            new = self.settings.replace(**changes)
            new.method_config(self.n_dims)
            self.session.tune(new)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.settings = new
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
        if self.running or self.flight is not None:
            response.success, response.message = False, "pause the learner first"
            return response
        try:
            self.session = LearningSession.open(self.checkpoint_dir, self.settings,
                                                feasible=self.feasible)
        except (OSError, ValueError) as exc:
            response.success, response.message = False, f"cannot load: {exc}"
            return response
        self._publish_policy()
        response.success, response.message = True, f"loaded update {self.session.epoch}"
        return response

    # ------------------------------------------------------------------ the loop
    def tick(self) -> None:
        if self._integrity_tick():  # waiting for the recorder or for disk space
            return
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
            self.pub_request.publish(request_to_msg(f["req"]))
            f["sent"] = now
        elif self.stage == "score" and now - f["sent"] > self.retry:
            self._ask_score(f)

    @staticmethod
    def _score_after(f) -> int:
        """The ``after`` of the flight's score request: the end of its motion (ns)."""
        return f["result"].end_ns or 0

    def _ask_score(self, f) -> None:
        req = ScoreRequest(rollout_id=f["req"].rollout_id, after_ns=self._score_after(f),
                           session=f["req"].session)
        f["score_req"] = req  # what the reward terms must name
        self.pub_score.publish(score_request_to_msg(req, f["req"].attempt))
        f["sent"] = time.monotonic()

    def _check_id(self, rid: str, what: str, stage: str) -> bool:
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

    def on_result(self, msg: ResultMsg) -> None:
        try:  # validated on arrival: a malformed result is refused, the request re-sent later
            res = msg_to_result(msg, n_steps=self.session.learner.dmp.n_steps)
        except ValueError as exc:
            self.unexpected += 1
            self.get_logger().warning(f"ignored rollout result: {exc}")
            return
        rid = res.rollout_id
        if not self._check_id(rid, "a rollout result", "request"):
            return
        f = self.flight
        if res.attempt != f["req"].attempt:
            self.unexpected += 1
            self.get_logger().info(f"ignored the result of attempt {res.attempt} of {rid}: "
                                   f"awaiting attempt {f['req'].attempt}")
            return
        if why := answer_mismatch(res, f["req"]):  # e.g. a forged request's, another session's
            self._refuse("rollout result", rid, why)
            return
        if res.status == "done":
            f["result"], self.stage = res, "score"
            self._ask_score(f)
        elif res.status == "rejected" and self.session.replaced(rid) < self.max_replacements:
            f["req"] = self.session.replace(rid, f["req"].attempt)  # persisted before it is sent
            f["result"], f["sent"] = None, 0.0
            self.stage = "scene" if self.wait_scene else "request"
            n = self.session.replaced(rid)
            self.get_logger().warning(f"{rid} rejected by the executor: {res.reason}; executing "
                                      f"a new sample of the same distribution instead (attempt "
                                      f"{f['req'].attempt}, replacement {n} of at most "
                                      f"{self.max_replacements})")
            self._publish_progress({
                "event": "replaced", "rollout_id": rid, "update": self.session.epoch,
                "reason": res.reason, "replaced": n, "attempt": f["req"].attempt})
            self.tick()
        elif res.status == "rejected":
            self.get_logger().warning(f"{rid} rejected by the executor: {res.reason}; replaced "
                                      f"{self.max_replacements} times already: cost "
                                      f"{self.penalty:g}")
            self._record(rejected_rewards(f["req"].dmp.n_steps, self.penalty),
                         {"status": "rejected", "reason": res.reason})
        else:
            self.get_logger().warning(f"{rid}: {res.status} ({res.reason}); trying it again")
            self.stage = "scene" if self.wait_scene else "request"
            f["sent"] = time.monotonic()

    def on_reward(self, msg: RewardTermsMsg) -> None:
        try:  # validated on arrival: malformed terms are refused, the score asked again later
            terms = msg_to_reward_terms(msg)
        except ValueError as exc:
            self.unexpected += 1
            self.get_logger().warning(f"ignored reward terms: {exc}")
            return
        rid = terms.rollout_id
        if terms.timed_out:
            if self._check_id(rid, "a vision timeout", "score"):
                if not answer_mismatch(terms, self.flight["score_req"]):
                    self._execute_again(terms.message)
                else:  # the answer to a request of an earlier execution (or not ours)
                    self.get_logger().info(f"ignored a stale vision timeout for {rid}")
            return
        if not self._check_id(rid, "reward terms", "score"):
            return
        if why := answer_mismatch(terms, self.flight["score_req"]):
            self._refuse("reward terms", rid, why)
            return
        res = self.flight["result"]
        r_t = rollout_rewards(res.acc_t, terms.R_color, terms.R_depth)
        info = {"status": "done", "R_color": terms.R_color, "R_depth": terms.R_depth,
                "R_acc": float(np.sum(res.acc_t)), "time_scale": res.time_scale,
                "valid": terms.valid, "message": terms.message}
        self._record(r_t, info)

    def _refuse(self, what: str, rid: str, why: str) -> None:
        """An answer that does not answer the request in flight: logged, counted, ignored (the
        request is sent again after retry_period)."""
        self.unexpected += 1
        self.get_logger().warning(f"refused {what} for {rid}: {why}; asking again after "
                                  f"{self.retry:g} s")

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
        if "counts" not in self.flight:  # before it is recorded (a retried write: already)
            self.flight["counts"] = {"redrawn": self.session.redrawn(rid),
                                     "replaced": self.session.replaced(rid)}
        counts = self.flight["counts"]
        if not self._commit(rid, r_t, info):  # issue 14: recorded by the bag and the disk?
            return
        update = self.committed
        self.flight, self.stage = None, "idle"
        prog = {"rollout_id": rid, "update": self.session.epoch, "return": float(np.sum(r_t)),
                "r_t": r_t,
                "received": self.session.received, "rollouts": len(self.session.requests),
                "latent_dim": self.session.learner.latent_dim, **info, **counts}
        self.get_logger().info(f"{rid}: return {prog['return']:.4f}")
        if update is not None:
            prog["update_info"] = update
            prog["policy_mean"] = self.session.learner.mu_w
            self._publish_policy()
            self.get_logger().info(
                f"update {update['update']}: return {update['reward_mean']:.4f} "
                f"± {update['reward_std']:.4f}, r = {update['latent_dim']}, "
                f"{update['redrawn']} samples redrawn, {update['rejected']} rejected by the "
                f"executor")
            if self.stop_after_epoch is not None and self.session.epoch >= self.stop_after_epoch:
                self.running, self.stop_after_epoch = False, None
        self._publish_progress(prog)
        self.tick()  # start the next rollout now rather than at the next timer tick

    # ------------------------------------------------------------------ integrity (issue 14)
    # A rollout counts (is recorded in the session) only once (1) the recorder has written its
    # request and its outcome durably, when ``wait_for_recorder`` (config/stack.yaml): the
    # outcome is published on ~/rollout_outcome, and both are re-sent every retry_period until
    # /recorder/written has acknowledged their sha256 (a request lost while the recorder was
    # stalled could not be repaired once the next one replaced it in the latched topic). An
    # acknowledgement names drdmp_ros.bag.message_sha256 of the message the recorder received
    # (a digest of its fields, for any type; not of its CDR bytes, whose padding is not
    # deterministic), which the learner computes of what it publishes;
    # (2) the checkpoint was written: a failed write (a full disk) is logged in one line and
    # retried every retry_period, the checkpoint on disk staying the last consistent one
    # (LearningSession writes atomically), until there is space again.
    def _init_integrity(self, p) -> None:
        self.wait_recorder = p("wait_for_recorder", False,
                               "a rollout counts only after the recorder acknowledged its outcome")
        ack_topic = p("recorder_ack_topic", "recorder/written", "the recorder's acknowledgements")
        self.pub_outcome = self.create_publisher(String, "~/rollout_outcome", RELIABLE)
        self.create_subscription(String, ack_topic, guarded(self)(self.on_recorder_ack),
                                 RELIABLE)
        self.ack_wait = None   # the outcome awaiting its acknowledgement
        self.acked = collections.deque(maxlen=256)  # sha256 acknowledged by the recorder
        self.disk_wait = None  # the write awaiting disk space
        self.committed = None  # what session.record returned for the rollout just recorded

    @staticmethod
    def _sha256(msg) -> str:
        """What the recorder acknowledges of a message (:func:`drdmp_ros.bag.message_sha256`)."""
        return message_sha256(msg)

    def _outcome_text(self, rid: str, r_t, info: dict) -> str:
        req = self.flight["req"]
        return dumps({"rollout_id": rid, "attempt": req.attempt, "epoch": req.epoch,
                      "index": req.index, "request_sha256": req.sha256,
                      "r_t": np.asarray(r_t, float), "info": info})

    def _commit(self, rid: str, r_t, info: dict) -> bool:
        """Record the rollout if the recorder and the disk allow; False: waiting (the flight
        stays, :meth:`_integrity_tick` and :meth:`on_recorder_ack` call :meth:`_record`
        again)."""
        if self.wait_recorder:
            text = self._outcome_text(rid, r_t, info)
            if self.ack_wait is None or self.ack_wait["text"] != text:
                request = request_to_msg(self.flight["req"])
                self.ack_wait = {"text": text, "sha256": self._sha256(String(data=text)),
                                 "acked": False,
                                 "request": request, "request_sha256": self._sha256(request),
                                 "r_t": r_t, "info": info, "sent": 0.0, "since": time.monotonic()}
            w = self.ack_wait
            w["acked"] = w["sha256"] in self.acked and w["request_sha256"] in self.acked
            if not w["acked"]:
                self.stage = "recorder"
                self._send_outcome()
                return False
        now = time.monotonic()
        try:
            if self.disk_wait is not None and self.disk_wait["retry"] == "save":
                self.session.save()  # the update was made; only its checkpoint is missing
                self.committed = self.session.last_update
            else:
                self.committed = self.session.record(rid, r_t, info)
        except OSError as exc:
            retry = "record" if self.session.is_pending(rid) else "save"
            if self.disk_wait is None:
                self.get_logger().error(
                    f"cannot write the checkpoint in {self.checkpoint_dir} ({exc.strerror or exc}"
                    f", errno {exc.errno}): {rid} is not recorded yet; the checkpoint on disk "
                    f"is the last consistent one; retrying every {self.retry:g} s")
                self.disk_wait = {"since": now}
            self.disk_wait.update(retry=retry, tried=now, r_t=r_t, info=info)
            self.stage = "disk"
            return False
        if self.disk_wait is not None:
            self.get_logger().info(f"wrote the checkpoint in {self.checkpoint_dir} after "
                                   f"{now - self.disk_wait['since']:.1f} s; continuing")
        self.ack_wait = self.disk_wait = None
        return True

    def _send_outcome(self) -> None:
        w = self.ack_wait
        if w["sent"]:
            what = " and ".join(n for n, k in (("request", "request_sha256"),
                                                ("outcome", "sha256")) if w[k] not in self.acked)
            self.get_logger().warning(
                f"{self.flight['req'].rollout_id}: the recorder has not acknowledged its {what} "
                f"for {time.monotonic() - w['since']:.0f} s (stalled, dead or restarting); "
                f"the rollout does not count until it has; sending again")
            if w["request_sha256"] not in self.acked:  # (the executor answers from its cache)
                self.pub_request.publish(w["request"])
        if w["sha256"] not in self.acked:
            self.pub_outcome.publish(String(data=w["text"]))
        w["sent"] = time.monotonic()

    def on_recorder_ack(self, msg: String) -> None:
        try:
            obj = json.loads(msg.data)
            digest = obj.get("sha256") if isinstance(obj, dict) else None
        except (ValueError, RecursionError):
            digest = None
        if not isinstance(digest, str):
            return  # malformed: nothing to do
        self.acked.append(digest)
        w = self.ack_wait
        if (w is not None and self.stage == "recorder" and w["sha256"] in self.acked
                and w["request_sha256"] in self.acked):
            self._record(w["r_t"], w["info"])

    def _integrity_tick(self) -> bool:
        """Re-send an unacknowledged outcome, retry a failed write; True while waiting."""
        now = time.monotonic()
        if self.stage == "recorder" and self.ack_wait is not None:
            if now - self.ack_wait["sent"] > self.retry:
                self._send_outcome()
            return True
        if self.stage == "disk" and self.disk_wait is not None:
            if now - self.disk_wait["tried"] > self.retry:
                self._record(self.disk_wait["r_t"], self.disk_wait["info"])
            return True
        return False

    def _publish_settings(self) -> None:
        """The session's settings, latched: what ``drdmp learn --from-bag`` rebuilds it from."""
        self.pub_settings.publish(settings_to_msg(
            self.settings, fold_script=self.task.config.script, task="cloth",
            reject_penalty=self.penalty, update=self.session.epoch,
            session_id=self.session.session_id))

    def _publish_progress(self, record: dict) -> None:
        """A progress record (:func:`drdmp_ros._wire.msg_to_progress` names its three forms)
        as a LearnerProgress message."""
        self.pub_progress.publish(progress_to_msg(record, self.session.session_id))

    def _publish_policy(self) -> None:
        lr = self.session.learner
        self.pub_mean.publish(array_to_multiarray(lr.mu_w, ["latent_weight"]))
        self.pub_omega.publish(array_to_multiarray(np.asarray(lr.Omegas),
                                                   ["segment", "dof", "latent"]))

    def _done(self) -> None:
        if self.running:
            self.running = False
            self.get_logger().info(f"finished {self.session.epoch} updates")
            self._publish_progress({"finished": True, "update": self.session.epoch})
        if self.exit_when_done:
            self.exit_code = 0


def main(args: list[str] | None = None) -> int:
    return spin_node("learner", LearnerNode, args)


if __name__ == "__main__":
    sys.exit(main())
