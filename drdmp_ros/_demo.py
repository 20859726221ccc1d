"""The main job (``make demo`` / ``drdmp demo``): the simulated stack learns the cloth fold.

Runs config/stack.yaml (sim_backend, executor, vision_reward, learner with IDR-DMP, recorder)
for the updates of its learner section (or ``--updates``), then summarises the recorded bag:

- ``OUT/summary.json`` (a contract for checks): ``updates``, ``rollouts_per_update``,
  ``executed_return_mean`` and ``executed_return_std`` (per update, over the rollouts the
  robot executed), ``redrawn_per_update`` (samples the learner drew again because the
  executor's plan refused them), ``rejected_per_update`` (samples the executor still refused),
  ``wall_s``; and, for the record, ``commanded_peak_velocity_ratio`` and
  ``commanded_peak_acceleration_ratio`` (the largest |qd| / v_max and |qdd| / a_max of every
  trajectory sent to the arms, interpolated as the simulator does: at most 1);
- ``OUT/plots``: the learning curve with the redraw counts, the final coordination matrix and
  the garment before and after learning.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["commanded_peaks", "read_run", "report_run", "run_demo", "summarize"]

ARM_TOPICS = ("/left_wam/joint_trajectory_controller/joint_trajectory",
              "/right_wam/joint_trajectory_controller/joint_trajectory")
GOOD_FOLD = ("a good fold: the garment folded in half into a flat 0.50 m x 0.35 m rectangle "
             "(R_color 0: its bounding rectangle has those sides and the garment fills it; "
             "R_depth 0: no wrinkles or heaps)")


def read_run(bag_dir) -> dict:
    """What a demo bag holds, per rollout: ``rollouts`` (rollout id -> its progress record),
    ``updates`` (update number -> the learner's update info), ``omega``, ``images`` (stamp ->
    colour image), ``rewards`` (rollout id -> RewardTerms) and ``commanded`` (the JointTrajectory
    messages sent to the arms)."""
    from drdmp_core import parse_reward_terms
    from drdmp_ros._images import image_to_array
    from drdmp_ros._msgs import multiarray_to_array, stamp_to_ns
    from drdmp_ros._wire import msg_to_reward_terms, progress_record
    from drdmp_ros.bag import BagReader

    run = {"rollouts": {}, "updates": {}, "omega": None, "images": {}, "rewards": {},
           "commanded": []}
    with BagReader(bag_dir) as bag:
        for m in bag.messages(["/learner/progress", "/learner/omega", "/vision_reward/reward",
                               "/camera/color/image_raw", *ARM_TOPICS]):
            if m.topic == "/learner/progress":
                obj = progress_record(m.msg)  # LearnerProgress (JSON: bags of earlier versions)
                if "rollout_id" in obj and "return" in obj:  # a recorded rollout
                    run["rollouts"].setdefault(obj["rollout_id"], obj)
                    if "update_info" in obj:
                        run["updates"][obj["update_info"]["update"]] = obj["update_info"]
            elif m.topic == "/learner/omega":
                run["omega"] = multiarray_to_array(m.msg)
            elif m.topic == "/vision_reward/reward":
                terms = (parse_reward_terms(m.msg.data) if m.type == "std_msgs/msg/String"
                         else msg_to_reward_terms(m.msg))  # (JSON: bags of earlier versions)
                run["rewards"][terms.rollout_id] = terms
            elif m.topic in ARM_TOPICS:
                run["commanded"].append(m.msg)
            else:
                run["images"][stamp_to_ns(m.msg.header.stamp)] = image_to_array(m.msg)[0]
    return run


def commanded_peaks(messages, limits) -> tuple[float, float]:
    """Largest |qd| / v_max and |qdd| / a_max over the trajectories sent to the arms,
    interpolated as the simulator interpolates them (exact per-segment extremes).

    Parameters
    ----------
    messages : sequence of trajectory_msgs/JointTrajectory
    limits : JointLimits
        Of the scene's joints (the messages' joints are looked up by name).

    Returns
    -------
    velocity_ratio, acceleration_ratio : float
        NaN without messages.
    """
    from drdmp_core import interpolate_points, motion_extremes
    from drdmp_ros._msgs import stamp_to_ns

    rv, ra = float("nan"), float("nan")
    for msg in messages:
        idx = [limits.names.index(n) for n in msg.joint_names]
        t = np.array([stamp_to_ns(p.time_from_start) for p in msg.points]) / 1e9
        q = np.array([p.positions for p in msg.points])
        qd = np.array([p.velocities for p in msg.points]) if msg.points[0].velocities else None
        ext = motion_extremes(interpolate_points(t, q, qd))
        rv = np.nanmax([rv, (ext.qd_max / limits.velocity[idx]).max()])
        ra = np.nanmax([ra, (ext.qdd_max / limits.acceleration[idx]).max()])
    return float(rv), float(ra)


def _by_update(run) -> dict[int, list[dict]]:
    out: dict[int, list[dict]] = {}
    for rid, p in sorted(run["rollouts"].items()):
        out.setdefault(int(rid[1:5]), []).append(p)
    return out


def summarize(run, wall_s: float, limits=None) -> dict:
    """The ``summary.json`` of a demo run (module docstring) from :func:`read_run`'s output."""
    by_update = _by_update(run)
    ups = sorted(by_update)
    executed = [[p["return"] for p in by_update[u] if p.get("status") == "done"] for u in ups]
    info = [run["updates"].get(u + 1, {}) for u in ups]
    summary = {
        "updates": len([u for u in ups if u + 1 in run["updates"]]),
        "rollouts_per_update": [len(by_update[u]) for u in ups],
        "executed_return_mean": [float(np.mean(r)) if r else None for r in executed],
        "executed_return_std": [float(np.std(r)) if r else None for r in executed],
        "redrawn_per_update": [int(i.get("redrawn", sum(p.get("redrawn", 0)
                                                        for p in by_update[u])))
                               for u, i in zip(ups, info, strict=True)],
        "rejected_per_update": [int(i.get("rejected", sum(p.get("replaced", 0)
                                                          for p in by_update[u])))
                                for u, i in zip(ups, info, strict=True)],
        "wall_s": float(wall_s),
    }
    if limits is not None:
        v, a = commanded_peaks(run["commanded"], limits)
        summary["commanded_peak_velocity_ratio"] = v
        summary["commanded_peak_acceleration_ratio"] = a
        summary["commanded_trajectories"] = len(run["commanded"])
    return summary


def _median_rollout(rollouts: list[dict], rewards: dict):
    """The executed rollout with the median return among those with an image."""
    have = sorted((p["return"], p["rollout_id"]) for p in rollouts
                  if p.get("status") == "done" and p["rollout_id"] in rewards
                  and rewards[p["rollout_id"]].image_ns is not None)
    return have[len(have) // 2] if have else None


def report_run(bag_dir, out_dir, run=None) -> list[Path]:
    """Plots of a recorded learning run; returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drdmp_core.experiments import plot_omegas as _plot_omegas

    run = read_run(bag_dir) if run is None else run
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    by_update = _by_update(run)
    ups = sorted(by_update)
    summary = summarize(run, 0.0)
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(7.0, 5.6), dpi=120, sharex=True,
                                 gridspec_kw={"height_ratios": [3, 1]})
    for u in ups:
        done = [p["return"] for p in by_update[u] if p.get("status") == "done"]
        ax.plot([u] * len(done), done, ".", color="0.6", ms=5,
                label="executed rollout" if u == ups[0] else None)
    mean = np.array([np.nan if m is None else m for m in summary["executed_return_mean"]])
    std = np.array([np.nan if s is None else s for s in summary["executed_return_std"]])
    ax.plot(ups, mean, "o-", color="tab:blue", label="mean return of the update")
    ax.fill_between(ups, mean - std, mean + std, color="tab:blue", alpha=0.15,
                    label="± std of the update's returns")
    ax.set_ylabel("return R = -(R_acc + R_color + R_depth)")
    ax.set_title("simulated two-WAM cloth fold, ROS 2 stack, IDR-DMP (higher is better)",
                 fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    width = 0.38
    bx.bar(np.array(ups) - width / 2, summary["redrawn_per_update"], width, color="tab:orange",
           label="samples redrawn before execution (infeasible)")
    bx.bar(np.array(ups) + width / 2, summary["rejected_per_update"], width, color="tab:red",
           label="samples the executor still refused")
    bx.set_xticks(ups)
    bx.set_xlabel("policy update (epoch)")
    bx.set_ylabel("samples")
    bx.legend(fontsize=7)
    bx.grid(alpha=0.3)
    fig.tight_layout()
    files = [out / "learning_curve.png"]
    fig.savefig(files[0])
    plt.close(fig)
    if run["omega"] is not None:
        files.append(_plot_omegas({"IDR-DMP": run["omega"]}, out / "omega.png"))
    panels = []
    for tag, u in (("before: update 0", ups[0]), (f"after: update {ups[-1]}", ups[-1])):
        pick = _median_rollout(by_update[u], run["rewards"])
        if pick is not None and run["rewards"][pick[1]].image_ns in run["images"]:
            panels.append((tag, pick, run["images"][run["rewards"][pick[1]].image_ns]))
    if panels:
        fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4.0), dpi=120,
                                 squeeze=False)
        for a, (tag, (ret, rid), img) in zip(axes[0], panels, strict=True):
            a.imshow(img)
            a.set_title(f"{tag} (median rollout {rid})\nreturn {ret:.3f}", fontsize=9)
            a.axis("off")
        fig.text(0.5, 0.02, GOOD_FOLD, ha="center", va="bottom", fontsize=8, wrap=True)
        fig.tight_layout(rect=(0, 0.08, 1, 1))
        files.append(out / "garment_before_after.png")
        fig.savefig(files[-1])
        plt.close(fig)
    for u, m, s, r, j in zip(ups, summary["executed_return_mean"],
                             summary["executed_return_std"], summary["redrawn_per_update"],
                             summary["rejected_per_update"], strict=True):
        print(f"update {u}: {len(by_update[u])} rollouts, executed return "
              + ("-" if m is None else f"{m:.4f} ± {s:.4f}")
              + f"; {r} samples redrawn, {j} refused by the executor")
    return files


def _learner_defaults(stack) -> dict:
    """The learner's parameters in the stack's parameter file (updates, rollouts, seed)."""
    import yaml

    if stack.params_file is None:
        return {}
    doc = yaml.safe_load(Path(stack.params_file).read_text()) or {}
    return dict((doc.get("learner") or {}).get("ros__parameters") or {})


# what a demo writes: the learner's checkpoint, the recorder's bag, the plots
_DEMO_FILES = {"session": ("learner.npz", "session.json", "settings.json"),
               "bag": ("metadata.yaml", "*.mcap", "*.mcap.damaged")}


def _not_a_demo_output(out: Path) -> str | None:
    """Why ``out`` must not be replaced (None: it is empty, missing or a previous demo's).

    ``run_demo`` deletes ``out/session`` and ``out/bag``: only when everything in ``out`` is
    what a demo writes (``session``, ``bag``, ``plots``, ``summary.json``; the first two holding
    only the checkpoint's and the bag's files, temporary ``*.tmp`` files of an interrupted
    write included).
    """
    if not out.exists():
        return None
    if not out.is_dir():
        return f"--out {out} is not a directory"
    other = sorted(p.name for p in out.iterdir()
                   if p.name not in (*_DEMO_FILES, "plots", "summary.json"))
    for sub, patterns in _DEMO_FILES.items():
        if not (out / sub).exists():
            continue
        if not (out / sub).is_dir():
            other.append(sub)
            continue
        other += [f"{sub}/{p.name}" for p in (out / sub).iterdir()
                  if not any(p.match(pat) or p.match(pat + ".tmp") for pat in patterns)
                  or not p.is_file()]
    if other:
        shown = ", ".join(other[:5]) + (", ..." if len(other) > 5 else "")
        return (f"--out {out} holds files a demo does not write ({shown}); it is not a "
                f"previous demo's output and nothing was deleted: choose another --out")
    return None


def run_demo(args) -> int:
    """Run the stack into ``args.out``, then write the summary and the plots."""
    from drdmp_core.tasks import ExecutionLimits, joint_limits
    from drdmp_ros._stack import load_stack, run_stack

    out = Path(args.out).resolve()
    if (problem := _not_a_demo_output(out)) is not None:  # issue 14: delete nothing foreign
        print(f"drdmp demo: {problem}", file=sys.stderr)
        return 2
    try:
        base = load_stack(args.config)
    except (ValueError, FileNotFoundError) as exc:
        print(f"drdmp demo: {exc}", file=sys.stderr)
        return 2
    defaults = {**{"updates": 16, "rollouts": 12, "seed": 0}, **_learner_defaults(base)}
    settings = {k: getattr(args, k) if getattr(args, k, None) is not None else defaults[k]
                for k in ("updates", "rollouts", "seed")}
    for k, v in settings.items():
        if not isinstance(v, int) or v < (1 if k != "seed" else 0):
            print(f"drdmp demo: --{k}: expected an integer >= {1 if k != 'seed' else 0}, got "
                  f"{v!r}", file=sys.stderr)
            return 2
    for sub in ("session", "bag", "plots"):
        if (out / sub).exists():
            print(f"demo: replacing the previous demo output {out / sub}")
            shutil.rmtree(out / sub)
    overrides = {"learner": {**settings, "checkpoint_dir": str(out / "session")},
                 "recorder": {"output": str(out / "bag")}}
    stack = load_stack(args.config, overrides)
    print(f"demo: the simulated two-WAM stack learns the cloth fold with IDR-DMP, "
          f"{settings['updates']} updates x {settings['rollouts']} rollouts, seed "
          f"{settings['seed']} (Ctrl-C stops it cleanly)")
    t0 = time.monotonic()
    code = run_stack(stack)
    wall = time.monotonic() - t0
    if code != 0:
        print(f"demo: the stack stopped with code {code}", file=sys.stderr)
        return code
    from drdmp_core.tasks import ClothFoldTask
    from drdmp_ros.bag import bag_info, format_bag_info

    run = read_run(out / "bag")
    task = ClothFoldTask()
    execution = ExecutionLimits.from_yaml()
    summary = summarize(run, wall, joint_limits(task.scene, execution.acceleration,
                                                execution.velocity))
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    files = report_run(out / "bag", out / "plots", run)
    print(format_bag_info(bag_info(out / "bag")))
    m = summary["executed_return_mean"]
    s0 = summary["executed_return_std"][0]
    if len(m) > 1 and None not in (m[0], m[-1], s0):
        verdict = "more" if m[-1] - m[0] > s0 else "less"
        print(f"demo: executed return {m[0]:.3f} ± {s0:.3f} (update 0) -> {m[-1]:.3f} (update "
              f"{len(m) - 1}): an improvement of {m[-1] - m[0]:+.3f}, {verdict} than the spread "
              f"of the first update; {sum(summary['redrawn_per_update'])} samples redrawn, "
              f"{sum(summary['rejected_per_update'])} refused by the executor; "
              f"{wall:.0f} s")
    print(f"demo: wrote {out / 'summary.json'}, " + ", ".join(str(f) for f in files))
    print(f"demo: checkpoint {out / 'session'}; rerun the updates offline with "
          f"`drdmp learn --from-bag {out / 'bag'} --out replay.json`")
    return 0
