"""Dual-arm robot pipeline timings: IK of a 200-pose two-arm trajectory, tracking of a 4 s motion.

Budgets (issue 5): IK for Nt = 200 poses of both arms, warm-started, <= 0.08 s on one core;
computed-torque tracking of a 4 s trajectory of both arms (14 DoF) <= 0.25 s on one core. Each is
timed side by side with a baseline in the same run:

- IK: the same solver started from the home configuration at every pose (no warm start);
- tracking: the literal computed-torque path, ``tau = M(q) a + h(q, qd)`` with ``M`` from CRBA and
  ``h`` from nonLinearEffects and the forward dynamics by a dense solve of ``M qdd = tau - h``
  (instead of RNEA and ABA), and the default path at twice the control rate.

The Cartesian trajectory is a folding-like stroke: both grippers start at home (0, +-0.25, 0.40)
pointing down, go down and back to (-0.25, +-0.25, 0.05) while tilting by 0.4 rad about y, along a
minimum-jerk profile over 4 s (Nt = 200); the IK joint trajectory is then tracked.

Run: ``.venv/bin/python benchmarks/bench_robot.py [--config config/dual_arm.yaml] [--repeats N]
[--json OUT.json]``. BLAS is pinned to one thread unless OPENBLAS_NUM_THREADS is set.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import statistics
import time

import numpy as np
from scipy.spatial.transform import Rotation

from drdmp_core.sim._ik import ik_trajectory
from drdmp_core.sim._scene import DualArmScene
from drdmp_core.sim._tracking import track

DURATION = 4.0
N_POSES = 200


def folding_stroke(scene: DualArmScene, nt: int = N_POSES) -> np.ndarray:
    """Targets (nt, 2, 4, 4): home -> (-0.25, +-0.25, 0.05), tilting 0.4 rad about world y."""
    home = scene.gripper_poses(scene.home_q)
    s = np.linspace(0.0, 1.0, nt)
    sigma = 10 * s**3 - 15 * s**4 + 6 * s**5
    targets = np.repeat(home[None], nt, axis=0)
    tilt = Rotation.from_rotvec(np.outer(0.4 * sigma, [0.0, 1.0, 0.0])).as_matrix()
    for i, side in enumerate((1.0, -1.0)):
        p0 = home[i, :3, 3]
        p1 = np.array([-0.25, 0.25 * side, 0.05])
        targets[:, i, :3, 3] = p0 + np.outer(sigma, p1 - p0)
        targets[:, i, :3, :3] = tilt @ home[i, :3, :3]
    return targets


def timed(fn, repeats: int):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=None, help="scene YAML (default config/dual_arm.yaml)")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--json", default=None, help="write the numbers to this file")
    args = parser.parse_args()

    scene = DualArmScene.from_yaml(args.config)
    targets = folding_stroke(scene)
    ik_trajectory(scene, targets)  # warm-up (builds the per-arm models)

    warm_med, warm_min, warm = timed(lambda: ik_trajectory(scene, targets), args.repeats)
    cold_med, cold_min, cold = timed(
        lambda: ik_trajectory(scene, targets, warm_start=False), args.repeats
    )
    dt_ref = DURATION / (N_POSES - 1)
    rate = scene.tracking.rate_hz
    q_ref = warm.q
    track(scene, q_ref, dt_ref)  # warm-up
    tr_med, tr_min, tr = timed(lambda: track(scene, q_ref, dt_ref), args.repeats)
    crba_med, crba_min, crba = timed(lambda: track(scene, q_ref, dt_ref, method="crba"), 3)
    fast_med, fast_min, fine = timed(lambda: track(scene, q_ref, dt_ref, rate_hz=2 * rate), 3)

    def row(name, med, mn, extra=""):
        print(f"  {name:<44s} median {med * 1e3:8.1f} ms   min {mn * 1e3:8.1f} ms  {extra}")

    print(f"scene: {scene}")
    print(f"IK, {N_POSES} poses x 2 arms (budget 80 ms):")
    row(
        "warm-started DLS (ours)",
        warm_med,
        warm_min,
        f"iterations {warm.iterations.sum()}, converged {warm.all_converged}",
    )
    row(
        "baseline: every pose from home",
        cold_med,
        cold_min,
        f"iterations {cold.iterations.sum()}, converged {cold.all_converged}",
    )
    print(f"  ratio baseline / ours: {cold_med / warm_med:.2f}x (median)")
    print(
        f"  max residual: pos {warm.position_error.max():.2e} m, "
        f"ori {warm.orientation_error.max():.2e} rad; joint path max step "
        f"{np.abs(np.diff(warm.q, axis=0)).max():.3f} rad (cold: "
        f"{np.abs(np.diff(cold.q, axis=0)).max():.3f})"
    )
    print(f"tracking, {DURATION:.0f} s, 14 DoF (budget 250 ms):")
    row(
        f"RNEA + ABA at {rate:.0f} Hz (ours)", tr_med, tr_min, f"error max {tr.error_max.max():.2e}"
    )
    row(
        f"baseline: CRBA + nle + solve at {rate:.0f} Hz",
        crba_med,
        crba_min,
        f"|q - q_ours| max {np.abs(crba.q - tr.q).max():.1e}",
    )
    row(
        f"RNEA + ABA at {2 * rate:.0f} Hz",
        fast_med,
        fast_min,
        f"error max {fine.error_max.max():.2e}",
    )
    print(f"  ratio CRBA path / ours: {crba_med / tr_med:.2f}x; 2x rate / ours: "
          f"{fast_med / tr_med:.2f}x (median)")  # fmt: skip
    print(
        f"  saturated fraction {tr.saturated_fraction:.3f}; max |tau| / limit "
        f"{(np.abs(tr.tau) / scene.effort_limit).max():.2f}"
    )
    if args.json:
        out = {
            "config": str(scene.config_path),
            "ik_warm_ms": warm_med * 1e3,
            "ik_cold_ms": cold_med * 1e3,
            "ik_ratio": cold_med / warm_med,
            "ik_iterations_warm": int(warm.iterations.sum()),
            "ik_iterations_cold": int(cold.iterations.sum()),
            "tracking_ms": tr_med * 1e3,
            "tracking_crba_ms": crba_med * 1e3,
            "tracking_2x_rate_ms": fast_med * 1e3,
            "tracking_rate_hz": rate,
            "tracking_error_max": float(tr.error_max.max()),
        }
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
