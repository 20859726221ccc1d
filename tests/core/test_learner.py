"""The ask/tell learner: every method of Table II end to end, persistence, and bad input."""

from __future__ import annotations

import copy
import itertools
import json

import numpy as np
import pytest
from demos import coupled_demos

from drdmp_core import DMP, Learner
from drdmp_core.tasks import PlanarViaPointTask

D, NT, NF = 6, 60, 8

# (method, ns, r, mf): every variant of Tables II and III
VARIANTS = [
    ("dmp", 1, None, None),
    ("fixed", 1, 3, None),
    ("fixed", 3, 3, None),
    ("cmu", 1, 3, None),
    ("cmu", 2, 3, None),
    ("idr", 1, None, None),
    ("idr", 3, None, None),
    ("em", 1, 3, None),
    ("pdr", 1, None, 12),
]


def _demos(n=8, seed=0, d=D, nt=NT):
    return coupled_demos(n, seed, d, nt)


def _target_reward(target):
    def reward(batch):
        return -((batch.y - target) ** 2).sum(axis=(1, 2)) / batch.y.shape[1]

    return reward


def _make(method, ns, r, mf, seed=0, **kw):
    kw.setdefault("rollouts", 10)
    kw.setdefault("reuse", 1)
    return Learner.from_demonstrations(_demos(), method=method, ns=ns, r=r, mf=mf, seed=seed,
                                       n_basis=NF, **kw)


@pytest.mark.parametrize(("method", "ns", "r", "mf"), VARIANTS)
def test_every_variant_learns_and_keeps_its_shapes(method, ns, r, mf):
    learner = _make(method, ns, r, mf, noise_std=0.05)
    target = _demos(1, seed=7)[0] + 0.3
    reward = _target_reward(target)
    first = reward(learner.mean_trajectory())[0]
    dims = []
    for _ in range(12):
        batch = learner.ask()
        assert batch.y.shape == (10, NT, D)
        assert batch.f.shape == batch.yd.shape == batch.ydd.shape == (10, NT, D)
        learner.tell(reward(batch))
        dims.append(learner.latent_dim)
        assert len(learner.omega) == ns
        expected_rows = D * NF if method == "pdr" else D
        assert all(o.shape == (expected_rows, learner.latent_dim) for o in learner.omega)
        assert np.all(np.isfinite(learner.mu_w)) and np.all(np.isfinite(learner.Sigma_w))
    last = reward(learner.mean_trajectory())[0]
    assert last > first, f"{method}: mean-policy reward went from {first} to {last}"
    assert all(a >= b for a, b in itertools.pairwise(dims)), dims  # r never grows


def test_standard_dmp_policy_mean_is_the_fitted_demo_mean():
    demos = _demos()
    learner = Learner.from_demonstrations(demos, method="dmp", rollouts=5, n_basis=NF, seed=0)
    dmp = DMP(n_dims=D, n_basis=NF, n_steps=NT, duration=1.0)
    W = dmp.fit(demos).mean(axis=0)
    ref = dmp.rollout(W[None], demos[:, 0].mean(0), demos[:, -1].mean(0))
    np.testing.assert_allclose(learner.mean_trajectory().y, ref.y, atol=1e-9)
    np.testing.assert_allclose(learner.omega[0], np.eye(D))


def test_fixed_reduction_keeps_omega_and_cmu_changes_it():
    fixed = _make("fixed", 1, 2, None)
    cmu = _make("cmu", 1, 2, None)
    omega_fixed, omega_cmu = fixed.omega[0], cmu.omega[0]
    np.testing.assert_allclose(omega_fixed, omega_cmu)  # same PCA initialisation
    reward = _target_reward(_demos(1, seed=3)[0] * 1.5)
    for learner in (fixed, cmu):
        for _ in range(3):
            learner.tell(reward(learner.ask()))
    np.testing.assert_array_equal(fixed.omega[0], omega_fixed)
    assert np.abs(cmu.omega[0] - omega_cmu).max() > 1e-6
    # PCA bases stay orthonormal after the CMU update
    np.testing.assert_allclose(cmu.omega[0].T @ cmu.omega[0], np.eye(2), atol=1e-10)


def test_idr_drops_dimensions_on_a_task_that_needs_few():
    """Rewards depend on one joint only: IDR must shed latent DoF over the updates."""
    learner = _make("idr", 1, None, None, eta=5.0, rollouts=12, noise_std=0.0)
    assert learner.latent_dim == D
    for _ in range(25):
        batch = learner.ask()
        learner.tell(-((batch.y[:, :, 0] - 1.0) ** 2).sum(axis=1))
    assert learner.latent_dim < D


@pytest.mark.parametrize(("method", "ns", "r", "mf"),
                         [("idr", 3, None, None), ("em", 1, 3, None), ("pdr", 1, None, 12),
                          ("cmu", 1, 2, None)])
def test_save_and_resume_continue_bit_for_bit(tmp_path, method, ns, r, mf):
    reward = _target_reward(_demos(1, seed=5)[0] + 0.2)

    def run(learner, n):
        out = []
        for _ in range(n):
            batch = learner.ask()
            R = reward(batch)
            learner.tell(np.repeat(R[:, None] / NT, NT, axis=1))  # per-timestep rewards
            out.append(batch.y)
        return out

    a = _make(method, ns, r, mf, noise_std=0.05, reuse=2)
    ys_a = run(a, 6)
    b = _make(method, ns, r, mf, noise_std=0.05, reuse=2)
    ys_b = run(b, 3)
    b.save(tmp_path / "ckpt.npz")
    c = Learner.load(tmp_path / "ckpt.npz")
    ys_c = run(c, 3)
    for ya, yb in zip(ys_a, ys_b + ys_c, strict=True):
        np.testing.assert_array_equal(ya, yb)
    np.testing.assert_array_equal(a.mu_w, c.mu_w)
    np.testing.assert_array_equal(a.Sigma_w, c.Sigma_w)
    np.testing.assert_array_equal(np.array(a.omega), np.array(c.omega))
    assert a.history == c.history


def test_pending_batch_survives_a_save(tmp_path):
    learner = _make("cmu", 2, 3, None, noise_std=0.05)
    batch = learner.ask()
    learner.save(tmp_path / "mid.npz")
    again = Learner.load(tmp_path / "mid.npz")
    np.testing.assert_array_equal(again.ask().y, batch.y)
    assert learner.ask() is batch  # asking twice before tell does not resample


def test_planar_task_improves_in_expectation():
    """Averaged over seeds, the return of the mean policy grows along the updates."""
    task = PlanarViaPointTask(n_steps=50)
    curves = []
    for seed in range(4):
        rng = np.random.default_rng(seed)
        learner = Learner.from_demonstrations(task.demonstrations(10, rng), method="idr",
                                              rollouts=10, reuse=2, n_basis=10, seed=seed)
        curve = []
        for _ in range(31):
            mean = learner.mean_trajectory()
            curve.append(task.rewards(mean.y, mean.ydd).sum())
            batch = learner.ask()
            learner.tell(task.rewards(batch.y, batch.ydd))
        curves.append(curve)
    m = np.mean(curves, axis=0)
    checkpoints = m[[0, 10, 20, 30]]
    assert np.all(np.diff(checkpoints) > 0), checkpoints


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"method": "cmu", "r": 9}, "r: expected r <= d"),
        ({"method": "cmu", "r": None}, "r: method 'cmu' needs a latent dimension"),
        ({"method": "warp"}, "method: expected one of"),
        ({"method": "pdr", "mf": 10_000}, "mf: expected M_f <= d"),
        ({"method": "idr", "n_basis": 0}, "n_basis"),
        ({"method": "idr", "duration": -1.0}, "duration"),
        ({"method": "idr", "rollouts": 1}, "rollouts: expected an integer >= 2"),
        ({"method": "dmp", "ns": 2}, "ns: method 'dmp' uses one matrix"),
    ],
)
def test_bad_configuration_raises_valueerror_naming_the_argument(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Learner.from_demonstrations(_demos(), **{"n_basis": NF, **kwargs})


def test_bad_demonstrations_and_rewards():
    demos = _demos()
    bad = demos.copy()
    bad[2, 5, 1] = np.nan
    with pytest.raises(ValueError, match="demos: expected finite values"):
        Learner.from_demonstrations(bad, method="idr", n_basis=NF)
    with pytest.raises(ValueError, match="Sigma_w: a single demonstration needs"):
        Learner.from_demonstrations(demos[0], method="idr", n_basis=NF)
    learner = _make("idr", 1, None, None)
    with pytest.raises(ValueError, match="rewards: tell\\(\\) called without a pending batch"):
        learner.tell(np.zeros(10))
    learner.ask()
    with pytest.raises(ValueError, match=r"rewards: expected shape \(K,\) = \(10,\)"):
        learner.tell(np.zeros(9))
    with pytest.raises(ValueError, match="rewards: expected finite values"):
        learner.tell(np.full(10, np.inf))
    learner.tell(np.zeros(10))  # a failed tell lost nothing: the batch is still pending


def test_single_demonstration_with_given_covariance():
    demo = _demos(1)[0]
    Sigma = np.eye(D * NF) * 4.0
    learner = Learner.from_demonstrations(demo, method="cmu", r=2, Sigma_w=Sigma, n_basis=NF,
                                          rollouts=6)
    batch = learner.ask()
    assert batch.y.shape == (6, NT, D)
    assert np.std(batch.y[:, NT // 2]) > 0  # the given covariance explores


def _rank_one_mean_demos(nt=NT, d=4):
    """Two demonstrations: every joint follows one ramp along v (the mean, rank 1 after the
    centring of Eq. 7), plus and minus a bump along u orthogonal to v (the spread)."""
    t = np.linspace(0.0, 1.0, nt)
    s = 10 * t**3 - 15 * t**4 + 6 * t**5
    bump = np.sin(np.pi * t) ** 2
    v = np.array([1.0, 1.0, 1.0, 1.0]) / 2.0
    u = np.array([1.0, -1.0, 0.0, 0.0]) / np.sqrt(2.0)
    base = s[:, None] * v[None, :]
    return np.stack([base + bump[:, None] * u, base - bump[:, None] * u]), v, u


@pytest.mark.parametrize("ns", [1, 2])
def test_pca_over_all_demonstrations_finds_the_spread_the_mean_lacks(ns):
    demos, v, u = _rank_one_mean_demos()
    assert np.allclose(demos.mean(axis=0)[:, :, None].squeeze() @ u, 0.0)  # the mean has no u
    learner = Learner.from_demonstrations(demos, method="fixed", r=2, ns=ns, n_basis=NF,
                                          pca_demos="all")
    for Omega in learner.omega:  # both v and u lie in the span of every Omega_s
        for direction in (v, u):
            assert np.linalg.norm(Omega.T @ direction) == pytest.approx(1.0, abs=1e-6)
    # the mean alone carries one direction: its PCA's second singular value is rounding noise
    f_mean = learner.dmp.forcing_from_demo(demos).mean(axis=0)
    s = np.linalg.svd(f_mean - f_mean.mean(axis=0), compute_uv=False)
    assert s[1] < 1e-9 * s[0]
    with pytest.raises(ValueError, match="pca_demos"):
        Learner.from_demonstrations(demos, method="fixed", r=2, pca_demos="median")


def test_pdr_pca_over_all_demonstrations_uses_their_spread():
    demos, _, _ = _rank_one_mean_demos()
    mean = Learner.from_demonstrations(demos, method="pdr", mf=12, n_basis=NF, pca_demos="mean")
    alld = Learner.from_demonstrations(demos, method="pdr", mf=12, n_basis=NF, pca_demos="all")
    # excitations the initial pDR Omega can express: with 'all' the u-bump is among them
    f_u = alld.dmp.forcing_from_demo(demos[:1])[0] - alld.dmp.forcing_from_demo(demos)[1]
    res = {}
    for name, L in (("mean", mean), ("all", alld)):
        _, residual = L.latent_from_excitation(f_u[None])
        res[name] = float(residual[0])
    assert res["all"] < 0.1 and res["mean"] > 0.9


def _checkpoint(tmp_path, cov_rate=0.3):
    """A checkpoint after two updates and with a pending batch; its Sigma_w is dense for
    cov_rate < 1 and the low-rank factor F with ridge c (Sigma_F, Sigma_c) for cov_rate = 1."""
    learner = _make("cmu", 2, 3, None, noise_std=0.05, reuse=1, cov_rate=cov_rate)
    for _ in range(2):
        batch = learner.ask()
        learner.tell(_target_reward(_demos(1, seed=5)[0])(batch))
    learner.ask()  # a pending batch too
    path = learner.save(tmp_path / "good.npz")
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(bytes(arrays.pop("header")).decode())
    return header, arrays


def _write(path, header, arrays):
    arrays = dict(arrays, header=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8))
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


def _nan_at(a, index=0):
    a = a.astype(float).copy()
    a.flat[index] = np.nan
    return a


def _not_pd(S):
    S = S.copy()
    S[0, 0] = -abs(S[0, 0]) - 1.0
    return S


# (what is corrupted, the header change or the array change, the entry the error must name)
CORRUPTIONS = [
    ("mu_w NaN", None, ("mu_w", lambda a: _nan_at(a)), "mu"),
    ("mu_w inf", None, ("mu_w", lambda a: a + np.inf), "mu"),
    ("mu_w shape", None, ("mu_w", lambda a: a[:-1]), "mu|Sigma"),
    ("Sigma_w NaN", None, ("Sigma_w", lambda a: _nan_at(a, 5)), "Sigma"),
    ("Sigma_w not PD", None, ("Sigma_w", _not_pd), "Sigma"),
    ("Omegas NaN", None, ("Omegas", lambda a: _nan_at(a)), "Omegas"),
    ("Omegas shape", None, ("Omegas", lambda a: a[:1]), "Omegas"),
    ("F_co shape", None, ("F_co", lambda a: a[:, :-1]), "F_co"),
    ("F_co NaN", None, ("F_co", lambda a: _nan_at(a)), "F_co"),
    ("y0 NaN", None, ("y0", lambda a: _nan_at(a)), "y0"),
    ("buffer f shape", None, ("buf0_f", lambda a: a[:, :-1]), "buf0_f"),
    ("buffer R NaN", None, ("buf0_R", lambda a: _nan_at(a)), "R"),
    ("pending noise shape", None, ("pending_noise", lambda a: a[:-1]), "noise"),
    ("epoch as a string", ("epoch", "2"), None, "epoch"),
    ("epoch negative", ("epoch", -1), None, "epoch"),
    ("rollouts as a float", ("rollouts", 10.5), None, "rollouts"),
    ("rng_name seed", ("rng_name", "seed"), None, "rng"),
    ("rng generator seed", ("rng", {"bit_generator": "seed"}), None, "rng"),
    ("sigma_f2 negative", ("sigma_f2", -1.0), None, "sigma_f2"),
    ("noise_std NaN", ("noise_std", float("nan")), None, "noise_std"),
    ("config method", ("config", {"method": "magic"}), None, "method"),
    ("config r string", ("config", {"method": "cmu", "r": "3", "ns": 2}), None, "r"),
    ("history not a list", ("history", {"a": 1}), None, "history"),
    ("Sigma_F NaN", None, ("Sigma_F", lambda a: _nan_at(a)), "Sigma_F"),
    ("Sigma_F shape", None, ("Sigma_F", lambda a: a[:, :-1]), "Sigma_F"),
    ("Sigma_c negative", ("Sigma_c", -1.0), None, "Sigma_c"),
    ("pending epoch off", ("pending_epoch", 7), None, "pending_epoch"),
    ("buffer meta", ("buffer", [{"has_R_t": "yes"}]), None, "buffer"),
    ("missing key", ("dmp", None), None, "dmp"),
]


@pytest.mark.parametrize(("what", "hchange", "achange", "entry"), CORRUPTIONS,
                         ids=[c[0] for c in CORRUPTIONS])
def test_a_corrupted_checkpoint_is_refused_naming_the_entry(tmp_path, what, hchange, achange,
                                                             entry):
    low_rank = what.startswith(("Sigma_F", "Sigma_c"))
    header, arrays = _checkpoint(tmp_path, cov_rate=1.0 if low_rank else 0.3)
    Learner.load(_write(tmp_path / "same.npz", header, arrays))  # the untouched copy loads
    if hchange is not None:
        key, value = hchange
        if value is None:
            del header[key]
        else:
            header[key] = value
    if achange is not None:
        key, fn = achange
        arrays[key] = fn(arrays[key])
    with pytest.raises(ValueError, match=entry) as err:
        Learner.load(_write(tmp_path / "bad.npz", header, arrays))
    assert "\n" not in str(err.value)


def test_a_file_that_is_not_a_checkpoint_is_refused(tmp_path):
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match=r"junk\.npz"):
        Learner.load(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match=r"other\.npz"):
        Learner.load(tmp_path / "other.npz")


def _limit_check(limit):
    """A feasibility check: no position beyond |limit| anywhere along the trajectory."""
    def feasible(batch):
        return np.abs(batch.y).max(axis=(1, 2)) <= limit
    return feasible


def test_ask_redraws_infeasible_samples_from_the_same_distribution(tmp_path):
    learner = _make("cmu", 1, 3, None, noise_std=0.05, rollouts=12)
    free = copy.deepcopy(learner).ask()
    peaks = np.abs(free.y).max(axis=(1, 2))
    limit = float(np.quantile(peaks, 0.5))  # about half of the samples are refused at first
    a = copy.deepcopy(learner)
    batch = a.ask(_limit_check(limit))
    assert np.all(np.abs(batch.y).max(axis=(1, 2)) <= limit)  # every rollout can run
    assert batch.redrawn.shape == (12,) and batch.redrawn.sum() >= 1
    np.testing.assert_array_equal(batch.redrawn == 0, peaks <= limit)  # feasible ones kept
    np.testing.assert_array_equal(batch.params[batch.redrawn == 0],
                                  free.params[peaks <= limit])
    np.testing.assert_array_equal(batch.noise, free.noise)  # the exploration noise is kept
    assert a.ask(_limit_check(0.0)) is batch  # asking again returns the pending batch
    # deterministic, resumable and counted in the update
    b = copy.deepcopy(learner)
    np.testing.assert_array_equal(b.ask(_limit_check(limit)).params, batch.params)
    a.save(tmp_path / "mid.npz")
    c = Learner.load(tmp_path / "mid.npz")
    np.testing.assert_array_equal(c.ask().redrawn, batch.redrawn)
    info = c.tell(-np.abs(c.ask().y).sum(axis=(1, 2)))
    assert info["redrawn"] == int(batch.redrawn.sum())


def test_ask_shrinks_towards_the_mean_when_redrawing_does_not_help():
    learner = _make("cmu", 1, 3, None, rollouts=8)
    y_mean = learner.mean_trajectory().y[0]
    free = copy.deepcopy(learner).ask()
    spread = np.abs(free.y - y_mean).max(axis=(1, 2))
    tol = 1e-3 * spread.min()  # only samples very close to the mean can run

    def near_mean(batch):
        return np.abs(batch.y - y_mean).max(axis=(1, 2)) <= tol

    batch = learner.ask(near_mean, max_redraws=2, shrink_steps=30)
    assert np.all(near_mean(batch))
    assert np.all(batch.redrawn == 2)  # redrawn twice each, then pulled towards mu_w
    d = np.linalg.norm(batch.params - learner.mu_w, axis=1)
    d_free = np.linalg.norm(free.params - learner.mu_w, axis=1)
    assert d.max() < 1e-2 * d_free.min()
    with pytest.raises(ValueError, match="feasible: expected 8 booleans"):
        _make("cmu", 1, 3, None, rollouts=8).ask(lambda b: np.ones(3, bool))


def test_noisy_trajectories_follow_a_changed_start_and_goal():
    # the noisy path reuses the free response of (y0, goal) across batches; it must notice when
    # either changes, in place or by assignment. Reference: the noise-free product path (which
    # reads y0 and goal directly) plus the response to the noise alone (the DMP is affine).
    learner = _make("cmu", 1, 3, None, noise_std=0.05)
    rng = np.random.default_rng(3)
    params = learner.mu_w + 0.01 * rng.standard_normal((4, learner.mu_w.size))
    noise = 0.05 * rng.standard_normal((4, NT, D))
    noise_y = learner.dmp.forcing_response(noise)[0]
    learner.trajectories(params, noise)  # fills the cached free response
    for change in ("in place", "assigned"):
        if change == "in place":
            learner.goal[:] = learner.goal + 0.3
        else:
            learner.y0 = learner.y0 - 0.2
        got = learner.trajectories(params, noise).y
        expected = learner.trajectories(params).y + noise_y
        np.testing.assert_allclose(got, expected, atol=1e-9, err_msg=change)
