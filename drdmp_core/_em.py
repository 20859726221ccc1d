"""EM DR-DMP(r): reward-weighted expectation-maximisation of the latent DMP model (Eq. 5).

The baseline "EM DR-DMP(r)" of the paper's Tables II-III adapts the weighted EM of its reference
[27] (Colomé, Neumann, Peters, Torras, Humanoids 2014) to the DMP forcing term, with one
coordination matrix ``Omega`` of fixed width ``r``. The generative model is

    omega ~ N(mu_w, Sigma_w),   f_t^k = Omega Psi_t^T omega^k + eps,   eps ~ N(0, sigma_f2 I_d),

with ``Psi_t^T = I_r ⊗ g_t^T`` (Eq. 5), i.e. ``f_t = Omega W_lat g_t`` where ``W_lat`` (r, Nf) is
the row-major reshape of ``omega`` (length ``r*Nf``, ordered ``[omega_1; ...; omega_r]``). Each
rollout ``k`` brings a whole excitation sequence ``F^k`` (Nt, d) and a weight ``w_k`` (from REPS);
EM maximises the weighted marginal log-likelihood ``sum_k w_k log p(F^k)``.

Everything runs on sufficient statistics that do not depend on ``Nt``: ``G = g^T g`` (Nf, Nf),
``FG_k = F^k^T g`` (d, Nf) and ``||F^k||^2``, using
``sum_t Psi_t Omega^T Omega Psi_t^T = (Omega^T Omega) ⊗ G``. After every M-step the parameters are
put in a canonical form (orthonormal ``Omega`` columns, latent energy diagonal and decreasing, sign
fixed), which leaves the likelihood unchanged. The derivation is in ``docs/em_derivation.md``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import linalg as sla

from drdmp_core._validation import as_array, check_int, check_positive

__all__ = ["EMState", "em_init", "em_log_likelihood", "em_update"]

_LOG_2PI = float(np.log(2.0 * np.pi))
# Default floors, relative to the data / covariance scale (see em_update).
_REL_COV_FLOOR = 1e-10
_REL_NOISE_FLOOR = 1e-12


class EMState(NamedTuple):
    """Parameters of the latent linear-Gaussian DMP model (Eqs. 5-6).

    Attributes
    ----------
    Omega : ndarray, shape (d, r)
        Coordination matrix, orthonormal columns ordered by decreasing latent energy.
    mu_w : ndarray, shape (r*Nf,)
        Mean of the latent DMP weights omega, ordered ``[omega_1; ...; omega_r]``.
    Sigma_w : ndarray, shape (r*Nf, r*Nf)
        Covariance of omega (symmetric positive definite).
    sigma_f2 : float
        Isotropic excitation noise variance, ``Sigma_f = sigma_f2 * I_d``.
    """

    Omega: np.ndarray
    mu_w: np.ndarray
    Sigma_w: np.ndarray
    sigma_f2: float


class _Stats(NamedTuple):
    """Nt-free sufficient statistics of K weighted excitation sequences."""

    FG: np.ndarray  # (K, d, Nf): F^k^T g
    ff: np.ndarray  # (K,): sum_t ||f_t^k||^2
    G: np.ndarray  # (Nf, Nf): g^T g
    w: np.ndarray  # (K,): normalised weights
    n_obs: int  # Nt * d, scalar observations per rollout


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------


def _check_f_g(name: str, f, g) -> tuple[np.ndarray, np.ndarray]:
    f = as_array(name, f, shape=(None, None, None), names=("K", "Nt", "d"))
    K, Nt, d = f.shape
    if K < 1 or Nt < 1 or d < 1:
        raise ValueError(f"{name}: expected a non-empty array (K, Nt, d), got {f.shape}")
    g = as_array("g", g, shape=(Nt, None), names=("Nt", "Nf"))
    if g.shape[1] < 1:
        raise ValueError(f"g: expected at least one basis function (Nt, Nf), got {g.shape}")
    return f, g


def _check_weights(w, K: int) -> np.ndarray:
    if w is None:
        return np.full(K, 1.0 / K)
    w = as_array("w", w, shape=(K,), names=("K",))
    if np.any(w < 0):
        raise ValueError(f"w: expected nonnegative weights, got min(w) = {w.min()!r}")
    total = float(w.sum())
    if total <= 0:
        raise ValueError(f"w: expected weights with a positive sum, got sum(w) = {total!r}")
    return w / total


def _check_r(name: str, r: int, d: int) -> int:
    r = check_int(name, r, minimum=1)
    if r > d:
        raise ValueError(f"{name}: expected a latent dimension r <= d = {d}, got r = {r}")
    return r


def _check_params(Omega, mu_w, Sigma_w, sigma_f2, d: int, Nf: int):
    Omega = as_array("Omega", Omega, shape=(d, None), names=("d", "r"))
    r = _check_r("Omega", Omega.shape[1], d)
    n = r * Nf
    mu_w = as_array("mu_w", mu_w, shape=(n,), names=(f"r*Nf = {r}*{Nf}",))
    Sigma_w = as_array("Sigma_w", Sigma_w, shape=(n, n), names=("r*Nf", "r*Nf"))
    asym = float(np.max(np.abs(Sigma_w - Sigma_w.T), initial=0.0))
    if asym > 1e-8 * max(float(np.max(np.abs(Sigma_w), initial=0.0)), 1e-300):
        raise ValueError(f"Sigma_w: expected a symmetric matrix, got max|S - S^T| = {asym:.3g}")
    try:
        np.linalg.cholesky(0.5 * (Sigma_w + Sigma_w.T))
    except np.linalg.LinAlgError:
        raise ValueError(
            "Sigma_w: expected a positive definite matrix, got one that is not"
        ) from None
    sigma_f2 = check_positive("sigma_f2", sigma_f2)
    return Omega, mu_w, 0.5 * (Sigma_w + Sigma_w.T), sigma_f2


def _stats(f: np.ndarray, g: np.ndarray, w: np.ndarray) -> _Stats:
    _, Nt, d = f.shape
    FG = np.einsum("ktd,tn->kdn", f, g, optimize=True)
    ff = np.einsum("ktd,ktd->k", f, f)
    return _Stats(FG=FG, ff=ff, G=g.T @ g, w=w, n_obs=Nt * d)


# --------------------------------------------------------------------------------------------
# numerical kernels
# --------------------------------------------------------------------------------------------


def _latent_transform(T: np.ndarray, S: np.ndarray, Nf: int) -> np.ndarray:
    """Return ``(T ⊗ I_Nf) S (T ⊗ I_Nf)^T`` for S (r*Nf, r*Nf), T (r, r), without the Kronecker."""
    r = T.shape[0]
    S4 = S.reshape(r, Nf, r, Nf)
    out = np.einsum("ab,bicj,ec->aiej", T, S4, T, optimize=True).reshape(r * Nf, r * Nf)
    return 0.5 * (out + out.T)


def _latent_energy(S: np.ndarray, G: np.ndarray, r: int) -> np.ndarray:
    """Return ``sum_t Psi_t^T S Psi_t`` (r, r), i.e. ``C_ab = tr(S_ab G)`` over the Nf blocks."""
    Nf = G.shape[0]
    return np.einsum("aibj,ij->ab", S.reshape(r, Nf, r, Nf), G)


def _chol_inv(A: np.ndarray) -> tuple[np.ndarray, float]:
    """Inverse and log-determinant of a symmetric positive definite matrix (LAPACK potrf/potri)."""
    c, info = sla.lapack.dpotrf(0.5 * (A + A.T), lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"matrix is not positive definite (potrf info {info})")
    logdet = 2.0 * float(np.sum(np.log(np.diag(c))))
    inv, info = sla.lapack.dpotri(c, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"inverse failed (potri info {info})")
    inv = np.tril(inv) + np.tril(inv, -1).T
    return inv, logdet


def _e_step(st: _Stats, Omega, mu, Sigma, s2):
    """Posterior of omega^k given F^k for every rollout, and the per-rollout log-likelihoods.

    Returns
    -------
    m : ndarray, shape (K, r*Nf)
        Posterior means ``E[omega^k | F^k]``.
    S_post : ndarray, shape (r*Nf, r*Nf)
        Posterior covariance (identical for every rollout).
    ll : ndarray, shape (K,)
        ``log p(F^k)`` under the marginal of Eq. 6 stacked over time.
    """
    K = st.FG.shape[0]
    r = Omega.shape[1]
    Nf = st.G.shape[0]
    n = r * Nf
    Sinv, logdet_S = _chol_inv(Sigma)
    Lam = np.kron(Omega.T @ Omega, st.G)  # sum_t Psi_t Omega^T Omega Psi_t^T
    S_post, logdet_P = _chol_inv(Sinv + Lam / s2)  # posterior precision P = S_post^-1
    b = np.einsum("dr,kdn->krn", Omega, st.FG).reshape(K, n)  # sum_t Psi_t Omega^T f_t
    m = (Sinv @ mu + b / s2) @ S_post
    # log N(F; A mu, s2 I + A Sigma A^T) via the matrix determinant lemma and the identity
    # (y-A mu)^T C^-1 (y-A mu) = ||y - A m||^2 / s2 + (m - mu)^T Sigma^-1 (m - mu).
    logdet = st.n_obs * np.log(s2) + logdet_S + logdet_P
    resid = st.ff - 2.0 * np.sum(m * b, axis=1) + np.sum((m @ Lam) * m, axis=1)
    resid = np.maximum(resid, 0.0)
    dm = m - mu
    quad = resid / s2 + np.sum((dm @ Sinv) * dm, axis=1)
    ll = -0.5 * (st.n_obs * _LOG_2PI + logdet + quad)
    return m, S_post, ll


def _canonical_transform(Omega: np.ndarray, C: np.ndarray):
    """Canonical form of ``Omega`` (d, r) and the latent map ``T`` with ``Omega_c T = Omega``.

    ``Omega_c`` has orthonormal columns, ordered so that the latent energy ``T C T^T`` is diagonal
    and decreasing, and the largest-magnitude entry of each column is positive.
    """
    U, sv, Vt = np.linalg.svd(Omega, full_matrices=False)
    T = sv[:, None] * Vt
    Ccan = T @ C @ T.T
    _, R = np.linalg.eigh(0.5 * (Ccan + Ccan.T))
    R = R[:, ::-1]
    Omega_c = U @ R
    idx = np.argmax(np.abs(Omega_c), axis=0)
    sign = np.sign(Omega_c[idx, np.arange(Omega_c.shape[1])])
    sign[sign == 0] = 1.0
    Omega_c = Omega_c * sign
    T_tot = (sign[:, None] * R.T) @ T
    return Omega_c, T_tot


def _clip_eigen(S: np.ndarray, floor: float) -> np.ndarray:
    """Project S onto ``{Sigma : Sigma >= floor I}`` (the exact constrained M-step for Sigma_w)."""
    n = S.shape[0]
    try:
        np.linalg.cholesky(S - floor * np.eye(n))
        return S
    except np.linalg.LinAlgError:
        pass
    lam, V = np.linalg.eigh(S)
    lam = np.maximum(lam, floor)
    out = (V * lam) @ V.T
    return 0.5 * (out + out.T)


def _m_step(st: _Stats, m, S_post, r: int, cov_floor: float, noise_floor: float) -> EMState:
    """Weighted M-step followed by the canonicalisation (see docs/em_derivation.md)."""
    K = m.shape[0]
    Nf = st.G.shape[0]
    w = st.w
    mu = w @ m
    dm = m - mu
    S_prior = S_post + (dm.T * w) @ dm  # E_w[(omega - mu)(omega - mu)^T]
    S_second = S_post + (m.T * w) @ m  # E_w[omega omega^T]
    C = _latent_energy(S_second, st.G, r)  # sum_k w_k sum_t E[z_t z_t^T]
    N_om = np.einsum("k,kdn,krn->dr", w, st.FG, m.reshape(K, r, Nf))  # sum w sum_t f E[z]^T
    Omega = sla.solve(0.5 * (C + C.T), N_om.T, assume_a="pos").T
    s2 = (float(w @ st.ff) - float(np.sum(Omega * N_om))) / st.n_obs
    s2 = max(s2, noise_floor)
    Omega_c, T = _canonical_transform(Omega, C)
    mu_c = (T @ mu.reshape(r, Nf)).reshape(-1)
    Sigma_c = _clip_eigen(_latent_transform(T, S_prior, Nf), cov_floor)
    return EMState(Omega_c, mu_c, Sigma_c, s2)


def _default_floors(st: _Stats, Omega, Sigma, cov_floor, noise_floor):
    r = Omega.shape[1]
    Nf = st.G.shape[0]
    if cov_floor is None:
        # mean eigenvalue of Sigma_w in the frame where Omega is orthonormal:
        # tr((T ⊗ I) Sigma (T ⊗ I)^T) = sum_ab (Omega^T Omega)_ab tr(Sigma_ab)
        blocks = np.einsum("aibi->ab", Sigma.reshape(r, Nf, r, Nf))
        scale = float(np.sum((Omega.T @ Omega) * blocks)) / (r * Nf)
        cov_floor = _REL_COV_FLOOR * max(scale, np.finfo(float).tiny)
    else:
        cov_floor = check_positive("cov_floor", cov_floor)
    if noise_floor is None:
        noise_floor = _REL_NOISE_FLOOR * float(st.w @ st.ff) / st.n_obs
    else:
        noise_floor = check_positive("noise_floor", noise_floor)
    return cov_floor, noise_floor


def _run_em(st: _Stats, state: EMState, n_iter: int, tol: float, cov_floor, noise_floor):
    Omega, mu, Sigma, s2 = state
    r = Omega.shape[1]
    if float(st.w @ st.ff) <= 0:
        raise ValueError("f: expected excitations that are not all zero (weighted), got all zero")
    cov_floor, noise_floor = _default_floors(st, Omega, Sigma, cov_floor, noise_floor)
    L_prev = None
    for _ in range(n_iter):
        m, S_post, ll = _e_step(st, Omega, mu, Sigma, s2)
        L = float(st.w @ ll)
        if L_prev is not None and abs(L - L_prev) <= tol * max(1.0, abs(L)):
            break
        L_prev = L
        Omega, mu, Sigma, s2 = _m_step(st, m, S_post, r, cov_floor, noise_floor)
    return EMState(Omega, mu, Sigma, float(s2))


# --------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------


def em_log_likelihood(f, w, g, Omega, mu_w, Sigma_w, sigma_f2) -> float:
    """Weighted marginal log-likelihood ``sum_k w_k log p(F^k)`` of the latent model (Eq. 6).

    ``F^k`` stacks ``f_1^k, ..., f_Nt^k`` and, under Eqs. 5-6 with ``Sigma_f = sigma_f2 I_d``,
    ``F^k ~ N(A mu_w, sigma_f2 I + A Sigma_w A^T)`` with ``A`` the stacked ``Omega Psi_t^T``.
    Evaluated without forming ``A`` (matrix determinant lemma, ``A^T A = Omega^T Omega ⊗ g^T g``).

    Parameters
    ----------
    f : ndarray, shape (K, Nt, d)
        Excitations of K rollouts.
    w : ndarray, shape (K,), or None
        Nonnegative rollout weights (normalised to sum 1); None means uniform.
    g : ndarray, shape (Nt, Nf)
        DMP basis ``g[t, i] = g_i(x_t)`` (Eq. 2).
    Omega : ndarray, shape (d, r)
        Coordination matrix.
    mu_w : ndarray, shape (r*Nf,)
        Mean of omega.
    Sigma_w : ndarray, shape (r*Nf, r*Nf)
        Covariance of omega (positive definite).
    sigma_f2 : float
        Excitation noise variance (> 0).

    Returns
    -------
    L : float
        ``sum_k w_k log p(F^k)`` with w normalised to sum 1.
    """
    f, g = _check_f_g("f", f, g)
    K, _, d = f.shape
    w = _check_weights(w, K)
    Omega, mu_w, Sigma_w, sigma_f2 = _check_params(Omega, mu_w, Sigma_w, sigma_f2, d, g.shape[1])
    _, _, ll = _e_step(_stats(f, g, w), Omega, mu_w, Sigma_w, sigma_f2)
    return float(w @ ll)


def em_update(
    f,
    w,
    g,
    Omega,
    mu_w,
    Sigma_w,
    sigma_f2,
    n_iter: int = 20,
    *,
    tol: float = 1e-10,
    cov_floor: float | None = None,
    noise_floor: float | None = None,
) -> EMState:
    """Reward-weighted EM of the latent DMP model: the policy update of EM DR-DMP(r).

    Starting from the current policy ``(Omega, mu_w, Sigma_w, sigma_f2)``, runs ``n_iter`` EM
    iterations maximising ``sum_k w_k log p(F^k)`` (Eqs. 5-6), with the rollout weights ``w`` from
    REPS (Eq. 4). This replaces REPS' weighted maximum likelihood and the CMU (Algorithm 1).
    E-step: ``omega^k | F^k ~ N(m_k, S)`` with ``S^-1 = Sigma_w^-1 + (Omega^T Omega ⊗ g^T g) /
    sigma_f2``. M-step: weighted updates of mu_w, Sigma_w, Omega, sigma_f2, then canonical form.

    Parameters
    ----------
    f : ndarray, shape (K, Nt, d)
        Excitations ``f_t^k`` of the K rollouts.
    w : ndarray, shape (K,)
        Nonnegative rollout weights (normalised to sum 1 here).
    g : ndarray, shape (Nt, Nf)
        DMP basis ``g[t, i] = g_i(x_t)`` (Eq. 2).
    Omega : ndarray, shape (d, r)
        Current coordination matrix (need not be orthonormal).
    mu_w : ndarray, shape (r*Nf,)
        Current mean of omega.
    Sigma_w : ndarray, shape (r*Nf, r*Nf)
        Current covariance of omega (positive definite).
    sigma_f2 : float
        Current excitation noise variance (> 0).
    n_iter : int, optional
        Maximum number of EM iterations (default 20; 0 returns the input unchanged).
    tol : float, optional
        Stop when the weighted log-likelihood changes by less than ``tol * max(1, |L|)``.
    cov_floor : float, optional
        Smallest eigenvalue allowed for Sigma_w in the canonical frame (orthonormal Omega).
        Default ``1e-10`` times the mean eigenvalue of the input Sigma_w in that frame.
        Policy-search callers wanting a minimum exploration should pass their own absolute value.
    noise_floor : float, optional
        Smallest sigma_f2; default ``1e-12`` times the weighted mean square excitation.

    Returns
    -------
    state : EMState
        ``(Omega (d, r), mu_w (r*Nf,), Sigma_w (r*Nf, r*Nf), sigma_f2)`` in canonical form:
        orthonormal Omega columns ordered by decreasing latent energy, sign fixed.

    Raises
    ------
    ValueError
        On NaN/inf, wrong shapes, r > d, negative or all-zero weights, non-PD Sigma_w,
        sigma_f2 <= 0, or all-zero (weighted) excitations.
    """
    f, g = _check_f_g("f", f, g)
    K, _, d = f.shape
    w = _check_weights(w, K)
    Omega, mu_w, Sigma_w, sigma_f2 = _check_params(Omega, mu_w, Sigma_w, sigma_f2, d, g.shape[1])
    n_iter = check_int("n_iter", n_iter, minimum=0)
    tol = check_positive("tol", tol, allow_zero=True)
    st = _stats(f, g, w)
    return _run_em(st, EMState(Omega, mu_w, Sigma_w, sigma_f2), n_iter, tol, cov_floor, noise_floor)


def em_init(
    f_demos,
    g,
    r: int,
    n_iter: int = 50,
    rng: np.random.Generator | None = None,
    *,
    init: str = "pca",
    tol: float = 1e-10,
    cov_floor: float | None = None,
    noise_floor: float | None = None,
) -> EMState:
    """EM(r) initialisation of EM DR-DMP(r) (Table III): unweighted EM from demonstrations.

    The starting point is a PCA of the stacked demonstrated excitations (Section III-A, Eq. 8):
    ``Omega`` = the r leading eigenvectors of ``sum_n sum_t f_t f_t^T`` (uncentred, because the
    latent model of Eq. 5 has no offset term), the per-demonstration latent weights by least
    squares, ``mu_w``/``Sigma_w`` their mean/covariance (plus a ridge), ``sigma_f2`` the residual
    mean square. Then ``n_iter`` EM iterations with uniform weights (see :func:`em_update`).

    Parameters
    ----------
    f_demos : ndarray, shape (N, Nt, d) or (Nt, d)
        Demonstrated excitations. With a single demonstration Sigma_w collapses towards the floor
        (the data say nothing about variability); set the exploration covariance yourself then.
    g : ndarray, shape (Nt, Nf)
        DMP basis ``g[t, i] = g_i(x_t)`` (Eq. 2).
    r : int
        Latent dimension, ``1 <= r <= d``.
    n_iter : int, optional
        Number of EM iterations (default 50).
    rng : numpy.random.Generator, optional
        Needed only for ``init="random"``.
    init : {"pca", "random"}, optional
        Initial Omega: PCA (default) or a random orthonormal matrix drawn from ``rng``.
    tol, cov_floor, noise_floor : float, optional
        As in :func:`em_update`.

    Returns
    -------
    state : EMState
        ``(Omega (d, r), mu_w (r*Nf,), Sigma_w (r*Nf, r*Nf), sigma_f2)``.
    """
    f = as_array("f_demos", f_demos, ndim=(2, 3))
    if f.ndim == 2:
        f = f[None]
    f, g = _check_f_g("f_demos", f, g)
    N, _, d = f.shape
    Nf = g.shape[1]
    r = _check_r("r", r, d)
    n_iter = check_int("n_iter", n_iter, minimum=0)
    tol = check_positive("tol", tol, allow_zero=True)
    if init == "pca":
        X = f.reshape(-1, d)
        _, V = np.linalg.eigh(X.T @ X)
        Omega = V[:, ::-1][:, :r].copy()
    elif init == "random":
        if not isinstance(rng, np.random.Generator):
            raise ValueError(
                f"rng: init='random' needs a numpy.random.Generator, got {type(rng).__name__}"
            )
        Omega, _ = np.linalg.qr(rng.standard_normal((d, r)))
    else:
        raise ValueError(f"init: expected 'pca' or 'random', got {init!r}")
    st = _stats(f, g, np.full(N, 1.0 / N))
    if float(st.ff.sum()) <= 0:
        raise ValueError("f_demos: expected excitations that are not all zero, got all zero")
    # least squares latent weights per demonstration: W_n = Omega^T F_n^T g (g^T g)^-1
    ridge = 1e-10 * np.trace(st.G) / Nf
    Gr = st.G + ridge * np.eye(Nf)
    W = np.einsum("dr,kdn->krn", Omega, st.FG)
    W = sla.solve(Gr, W.reshape(-1, Nf).T, assume_a="pos").T.reshape(N, r * Nf)
    mu = W.mean(axis=0)
    dW = W - mu
    cov = dW.T @ dW / N
    n = r * Nf
    delta = 0.1 * max(np.trace(cov) / n, float(mu @ mu) / n, np.finfo(float).tiny)
    Sigma = cov + delta * np.eye(n)
    pred = np.einsum("dr,krn,tn->ktd", Omega, W.reshape(N, r, Nf), g, optimize=True)
    mean_sq = float(st.ff.mean()) / st.n_obs
    s2 = max(float(np.mean((f - pred) ** 2)), 1e-6 * mean_sq)
    return _run_em(st, EMState(Omega, mu, Sigma, s2), n_iter, tol, cov_floor, noise_floor)
