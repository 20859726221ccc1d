"""``drdmp learn --from-bag``: rerun the policy updates of a recorded session without a robot.

The bag of a learning run (config/stack.yaml records it) holds, per rollout, the request (the
latent sample omega_k and the excitation f_t it applied; a drdmp_interfaces/msg/RolloutRequest,
or JSON in std_msgs/String in bags recorded before issue 15: both are read), the learner's
outcome (``/learner/rollout_outcome``: its per-step rewards r_t and the sha256 of the request
they are the rewards of; published before the rollout counts, see docs/ros_stack.md) and
progress messages, the learner's settings (``/learner/settings``, the demonstration included)
and the policy mean after every update (progress and settings: drdmp_interfaces/msg/
LearnerProgress and LearnerSettings, or JSON in std_msgs/String in older bags: both are read,
:func:`drdmp_ros._wire.progress_record`, :func:`drdmp_ros._wire.settings_record`).
This module only reads them; the replay (the recorded settings: the updates reproduced
exactly) and the off-policy updates of another method are
:func:`drdmp_core.relearn`'s (see its module for what off-policy means here, and
docs/bags.md).

What a bag may hold besides (junk, messages of other types, forged or conflicting messages on
these topics, damaged chunks) is skipped, never fatal, and reported: each skipped message is
counted with its reason, and each rollout that cannot be told apart from a forgery is named:

- a rollout's request is the one whose sha256 its outcome names; other requests with the same
  id and other content (an earlier forged one) are ignored and reported;
- a rollout with two different outcomes (or, in a bag without outcomes, two different requests
  or rewards) is not used: which one is genuine cannot be told; its update is then incomplete,
  and so are the updates after it (they are reported, not replayed);
- damaged chunks (:meth:`drdmp_ros.bag.BagReader.verify`) are skipped and named.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from drdmp_core import (
    OVERRIDABLE,
    SESSION_KEYS,
    LearnerSettings,
    dumps,
    parse_request,
    recorded_epochs,
    relearn,
    rollout_id,
)

__all__ = ["learn_from_bag", "read_session"]

# the keys of /learner/settings that are the node's, not the learner's
_MESSAGE_KEYS = ("task", "reject_penalty", "update", "fold_script", "session_id")
REQUEST, OUTCOME, PROGRESS, SETTINGS = ("/learner/rollout_request", "/learner/rollout_outcome",
                                        "/learner/progress", "/learner/settings")
_STRING = "std_msgs/msg/String"
_REQUEST_MSG = "drdmp_interfaces/msg/RolloutRequest"
_PROGRESS_MSG, _SETTINGS_MSG = ("drdmp_interfaces/msg/LearnerProgress",
                                "drdmp_interfaces/msg/LearnerSettings")


def _stack_namespace(topics, bag_dir) -> str:
    """The namespace of the recorded learner: "" for ``/learner/settings``, ``/NS`` for
    ``/NS/learner/settings`` (a stack run with ``drdmp stack --namespace NS``)."""
    found = sorted({t[: -len(SETTINGS)] for t in topics if t.endswith(SETTINGS)})
    if len(found) > 1 and "" not in found:
        raise ValueError(f"{bag_dir}: learners in several namespaces recorded "
                         f"({', '.join(found)}): expected one")
    return "" if "" in found or not found else found[0]


class _Skip(ValueError):
    """A message that is not used: ``category`` (counted), ``detail`` (the first example)."""

    def __init__(self, category: str, detail: str = "") -> None:
        super().__init__(category)
        self.category, self.detail = category, detail


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _json_object(m) -> tuple[dict, str]:
    if m.type != _STRING:
        raise _Skip(f"of type {m.type or 'unknown'}, not {_STRING}")
    text = getattr(m.msg, "data", None)
    if not isinstance(text, str):
        raise _Skip("without text")
    try:
        obj = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise _Skip("not JSON", str(exc)[:80]) from None
    if not isinstance(obj, dict):
        raise _Skip("not a JSON object", type(obj).__name__)
    return obj, text


def _typed_request(msg):
    """A recorded drdmp_interfaces/msg/RolloutRequest -> RolloutRequest (its sha256, which the
    outcome names, is that of its content: the same as of the JSON text of older bags)."""
    from drdmp_ros._wire import msg_to_request

    try:
        return msg_to_request(msg)
    except (ValueError, TypeError, AttributeError) as exc:
        raise _Skip("invalid request", str(exc)[:120]) from None


def _typed_record(msg, name: str) -> dict:
    """A recorded LearnerProgress or LearnerSettings -> the dictionary form of the JSON
    messages of older bags (:func:`drdmp_ros._wire.progress_record`,
    :func:`drdmp_ros._wire.settings_record`)."""
    from drdmp_ros._wire import progress_record, settings_record

    try:
        return (progress_record if name == PROGRESS else settings_record)(msg)
    except (ValueError, TypeError, AttributeError) as exc:
        what = "progress" if name == PROGRESS else "settings"
        raise _Skip(f"invalid {what}", str(exc)[:120]) from None


def _rewards(value, what: str) -> np.ndarray:
    try:
        r_t = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise _Skip(f"{what}: r_t is not a list of numbers") from None
    if r_t.ndim != 1 or not r_t.size or not np.all(np.isfinite(r_t)):
        raise _Skip(f"{what}: r_t is not a list of finite numbers")
    return r_t


def _outcome(obj: dict) -> dict:
    rid, digest = obj.get("rollout_id"), obj.get("request_sha256")
    if not isinstance(rid, str) or not isinstance(digest, str):
        raise _Skip("outcome without rollout_id and request_sha256")
    return {"rollout_id": rid, "request_sha256": digest, "r_t": _rewards(obj.get("r_t"),
                                                                          "outcome")}


class _Report:
    """What was skipped, and why (printed by ``drdmp learn``, kept in its output)."""

    def __init__(self) -> None:
        self.skipped: dict[tuple[str, str], int] = defaultdict(int)
        self.examples: dict[tuple[str, str], str] = {}
        self.rollouts: list[str] = []   # rollouts not used, or with something ignored
        self.damaged: list[dict] = []

    def skip(self, topic: str, exc: _Skip) -> None:
        key = (topic, exc.category)
        self.skipped[key] += 1
        if exc.detail:
            self.examples.setdefault(key, exc.detail)

    def to_dict(self) -> dict:
        return {"skipped_messages": [
                    {"topic": t, "reason": c, "count": n,
                     **({"example": self.examples[(t, c)]} if (t, c) in self.examples else {})}
                    for (t, c), n in sorted(self.skipped.items())],
                "rollouts": list(self.rollouts), "damaged_chunks": list(self.damaged)}

    def lines(self) -> list[str]:
        out = []
        for (topic, category), n in sorted(self.skipped.items()):
            example = self.examples.get((topic, category))
            out.append(f"skipped {n} message{'s' * (n != 1)} on {topic}: {category}"
                       + (f" (e.g. {example})" if example else ""))
        out.extend(self.rollouts)
        for d in self.damaged:
            where = f" on {', '.join(d['topics'])}" if d["topics"] else ""
            out.append(f"skipped the damaged chunk at byte {d['offset']} of {d['file']} "
                       f"({d['reason']}): {d['messages']} messages{where}")
        return out


def _single(variants: dict, rid: str, what: str, report: _Report):
    """The one value recorded for a rollout, or None (reported) when there are several."""
    if len(variants) == 1:
        return next(iter(variants.values()))
    report.rollouts.append(f"rollout {rid}: {len(variants)} different {what} recorded (one is "
                           f"not the learner's); not used")
    return None


def read_session(bag_dir) -> dict:
    """The learning session recorded in a bag.

    Returns
    -------
    session : dict
        ``task`` (str), ``settings`` (LearnerSettings), ``epochs`` (list, one per complete
        update, of dicts with ``ids``, ``params`` (K, n), ``f`` (K, Nt, d), ``r_t`` (K, Nt)),
        ``policy`` ({update: mu_w}) and ``report`` (what was skipped: ``skipped_messages``
        (topic, reason, count), ``rollouts`` (one line each) and ``damaged_chunks``).

    Raises
    ------
    ValueError
        No valid settings, no valid requests, or no complete update.
    """
    from drdmp_ros.bag import BagReader

    report = _Report()
    by_sha: dict[str, object] = {}                       # request text's sha256 -> request
    by_id: dict[str, dict[str, object]] = defaultdict(dict)  # id -> content key -> request
    outcomes: dict[str, dict[str, dict]] = defaultdict(dict)
    progress: dict[str, dict[str, np.ndarray]] = defaultdict(dict)
    policies: dict[int, dict[str, np.ndarray]] = defaultdict(dict)
    settings: list[tuple[LearnerSettings, dict]] = []
    with BagReader(bag_dir) as bag:
        ns = _stack_namespace(bag.topics(), bag_dir)  # the topics map back to the names below
        topic = {ns + t: t for t in (REQUEST, OUTCOME, PROGRESS, SETTINGS)}
        for m in bag.messages(list(topic)):
            try:
                name = topic[m.topic]
                if name == REQUEST and m.type == _REQUEST_MSG:  # bags of typed messages
                    req = _typed_request(m.msg)
                    by_sha[req.sha256] = req
                    by_id[req.rollout_id][dataclasses.replace(req, attempt=0).sha256] = req
                    continue
                if (name, m.type) in ((PROGRESS, _PROGRESS_MSG), (SETTINGS, _SETTINGS_MSG)):
                    obj = _typed_record(m.msg, name)  # bags of typed messages (issue 15)
                else:
                    obj, text = _json_object(m)
                if name == REQUEST:
                    try:
                        req = parse_request(obj)
                    except (ValueError, TypeError) as exc:
                        raise _Skip("invalid request", str(exc)[:120]) from None
                    by_sha[_sha256(text)] = req
                    by_id[req.rollout_id][_sha256(dumps({**obj, "attempt": 0}))] = req
                elif name == OUTCOME:
                    o = _outcome(obj)
                    outcomes[o["rollout_id"]][_sha256(dumps(o))] = o
                elif name == SETTINGS:
                    try:
                        settings.append((LearnerSettings.from_dict(obj, ignore=_MESSAGE_KEYS),
                                         obj))
                    except (ValueError, TypeError) as exc:
                        raise _Skip("invalid settings", str(exc)[:120]) from None
                elif isinstance(obj.get("rollout_id"), str) and "r_t" in obj:
                    r_t = _rewards(obj["r_t"], "progress")
                    progress[obj["rollout_id"]][_sha256(dumps({"r_t": r_t}))] = r_t
                    if "policy_mean" in obj:
                        upd = (obj.get("update_info") or {}).get("update")
                        if isinstance(upd, bool) or not isinstance(upd, int):
                            raise _Skip("progress: update_info.update is not an integer")
                        mean = _rewards(obj["policy_mean"], "progress policy_mean")
                        policies[upd][_sha256(dumps({"mu": mean}))] = mean
            except _Skip as exc:
                report.skip(m.topic, exc)
        report.damaged = bag.damaged
    if not settings:
        raise ValueError(f"{bag_dir}: no valid /learner/settings message (was the learner "
                         f"recorded?)")
    first, message = settings[0]
    for other, _ in settings[1:]:
        diff = first.differences(other, SESSION_KEYS)
        if diff:
            report.skip(SETTINGS, _Skip("other session-defining settings than the first "
                                        "(ignored)", ", ".join(diff)))
    if not by_sha:
        raise ValueError(f"{bag_dir}: no valid /learner/rollout_request messages")
    requests, rewards = _rollouts(by_sha, by_id, outcomes, progress, report)
    policy = {u: mu for u, variants in policies.items()
              if (mu := _single(variants, f"update {u}", "policy means", report)) is not None}
    epochs = recorded_epochs(requests, rewards, first.rollouts)
    _report_incomplete(requests, rewards, first.rollouts, len(epochs), report)
    unknown = [u for u in range(1, len(epochs) + 1) if u not in policy]
    if unknown and policy:  # e.g. the progress message of a recorder's last moment
        report.rollouts.append(f"no recorded policy mean after update"
                               f"{'s' * (len(unknown) > 1)} {', '.join(map(str, unknown))}: "
                               f"not compared")
    if not epochs:
        raise ValueError(f"{bag_dir}: no complete update of {first.rollouts} rollouts "
                         f"recorded" + "".join(f"; {line}" for line in report.lines()[:5]))
    return {"task": message.get("task"), "fold_script": message.get("fold_script"),
            "settings": first, "epochs": epochs, "policy": policy,
            "report": report.to_dict(), "report_lines": report.lines()}


def _rollouts(by_sha, by_id, outcomes, progress, report: _Report):
    """{id: request}, {id: r_t} of the rollouts whose records are unambiguous."""
    requests, rewards = {}, {}
    if outcomes:  # the learner names the request of each rollout it recorded
        for rid, variants in outcomes.items():
            o = _single(variants, rid, "outcomes", report)
            if o is None:
                continue
            req = by_sha.get(o["request_sha256"])
            if req is None or req.rollout_id != rid:
                report.rollouts.append(f"rollout {rid}: the request its outcome names "
                                       f"(sha256 {o['request_sha256'][:12]}...) is not in the "
                                       f"bag; not used")
                continue
            if o["r_t"].shape != (req.dmp.n_steps,):
                report.rollouts.append(f"rollout {rid}: its outcome has {o['r_t'].size} "
                                       f"rewards for {req.dmp.n_steps} steps; not used")
                continue
            others = len(by_id[rid]) - 1
            if others:
                report.rollouts.append(f"rollout {rid}: {others} other request"
                                       f"{'s' * (others != 1)} with this id and other content "
                                       f"ignored (not the one the learner's outcome names)")
            requests[rid], rewards[rid] = req, o["r_t"]
        return requests, rewards
    for rid, variants in by_id.items():  # bags recorded before outcomes existed
        req = _single(variants, rid, "requests", report)
        r_t = _single(progress[rid], rid, "rewards", report) if rid in progress else None
        if req is None or r_t is None:
            continue
        requests[rid], rewards[rid] = req, r_t
    return requests, rewards


def _report_incomplete(requests, rewards, rollouts: int, complete: int, report: _Report) -> None:
    later = [r.epoch for r in requests.values() if r.epoch >= complete]
    if not later:
        return
    ids = [rollout_id(complete, i) for i in range(rollouts)]
    missing = [i for i in ids if i not in requests or i not in rewards]
    report.rollouts.append(f"update {complete} is incomplete (no usable record of "
                           f"{', '.join(missing)}): it and the {max(later) - complete} updates "
                           f"recorded after it are not replayed")


def learn_from_bag(bag_dir, overrides: dict | None = None, *, progress=None) -> dict:
    """Rerun the recorded updates (module docstring); return the results dictionary.

    The demonstration and the replay run with BLAS and OpenMP on one thread
    (:func:`drdmp_core.experiments.one_blas_thread`), as the nodes that recorded the bag do
    (:data:`drdmp_ros._stack.NODE_THREADS`): the last bits of a multi-threaded BLAS result
    differ, and a feasibility decision on such a sample can flip (another sample redrawn), so
    the rebuilt samples would not be the recorded ones.
    """
    from drdmp_core.experiments import one_blas_thread
    from drdmp_core.tasks import ClothFoldTask, ClothTaskConfig, FoldScript

    t0 = time.perf_counter()
    rec = read_session(bag_dir)
    if rec["task"] != "cloth":
        raise ValueError(f"{bag_dir}: task {rec['task']!r} is not supported (cloth only)")
    script = rec.get("fold_script")  # the recorded demonstration (absent: the default one)
    try:
        script = FoldScript(**{k: tuple(v) if isinstance(v, list) else v
                               for k, v in script.items()}) if script else FoldScript()
    except (AttributeError, TypeError, ValueError) as exc:
        raise ValueError(f"{bag_dir}: /learner/settings: fold_script: {exc}") from None
    with one_blas_thread():
        task = ClothFoldTask(ClothTaskConfig(script=script))
        out = relearn(rec["settings"], rec["epochs"], task, overrides=overrides,
                      policy=rec["policy"], progress=progress)
    return {"task": "cloth", "source": "bag", "bag": str(bag_dir), **out,
            "bag_report": rec["report"], "bag_report_lines": rec["report_lines"],
            "wall_s": time.perf_counter() - t0}


def learn_main(args) -> int:
    """``drdmp learn``: the CLI entry."""
    overrides = {k: getattr(args, k) for k in OVERRIDABLE}
    try:
        out = learn_from_bag(args.from_bag, overrides, progress=lambda u, n, info: print(
            f"update {u}/{n}: recorded return {info['reward_mean']:.4f}, r = "
            f"{info['latent_dim']}", flush=True))
    except (ValueError, FileNotFoundError, KeyError) as exc:
        print(f"drdmp learn: {exc}", file=sys.stderr)
        return 1
    for line in out.pop("bag_report_lines"):
        print(f"drdmp learn: {args.from_bag}: {line}", file=sys.stderr)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(dumps(out))
    if out["mode"] == "replay":
        worst = max(out["policy_max_abs_diff"] or [0.0])
        print(f"replayed {out['updates']} updates of {out['method']}: largest difference to the "
              f"recorded policy means {worst:.3g} -> {args.out}")
    else:
        print(f"{out['method']} (r = {out['final_latent_dim']}) on the recorded rollouts: "
              f"{out['updates']} updates, largest projection residual "
              f"{max(out['projection_residual']):.3g} -> {args.out}")
    return 0
