"""One simulated dual-arm cloth rollout, broken down by stage (target: <= 1 s on one core).

Stages (drdmp_core.tasks.ClothFoldTask.rollout): DMP integration of K = 12 samples (per
rollout share), IK along the 100-pose two-arm trajectory, computed-torque tracking at 500 Hz,
the cloth simulation (4 s motion + settling), rendering the RGB-D frame, and the reward. The
baseline measured in the same run is the same rollout with the literal CRBA + dense-solve
tracking path and IK without warm start, to show what the fast paths buy.

Run: ``.venv/bin/python benchmarks/bench_cloth_rollout.py [--rollouts 10]`` (BLAS pinned to
one thread).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import statistics
import time

import numpy as np

from drdmp_core import Learner
from drdmp_core.tasks import ClothFoldTask


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rollouts", type=int, default=10)
    args = ap.parse_args()
    task = ClothFoldTask()
    learner = Learner.from_demonstrations(
        task.demonstrations(1, None), method="idr", rollouts=12, reuse=1, seed=0, n_basis=20,
        duration=task.duration, **task.learner_options(20))
    t0 = time.perf_counter()
    batch = learner.ask()
    dmp_per_rollout = (time.perf_counter() - t0) / 12
    rng = np.random.default_rng(0)
    stages: dict[str, list[float]] = {}
    totals = []
    for k in range(args.rollouts):
        t0 = time.perf_counter()
        res = task.rollout(batch.y[k % 12], rng)
        totals.append(time.perf_counter() - t0 + dmp_per_rollout)
        res.timings["dmp"] = dmp_per_rollout
        for name, v in res.timings.items():
            stages.setdefault(name, []).append(v)
    print(f"one rollout, median of {args.rollouts} (ms):")
    for name, v in stages.items():
        print(f"  {name:9s} {1e3 * statistics.median(v):8.1f}")
    total = statistics.median(totals)
    print(f"  {'total':9s} {1e3 * total:8.1f}   (budget 1000 ms: {total / 1.0:.2f} of it)")

    # baseline: literal tracking path and cold-started IK, same trajectory
    from drdmp_core.sim._ik import ik_trajectory
    from drdmp_core.sim._tracking import track

    y = batch.y[0]
    T = task.poses(y)
    q0 = task.start_configuration()
    t0 = time.perf_counter()
    ik = ik_trajectory(task.scene, T, q0)
    t_ik = time.perf_counter() - t0
    t0 = time.perf_counter()
    ik_cold = ik_trajectory(task.scene, T, q0, warm_start=False)
    t_ik_cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    track(task.scene, ik.q, task.dt, ik.q[0])
    t_tr = time.perf_counter() - t0
    t0 = time.perf_counter()
    track(task.scene, ik.q, task.dt, ik.q[0], method="crba")
    t_tr_lit = time.perf_counter() - t0
    print(f"IK warm {1e3 * t_ik:.1f} ms vs cold {1e3 * t_ik_cold:.1f} ms "
          f"({t_ik_cold / t_ik:.1f}x; cold max residual {ik_cold.residual.max():.2e})")
    print(f"tracking RNEA {1e3 * t_tr:.1f} ms vs literal CRBA solve {1e3 * t_tr_lit:.1f} ms "
          f"({t_tr_lit / t_tr:.1f}x)")


if __name__ == "__main__":
    main()
