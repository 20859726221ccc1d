"""``drdmp learn --from-bag``: rerun the policy updates of a recorded session without a robot.

The bag of a learning run (config/stack.yaml records it) holds, per rollout, the request (the
latent sample omega_k and the excitation f_t it applied) and the learner's progress message
(its per-step rewards r_t), the learner's settings (``/learner/settings``) and the policy mean
after every update. From these:

- **replay** (the recorded method and settings): the learner is rebuilt from the same
  demonstration and seed; each update's samples are checked to be the recorded ones and the
  recorded rewards are told, so the updates are reproduced exactly (the JSON reports the
  largest difference to the recorded policy means: 0 when nothing differs);
- **off-policy** (another method, r, N_s, epsilon, eta or reuse): each recorded rollout's
  excitation f_t is expressed in the new method's latent space by least squares
  (:meth:`drdmp_core.Learner.latent_from_excitation`, residual reported) and the update that
  method would make from those rollouts and rewards is computed
  (:meth:`drdmp_core.Learner.observe`). The rollouts were sampled by the recorded policy, not
  by the new one; REPS has no importance weights, so the new method's updates are what it would
  do *if* it had drawn those samples. The rewards in the curve are the recorded ones: a bag
  cannot say what the new policy would score. See docs/bags.md.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from drdmp_core._rollout_io import dumps

__all__ = ["learn_from_bag", "read_session"]

OVERRIDABLE = ("method", "r", "ns", "mf", "eta", "epsilon", "reuse")


def read_session(bag_dir) -> dict:
    """The learning session recorded in a bag.

    Returns
    -------
    session : dict
        ``settings`` (dict), ``epochs`` (list, one per complete update, of dicts with ``ids``,
        ``params`` (K, n), ``f`` (K, Nt, d), ``r_t`` (K, Nt)), ``policy`` ({update: mu_w}).
    """
    from drdmp_ros.bag import BagReader

    requests, rewards, policy, settings = {}, {}, {}, None
    with BagReader(bag_dir) as bag:
        for m in bag.messages(["/learner/rollout_request", "/learner/progress",
                               "/learner/settings"]):
            obj = json.loads(m.msg.data)
            if m.topic == "/learner/settings":
                settings = settings or obj  # the first: the session's start
            elif m.topic == "/learner/rollout_request":
                requests.setdefault(obj["rollout_id"], obj)
            elif "rollout_id" in obj and "r_t" in obj:
                rewards.setdefault(obj["rollout_id"], np.asarray(obj["r_t"], dtype=float))
                if "policy_mean" in obj:
                    policy[obj["update_info"]["update"]] = np.asarray(obj["policy_mean"], float)
    if settings is None:
        raise ValueError(f"{bag_dir}: no /learner/settings message (was the learner recorded?)")
    if not requests:
        raise ValueError(f"{bag_dir}: no /learner/rollout_request messages")
    k = int(settings["rollouts"])
    epochs = []
    for e in range(max(r["epoch"] for r in requests.values()) + 1):
        ids = [f"e{e:04d}-k{i:02d}" for i in range(k)]
        if not all(i in requests and i in rewards for i in ids):
            break  # an incomplete update (the recording stopped in the middle)
        epochs.append({
            "ids": ids,
            "params": np.array([requests[i]["params"] for i in ids], dtype=float),
            "f": np.array([requests[i]["f"] for i in ids], dtype=float),
            "r_t": np.stack([rewards[i] for i in ids]),
        })
    if not epochs:
        raise ValueError(f"{bag_dir}: no complete update of {k} rollouts recorded")
    return {"settings": settings, "epochs": epochs, "policy": policy}


def learn_from_bag(bag_dir, overrides: dict | None = None, *, progress=None) -> dict:
    """Rerun the recorded updates (module docstring); return the results dictionary."""
    from drdmp_core.tasks._cloth import ClothFoldTask
    from drdmp_core.tasks._cloth_stages import make_cloth_learner

    t0 = time.perf_counter()
    rec = read_session(bag_dir)
    st = dict(rec["settings"])
    if st.get("task") != "cloth":
        raise ValueError(f"{bag_dir}: task {st.get('task')!r} is not supported (cloth only)")
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    unknown = set(given) - set(OVERRIDABLE)
    if unknown:
        raise ValueError(f"overrides: unknown settings {sorted(unknown)}")
    replay = all(st.get(k) == v for k, v in given.items())
    if given.get("method") not in (None, st["method"]) and "r" not in given:
        st["r"] = 0  # a different method starts from its own default r
    st.update(given)

    def opt(v):
        return None if v is None or int(v) <= 0 else int(v)

    learner = make_cloth_learner(
        ClothFoldTask(), method=st["method"], ns=int(st["ns"]), r=opt(st["r"]),
        mf=opt(st.get("mf")), rollouts=int(st["rollouts"]), reuse=int(st["reuse"]),
        seed=int(st["seed"]), n_basis=int(st["n_basis"]), eta=float(st["eta"]),
        epsilon=float(st["epsilon"]))
    curve = [{"update": 0, "reward_mean": None, "reward_ci95": 0.0,
              "latent_dim_mean": float(learner.latent_dim), "rollouts_used": 0}]
    diffs, residuals = [], []
    for e, ep in enumerate(rec["epochs"]):
        if replay:
            batch = learner.ask()
            if not np.array_equal(batch.params, ep["params"]):
                raise ValueError(
                    f"update {e}: the rebuilt learner's samples differ from the recorded ones "
                    f"(max {np.abs(batch.params - ep['params']).max():.3g}); the bag was not "
                    f"recorded with these settings: {st}")
            info = learner.tell(ep["r_t"])
            if e + 1 in rec["policy"]:
                diffs.append(float(np.abs(learner.mu_w - rec["policy"][e + 1]).max()))
        else:
            params, res = learner.latent_from_excitation(ep["f"])
            residuals.append(float(res.max()))
            info = learner.observe(params, ep["r_t"])
        returns = ep["r_t"].sum(axis=1)
        curve[-1]["reward_mean"] = float(returns.mean())  # the policy that drew them
        curve[-1]["reward_std"] = float(returns.std())
        curve.append({"update": e + 1, "reward_mean": None, "reward_ci95": 0.0,
                      "latent_dim_mean": float(info["latent_dim"]),
                      "rollouts_used": int(info["rollouts_used"])})
        if progress is not None:
            progress(e + 1, len(rec["epochs"]), info)
    final = [float(rec["epochs"][-1]["r_t"].sum(axis=1).mean())]
    return {
        "task": "cloth", "source": "bag", "bag": str(bag_dir),
        "mode": "replay" if replay else "off-policy",
        "method": st["method"], "r": opt(st["r"]), "ns": int(st["ns"]), "mf": opt(st.get("mf")),
        "runs": 1, "updates": len(rec["epochs"]), "rollouts": int(st["rollouts"]),
        "reuse": int(st["reuse"]), "seed": int(st["seed"]), "eta": float(st["eta"]),
        "epsilon": float(st["epsilon"]), "curve": curve, "final_reward_per_run": final,
        "policy_max_abs_diff": diffs if replay else None,
        "projection_residual": residuals if not replay else None,
        "final_policy_mean": learner.mu_w.tolist(),
        "final_latent_dim": learner.latent_dim,
        "wall_s": time.perf_counter() - t0,
    }


def learn_main(args) -> int:
    """``drdmp learn``: the CLI entry."""
    if not args.from_bag:
        print("drdmp learn: --from-bag DIR is required (online learning: drdmp stack)",
              file=sys.stderr)
        return 2
    overrides = {k: getattr(args, k) for k in OVERRIDABLE}
    try:
        out = learn_from_bag(args.from_bag, overrides, progress=lambda u, n, info: print(
            f"update {u}/{n}: recorded return {info['reward_mean']:.4f}, r = "
            f"{info['latent_dim']}", flush=True))
    except (ValueError, FileNotFoundError, KeyError) as exc:
        print(f"drdmp learn: {exc}", file=sys.stderr)
        return 1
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
