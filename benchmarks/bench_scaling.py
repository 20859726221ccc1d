"""How the cost of one update (ask + tell) grows with d, N_f, N_t and K, for every method.

Methods: dmp; cmu at r = d/2 with N_s = 1 and 3; idr with N_s = 1 and 3; fixed, em at r = d/2;
pdr at M_f = 45 (a value of Table V; Eq. 20 needs M_f < N_t). For each method and each of the
four sizes, the other three stay at the base point (d = 14, N_f = 20, N_t = 200, K = 24, reuse
4, noise 0.05, covariance rate ``--cov-rate``, default 1.0) while one takes the values of
``--d``, ``--nf``, ``--nt`` or ``--k``. A learner is built from the coupled demonstrations of
``bench_ask_tell.coupled_demos`` (2 d of them) and warmed up for ``--warmup`` updates (the reuse
buffer full, IDR at the r it reaches); every round then times ``ask()`` + ``tell()`` with
per-time-step quadratic rewards on a copy of it (the same state each round), CPU time of this
process, BLAS on one thread. The sizes of one sweep are interleaved round by round. Printed: the
median time per size and the exponent, the least-squares slope of log(time) against log(size),
with the slope between the two largest sizes (closer to the asymptotic exponent where a fixed
per-update cost dominates the small sizes).

Run: ``.venv/bin/python benchmarks/bench_scaling.py [--rounds 5] [--methods dmp idr ...]
[--vars d]``
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import copy
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_ask_tell import coupled_demos

from drdmp_core import Learner

BASE = {"d": 14, "nf": 20, "nt": 200, "k": 24}


def method_settings(name: str, d: int, nf: int) -> dict:
    """Learner keywords of a method name of this benchmark at size (d, N_f)."""
    r = max(1, d // 2)
    table = {
        "dmp": {"method": "dmp"},
        "cmu": {"method": "cmu", "r": r},
        "cmu ns=3": {"method": "cmu", "r": r, "ns": 3},
        "idr": {"method": "idr"},
        "idr ns=3": {"method": "idr", "ns": 3},
        "fixed": {"method": "fixed", "r": r},
        "em": {"method": "em", "r": r},
        "pdr": {"method": "pdr", "mf": 45},  # Eq. 20 needs M_f < N_t: fixed, as in Table V
    }
    return table[name]


def warmed_learner(name: str, d: int, nf: int, nt: int, k: int, warmup: int,
                   cov_rate: float = 1.0):
    demos = coupled_demos(2 * d, d, nt)
    target = demos.mean(axis=0) + 0.3
    L = Learner.from_demonstrations(demos, rollouts=k, reuse=4, seed=1, n_basis=nf,
                                    noise_std=0.05, cov_rate=cov_rate,
                                    **method_settings(name, d, nf))
    for _ in range(warmup):
        b = L.ask()
        L.tell(-((b.y - target) ** 2).sum(axis=2))
    return L, target


def one_update(L, target) -> float:
    trial = copy.deepcopy(L)
    t0 = time.process_time()
    b = trial.ask()
    trial.tell(-((b.y - target) ** 2).sum(axis=2))
    return time.process_time() - t0


def sweep(name: str, var: str, values, rounds: int, warmup: int, cov_rate: float = 1.0
          ) -> tuple[list, list, float, float]:
    """Median seconds per update for each value of ``var``, the final r's, the slope fitted
    over all values and the slope between the last two (the largest sizes)."""
    built = []
    for v in values:
        size = {**BASE, var: v}
        built.append(warmed_learner(name, size["d"], size["nf"], size["nt"], size["k"],
                                    warmup, cov_rate))
    times = [[] for _ in values]
    for _ in range(rounds):
        for i, (L, target) in enumerate(built):
            times[i].append(one_update(L, target))
    med = [statistics.median(t) for t in times]
    slope = float(np.polyfit(np.log(values), np.log(med), 1)[0])
    last = float(np.log(med[-1] / med[-2]) / np.log(values[-1] / values[-2]))
    return med, [L.latent_dim for L, _ in built], slope, last


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", nargs="+",
                    default=["dmp", "cmu", "cmu ns=3", "idr", "idr ns=3", "fixed", "em", "pdr"])
    ap.add_argument("--d", type=int, nargs="+", default=[7, 14, 28, 56])
    ap.add_argument("--nf", type=int, nargs="+", default=[10, 20, 40])
    ap.add_argument("--nt", type=int, nargs="+", default=[100, 200, 400, 800])
    ap.add_argument("--k", type=int, nargs="+", default=[12, 24, 48, 96])
    ap.add_argument("--vars", nargs="+", default=["d", "nf", "nt", "k"],
                    choices=["d", "nf", "nt", "k"], help="the sizes to vary (default: all four)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--cov-rate", type=float, default=1.0,
                    help="covariance learning rate (1.0: the low-rank covariance path)")
    a = ap.parse_args(argv)
    ranges = {v: vals for v, vals in {"d": a.d, "nf": a.nf, "nt": a.nt, "k": a.k}.items()
              if v in a.vars}
    print(f"base point {BASE}, reuse 4, cov_rate {a.cov_rate}; CPU ms per ask + tell, median of "
          f"{a.rounds} interleaved rounds; exponent = slope of log time against log size")
    slopes = {}
    for name in a.methods:
        for var, values in ranges.items():
            t0 = time.perf_counter()
            med, dims, slope, last = sweep(name, var, values, a.rounds, a.warmup, a.cov_rate)
            slopes[(name, var)] = (slope, last)
            cells = ", ".join(f"{v}: {1e3 * m:.2f}" for v, m in zip(values, med, strict=True))
            print(f"{name:9s} {var:>2s} exponent {slope:5.2f} (last step {last:5.2f})  "
                  f"[{cells}] ms  r = {dims}  ({time.perf_counter() - t0:.0f} s)", flush=True)
    print("\nexponent fitted over all sizes (between the two largest)")
    print("| method | " + " | ".join(ranges) + " |\n" + "|---" * (len(ranges) + 1) + "|")
    for name in a.methods:
        print(f"| {name} | " + " | ".join(f"{slopes[(name, v)][0]:.2f} ({slopes[(name, v)][1]:.2f})"
                                          for v in ranges) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
