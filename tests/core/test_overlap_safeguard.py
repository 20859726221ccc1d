"""The subspace-overlap safeguard of the CMU/MCMU reprojection (docs/decisions.md)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import ortho_group

from drdmp_core import DMP, Learner
from drdmp_core._cmu import subspace_overlap
from drdmp_core._mcmu import segment_activations
from drdmp_core._reprojection import reprojection_operator, reprojection_operator_truncated
from drdmp_core.tasks import PlanarViaPointTask


def _qr(A):
    """Q of A = QR with the signs fixed (diag R > 0), so nearby A give nearby Q."""
    Q, R = np.linalg.qr(A)
    return Q * np.sign(np.diag(R))[None, :]


def _orth(d, r, rng):
    return ortho_group.rvs(d, random_state=rng)[:, :r]


def test_overlap_is_one_within_the_span_and_zero_for_orthogonal_subspaces():
    rng = np.random.default_rng(0)
    Q = ortho_group.rvs(6, random_state=rng)
    O = Q[:, :3]
    rot = ortho_group.rvs(3, random_state=rng)
    assert subspace_overlap(O[None], (O @ rot)[None]) == pytest.approx(1.0)
    assert subspace_overlap(O[None], O[None, :, :2]) == pytest.approx(1.0)  # an IDR drop
    assert subspace_overlap(O[None], Q[None, :, 3:]) == pytest.approx(0.0, abs=1e-12)
    # one direction swapped for an orthogonal one: the smallest cosine is 0
    swapped = np.column_stack([O[:, :2], Q[:, 4]])
    assert subspace_overlap(O[None], swapped[None]) == pytest.approx(0.0, abs=1e-12)
    # a rotation by theta of one direction out of the span: cosine theta
    theta = 0.3
    tilted = np.column_stack([O[:, :2], np.cos(theta) * O[:, 2] + np.sin(theta) * Q[:, 5]])
    assert subspace_overlap(O[None], tilted[None]) == pytest.approx(np.cos(theta))


@pytest.mark.parametrize("ns", [1, 3])
def test_truncated_operator_equals_the_exact_one_when_nothing_is_cut(ns):
    rng = np.random.default_rng(1)
    dmp = DMP(n_dims=5, n_basis=8, n_steps=60)
    phi = segment_activations(dmp.n_steps, ns)
    # per-segment matrices close to each other, as Algorithm 2 keeps them
    base = _orth(5, 3, rng)
    old = np.stack([_qr(base + 0.1 * rng.standard_normal(base.shape))
                    for _ in range(ns)])
    # a small perturbation of each old matrix, re-orthonormalised
    new = np.stack([_qr(o + 0.05 * rng.standard_normal(o.shape)) for o in old])
    exact = reprojection_operator(old, new, dmp.basis, phi)
    cut = reprojection_operator_truncated(old, new, dmp.basis, phi, min_sv=0.5)
    np.testing.assert_allclose(cut, exact, rtol=1e-8, atol=1e-8 * np.abs(exact).max())


def test_truncated_operator_stays_bounded_when_a_direction_flips():
    rng = np.random.default_rng(2)
    dmp = DMP(n_dims=6, n_basis=10, n_steps=80)
    Q = ortho_group.rvs(6, random_state=rng)
    old = Q[None, :, :3]
    new = np.column_stack([Q[:, :2], 0.05 * Q[:, 2] + np.sqrt(1 - 0.05**2) * Q[:, 4]])[None]
    exact = reprojection_operator(old, new, dmp.basis)
    cut = reprojection_operator_truncated(old, new, dmp.basis, min_sv=0.5)
    # the exact M^+ amplifies by about 1 / cos = 20; the truncated one does not
    assert np.linalg.norm(exact, 2) > 10 * np.linalg.norm(cut, 2)
    # the kept directions are carried exactly: weights of the first two latent DoF survive
    w_old = np.zeros(3 * dmp.n_basis)
    w_old[: 2 * dmp.n_basis] = rng.standard_normal(2 * dmp.n_basis)
    np.testing.assert_allclose(cut @ w_old, exact @ w_old, atol=1e-8)


def test_learner_does_not_blow_up_when_the_pca_swaps_nearly_equal_directions():
    # the seed and settings of a planar DR-DMP_MCMU(2, 8) run whose first update swapped the 8th
    # principal direction (cosine 0.1 to the old span); exact M^+ multiplied |mu_w| by 800
    seed = 2228439693
    task = PlanarViaPointTask()
    demos = task.demonstrations(20, np.random.default_rng(seed))
    kw = dict(method="cmu", r=8, ns=2, rollouts=20, reuse=4, seed=seed + 1, n_basis=20,
              duration=1.0, noise_std=0.1)
    norms = {}
    for mo in (0.0, 0.5):
        L = Learner.from_demonstrations(demos, min_overlap=mo, **kw)
        n0 = np.linalg.norm(L.mu_w)
        b = L.ask()
        L.tell(task.rewards(b.y, b.ydd))
        norms[mo] = np.linalg.norm(L.mu_w) / n0
        if mo > 0:
            assert L.omega_updates_truncated == 1 and L.last_overlap < 0.5
    assert norms[0.0] > 100  # the failure the safeguard exists for is real
    assert norms[0.5] < 3


def test_min_overlap_is_validated():
    with pytest.raises(ValueError, match="min_overlap"):
        Learner.from_demonstrations(np.zeros((1, 20, 2)) + np.linspace(0, 1, 20)[None, :, None],
                                    method="cmu", r=1, min_overlap=1.5)
