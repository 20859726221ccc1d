"""The local sweep runner (issue 16): the same numbers for any --jobs, BLAS on one thread in every
process, errors and dead workers reported, and Ctrl-C stopping a real ``drdmp bench`` at once."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import psutil
import pytest

from drdmp_core.experiments import (
    BenchSpec,
    SweepError,
    blas_threads,
    run_benchmark,
    run_many,
)

SMALL = {"runs": 3, "updates": 15, "rollouts": 10, "reuse": 1, "progress": False}
_RESULT_KEYS = ("reward_per_run", "latent_dim_per_run", "final_mean_policy_reward_per_run",
                "curve", "run_seeds")


def _same_numbers(a: dict, b: dict) -> None:
    for key in _RESULT_KEYS:
        assert a[key] == b[key], key  # bit for bit, not approximately


@pytest.mark.parametrize("method", ["dmp", "idr"])
def test_jobs_do_not_change_the_numbers(method):
    # before issue 16 the parent of --jobs 1 ran OpenBLAS with its default threads and the
    # workers with one: dmp and idr differed in the last bits between --jobs 1 and --jobs 2
    one = run_benchmark("planar", method, seed=11, jobs=1, **SMALL)
    two = run_benchmark("planar", method, seed=11, jobs=2, **SMALL)
    three = run_benchmark("planar", method, seed=11, jobs=3, **SMALL)
    _same_numbers(one, two)
    _same_numbers(one, three)
    assert one["blas_threads"] == two["blas_threads"] == three["blas_threads"] == 1
    other = run_benchmark("planar", method, seed=12, jobs=2, **SMALL)
    assert other["reward_per_run"] != one["reward_per_run"]


def test_this_process_keeps_its_own_blas_threads_after_a_sweep():
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=2):
        before = blas_threads()
        res = run_benchmark("planar", "cmu", r=2, seed=1, jobs=1, runs=1, updates=2, rollouts=4,
                            reuse=0, progress=False)
        assert res["blas_threads"] == 1  # the runs computed on one thread
        assert blas_threads() == before  # and the caller's setting is back


def test_results_come_back_in_argument_order():
    args = []
    for seed in (3, 4):
        spec = BenchSpec.make("planar", "cmu", r=2, runs=3, updates=4, rollouts=6, reuse=0,
                              seed=seed)
        args += spec.run_args()
    # long and short runs mixed, so the workers finish out of order
    args = [a if i % 2 else (*a[:2], 40, *a[3:]) for i, a in enumerate(args)]
    serial = run_many(args, jobs=1, progress=False)
    parallel = run_many(args, jobs=3, progress=False)
    assert [r["seed"] for r in parallel] == [a[5] for a in args]
    assert [r["reward"] for r in parallel] == [r["reward"] for r in serial]


def test_a_workers_error_reaches_the_caller():
    good = BenchSpec.make("planar", "dmp", runs=1, updates=60, rollouts=6, reuse=0).run_args()
    bad = (good[0][0], {"method": "no-such-method"}, *good[0][2:])
    # the parent takes the long good run, the worker the bad one
    with pytest.raises(ValueError, match="method: expected one of"):
        run_many([good[0], bad], jobs=2, progress=False)


def test_a_dead_worker_is_an_error_not_a_hang():
    # enough runs that the sweep is still going when a worker is past its imports, also on a
    # loaded machine (a planar run of 300 updates takes about a second)
    args = BenchSpec.make("planar", "dmp", runs=48, updates=300, rollouts=10, reuse=1
                          ).run_args()
    me = psutil.Process()

    def kill_a_worker():
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            workers = _spawned_children(me)
            # the worker holds a run once it has sent a result: the result queue's feeder thread
            # starts with its first put, and it takes the next run at once. (A CPU-time mark of
            # 2 s was no sign: measured here, the first result came at 2.5 s of the worker's
            # CPU, imports included; where imports take longer, a kill at 2 s meets a worker
            # holding nothing and the sweep rightly completes: "DID NOT RAISE", once in six
            # full runs.)
            if workers and workers[0].num_threads() >= 2:
                workers[0].kill()
                return
            time.sleep(0.05)

    killer = threading.Thread(target=kill_a_worker, daemon=True)
    killer.start()
    with pytest.raises(SweepError, match="died"):
        run_many(args, jobs=2, progress=False)
    killer.join(5)


def _spawned_children(proc: psutil.Process) -> list[psutil.Process]:
    return [p for p in proc.children(recursive=True) if "spawn_main" in " ".join(p.cmdline())]


def test_ctrl_c_stops_jobs_2_with_one_line_and_code_130(tmp_path):
    # a sweep of minutes; before issue 16 Ctrl-C waited for every submitted run to finish
    cmd = [sys.executable, "-m", "drdmp_core.experiments.cli", "bench", "planar", "--method",
           "dmp", "--runs", "200", "--updates", "200", "--jobs", "2", "--quiet", "--out",
           str(tmp_path / "x.json")]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    workers = []

    def computing():  # a worker past its imports, so the interrupt meets running work
        ps = psutil.Process(proc.pid)
        deadline = time.monotonic() + 120  # hang detector only
        while not workers:
            assert time.monotonic() < deadline, "no worker started"
            workers.extend(p for p in _spawned_children(ps) if p.cpu_times().user > 2.0)
            time.sleep(0.1)

    assert ctrl_c(proc, computing) == (130, ["drdmp bench: interrupted"])
    assert not workers[0].is_running() or workers[0].status() == psutil.STATUS_ZOMBIE


def ctrl_c(proc: subprocess.Popen, ready, timeout: float = 60) -> tuple[int, list[str]]:
    """Once ``ready()`` returns, Ctrl-C as a terminal sends it: SIGINT to the whole process group
    of ``proc`` (started with ``start_new_session``). Returns the exit code and the stderr
    lines; ``timeout`` only detects a hang."""
    try:
        ready()
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, err.strip().splitlines()


def test_cli_jobs_and_scheduler_are_mutually_exclusive(tmp_path):
    out = tmp_path / "x.json"
    for argv in (["bench", "planar", "--method", "dmp", "--jobs", "2", "--scheduler",
                  "tcp://127.0.0.1:8786", "--out", str(out)],
                 ["results", "--jobs", "2", "--scheduler", "tcp://127.0.0.1:8786", "--out",
                  str(tmp_path)]):
        proc = subprocess.run([sys.executable, "-m", "drdmp_core.experiments.cli", *argv],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and "mutually exclusive" in lines[0], proc.stderr
    assert not out.exists()


def test_cli_rejects_a_malformed_scheduler_address(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "drdmp_core.experiments.cli", "bench", "planar", "--method",
         "dmp", "--scheduler", "127.0.0.1:8786", "--out", str(tmp_path / "x.json")],
        capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "drdmp bench: error: scheduler: expected an address like tcp://HOST:PORT, "
        "got '127.0.0.1:8786'"]


def test_identical_curves_from_the_api_and_from_the_cli(tmp_path):
    import json

    out = tmp_path / "cli.json"
    subprocess.run([sys.executable, "-m", "drdmp_core.experiments.cli", "bench", "planar",
                    "--method", "idr", "--runs", "2", "--updates", "6", "--rollouts", "8",
                    "--reuse", "1", "--seed", "5", "--jobs", "2", "--quiet", "--out", str(out)],
                   check=True, capture_output=True, timeout=300)
    cli = json.loads(out.read_text())
    api = run_benchmark("planar", "idr", runs=2, updates=6, rollouts=8, reuse=1, seed=5, jobs=1,
                        progress=False)
    _same_numbers(cli, api)
    assert cli["blas_threads"] == 1 and cli["jobs"] == 2
    assert np.isfinite(cli["reward_per_run"]).all()


_FAULTS = """
import resource, numpy as np
from drdmp_core.experiments._pool import heap_for_arrays
def faults():  # page faults of 200 batches of planar size (K, Nt, d) = (20, 100, 10), 160 KB
    r0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(200):
        a = np.ones((20, 100, 10))
        a += 1
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - r0
faults()
before = faults()
changed = heap_for_arrays()
faults()
print(changed, before, faults())
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc")
def test_dask_workers_malloc_setting_is_undone():
    # Dask's nanny starts workers with MALLOC_TRIM_THRESHOLD_=65536: every 160 KB batch was
    # mapped afresh (40 page faults each), a planar run took 1.5-1.7x the CPU time
    env = dict(os.environ, MALLOC_TRIM_THRESHOLD_="65536")
    out = subprocess.run([sys.executable, "-c", _FAULTS], env=env, capture_output=True,
                         text=True, timeout=120, check=True).stdout.split()
    changed, before, after = out[0] == "True", int(out[1]), int(out[2])
    assert changed
    # the defect: fresh pages (page faults) on every allocation; how many per 160 KB batch depends
    # on the kernel (40 on one machine, 20 on CI's, and one run here saw none at all), so the
    # defect's size is not asserted; the fix is: fewer faults than batches once undone
    assert after < 200, out
    if before >= 200 * 5:
        assert after < before / 20, out
    env.pop("MALLOC_TRIM_THRESHOLD_")
    out = subprocess.run([sys.executable, "-c", _FAULTS], env=env, capture_output=True,
                         text=True, timeout=120, check=True).stdout.split()
    assert out[0] == "False"  # without Dask's setting nothing is touched
