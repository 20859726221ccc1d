"""The large-system routes of the reprojection (r_hat N_f >= LARGE_SYSTEM): the blockwise LU
completion of [P, K] and the eigen-decomposition of the truncated operator.

Each route is checked against the literal dense reference (Eqs. 12-17, 26) on small sizes, with
``LARGE_SYSTEM`` lowered so that the small sizes take it, and against the earlier route at a
size above the threshold.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import ortho_group

from drdmp_core import DMP, _reprojection
from drdmp_core._mcmu import segment_activations
from drdmp_core._reprojection import (
    SolveMap,
    _completion_K,
    _gram_blocks,
    _pinv_core_factors,
    latent_map,
    latent_map_truncated,
    reprojection_basis,
)
from drdmp_core._reprojection_dense import reprojection_operator_dense


def _qr(A):
    Q, R = np.linalg.qr(A)
    return Q * np.sign(np.diag(R))[None, :]


def _omegas(rng, d, r_hat, r, ns, change):
    """Old orthonormal Omegas (ns, d, r_hat) and new ones (ns, d, r) near their first r columns."""
    old = np.stack([ortho_group.rvs(d, random_state=rng)[:, :r_hat] for _ in range(ns)])
    new = np.stack([_qr(o[:, :r] + change * rng.standard_normal((d, r))) for o in old])
    return old, new


def _rel(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.mark.parametrize(("ns", "r_hat", "r", "seed"), [(2, 4, 3, 0), (3, 4, 2, 1), (3, 5, 4, 2)])
def test_block_lu_route_equals_the_dense_reference(monkeypatch, ns, r_hat, r, seed):
    monkeypatch.setattr(_reprojection, "LARGE_SYSTEM", 1)
    rng = np.random.default_rng(seed)
    dmp = DMP(n_dims=6, n_basis=7, n_steps=80)
    phi = segment_activations(dmp.n_steps, ns)
    old, new = _omegas(rng, 6, r_hat, r, ns, 0.3)
    remap = latent_map(old, new, dmp.basis, phi)
    assert isinstance(remap, SolveMap) and remap.trans == 0  # the blockwise LU was used
    dense = reprojection_operator_dense(old, new, dmp.basis, phi)
    # excitation space is where both are exact to rounding (the weights inherit cond(G))
    design = reprojection_operator_dense(new, new, dmp.basis, phi)
    assert _rel(remap.matrix(), dense) < 1e-7
    X = rng.standard_normal((5, r_hat * dmp.n_basis))
    assert _rel(remap.apply(X) @ design.T, X @ dense.T @ design.T) < 1e-9


def test_block_lu_factors_are_an_lu_of_p_and_a_completion_orthogonal_to_it(monkeypatch):
    monkeypatch.setattr(_reprojection, "LARGE_SYSTEM", 1)
    rng = np.random.default_rng(3)
    dmp = DMP(n_dims=5, n_basis=6, n_steps=70)
    ns, r_hat, r = 3, 4, 2
    phi = segment_activations(dmp.n_steps, ns)
    old, new = _omegas(rng, 5, r_hat, r, ns, 0.4)
    basis = reprojection_basis(dmp.basis, phi)
    AtA, AtB = _gram_blocks(old, new, basis)
    lu, piv, trans = _pinv_core_factors(AtA, AtB, basis, r_hat, r)
    assert trans == 0
    n_hat, n = AtB.shape
    L = np.tril(lu, -1) + np.eye(n_hat)
    U = np.triu(lu)
    # LAPACK's sequential interchanges as a row order p: [P, K][p] = L U
    p = np.arange(n_hat)
    for i, j in enumerate(piv):
        p[i], p[j] = p[j], p[i]
    A = np.empty((n_hat, n_hat))
    A[p] = L @ U  # [P, K] = Pi L U
    assert _rel(A[:, :n], AtB) < 1e-12  # the first n columns are P itself
    K = A[:, n:]
    np.testing.assert_allclose(np.linalg.norm(K, axis=0), 1.0, rtol=1e-12)  # unit columns
    # K = Q (I kron S^2) Q N0 with N0 in null(P^T): P^T (Q S^2 Q)^-1 K = 0
    s2 = np.tile(np.sum(basis.R**2, axis=1), r_hat)
    N0 = np.linalg.solve(AtA, np.linalg.solve(AtA, K) / s2[:, None])
    assert np.abs(AtB.T @ N0).max() < 1e-10 * np.abs(AtB).max() * np.abs(N0).max()
    # the same completion as the QR route's, up to a change of basis of N0
    Kqr = _completion_K(AtA, _reprojection._null_space_of_transpose(AtB), basis, r_hat)
    coef = np.linalg.lstsq(K, Kqr, rcond=None)[0]
    assert _rel(K @ coef, Kqr) < 1e-9


def test_block_lu_route_agrees_with_the_qr_route_above_the_threshold(monkeypatch):
    # IDR-like drop at n_hat = 26 x 20 = 520 >= LARGE_SYSTEM, N_s = 3, the DMP basis
    rng = np.random.default_rng(4)
    dmp = DMP(n_dims=27, n_basis=20, n_steps=150)
    phi = segment_activations(dmp.n_steps, 3)
    old, new = _omegas(rng, 27, 26, 25, 3, 0.2)
    basis = reprojection_basis(dmp.basis, phi)
    assert 26 * 20 >= _reprojection.LARGE_SYSTEM
    large = latent_map(old, new, basis=basis)
    assert large.trans == 0
    monkeypatch.setattr(_reprojection, "LARGE_SYSTEM", 10**9)
    small = latent_map(old, new, basis=basis)
    assert small.trans == 1
    X = rng.standard_normal((30, 26 * 20))
    assert _rel(large.apply(X), small.apply(X)) < 1e-9


@pytest.mark.parametrize("flip", [False, True])
def test_truncated_eigh_route_equals_the_svd_route(monkeypatch, flip):
    # nothing cut (a small perturbation), and one direction cut and one kept near the cut-off:
    # both routes keep the same principal directions
    rng = np.random.default_rng(5)
    dmp = DMP(n_dims=6, n_basis=8, n_steps=80)
    phi = segment_activations(dmp.n_steps, 3)
    Q = ortho_group.rvs(6, random_state=rng)
    old = np.stack([_qr(Q[:, :3] + 0.1 * rng.standard_normal((6, 3))) for _ in range(3)])
    if flip:
        # one direction tilted to cosine 0.6 (kept: above min_sv = 0.5, below sqrt(0.5)),
        # one swapped for a nearly orthogonal one (cosine 0.05, cut)
        new = np.stack([np.column_stack([o[:, 0], 0.6 * o[:, 1] + 0.8 * Q[:, 3],
                                         0.05 * o[:, 2] + np.sqrt(1 - 0.05**2) * Q[:, 4]])
                        for o in old])
    else:
        new = np.stack([_qr(o + 0.05 * rng.standard_normal(o.shape)) for o in old])
    svd_route = latent_map_truncated(old, new, dmp.basis, phi, min_sv=0.5).matrix()
    monkeypatch.setattr(_reprojection, "LARGE_SYSTEM", 1)
    eigh_route = latent_map_truncated(old, new, dmp.basis, phi, min_sv=0.5).matrix()
    assert _rel(eigh_route, svd_route) < 1e-9
    if flip:  # something was cut: the truncated operator differs from the exact one
        exact = latent_map(old, new, dmp.basis, phi).matrix()
        assert np.linalg.norm(exact, 2) > 2 * np.linalg.norm(svd_route, 2)


@settings(max_examples=25, deadline=None)
@given(d=st.integers(3, 6), drop=st.integers(1, 2), ns=st.integers(2, 3), nf=st.integers(3, 6),
       seed=st.integers(0, 2**31 - 1), change=st.floats(0.05, 0.5))
def test_block_lu_route_matches_the_qr_route_on_random_problems(d, drop, ns, nf, seed, change):
    r_hat = d - 1
    r = max(1, r_hat - drop)
    rng = np.random.default_rng(seed)
    dmp = DMP(n_dims=d, n_basis=nf, n_steps=50)
    phi = segment_activations(dmp.n_steps, ns)
    old, new = _omegas(rng, d, r_hat, r, ns, change)
    small = latent_map(old, new, dmp.basis, phi)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_reprojection, "LARGE_SYSTEM", 1)
        large = latent_map(old, new, dmp.basis, phi)
    assert type(large) is type(small)
    X = rng.standard_normal((4, r_hat * nf))
    design = reprojection_operator_dense(new, new, dmp.basis, phi)  # O Psi^T in omega's basis
    assert _rel(large.apply(X) @ design.T, small.apply(X) @ design.T) < 1e-8


def test_block_lu_route_falls_back_to_the_pseudoinverse_when_p_is_singular(monkeypatch):
    # a new direction orthogonal to every old one: P = A~^T B~ loses rank, the LU is refused and
    # the explicit pseudoinverse (the dense reference's answer) is used
    monkeypatch.setattr(_reprojection, "LARGE_SYSTEM", 1)
    dmp = DMP(n_dims=4, n_basis=5, n_steps=60)
    phi = segment_activations(dmp.n_steps, 2)
    E = np.eye(4)
    old = np.stack([E[:, :3], E[:, :3]])
    new = np.stack([E[:, [0, 3]], E[:, [0, 3]]])  # keeps e_0, adds e_3 (unseen), drops e_1, e_2
    remap = latent_map(old, new, dmp.basis, phi)
    assert not isinstance(remap, SolveMap)
    dense = reprojection_operator_dense(old, new, dmp.basis, phi)
    assert _rel(remap.matrix(), dense) < 1e-8
