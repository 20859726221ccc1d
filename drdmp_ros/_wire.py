"""Conversions between drdmp_core's wire records and the drdmp_interfaces messages.

The core's records (:class:`drdmp_core.RolloutRequest`, :class:`drdmp_core.RolloutResult`,
:class:`drdmp_core.ScoreRequest`, :class:`drdmp_core.RewardTerms`, the learner's
:class:`drdmp_core.LearnerSettings` with its demonstration, and the learner node's progress
records) stay plain Python; the nodes send and receive them as typed messages
(``drdmp_interfaces/msg/*``). Every ``*_to_msg`` builds a message of the generated class;
every ``msg_to_*`` reads any object with the message's attributes (a received rclpy message,
or a message decoded from a bag by ``mcap_ros2`` without the interfaces installed) and returns
the core record, validated by the record itself.

Floats travel as float64, so a round trip is exact: a request rebuilt from its message has the
same :attr:`~drdmp_core.RolloutRequest.sha256` (the digest answers name), which
:func:`msg_to_request` checks against the message's ``request_digest`` when one is given.
Stamps are integer nanoseconds on the core side; "not set" (None) is a zero stamp with the
message's flag (``sent``) or status saying so, and NaN where the core has None for a float.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from builtin_interfaces.msg import Duration, Time

from drdmp_core import DMP, RewardTerms, RolloutRequest, RolloutResult, ScoreRequest

__all__ = [
    "PROGRESS_KINDS",
    "msg_to_progress",
    "msg_to_request",
    "msg_to_result",
    "msg_to_reward_terms",
    "msg_to_score_request",
    "msg_to_settings",
    "progress_record",
    "progress_to_msg",
    "request_to_msg",
    "result_to_msg",
    "reward_terms_to_msg",
    "score_request_to_msg",
    "settings_record",
    "settings_to_msg",
]

_NS = 1_000_000_000


def _interfaces():
    # imported on first use: drdmp_ros modules that never send typed messages import this one
    # without the interfaces package being built
    from drdmp_interfaces import msg

    return msg


def _ns(stamp, name: str) -> int:
    """``builtin_interfaces/Time`` or ``Duration`` (any object with sec, nanosec) -> ns."""
    try:
        sec, nanosec = int(stamp.sec), int(stamp.nanosec)
    except (AttributeError, TypeError, ValueError):
        raise ValueError(f"{name}: expected a stamp with sec and nanosec, got "
                         f"{type(stamp).__name__}") from None
    if not 0 <= nanosec < _NS:
        raise ValueError(f"{name}.nanosec: expected an integer in [0, 1e9), got {nanosec}")
    return sec * _NS + nanosec


def _stamp(ns: int, cls=Time):
    sec, nanosec = divmod(int(ns), _NS)
    return cls(sec=sec, nanosec=nanosec)


def _floats(name: str, v) -> np.ndarray:
    """A sequence field (array.array, list, numpy array) -> float64 copy, shape (n,)."""
    try:
        a = np.array(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected numbers") from None
    if a.ndim != 1:
        raise ValueError(f"{name}: expected a flat sequence, got shape {a.shape}")
    return a


def _text(name: str, v) -> str:
    if not isinstance(v, str):
        raise ValueError(f"{name}: expected a string, got {type(v).__name__}")
    return v


# ---------------------------------------------------------------------------- DMP
def _dmp_to_msg(dmp: DMP):
    m = _interfaces().DmpSpec()
    m.n_dims, m.n_basis, m.n_steps = int(dmp.n_dims), int(dmp.n_basis), int(dmp.n_steps)
    m.duration, m.alpha_z = float(dmp.duration), float(dmp.alpha_z)
    m.beta_z, m.alpha_x = float(dmp.beta_z), float(dmp.alpha_x)
    m.widths = np.asarray(dmp.widths, dtype=np.float64).tolist()
    m.centers = np.asarray(dmp.centers, dtype=np.float64).tolist()
    return m


def _msg_to_dmp(m) -> DMP:
    spec = {"n_dims": int(m.n_dims), "n_basis": int(m.n_basis), "n_steps": int(m.n_steps),
            "duration": float(m.duration), "alpha_z": float(m.alpha_z),
            "beta_z": float(m.beta_z), "alpha_x": float(m.alpha_x),
            "widths": _floats("request.dmp.widths", m.widths).tolist(),
            "centers": _floats("request.dmp.centers", m.centers).tolist()}
    try:
        return DMP.from_dict(spec)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"request.dmp: {exc}") from None


# ---------------------------------------------------------------------------- request
def request_to_msg(req: RolloutRequest):
    """:class:`drdmp_core.RolloutRequest` -> ``drdmp_interfaces/msg/RolloutRequest``.

    ``f`` (Nt, d) is sent row-major with ``f_shape = (Nt, d)``; ``request_digest`` is the
    request's sha256.
    """
    m = _interfaces().RolloutRequest()
    m.session_id, m.request_digest = req.session, req.sha256
    m.rollout_id, m.epoch, m.index, m.attempt = req.rollout_id, req.epoch, req.index, req.attempt
    m.params = req.params.tolist()
    m.dmp = _dmp_to_msg(req.dmp)
    m.y0, m.g = req.y0.tolist(), req.g.tolist()
    m.f = np.ascontiguousarray(req.f).ravel().tolist()
    m.f_shape = [int(n) for n in req.f.shape]
    return m


def msg_to_request(m) -> RolloutRequest:
    """A RolloutRequest message -> :class:`drdmp_core.RolloutRequest`.

    Raises
    ------
    ValueError
        Naming the field: a DMP the core refuses, ``f_shape`` other than (dmp.n_steps,
        dmp.n_dims) or ``f`` of another length, NaN or infinite values, wrong shapes, or a
        non-empty ``request_digest`` that is not the sha256 of the content.
    """
    dmp = _msg_to_dmp(m.dmp)
    shape = tuple(int(n) for n in m.f_shape)
    if shape != (dmp.n_steps, dmp.n_dims):
        raise ValueError(f"request.f_shape: expected (Nt, d) = ({dmp.n_steps}, {dmp.n_dims}), "
                         f"got {shape}")
    f = _floats("request.f", m.f)
    if f.size != shape[0] * shape[1]:
        raise ValueError(f"request.f: expected {shape[0]} x {shape[1]} = {shape[0] * shape[1]} "
                         f"values, got {f.size}")
    req = RolloutRequest(rollout_id=_text("request.rollout_id", m.rollout_id),
                         epoch=int(m.epoch), index=int(m.index),
                         params=_floats("request.params", m.params), dmp=dmp,
                         y0=_floats("request.y0", m.y0), g=_floats("request.g", m.g),
                         f=f.reshape(shape), attempt=int(m.attempt),
                         session=_text("request.session_id", m.session_id))
    _check_digest("request", m.request_digest, req.sha256)
    return req


# ---------------------------------------------------------------------------- result
def result_to_msg(res: RolloutResult):
    """:class:`drdmp_core.RolloutResult` -> ``drdmp_interfaces/msg/RolloutResult``.

    ``acc_t`` is empty unless done; ``final_error`` and an unknown ``ik_residual`` are NaN;
    ``sent`` says whether the start and end stamps are set (zero otherwise).
    """
    m = _interfaces().RolloutResult()
    m.session_id, m.request_digest = res.session, res.request_sha256
    m.rollout_id, m.attempt, m.status, m.reason = (res.rollout_id, res.attempt, res.status,
                                                   res.reason)
    m.acc_t = [] if res.acc_t is None else res.acc_t.tolist()
    m.time_scale, m.dt = float(res.time_scale), float(res.dt)
    m.duration = _stamp(res.total_ns, Duration)
    m.ik_residual = float(res.ik_residual)
    m.sent = res.start_ns is not None
    m.start_stamp = _stamp(res.start_ns or 0)
    m.end_stamp = _stamp(res.end_ns or 0)
    m.joint_states = int(res.joint_states)
    m.final_error = math.nan if res.final_error is None else float(res.final_error)
    return m


def msg_to_result(m, n_steps: int | None = None) -> RolloutResult:
    """A RolloutResult message -> :class:`drdmp_core.RolloutResult`.

    Parameters
    ----------
    m : RolloutResult message (or a decoded equivalent)
    n_steps : int, optional
        N_t: the length a done rollout's ``acc_t`` must have.

    Raises
    ------
    ValueError
        Naming the field (:class:`drdmp_core.RolloutResult`'s checks: status, costs, timing).
    """
    status = _text("result.status", m.status)
    done = status == "done"
    acc = _floats("result.acc_t", m.acc_t)
    if not done and acc.size:
        raise ValueError(f"result.acc_t: expected no costs for a {status} rollout, got "
                         f"{acc.size}")
    sent = bool(m.sent)
    final = float(m.final_error)
    res = RolloutResult(
        rollout_id=_text("result.rollout_id", m.rollout_id), status=status,
        acc_t=acc if done else None, time_scale=float(m.time_scale), dt=float(m.dt),
        total_ns=_ns(m.duration, "result.duration"), ik_residual=float(m.ik_residual),
        attempt=int(m.attempt), reason=_text("result.reason", m.reason),
        start_ns=_ns(m.start_stamp, "result.start_stamp") if sent else None,
        end_ns=_ns(m.end_stamp, "result.end_stamp") if sent else None,
        joint_states=int(m.joint_states),
        final_error=final if done else (None if math.isnan(final) else final),
        session=_text("result.session_id", m.session_id),
        request_sha256=_text("result.request_digest", m.request_digest))
    return res if n_steps is None else res.check_steps(n_steps)


# ---------------------------------------------------------------------------- score request
def score_request_to_msg(req: ScoreRequest, attempt: int = 0):
    """:class:`drdmp_core.ScoreRequest` -> ``drdmp_interfaces/msg/ScoreRequest``.

    ``attempt`` is the execution attempt of the rollout whose images are asked for (carried
    for the reader; not part of the request's digest).
    """
    m = _interfaces().ScoreRequest()
    m.session_id, m.request_digest = req.session, req.sha256
    m.rollout_id, m.attempt = req.rollout_id, int(attempt)
    m.after = _stamp(req.after_ns)
    return m


def msg_to_score_request(m) -> ScoreRequest:
    """A ScoreRequest message -> :class:`drdmp_core.ScoreRequest` (ValueError naming the
    field; a non-empty ``request_digest`` must be the request's sha256)."""
    req = ScoreRequest(rollout_id=_text("score_request.rollout_id", m.rollout_id),
                       after_ns=_ns(m.after, "score_request.after"),
                       session=_text("score_request.session_id", m.session_id))
    _check_digest("score_request", m.request_digest, req.sha256)
    return req


def _check_digest(name: str, digest, sha256: str) -> None:
    """A non-empty ``{name}.request_digest`` must be the sha256 of the request's content."""
    digest = _text(f"{name}.request_digest", digest)
    if digest and digest != sha256:
        raise ValueError(f"{name}.request_digest: {digest[:12]}... is not the sha256 of the "
                         f"request's content ({sha256[:12]}...)")


# ---------------------------------------------------------------------------- reward terms
def reward_terms_to_msg(terms: RewardTerms, attempt: int = 0):
    """:class:`drdmp_core.RewardTerms` -> ``drdmp_interfaces/msg/RewardTerms`` (NaN where the
    core has NaN, zero stamps where it has None; ``attempt`` echoes the score request's)."""
    m = _interfaces().RewardTerms()
    m.session_id, m.request_digest = terms.session, terms.request_sha256
    m.rollout_id, m.attempt, m.status = terms.rollout_id, int(attempt), terms.status
    m.r_color, m.r_depth = float(terms.R_color), float(terms.R_depth)
    m.a, m.b, m.ratio = float(terms.a), float(terms.b), float(terms.ratio)
    m.valid, m.message = bool(terms.valid), terms.message
    m.image_stamp = _stamp(terms.image_ns or 0)
    m.after = _stamp(terms.after_ns or 0)
    return m


def msg_to_reward_terms(m) -> RewardTerms:
    """A RewardTerms message -> :class:`drdmp_core.RewardTerms` (ValueError naming the field).

    A scored message's ``image_stamp`` is the image pair's; a timeout's ``after`` the request's.
    """
    status = _text("reward.status", m.status)
    scored = status == "scored"
    return RewardTerms(
        rollout_id=_text("reward.rollout_id", m.rollout_id), status=status,
        R_color=float(m.r_color), R_depth=float(m.r_depth), a=float(m.a), b=float(m.b),
        ratio=float(m.ratio), valid=bool(m.valid), message=_text("reward.message", m.message),
        image_ns=_ns(m.image_stamp, "reward.image_stamp") if scored else None,
        after_ns=None if scored else _ns(m.after, "reward.after"),
        session=_text("reward.session_id", m.session_id),
        request_sha256=_text("reward.request_digest", m.request_digest))


# ---------------------------------------------------------------------------- learner settings
def _uint(name: str, v) -> int:
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
        raise ValueError(f"{name}: expected an integer >= 0, got {v!r}")
    return int(v)


def _fold_script_to_msg(script):
    m = _interfaces().FoldScript()
    for f in dataclasses.fields(script):
        v = getattr(script, f.name)
        setattr(m, f.name, [float(x) for x in v] if isinstance(v, tuple) else float(v))
    return m


def _msg_to_fold_script(m):
    from drdmp_core.tasks import FoldScript

    values = {}
    for f in dataclasses.fields(FoldScript):
        name = f"settings.fold_script.{f.name}"
        v = getattr(m, f.name, None)
        if v is None:
            raise ValueError(f"{name}: missing")
        if isinstance(f.default, tuple):
            a = _floats(name, v)
            if a.shape != (len(f.default),):
                raise ValueError(f"{name}: expected {len(f.default)} values, got {a.size}")
            values[f.name] = tuple(float(x) for x in a)
        else:
            values[f.name] = float(v)
        if not np.all(np.isfinite(values[f.name])):
            raise ValueError(f"{name}: expected finite values, got {values[f.name]}")
    return FoldScript(**values)


def settings_to_msg(settings, *, fold_script, task: str = "cloth", reject_penalty: float,
                    update: int, session_id: str = ""):
    """The learner's settings -> ``drdmp_interfaces/msg/LearnerSettings``.

    Parameters
    ----------
    settings : drdmp_core.LearnerSettings
        What defines the session (r and mf None: 0 in the message).
    fold_script : drdmp_core.tasks.FoldScript
        The demonstration learned from (the ``fold_script`` sub-message).
    task : str
    reject_penalty : float
        Cost of a rollout the executor rejected (per rollout).
    update : int
        Updates done when the settings are published.
    session_id : str
    """
    m = _interfaces().LearnerSettings()
    for key, value in settings.to_dict().items():  # r, mf: 0 for none (the dictionary form)
        setattr(m, key, value if isinstance(value, str) else type(getattr(m, key))(value))
    m.session_id, m.task = session_id, task
    m.reject_penalty, m.update = float(reject_penalty), int(update)
    m.fold_script = _fold_script_to_msg(fold_script)
    return m


def msg_to_settings(m) -> dict:
    """A LearnerSettings message -> ``settings`` (:class:`drdmp_core.LearnerSettings`),
    ``fold_script`` (:class:`drdmp_core.tasks.FoldScript`), ``task``, ``reject_penalty``,
    ``update`` and ``session_id``.

    Raises
    ------
    ValueError
        Naming the field (``settings.<name>``): what :class:`drdmp_core.LearnerSettings`
        refuses, a fold script value that is not finite or of another length.
    """
    from drdmp_core import LearnerSettings

    values = {}
    for key in LearnerSettings().to_dict():
        if not hasattr(m, key):
            raise ValueError(f"settings.{key}: missing")
        values[key] = getattr(m, key)
    try:
        settings = LearnerSettings.from_dict(values)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"settings: {exc}") from None
    penalty = float(m.reject_penalty)
    if not math.isfinite(penalty):
        raise ValueError(f"settings.reject_penalty: expected a finite number, got {penalty}")
    return {"settings": settings, "fold_script": _msg_to_fold_script(m.fold_script),
            "task": _text("settings.task", m.task), "reject_penalty": penalty,
            "update": _uint("settings.update", m.update),
            "session_id": _text("settings.session_id", m.session_id)}


def settings_record(msg) -> dict:
    """A recorded ``/learner/settings`` message -> its dictionary form, the JSON object of bags
    recorded before issue 15 (``task``, every :meth:`drdmp_core.LearnerSettings.to_dict` key,
    ``fold_script`` as a dict, ``reject_penalty``, ``update``; typed: also ``session_id``).

    ``msg``: a LearnerSettings message (or a decoded equivalent), or a std_msgs/String whose
    ``data`` is that JSON object (returned as it is: its reader validates it). ValueError
    names the field.
    """
    if hasattr(msg, "fold_script"):
        rec = msg_to_settings(msg)
        return {"task": rec["task"], **rec["settings"].to_dict(),
                "fold_script": dataclasses.asdict(rec["fold_script"]),
                "reject_penalty": rec["reject_penalty"], "update": rec["update"],
                "session_id": rec["session_id"]}
    return _json(msg, "settings")


def _json(msg, what: str) -> dict:
    import json

    text = getattr(msg, "data", None)
    if not isinstance(text, str):
        raise ValueError(f"{what}: expected a typed message or JSON text, got "
                         f"{type(msg).__name__}")
    try:
        obj = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise ValueError(f"{what}: not JSON ({str(exc)[:80]})") from None
    if not isinstance(obj, dict):
        raise ValueError(f"{what}: expected a JSON object, got {type(obj).__name__}")
    return obj


# ---------------------------------------------------------------------------- learner progress
#: LearnerProgress.kind of each record form: a recorded rollout, a replaced sample, the end
PROGRESS_KINDS = {"rollout": 0, "replaced": 1, "finished": 2}
_UPDATE_KEYS = ("update", "reward_mean", "reward_std", "latent_dim", "eta", "rollouts_used",
                "omega_overlap", "omega_updates_truncated", "redrawn", "rejected")
_UPDATE_FLOATS = ("reward_mean", "reward_std", "eta", "omega_overlap")


def _nan(v) -> float:
    return math.nan if v is None else float(v)


def progress_kind(record: dict) -> str:
    """``"rollout"``, ``"replaced"`` or ``"finished"``: the form of a progress record."""
    if record.get("finished"):
        return "finished"
    return "replaced" if record.get("event") == "replaced" else "rollout"


def progress_to_msg(record: dict, session_id: str = ""):
    """A progress record of the learner node -> ``drdmp_interfaces/msg/LearnerProgress``.

    ``record`` is one of the three forms of :func:`msg_to_progress` (a KeyError names a
    missing key as a ValueError).
    """
    m = _interfaces().LearnerProgress()
    kind = progress_kind(record)
    m.session_id, m.kind = session_id, PROGRESS_KINDS[kind]
    try:
        m.update = int(record["update"])
        if kind == "finished":
            return m
        m.rollout_id, m.reason = record["rollout_id"], record.get("reason", "")
        m.replaced = int(record["replaced"])
        if kind == "replaced":
            m.attempt, m.reason = int(record["attempt"]), record["reason"]
            return m
        m.status, m.rollout_return = record["status"], float(record["return"])
        m.r_t = np.asarray(record["r_t"], dtype=np.float64).tolist()
        m.received, m.rollouts = int(record["received"]), int(record["rollouts"])
        m.latent_dim, m.redrawn = int(record["latent_dim"]), int(record["redrawn"])
        done = m.status == "done"
        m.r_color = float(record["R_color"]) if done else math.nan
        m.r_depth = float(record["R_depth"]) if done else math.nan
        m.r_acc = float(record["R_acc"]) if done else math.nan
        m.time_scale = float(record["time_scale"]) if done else math.nan
        m.valid = bool(record["valid"]) if done else False
        m.message = record["message"] if done else ""
        m.updated = "update_info" in record
        if m.updated:
            info = record["update_info"]
            u = _interfaces().UpdateInfo()
            for key in _UPDATE_KEYS:
                setattr(u, key, _nan(info[key]) if key in _UPDATE_FLOATS else int(info[key]))
            m.update_info = u
            m.policy_mean = np.asarray(record["policy_mean"], dtype=np.float64).tolist()
    except KeyError as exc:
        raise ValueError(f"progress record: {exc.args[0]!r} missing (a {kind} record)") from None
    return m


def msg_to_progress(m) -> dict:
    """A LearnerProgress message -> the learner node's progress record (the JSON object of
    bags recorded before issue 15; floats as float64, lists for the arrays):

    - a rollout (KIND_ROLLOUT): ``rollout_id``, ``update``, ``return``, ``r_t`` (Nt,),
      ``received``, ``rollouts``, ``latent_dim``, ``status``, for a done one ``R_color``,
      ``R_depth``, ``R_acc``, ``time_scale``, ``valid``, ``message``, for a rejected one
      ``reason``; ``redrawn``, ``replaced``; when it completed an update ``update_info``
      (:meth:`drdmp_core.Learner.tell`'s keys and ``rejected``; ``omega_overlap`` None when
      NaN) and ``policy_mean`` (n,);
    - a replaced sample (KIND_REPLACED): ``event`` ("replaced"), ``rollout_id``, ``update``,
      ``reason``, ``replaced``, ``attempt``;
    - the end (KIND_FINISHED): ``finished`` (True), ``update``.

    Raises
    ------
    ValueError
        Naming the field: an unknown ``kind``, a rollout whose ``status`` is neither done nor
        rejected, whose ``r_t`` is empty or not finite, an update without ``policy_mean``.
    """
    kinds = {v: k for k, v in PROGRESS_KINDS.items()}
    kind = kinds.get(int(m.kind))
    if kind is None:
        raise ValueError(f"progress.kind: expected one of {sorted(kinds)} (KIND_*), got "
                         f"{int(m.kind)}")
    update = _uint("progress.update", m.update)
    if kind == "finished":
        return {"finished": True, "update": update}
    rid = _text("progress.rollout_id", m.rollout_id)
    if not rid:
        raise ValueError("progress.rollout_id: expected a rollout id, got ''")
    reason = _text("progress.reason", m.reason)
    if kind == "replaced":
        return {"event": "replaced", "rollout_id": rid, "update": update, "reason": reason,
                "replaced": _uint("progress.replaced", m.replaced),
                "attempt": _uint("progress.attempt", m.attempt)}
    status = _text("progress.status", m.status)
    if status not in ("done", "rejected"):
        raise ValueError(f"progress.status: expected 'done' or 'rejected', got {status!r}")
    r_t = _floats("progress.r_t", m.r_t)
    if not r_t.size or not np.all(np.isfinite(r_t)):
        raise ValueError(f"progress.r_t: expected a non-empty sequence of finite numbers, got "
                         f"{r_t.size} values")
    rec = {"rollout_id": rid, "update": update, "return": float(m.rollout_return),
           "r_t": r_t.tolist(), "received": _uint("progress.received", m.received),
           "rollouts": _uint("progress.rollouts", m.rollouts),
           "latent_dim": _uint("progress.latent_dim", m.latent_dim), "status": status}
    if status == "done":
        rec.update(R_color=float(m.r_color), R_depth=float(m.r_depth), R_acc=float(m.r_acc),
                   time_scale=float(m.time_scale), valid=bool(m.valid),
                   message=_text("progress.message", m.message))
    else:
        rec["reason"] = reason
    rec.update(redrawn=_uint("progress.redrawn", m.redrawn),
               replaced=_uint("progress.replaced", m.replaced))
    if bool(m.updated):
        u = m.update_info
        info = {}
        for key in _UPDATE_KEYS:
            v = getattr(u, key)
            info[key] = (float(v) if key in _UPDATE_FLOATS
                         else _uint(f"progress.update_info.{key}", v))
        if math.isnan(info["omega_overlap"]):
            info["omega_overlap"] = None  # the core's "none"
        mean = _floats("progress.policy_mean", m.policy_mean)
        if not mean.size or not np.all(np.isfinite(mean)):
            raise ValueError(f"progress.policy_mean: expected the (n,) finite policy mean of "
                             f"the update, got {mean.size} values")
        rec.update(update_info=info, policy_mean=mean.tolist())
    return rec


def progress_record(msg) -> dict:
    """A recorded ``/learner/progress`` message -> its record (:func:`msg_to_progress`):
    a LearnerProgress message (or a decoded equivalent), or a std_msgs/String whose ``data``
    is the JSON object of bags recorded before issue 15 (returned as it is: its reader
    validates what it uses). ValueError names the field."""
    if hasattr(msg, "kind"):
        return msg_to_progress(msg)
    return _json(msg, "progress")
