"""Tests of the discrete DMP (paper Eqs. 1-2) in drdmp_core._dmp."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drdmp_core._dmp import DMP, Trajectory, resample_demo

FAST = settings(max_examples=30, deadline=None)
FEW = settings(max_examples=8, deadline=None)


# ------------------------------------------------------------------------------------------------
# independent references (written from Eqs. 1-2 and the documented scheme, not from the module)
# ------------------------------------------------------------------------------------------------


def reference_basis(dmp: DMP) -> np.ndarray:
    """g_i(x_t) of Eq. 2 computed directly from the phase x = exp(-alpha_x t / T)."""
    t = np.arange(dmp.n_steps) * (dmp.duration / (dmp.n_steps - 1))
    x = np.exp(-dmp.alpha_x * t / dmp.duration)
    G = np.empty((dmp.n_steps, dmp.n_basis))
    for n in range(dmp.n_steps):
        phi = np.exp(-0.5 * (x[n] - dmp.centers) ** 2 / dmp.widths)
        G[n] = phi / phi.sum() * x[n]
    return G


def reference_integrate(dmp: DMP, F: np.ndarray, y0, g, yd0=None):
    """Step-by-step semi-implicit Euler integration of Eq. 1 for one forcing sequence F (Nt, d)."""
    tau, az, bz, dt = dmp.tau, dmp.alpha_z, dmp.beta_z, dmp.duration / (dmp.n_steps - 1)
    y = np.array(y0, dtype=float)
    yd = np.zeros_like(y) if yd0 is None else np.array(yd0, dtype=float)
    g = np.asarray(g, dtype=float)
    Y, Yd, Ydd = [y.copy()], [yd.copy()], [tau**2 * (az * (bz * (g - y) - yd / tau) + F[0])]
    for n in range(1, dmp.n_steps):
        ydd = tau**2 * (az * (bz * (g - y) - yd / tau) + F[n])
        yd = yd + dt * ydd
        y = y + dt * yd
        Y.append(y.copy())
        Yd.append(yd.copy())
        Ydd.append(ydd)
    return np.array(Y), np.array(Yd), np.array(Ydd)


def assert_close(a, b, rel=1e-10):
    scale = max(1.0, float(np.abs(b).max()))
    np.testing.assert_allclose(a, b, rtol=0, atol=rel * scale)


def smooth_demo(rng: np.random.Generator, d: int, n: int, s=None) -> np.ndarray:
    """Minimum-jerk motion between random points plus Gaussian bumps; starts and ends at rest."""
    s = np.linspace(0.0, 1.0, n) if s is None else s
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    y0, g = rng.uniform(-1, 1, d), rng.uniform(-1, 1, d)
    Y = y0 + (g - y0) * mj[:, None]
    for j in range(d):
        for _ in range(2):
            c, w, A = rng.uniform(0.3, 0.7), rng.uniform(0.07, 0.15), rng.uniform(-0.5, 0.5)
            Y[:, j] += A * np.exp(-0.5 * ((s - c) / w) ** 2)
    return Y


# ------------------------------------------------------------------------------------------------
# phase, basis, conventions
# ------------------------------------------------------------------------------------------------


def test_phase_and_time_grid():
    dmp = DMP(n_dims=2, n_basis=10, n_steps=101, duration=2.0)
    assert dmp.tau == pytest.approx(0.5)
    assert dmp.dt == pytest.approx(0.02)
    np.testing.assert_allclose(dmp.t, np.arange(101) * 0.02, atol=1e-14)
    assert dmp.t[0] == 0.0 and dmp.t[-1] == pytest.approx(2.0, abs=1e-15)
    # closed-form solution of x' = -alpha_x tau x, x(0) = 1; default ends at x(T) = 0.01
    np.testing.assert_allclose(dmp.x, np.exp(-dmp.alpha_x * dmp.tau * dmp.t), rtol=1e-14)
    assert dmp.x[0] == 1.0 and dmp.x[-1] == pytest.approx(0.01, rel=1e-12)
    # the derivative along the grid matches the canonical system
    xdot = np.gradient(dmp.x, dmp.t, edge_order=2)
    np.testing.assert_allclose(xdot[1:-1], -dmp.alpha_x * dmp.tau * dmp.x[1:-1], rtol=1e-3)


def test_tau_keyword_equals_inverse_duration():
    a = DMP(3, 5, 50, duration=0.5)
    b = DMP(3, 5, 50, tau=2.0)
    assert b.duration == pytest.approx(0.5)
    np.testing.assert_allclose(a.basis, b.basis)


def test_default_centres_and_widths():
    dmp = DMP(n_dims=1, n_basis=12, n_steps=50, alpha_x=3.0)
    times = np.linspace(0.0, 1.0, 12)
    np.testing.assert_allclose(dmp.centers, np.exp(-3.0 * times), rtol=1e-14)
    # each Gaussian has value 0.8 at the next centre; last copies its neighbour
    phi_next = np.exp(-0.5 * np.diff(dmp.centers) ** 2 / dmp.widths[:-1])
    np.testing.assert_allclose(phi_next, 0.8, rtol=1e-12)
    assert dmp.widths[-1] == dmp.widths[-2]
    scaled = DMP(n_dims=1, n_basis=12, n_steps=50, alpha_x=3.0, widths=2.5)
    np.testing.assert_allclose(scaled.widths, 2.5 * dmp.widths)
    explicit = DMP(n_dims=1, n_basis=3, n_steps=50, widths=[0.1, 0.2, 0.3])
    np.testing.assert_allclose(explicit.widths, [0.1, 0.2, 0.3])


@FAST
@given(
    n_basis=st.integers(1, 40),
    n_steps=st.integers(2, 300),
    alpha_x=st.floats(0.5, 10.0),
    scale=st.floats(0.05, 5.0),
)
def test_basis_rows_sum_to_phase(n_basis, n_steps, alpha_x, scale):
    dmp = DMP(n_dims=1, n_basis=n_basis, n_steps=n_steps, alpha_x=alpha_x, widths=scale)
    assert dmp.basis.shape == (n_steps, n_basis)
    np.testing.assert_allclose(dmp.basis.sum(axis=1), dmp.x, rtol=1e-12)
    assert np.all(dmp.basis >= 0)
    np.testing.assert_allclose(dmp.basis, reference_basis(dmp), rtol=1e-10, atol=1e-300)


# ------------------------------------------------------------------------------------------------
# rollout against the step-by-step reference
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("d", "nf", "nt", "duration", "kw", "with_yd0"),
    [
        (3, 20, 1000, 1.0, {}, False),
        (1, 1, 2, 1.0, {}, False),
        (7, 8, 257, 2.5, {"alpha_z": 40.0, "beta_z": 7.0, "alpha_x": 2.0}, True),
        (14, 20, 500, 0.7, {"widths": 0.5}, True),
    ],
)
def test_rollout_equals_reference_integration(d, nf, nt, duration, kw, with_yd0):
    rng = np.random.default_rng(d * 100 + nf)
    dmp = DMP(n_dims=d, n_basis=nf, n_steps=nt, duration=duration, **kw)
    K = 4
    W = rng.normal(scale=50.0, size=(K, d, nf))
    y0, g = rng.normal(size=(K, d)), rng.normal(size=(K, d))
    yd0 = rng.normal(size=(K, d)) if with_yd0 else None
    traj = dmp.rollout(W, y0, g, yd0=yd0)
    assert isinstance(traj, Trajectory)
    assert traj.y.shape == traj.yd.shape == traj.ydd.shape == traj.f.shape == (K, nt, d)
    np.testing.assert_array_equal(traj.t, dmp.t)
    G = reference_basis(dmp)
    for k in range(K):
        F = G @ W[k].T
        Y, Yd, Ydd = reference_integrate(dmp, F, y0[k], g[k], None if yd0 is None else yd0[k])
        assert_close(traj.f[k], F)
        assert_close(traj.y[k], Y)
        assert_close(traj.yd[k], Yd)
        assert_close(traj.ydd[k], Ydd)


def test_rollout_single_weight_matrix_gives_k_one():
    dmp = DMP(2, 5, 30)
    W = np.ones((2, 5))
    traj = dmp.rollout(W, [0.0, 1.0], [1.0, 0.0])
    assert traj.y.shape == (1, 30, 2)
    np.testing.assert_allclose(traj.y[0, 0], [0.0, 1.0], atol=1e-15)


@FAST
@given(seed=st.integers(0, 2**32 - 1), K=st.integers(1, 6), d=st.integers(1, 5))
def test_batched_rollout_equals_single_rollouts(seed, K, d):
    rng = np.random.default_rng(seed)
    dmp = DMP(n_dims=d, n_basis=6, n_steps=120)
    W = rng.normal(scale=30.0, size=(K, d, 6))
    y0, g, yd0 = rng.normal(size=(K, d)), rng.normal(size=(K, d)), rng.normal(size=(K, d))
    batch = dmp.rollout(W, y0, g, yd0=yd0)
    for k in range(K):
        one = dmp.rollout(W[k], y0[k], g[k], yd0=yd0[k])
        for name in ("y", "yd", "ydd", "f"):
            assert_close(getattr(batch, name)[k], getattr(one, name)[0], rel=1e-12)
    # broadcasting a shared start and goal over the K samples
    shared = dmp.rollout(W, y0[0], g[0])
    for k in range(K):
        assert_close(shared.y[k], dmp.rollout(W[k], y0[0], g[0]).y[0], rel=1e-12)


def test_rollout_is_consistent_with_the_euler_scheme():
    rng = np.random.default_rng(3)
    dmp = DMP(3, 10, 400, duration=1.3)
    traj = dmp.rollout(rng.normal(scale=40, size=(2, 3, 10)), rng.normal(size=3), np.zeros(3))
    assert_close(np.diff(traj.yd, axis=1), dmp.dt * traj.ydd[:, 1:])
    assert_close(np.diff(traj.y, axis=1), dmp.dt * traj.yd[:, 1:])


def test_free_response_matches_critically_damped_solution():
    # with f = 0 and beta_z = alpha_z / 4: y - g = (y0 - g) (1 + w t) exp(-w t), w = alpha_z tau / 2
    errors = []
    for nt in (2001, 4001):
        dmp = DMP(n_dims=2, n_basis=5, n_steps=nt, duration=1.5, alpha_z=20.0)
        y0, g = np.array([1.0, -2.0]), np.array([0.5, 1.0])
        y = dmp.free_response(y0, g)[0]
        w = dmp.alpha_z * dmp.tau / 2
        exact = g + (y0 - g) * ((1 + w * dmp.t) * np.exp(-w * dmp.t))[:, None]
        errors.append(np.abs(y[0] - exact).max())
        assert errors[-1] < w * dmp.dt * np.abs(y0 - g).max()  # O(dt) global error
        # the same W = 0 rollout
        assert_close(dmp.rollout(np.zeros((2, 5)), y0, g).y[0], y[0])
    # first-order scheme: halving dt halves the error
    assert errors[0] / errors[1] == pytest.approx(2.0, rel=0.05)


# ------------------------------------------------------------------------------------------------
# responses (the affine structure)
# ------------------------------------------------------------------------------------------------


@FAST
@given(seed=st.integers(0, 2**32 - 1), a=st.floats(-5, 5), b=st.floats(-5, 5))
def test_forcing_response_is_linear(seed, a, b):
    rng = np.random.default_rng(seed)
    dmp = DMP(n_dims=3, n_basis=4, n_steps=150, duration=0.8)
    F1 = rng.normal(scale=20.0, size=(5, 150, 3))
    F2 = rng.normal(scale=20.0, size=(5, 150, 3))
    r1, r2 = dmp.forcing_response(F1), dmp.forcing_response(F2)
    r12 = dmp.forcing_response(a * F1 + b * F2)
    for q in range(3):
        assert_close(r12[q], a * r1[q] + b * r2[q], rel=1e-11)


def test_forcing_response_equals_reference_and_splits_rollout():
    rng = np.random.default_rng(11)
    dmp = DMP(n_dims=4, n_basis=7, n_steps=600, duration=1.2)
    F = rng.normal(scale=30.0, size=(3, 600, 4))
    y, yd, ydd = dmp.forcing_response(F)
    assert y.shape == yd.shape == ydd.shape == (3, 600, 4)
    for k in range(3):
        Y, Yd, Ydd = reference_integrate(dmp, F[k], np.zeros(4), np.zeros(4))
        assert_close(y[k], Y)
        assert_close(yd[k], Yd)
        assert_close(ydd[k], Ydd)
    # rollout = free response + forced response of f = G omega
    W = rng.normal(scale=30.0, size=(3, 4, 7))
    y0, g = rng.normal(size=(3, 4)), rng.normal(size=(3, 4))
    traj = dmp.rollout(W, y0, g)
    free = dmp.free_response(y0, g)
    forced = dmp.forcing_response(np.einsum("tf,kdf->ktd", dmp.basis, W))
    for q, name in enumerate(("y", "yd", "ydd")):
        assert_close(getattr(traj, name), free[q] + forced[q])


def test_basis_response_equals_reference():
    rng = np.random.default_rng(5)
    dmp = DMP(n_dims=2, n_basis=6, n_steps=300, duration=0.9)
    B = np.column_stack([dmp.basis, rng.normal(scale=10.0, size=(300, 3))])  # (Nt, 9)
    Ry, Ryd, Rydd = dmp.basis_response(B)
    assert Ry.shape == Ryd.shape == Rydd.shape == (300, 9)
    Y, Yd, Ydd = reference_integrate(dmp, B, np.zeros(9), np.zeros(9))
    assert_close(Ry, Y)
    assert_close(Ryd, Yd)
    assert_close(Rydd, Ydd)


def test_free_response_with_initial_velocity_equals_reference():
    dmp = DMP(n_dims=3, n_basis=3, n_steps=200)
    y0, g, yd0 = np.array([0.1, 0.2, 0.3]), np.array([1.0, -1.0, 0.0]), np.array([2.0, 0.0, -1.0])
    y, yd, ydd = dmp.free_response(y0, g, yd0=yd0)
    Y, Yd, Ydd = reference_integrate(dmp, np.zeros((200, 3)), y0, g, yd0)
    assert_close(y[0], Y)
    assert_close(yd[0], Yd)
    assert_close(ydd[0], Ydd)


# ------------------------------------------------------------------------------------------------
# learning from demonstration
# ------------------------------------------------------------------------------------------------


def test_forcing_from_demo_inverts_the_integrator():
    rng = np.random.default_rng(2)
    dmp = DMP(n_dims=3, n_basis=10, n_steps=400)
    Y = smooth_demo(rng, 3, 400)
    F = dmp.forcing_from_demo(Y)
    assert F.shape == (400, 3)
    y, _, _ = dmp.forcing_response(F)
    yf, _, _ = dmp.free_response(Y[0], Y[-1])
    assert_close(y[0] + yf[0], Y, rel=1e-9)
    # several demos at once
    Ys = np.stack([Y, smooth_demo(rng, 3, 400)])
    Fs = dmp.forcing_from_demo(Ys)
    assert Fs.shape == (2, 400, 3)
    np.testing.assert_allclose(Fs[0], F)


@FEW
@given(seed=st.integers(0, 2**32 - 1), d=st.integers(1, 6), nt=st.sampled_from([200, 500, 1000]))
def test_fitted_demo_is_reproduced(seed, d, nt):
    rng = np.random.default_rng(seed)
    dmp = DMP(n_dims=d, n_basis=20, n_steps=nt)
    Y = smooth_demo(rng, d, nt)
    W = dmp.fit(Y)
    assert W.shape == (d, 20)
    traj = dmp.rollout(W, Y[0], Y[-1])
    rmse = np.sqrt(np.mean((traj.y[0] - Y) ** 2, axis=0))
    assert np.all(rmse < 0.01 * np.ptp(Y, axis=0))


def test_fit_of_several_demos_and_distribution():
    rng = np.random.default_rng(7)
    d, nf, nt, N = 3, 8, 300, 5
    dmp = DMP(n_dims=d, n_basis=nf, n_steps=nt)
    Ys = np.stack([smooth_demo(rng, d, nt) for _ in range(N)])
    W = dmp.fit(Ys)
    assert W.shape == (N, d, nf)
    singles = np.stack([dmp.fit(Y) for Y in Ys])
    np.testing.assert_allclose(W, singles, rtol=1e-12, atol=1e-10)
    # least squares: the residual is orthogonal to the basis
    F = dmp.forcing_from_demo(Ys[0])
    resid = F - dmp.basis @ W[0].T
    assert np.abs(dmp.basis.T @ resid).max() < 1e-8 * np.abs(dmp.basis.T @ F).max()

    mu_w, Sigma_w = dmp.fit_distribution(Ys, reg=1e-3)
    assert mu_w.shape == (d * nf,) and Sigma_w.shape == (d * nf, d * nf)
    flat = singles.reshape(N, d * nf)
    np.testing.assert_allclose(mu_w, singles.mean(axis=0).ravel(), rtol=1e-12, atol=1e-10)
    # the paper's ordering omega = [omega_1; ...; omega_d]
    np.testing.assert_allclose(mu_w[nf : 2 * nf], singles[:, 1, :].mean(axis=0), atol=1e-10)
    expected = np.cov(flat, rowvar=False, bias=True) + 1e-3 * np.eye(d * nf)
    np.testing.assert_allclose(Sigma_w, expected, rtol=1e-10, atol=1e-8)
    assert np.all(np.linalg.eigvalsh(Sigma_w) > 0)


def test_fit_distribution_single_demo_needs_sigma():
    rng = np.random.default_rng(8)
    dmp = DMP(n_dims=2, n_basis=4, n_steps=100)
    Y = smooth_demo(rng, 2, 100)
    with pytest.raises(ValueError, match="Sigma_w"):
        dmp.fit_distribution(Y)
    with pytest.raises(ValueError, match="Sigma_w"):
        dmp.fit_distribution(Y[None])
    mu_w, S = dmp.fit_distribution(Y, Sigma_w=4.0)
    np.testing.assert_allclose(mu_w, dmp.fit(Y).ravel())
    np.testing.assert_array_equal(S, 4.0 * np.eye(8))
    _, S = dmp.fit_distribution(Y, Sigma_w=np.arange(1.0, 9.0))
    np.testing.assert_array_equal(S, np.diag(np.arange(1.0, 9.0)))
    full = np.eye(8) * 2.0
    full[0, 1] = full[1, 0] = 0.5
    _, S = dmp.fit_distribution(Y, Sigma_w=full)
    np.testing.assert_array_equal(S, full)
    with pytest.raises(ValueError, match="Sigma_w"):
        dmp.fit_distribution(Y, Sigma_w=np.eye(7))
    with pytest.raises(ValueError, match="Sigma_w"):
        bad = full.copy()
        bad[0, 1] = 3.0
        dmp.fit_distribution(Y, Sigma_w=bad)


def test_ridge_regularisation_shrinks_weights():
    rng = np.random.default_rng(9)
    dmp = DMP(n_dims=2, n_basis=15, n_steps=200)
    Y = smooth_demo(rng, 2, 200)
    W0, W1 = dmp.fit(Y), dmp.fit(Y, reg=1.0)
    assert np.linalg.norm(W1) < np.linalg.norm(W0)
    G, F = dmp.basis, dmp.forcing_from_demo(Y)
    np.testing.assert_allclose(W1.T, np.linalg.solve(G.T @ G + np.eye(15), G.T @ F), rtol=1e-9)


# ------------------------------------------------------------------------------------------------
# demonstrations of different lengths
# ------------------------------------------------------------------------------------------------


def test_resampling_demos_of_different_lengths():
    rng = np.random.default_rng(4)
    nt, d = 400, 2
    dmp = DMP(n_dims=d, n_basis=12, n_steps=nt, duration=2.0)
    # the same underlying motion sampled at 60, 173 and 400 points over its own duration
    coeffs = rng.normal(size=(3, d))

    def motion(s):
        mj = 10 * s**3 - 15 * s**4 + 6 * s**5
        return coeffs[0] + coeffs[1] * mj[:, None] + coeffs[2] * np.sin(np.pi * s)[:, None] ** 4

    demos = [motion(np.linspace(0, 1, n)) for n in (60, 173, nt)]
    exact = motion(np.linspace(0, 1, nt))
    np.testing.assert_allclose(resample_demo(demos[0], nt), exact, atol=1e-5)
    r = resample_demo(demos[1], nt)
    np.testing.assert_array_equal(r[[0, -1]], demos[1][[0, -1]])  # endpoints are kept
    np.testing.assert_array_equal(resample_demo(demos[2], nt), demos[2])  # already Nt samples
    W = dmp.fit(demos)
    assert W.shape == (3, d, 12)
    W_exact = dmp.fit(exact)
    np.testing.assert_array_equal(W[2], W_exact)
    for k in range(2):
        y = dmp.rollout(W[k], exact[0], exact[-1]).y[0]
        y_exact = dmp.rollout(W_exact, exact[0], exact[-1]).y[0]
        assert np.abs(y - y_exact).max() < 1e-3 * np.ptp(exact)
    F = dmp.forcing_from_demo(demos)
    assert F.shape == (3, nt, d)
    # two samples: a straight line
    line = resample_demo(np.array([[0.0, 1.0], [1.0, 3.0]]), 5)
    np.testing.assert_allclose(line, [[0, 1], [0.25, 1.5], [0.5, 2], [0.75, 2.5], [1, 3]])


def test_list_of_rows_is_one_demo():
    rng = np.random.default_rng(6)
    dmp = DMP(n_dims=2, n_basis=5, n_steps=50)
    Y = smooth_demo(rng, 2, 50)
    np.testing.assert_allclose(dmp.fit(Y.tolist()), dmp.fit(Y))


# ------------------------------------------------------------------------------------------------
# validation
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"n_basis": 0}, "n_basis"),
        ({"n_basis": 2.5}, "n_basis"),
        ({"n_steps": 1}, "n_steps"),
        ({"n_dims": 0}, "n_dims"),
        ({"duration": 0.0}, "duration"),
        ({"duration": -1.0}, "duration"),
        ({"duration": float("nan")}, "duration"),
        ({"tau": 0.0}, "tau"),
        ({"tau": -2.0}, "tau"),
        ({"alpha_z": 0.0}, "alpha_z"),
        ({"beta_z": -1.0}, "beta_z"),
        ({"alpha_x": 0.0}, "alpha_x"),
        ({"widths": -1.0}, "widths"),
        ({"widths": [1.0, 2.0]}, "widths"),
        ({"widths": [1.0, 0.0, 1.0]}, "widths"),
        ({"centers": [1.0, 0.5]}, "centers"),
    ],
)
def test_constructor_validation(kwargs, name):
    args = {"n_dims": 2, "n_basis": 3, "n_steps": 10} | kwargs
    with pytest.raises(ValueError, match=name):
        DMP(**args)


def _bad_demo(kind):
    Y = np.linspace(0, 1, 20)[:, None] * np.ones((1, 3))
    if kind == "nan":
        Y[5, 1] = np.nan
    elif kind == "inf":
        Y[3, 0] = np.inf
    elif kind == "wrong_d":
        Y = Y[:, :2]
    elif kind == "wrong_nt":
        Y = Y[:15]
    elif kind == "batch_wrong_d":
        Y = np.stack([Y[:, :2], Y[:, :2]])
    elif kind == "1d":
        Y = Y[:, 0]
    return Y


@pytest.mark.parametrize("kind", ["nan", "inf", "wrong_d", "wrong_nt", "batch_wrong_d", "1d"])
@pytest.mark.parametrize("method", ["fit", "forcing_from_demo", "fit_distribution"])
def test_demo_validation(kind, method):
    dmp = DMP(n_dims=3, n_basis=4, n_steps=20)
    with pytest.raises(ValueError, match=r"^Y"):
        getattr(dmp, method)(_bad_demo(kind))


def test_list_demo_validation_names_the_item():
    dmp = DMP(n_dims=3, n_basis=4, n_steps=20)
    good = np.zeros((30, 3))
    with pytest.raises(ValueError, match=r"Y\[1\].*\(N_i, d\)"):
        dmp.fit([good, np.zeros((30, 2))])
    bad = good.copy()
    bad[2, 2] = np.nan
    with pytest.raises(ValueError, match=r"Y\[0\]"):
        dmp.fit([bad, good])
    with pytest.raises(ValueError, match=r"Y\[0\]"):
        dmp.fit([np.zeros((1, 3)), good])


def test_error_message_names_expected_and_actual_shape():
    dmp = DMP(n_dims=3, n_basis=4, n_steps=20)
    with pytest.raises(ValueError) as err:
        dmp.fit(np.zeros((20, 2)))
    msg = str(err.value)
    assert "(20, 3)" in msg and "(20, 2)" in msg


@pytest.mark.parametrize(
    ("W", "y0", "g", "name"),
    [
        (np.zeros((3, 5)), np.zeros(3), np.zeros(3), "W"),
        (np.zeros((2, 4, 3)), np.zeros(3), np.zeros(3), "W"),
        (np.zeros(12), np.zeros(3), np.zeros(3), "W"),
        (np.full((3, 4), np.nan), np.zeros(3), np.zeros(3), "W"),
        (np.zeros((3, 4)), np.zeros(2), np.zeros(3), "y0"),
        (np.zeros((3, 4)), np.zeros((2, 2, 3)), np.zeros(3), "y0"),
        (np.zeros((3, 4)), np.zeros(3), np.zeros(4), "g"),
        (np.zeros((3, 4)), np.zeros(3), [0.0, np.inf, 0.0], "g"),
        (np.zeros((2, 3, 4)), np.zeros((3, 3)), np.zeros(3), "y0"),
        (np.zeros((2, 3, 4)), np.zeros(3), np.zeros((5, 3)), "g"),
    ],
)
def test_rollout_validation(W, y0, g, name):
    dmp = DMP(n_dims=3, n_basis=4, n_steps=20)
    with pytest.raises(ValueError, match=rf"^{name}"):
        dmp.rollout(W, y0, g)


def test_response_validation():
    dmp = DMP(n_dims=3, n_basis=4, n_steps=20)
    with pytest.raises(ValueError, match=r"^yd0"):
        dmp.rollout(np.zeros((3, 4)), np.zeros(3), np.zeros(3), yd0=np.zeros(2))
    with pytest.raises(ValueError, match=r"^B"):
        dmp.basis_response(np.zeros((19, 2)))
    with pytest.raises(ValueError, match=r"^F"):
        dmp.forcing_response(np.zeros((2, 20, 2)))
    with pytest.raises(ValueError, match=r"^F"):
        dmp.forcing_response(np.zeros((20, 3, 1, 1)))
    with pytest.raises(ValueError, match=r"^y0"):
        dmp.free_response(np.zeros(4), np.zeros(3))
    with pytest.raises(ValueError, match=r"^reg"):
        dmp.fit(np.zeros((20, 3)), reg=-1.0)


def test_trajectory_is_frozen_and_cached_arrays_read_only():
    dmp = DMP(n_dims=1, n_basis=2, n_steps=5)
    traj = dmp.rollout(np.zeros((1, 2)), [0.0], [1.0])
    with pytest.raises(dataclasses.FrozenInstanceError):
        traj.y = np.zeros(1)
    with pytest.raises(ValueError):
        dmp.basis[0, 0] = 1.0
