"""Re-expressing the weight distribution after a change of coordination matrices (Eqs. 10-17, 26).

When the coordination matrices change from Omega_hat_s (latent dimension r_hat) to Omega_s
(latent dimension r, r <= r_hat after an IDR drop), the weight distribution N(mu_hat, Sigma_hat)
is carried over with the KL-optimal map of Section III-B:

    M     = (O_hat Psi_hat^T)^+ (O Psi^T),                          (Eq. 15's M)
    mu    = M^+ mu_hat,                                             (Eq. 16)
    Sigma = M^+ [Sigma_hat + e e^T] (M^+)^T,  e = M mu - mu_hat,    (Eq. 17)

where ``+`` is the Moore-Penrose pseudoinverse and O Psi^T is the (Nt d) x (r Nf) matrix whose
block row t is Omega^t (I_r kron g_t^T) = Omega^t kron g_t^T (Eqs. 12-13; O is I_Nt kron Omega,
or the block diagonal of the Omega^t of Eq. 23 when Ns > 1, Eq. 26). The paper writes this matrix
as O Psi^T with Psi of Eq. 13; its transposes are loose, the stacked matrix [I_r kron g_t^T]_t of
Eq. 13 is the one that multiplies omega here.

Fast path
---------
The (Nt d)-row matrices are never formed. With G the (Nt, Nf) basis matrix g and its thin SVD
G = Q S V^T (rank k, Q orthonormal), write g_t = R^T q_t with R = S V^T (k x Nf). Then
O Psi^T = A_tilde (I_r kron R), where A_tilde has block rows Omega^t kron q_t^T, and

    A_tilde^T A_tilde = sum_{s,s'} (Omega_hat_s^T Omega_hat_s') kron H_ss',
    A_tilde^T B_tilde = sum_{s,s'} (Omega_hat_s^T Omega_s')     kron H_ss',
    H_ss' = sum_t phi_s^t phi_s'^t q_t q_t^T                     (k x k),

so M = (I_r_hat kron R^+) (A_tilde^T A_tilde)^-1 A_tilde^T B_tilde (I_r kron R). Working with the
orthonormalised basis q_t instead of g_t matters: a DMP basis (Eq. 2) typically has
cond(G) ~ 1e5-1e6, and the textbook normal equations with H_ss' built from g_t would square it.
The Gram blocks H_ss' depend on g and phi only and can be precomputed once with
:func:`reprojection_basis`.

M^+ is obtained without forming M either. Write P = A_tilde^T B_tilde, Q = A_tilde^T A_tilde.
For r = r_hat, M^-1 = (I kron R^-1) P^-1 Q (I kron R) and e = 0. For r < r_hat (IDR dropped a
latent DoF, M tall), M is completed to a square matrix [M N] with N = (I kron R^T) Q N0, N0 an
orthonormal basis of null(P^T); then N^T M = 0, so [M N]^-1 = [M^+; N^+], and inverting [M N]
reduces to one LU solve [P, K]^-1 Q with K = Q (I kron S^2) Q N0 (derivation in ``_pinv_core``),
which also gives e = -N N^+ mu_hat. That LU solve and the two products M^+ Sigma_hat M^+^T
dominate the cost (a few (r_hat Nf)^3 flops; about 6.5 ms single-threaded for r_hat Nf = 280).
From r_hat Nf = :data:`LARGE_SYSTEM` on, N0 and the LU of [P, K] both come from one LU of the
tall P (:func:`_pinv_core_factors`) and the truncated operator from an eigen-decomposition
instead of an SVD (:func:`_truncated_pinv`); below it the earlier routes are kept, so the
results of small systems are unchanged bit for bit.

Every factorisation is checked with a LAPACK condition estimate; when one is ill-conditioned
(reciprocal condition below ``RCOND_SOLVE``, or r > r_hat, or rank(G) < Nf) the code forms M
and uses an explicit pseudoinverse (SVD-based, cutoff ``PINV_RCOND``), so rank-deficient cases
still give the minimum-norm answer. One caveat: if O_hat Psi_hat^T itself is rank-deficient (a
latent direction that is never excited), the minimum-norm M is taken in the orthonormalised
coordinates (I kron R) omega rather than in omega itself; both give the same excitations
O_hat Psi_hat^T M omega, but M may differ from the literal Euclidean pseudoinverse of
:func:`projection_matrix_dense`.

Accuracy. With Ns > 1 and a DMP basis, M itself inherits cond(G): its entries and those of the
reprojected mu_w, Sigma_w can become large along weight directions that barely change f (the
late basis functions, scaled by a small phase x). Both paths agree to ~1e-9 relative there, which
is the rounding level of the dense reference itself; the excitation-space quantities agree to
~1e-11 (see benchmarks/bench_reprojection.py).

One coordination matrix
-----------------------
With Ns = 1 all of this collapses: f_t = Omega W_lat g_t, the least-squares M maps the new W_lat
to the old one as W_hat = Omega_hat^+ Omega W_lat whatever the basis, so M = (Omega_hat^+ Omega)
kron I_Nf and M^+ = (Omega_hat^+ Omega)^+ kron I_Nf exactly (:class:`KronMap`): an (r, r_hat)
pseudoinverse instead of (r_hat Nf)^3 work, and O(r r_hat Nf) per mapped vector.

Maps, not matrices
------------------
:func:`latent_map` returns M^+ as an object that maps latent samples (``apply``) and
covariances (``sandwich``): :class:`KronMap` (Ns = 1), :class:`SolveMap` (the fast path above,
keeping the LU factors of [P, K] and solving for the vectors it is applied to) or
:class:`MatrixMap` (the explicit fallback). The learner maps its N = K (reuse + 1) buffered
samples and refits the distribution to them, never an n x n matrix.

Reference path
--------------
:mod:`drdmp_core._reprojection_dense` implements Eqs. 12-17 literally with Kronecker products and
``numpy.linalg.pinv``: the reference the tests compare against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack

from drdmp_core._mcmu import check_omegas, check_phi
from drdmp_core._validation import as_array, check_positive

__all__ = [
    "LARGE_SYSTEM",
    "PINV_RCOND",
    "RCOND_BASIS",
    "RCOND_SOLVE",
    "KronMap",
    "MatrixMap",
    "ReprojectionBasis",
    "SolveMap",
    "latent_map",
    "latent_map_truncated",
    "projection_matrix",
    "reproject",
    "reprojection_basis",
    "reprojection_operator",
    "reprojection_operator_truncated",
]

#: Relative singular-value cutoff for the numerical rank k of the basis matrix G.
RCOND_BASIS = 1e-12
#: Smallest accepted LAPACK reciprocal condition estimate of a factorised system before falling
#: back to an SVD-based pseudoinverse.
RCOND_SOLVE = 1e-10
#: Relative singular-value cutoff of every SVD-based pseudoinverse of M (the fast path's fallback
#: and the dense reference). numpy's default (~ n eps) would invert the rounding noise of a
#: numerically computed M, whose entries carry errors ~ eps cond(O_hat Psi_hat^T).
PINV_RCOND = 1e-10
#: Latent size r_hat N_f from which the reprojection takes its large-system routes: the LU of
#: the tall P completed blockwise instead of a QR of P and a second LU (:func:`_pinv_core_factors`),
#: and an eigen-decomposition of W^T W instead of the SVD of W (:func:`_truncated_pinv`); 2-3x
#: less work, the same operator up to rounding. Below it the earlier routes are kept: every task
#: of the paper (r_hat N_f <= 240) gives the same numbers bit for bit as before.
LARGE_SYSTEM = 512


@dataclass(frozen=True)
class ReprojectionBasis:
    """Factors of the DMP basis g and the segment activations phi used by the fast path.

    Attributes
    ----------
    R : ndarray, shape (k, Nf)
        S V^T of the thin SVD G = Q S V^T (g_t = R^T q_t).
    R_pinv : ndarray, shape (Nf, k)
        V S^-1, the pseudoinverse of R.
    H : ndarray, shape (Ns, k, Ns, k)
        H[s, :, s', :] = sum_t phi_s^t phi_s'^t q_t q_t^T.
    """

    R: np.ndarray
    R_pinv: np.ndarray
    H: np.ndarray

    @property
    def Nf(self) -> int:
        """Number of basis functions per latent DoF."""
        return int(self.R.shape[1])

    @property
    def k(self) -> int:
        """Numerical rank of G (k = Nf unless the basis is degenerate or Nt < Nf)."""
        return int(self.R.shape[0])

    @property
    def Ns(self) -> int:
        """Number of coordination matrices."""
        return int(self.H.shape[0])


def _check_g_phi(g, phi):
    g = as_array("g", g, shape=(None, None), names=("Nt", "Nf"))
    Nt, Nf = g.shape
    if Nt < 1 or Nf < 1:
        raise ValueError(f"g: expected shape (Nt, Nf) with Nt, Nf >= 1, got {g.shape}")
    phi = np.ones((Nt, 1)) if phi is None else check_phi(phi, Nt=Nt)
    return g, phi


def reprojection_basis(g, phi=None) -> ReprojectionBasis:
    """Precompute the (g, phi) factors of the fast reprojection (module docstring).

    Parameters
    ----------
    g : array_like, shape (Nt, Nf)
        DMP basis values g_i(x_t) of Eq. 2.
    phi : array_like, shape (Nt, Ns), optional
        Segment activations of Eq. 22 (None: Ns = 1, phi = 1).

    Returns
    -------
    basis : ReprojectionBasis
        Reusable for every update that keeps g and phi (they are fixed for a DMP).
    """
    g, phi = _check_g_phi(g, phi)
    Nt = g.shape[0]
    Ns = phi.shape[1]
    Q, S, Vt = np.linalg.svd(g, full_matrices=False)
    if not S[0] > 0:
        raise ValueError("g: expected a non-zero basis matrix, got all zeros")
    k = int(np.count_nonzero(S > RCOND_BASIS * S[0]))
    Q, S, Vt = Q[:, :k], S[:k], Vt[:k]
    W = (Q[:, None, :] * phi[:, :, None]).reshape(Nt, Ns * k)
    H = (W.T @ W).reshape(Ns, k, Ns, k)
    return ReprojectionBasis(R=S[:, None] * Vt, R_pinv=Vt.T / S[None, :], H=H)


def _resolve_basis(g, phi, basis, Ns):
    if basis is None:
        if g is None:
            raise ValueError("g: expected the (Nt, Nf) basis matrix (or basis=...), got None")
        basis = reprojection_basis(g, phi)
    elif not isinstance(basis, ReprojectionBasis):
        raise ValueError(f"basis: expected a ReprojectionBasis, got {type(basis).__name__}")
    if basis.Ns != Ns:
        raise ValueError(
            f"phi: expected Ns = {Ns} segments (as in Omegas), got {basis.Ns} activation columns"
        )
    return basis


def _kron_gram(C: np.ndarray, H: np.ndarray) -> np.ndarray:
    """sum_{s,s'} C[s, s'] kron H[s, :, s', :] -> shape (a k, b k); C: (Ns, Ns, a, b)."""
    Ns, _, a, b = C.shape
    k = H.shape[1]
    X = C.transpose(2, 3, 0, 1).reshape(a * b, Ns * Ns)
    Y = H.transpose(0, 2, 1, 3).reshape(Ns * Ns, k * k)
    return (X @ Y).reshape(a, b, k, k).transpose(0, 2, 1, 3).reshape(a * k, b * k)


def _kron_apply(Z: np.ndarray, X: np.ndarray) -> np.ndarray:
    """(I_a kron Z) X for Z: (p, q) and X: (a q,) or (a q, m)."""
    q = Z.shape[1]
    if X.ndim == 1:
        return (X.reshape(-1, q) @ Z.T).reshape(-1)
    m = X.shape[1]
    return np.matmul(Z, X.reshape(-1, q, m)).reshape(-1, m)


def _gram_blocks(Omegas_hat, Omegas, basis):
    C = np.einsum("sda,pdb->spab", Omegas_hat, Omegas_hat)
    D = np.einsum("sda,pdb->spab", Omegas_hat, Omegas)
    return _kron_gram(C, basis.H), _kron_gram(D, basis.H)


def _solve_spd(A: np.ndarray, B: np.ndarray, hermitian_pinv_rcond=RCOND_SOLVE) -> np.ndarray:
    """A^+ B for symmetric PSD A: Cholesky if well conditioned, else an eigh pseudoinverse.

    The eigenvalue cutoff is relative to the largest eigenvalue; A = A_tilde^T A_tilde is
    well-scaled (orthonormalised basis), so 1e-10 on eigenvalues is 1e-5 on singular values.
    """
    c, info = lapack.dpotrf(A, lower=False, clean=True, overwrite_a=False)
    if info == 0:
        anorm = np.abs(A).sum(axis=0).max()
        rcond, info2 = lapack.dpocon(c, anorm)
        if info2 == 0 and rcond > RCOND_SOLVE:
            return sla.cho_solve((c, False), B, check_finite=False)
    w, V = np.linalg.eigh(A)
    keep = w > hermitian_pinv_rcond * max(w[-1], 0.0)
    if not keep.any():
        return np.zeros((A.shape[1], *B.shape[1:]))
    Vk = V[:, keep]
    return Vk @ ((Vk.T @ B) / w[keep].reshape((-1,) + (1,) * (B.ndim - 1)))


def _check_pair(Omegas_hat, Omegas):
    Omegas_hat = check_omegas("Omegas_hat", Omegas_hat)
    Ns, d, _ = Omegas_hat.shape
    Omegas = check_omegas("Omegas", Omegas, d=d, Ns=Ns)
    return Omegas_hat, Omegas


def projection_matrix(Omegas_hat, Omegas, g, phi=None, *, basis=None) -> np.ndarray:
    """M = (O_hat Psi_hat^T)^+ (O Psi^T) of Section III-B / Eq. 26, without the (Nt d)-row matrices.

    Parameters
    ----------
    Omegas_hat : array_like, shape (Ns, d, r_hat) or (d, r_hat)
        Previous coordination matrices Omega_hat_s.
    Omegas : array_like, shape (Ns, d, r) or (d, r)
        New coordination matrices Omega_s.
    g : array_like, shape (Nt, Nf), or None if ``basis`` is given
        DMP basis g_i(x_t) (Eq. 2).
    phi : array_like, shape (Nt, Ns), optional
        Segment activations (Eq. 22); None for Ns = 1.
    basis : ReprojectionBasis, optional
        Precomputed :func:`reprojection_basis` of (g, phi).

    Returns
    -------
    M : ndarray, shape (r_hat Nf, r Nf)
        Maps new latent weights omega to the old ones: O_hat Psi_hat^T M omega is the least-squares
        approximation of O Psi^T omega (module docstring for the rank-deficient case).
    """
    Omegas_hat, Omegas = _check_pair(Omegas_hat, Omegas)
    basis = _resolve_basis(g, phi, basis, Omegas_hat.shape[0])
    AtA, AtB = _gram_blocks(Omegas_hat, Omegas, basis)
    return _kron_conjugate(_solve_spd(AtA, AtB), basis)  # M_Q = A~^+ B~ = (A~^T A~)^+ A~^T B~


def _kron_conjugate(X: np.ndarray, basis: ReprojectionBasis) -> np.ndarray:
    """(I kron R^+) X (I kron R): a matrix in the orthonormalised coordinates back in omega's.

    Gives M from M_Q = A~^+ B~, and M^+ from the Z_1 of :func:`_pinv_core`.
    """
    left = _kron_apply(basis.R_pinv, X)
    return _kron_apply(basis.R.T, left.T).T  # right factor: X (I kron R) = ((I kron R^T) X^T)^T


def _check_distribution(mu_hat, Sigma_hat, n_hat):
    mu_hat = as_array("mu_hat", mu_hat, shape=(n_hat,), names=("r_hat*Nf",))
    Sigma_hat = as_array(
        "Sigma_hat", Sigma_hat, shape=(n_hat, n_hat), names=("r_hat*Nf", "r_hat*Nf")
    )
    scale = max(np.abs(Sigma_hat).max(), np.finfo(float).tiny)
    asym = np.abs(Sigma_hat - Sigma_hat.T).max()
    if asym > 1e-8 * scale:
        raise ValueError(
            f"Sigma_hat: expected a symmetric matrix, got max |Sigma - Sigma^T| = {asym:.3g}"
        )
    return mu_hat, Sigma_hat


def _symmetrise(S: np.ndarray) -> np.ndarray:
    return 0.5 * (S + S.T)


def _pinv_explicit(M: np.ndarray) -> np.ndarray:
    """M^+ of an explicit M (fallback path): LU for a well-conditioned square M, else SVD pinv."""
    if M.shape[0] == M.shape[1]:
        factors = _lu_checked(M)
        if factors is not None:
            Minv, info = lapack.dgetrs(*factors, np.eye(M.shape[0]), trans=1)
            if info == 0:
                return Minv
    return np.linalg.pinv(M, rcond=PINV_RCOND)


def _null_space_of_transpose(P: np.ndarray) -> np.ndarray:
    """Orthonormal basis N0 (m, m - n) of null(P^T) for a tall P (m, n) of full column rank."""
    m, n = P.shape
    lwork = int(lapack.dgeqrf(P, lwork=-1)[2][0])  # the blocked algorithm (3x the default)
    qr, tau, _, info = lapack.dgeqrf(P, lwork=lwork)
    if info != 0:  # pragma: no cover - LAPACK argument error
        raise np.linalg.LinAlgError(f"dgeqrf failed with info={info}")
    C = np.zeros((m, m - n), order="F")
    C[n:, :] = np.eye(m - n)
    lwork = max(1, 64 * (m - n))
    N0, _, info = lapack.dormqr("L", "N", qr, tau, C, lwork)
    if info != 0:  # pragma: no cover
        raise np.linalg.LinAlgError(f"dormqr failed with info={info}")
    return N0


def _completion_K(AtA: np.ndarray, N0: np.ndarray, basis: ReprojectionBasis, r_hat: int
                  ) -> np.ndarray:
    """K = Q (I kron S^2) Q N0 of :func:`_pinv_core_factors`, columns scaled to unit norm.

    AtA is Q, shape (n_hat, n_hat); N0 an orthonormal basis of null(P^T), shape (n_hat, m) with
    m = n_hat - n; returns K, shape (n_hat, m).
    """
    QN0 = AtA @ N0
    s2 = np.tile(np.sum(basis.R**2, axis=1), r_hat)  # diag of I kron S^2 (rows of R = S V^T)
    K = AtA @ (s2[:, None] * QN0)
    K /= np.linalg.norm(K, axis=0)
    return K


def _pinv_core_factors_qr(AtA, AtB, basis, r_hat):
    """The r < r_hat case of :func:`_pinv_core_factors` below :data:`LARGE_SYSTEM`: N0 from a QR
    of P, then one LU of [P, K] (the route of earlier versions, kept for small systems so that
    their results stay the same bit for bit).

    AtA (n_hat, n_hat) and AtB (n_hat, n) as in :func:`_pinv_core_factors`; returns (lu, piv, 1)
    with the factors of [P, K]^T, or None when ill-conditioned.
    """
    K = _completion_K(AtA, _null_space_of_transpose(AtB), basis, r_hat)
    factors = _lu_checked(np.hstack([AtB, K]))
    return None if factors is None else (*factors, 1)


def _row_permutation(piv: np.ndarray, m: int) -> np.ndarray:
    """Row order p of LAPACK's sequential interchanges ``piv`` (0-based): A[p] = L U."""
    p = np.arange(m)
    for i, j in enumerate(piv):
        p[i], p[j] = p[j], p[i]
    return p


def _pinv_core_factors(AtA: np.ndarray, AtB: np.ndarray, basis: ReprojectionBasis, r_hat: int,
                       r: int):
    """LU factors giving M^+ for r <= r_hat and rank(G) = Nf, without forming M (None if ill-posed).

    With X = I kron R^-1, Y = I kron R, Q = A~^T A~, P = A~^T B~, M = X Q^-1 P Y. Complete M by
    N = X^-T Q N0, N0 an orthonormal basis of null(P^T): N^T M = N0^T P Y = 0, so
    [M N]^-1 = [M^+; N^+]. Since [M N] = X Q^-1 W with W = [P Y, Q (X^T X)^-1 Q N0] and
    X^T X = I kron S^-2,

        M^+ = Y^-1 Z_1 X^-1,  N^+ = Z_2 X^-1,  [Z_1; Z_2] = [P, K]^-1 Q,  K = Q (I kron S^2) Q N0.

    For r = r_hat there is no N and M^-1 = Y^-1 P^-1 Q X^-1.

    For r < r_hat and n_hat >= :data:`LARGE_SYSTEM`, one LU with partial pivoting of the tall P
    (n_hat, n), P[p] = [L_1; L_2] U, gives both N0 and the factors of [P, K]: null(P^T) is
    spanned by the z with z[p] = [-L_1^-T L_2^T; I] (orthonormalised by a thin QR of n_hat - n
    columns), and the first n steps of the LU of [P, K] are those of P, so its factors are
    completed by the Schur complement K[p]_2 - L_2 L_1^-1 K[p]_1 of n_hat - n rows (the pivots
    LAPACK's LU of [P, K] would choose, up to rounding). Below :data:`LARGE_SYSTEM` a QR of P
    gives N0 and a second LU factorises [P, K] (the earlier route, about 2.5x the work).

    Returns
    -------
    factors : (lu, piv, trans) or None
        LU factors for ``lapack.dgetrs(lu, piv, V, trans=trans)`` solving [P, K] Z = V (P Z = V
        for r = r_hat), for :class:`SolveMap`; None when the system is ill-conditioned.
    """
    n_hat = AtA.shape[0]
    n = AtB.shape[1]
    if n == n_hat:
        factors = _lu_checked(AtB)
        return None if factors is None else (*factors, 1)
    if n_hat < LARGE_SYSTEM:
        return _pinv_core_factors_qr(AtA, AtB, basis, r_hat)
    lu, piv, info = lapack.dgetrf(AtB, overwrite_a=False)
    if info != 0:  # an exactly singular pivot: P is not of full column rank
        return None
    p = _row_permutation(piv, n_hat)
    L1, L2 = lu[:n], lu[n:]
    X = sla.solve_triangular(L1, L2.T, trans="T", lower=True, unit_diagonal=True,
                             check_finite=False)  # L_1^-T L_2^T, (n, n_hat - n)
    Z = np.empty((n_hat, n_hat - n))
    Z[p[:n]] = -X
    Z[p[n:]] = np.eye(n_hat - n)
    K = _completion_K(AtA, np.linalg.qr(Z)[0], basis, r_hat)  # N0: orthonormal null(P^T)
    Kp = K[p]
    U12 = sla.solve_triangular(L1, Kp[:n], lower=True, unit_diagonal=True, check_finite=False)
    lu_s, piv_s, info = lapack.dgetrf(Kp[n:] - L2 @ U12, overwrite_a=True)
    if info != 0:
        return None
    full = np.empty((n_hat, n_hat), order="F")
    full[:n, :n] = L1
    full[n:, :n] = L2[_row_permutation(piv_s, n_hat - n)]  # the Schur pivots swap L_2's rows
    full[:n, n:] = U12
    full[n:, n:] = lu_s
    anorm = max(np.abs(AtB).sum(axis=0).max(), np.abs(K).sum(axis=0).max())  # ||[P, K]||_1
    rcond, info2 = lapack.dgecon(full, anorm, norm="1")
    if info2 != 0 or not rcond > RCOND_SOLVE:
        return None
    return full, np.concatenate([piv, piv_s + n]).astype(piv.dtype), 0


class MatrixMap:
    """omega = N omega_hat with an explicit N of shape (n, n_hat)."""

    def __init__(self, N: np.ndarray) -> None:
        self.N = N

    def apply(self, X: np.ndarray) -> np.ndarray:
        """Rows X (m, n_hat) -> (m, n)."""
        return X @ self.N.T

    def sandwich(self, S: np.ndarray) -> np.ndarray:
        """N S N^T for a symmetric S (n_hat, n_hat)."""
        return _symmetrise(self.N @ S @ self.N.T)

    def matrix(self) -> np.ndarray:
        """N, shape (n, n_hat)."""
        return self.N


class KronMap:
    """omega = (C kron I_Nf) omega_hat: the exact M^+ of one coordination matrix (Ns = 1).

    With Ns = 1 the forcing term is Omega W_lat g_t, so the least-squares M of Section III-B maps
    new latent weights W to the old ones as W_hat = Omega_hat^+ Omega W whatever the (full-rank)
    basis: M = (Omega_hat^+ Omega) kron I_Nf and M^+ = (Omega_hat^+ Omega)^+ kron I_Nf. Applying
    it costs O(r r_hat N_f) per vector instead of O(r r_hat N_f^2).

    Attributes
    ----------
    C : ndarray, shape (r, r_hat)
    Nf : int
    """

    def __init__(self, C: np.ndarray, Nf: int) -> None:
        self.C, self.Nf = C, int(Nf)

    def apply(self, X: np.ndarray) -> np.ndarray:
        """Rows X (m, r_hat Nf) -> (m, r Nf)."""
        r, r_hat = self.C.shape
        X3 = X.reshape(X.shape[0], r_hat, self.Nf)
        return np.matmul(self.C, X3).reshape(X.shape[0], r * self.Nf)

    def sandwich(self, S: np.ndarray) -> np.ndarray:
        """(C kron I) S (C kron I)^T for a symmetric S (r_hat Nf, r_hat Nf)."""
        r, r_hat = self.C.shape
        S4 = S.reshape(r_hat, self.Nf, r_hat, self.Nf)
        T = np.tensordot(self.C, S4, axes=(1, 0))  # (r, Nf, r_hat, Nf)
        T = np.tensordot(T, self.C, axes=(2, 1))  # (r, Nf, Nf, r)
        return _symmetrise(T.transpose(0, 1, 3, 2).reshape(r * self.Nf, r * self.Nf))

    def matrix(self) -> np.ndarray:
        """C kron I_Nf, shape (r Nf, r_hat Nf)."""
        return np.kron(self.C, np.eye(self.Nf))


class SolveMap:
    """M^+ of the fast path for Ns > 1, applied by one LU solve instead of being formed.

    M^+ x = (I kron R^+) [Z_1 ((I kron R) x)] with [Z_1; Z_2] = [P, K]^-1 Q (:func:`_pinv_core`):
    the LU factors of [P, K] (one (r_hat k)^3 factorisation) are kept and every application is a
    triangular solve, O((r_hat k)^2) per vector.

    Attributes
    ----------
    lu : ndarray, shape (r_hat k, r_hat k)
        LAPACK LU factors of [P, K] (``trans = 0``) or of its transpose (``trans = 1``).
    piv : ndarray, shape (r_hat k,)
        Their 0-based row interchanges.
    trans : int
        ``trans`` of ``lapack.dgetrs`` that solves [P, K] Z = V with these factors.
    AtA : ndarray, shape (r_hat k, r_hat k)
        Q = A~^T A~.
    basis : ReprojectionBasis
    n : int
        r k, the new latent size.
    """

    def __init__(self, lu, piv, trans: int, AtA: np.ndarray, basis: ReprojectionBasis,
                 n: int) -> None:
        self.lu, self.piv, self.trans = lu, piv, int(trans)
        self.AtA, self.basis, self.n = AtA, basis, int(n)

    def apply(self, X: np.ndarray) -> np.ndarray:
        """Rows X (m, r_hat Nf) -> (m, r Nf)."""
        V = self.AtA @ _kron_apply(self.basis.R, X.T)  # Q (I kron R) x, (r_hat k, m)
        Y, info = lapack.dgetrs(self.lu, self.piv, V, trans=self.trans)
        if info != 0:  # pragma: no cover - LAPACK argument error
            raise np.linalg.LinAlgError(f"dgetrs failed with info={info}")
        return _kron_apply(self.basis.R_pinv, Y[: self.n]).T

    def sandwich(self, S: np.ndarray) -> np.ndarray:
        """M^+ S M^+T for a symmetric S."""
        return _symmetrise(self.apply(self.apply(S).T))

    def matrix(self) -> np.ndarray:
        """M^+, shape (r Nf, r_hat Nf)."""
        return self.apply(np.eye(self.AtA.shape[0])).T


def _lu_checked(A: np.ndarray):
    """LU factors (of A^T, for a transposed solve) if A is well conditioned, else None."""
    At = A.T
    anorm = np.abs(A).sum(axis=1).max()
    lu, piv, info = lapack.dgetrf(At, overwrite_a=False)
    if info != 0:
        return None
    rcond, info2 = lapack.dgecon(lu, anorm, norm="1")
    if info2 != 0 or not rcond > RCOND_SOLVE:
        return None
    return lu, piv


def _kron_pinv(Omega_hat: np.ndarray, Omega: np.ndarray) -> np.ndarray:
    """(Omega_hat^+ Omega)^+, the C of :class:`KronMap`; small (r, r_hat) pseudoinverses."""
    return np.linalg.pinv(np.linalg.pinv(Omega_hat, rcond=PINV_RCOND) @ Omega, rcond=PINV_RCOND)


def latent_map(Omegas_hat, Omegas, g=None, phi=None, *, basis=None):
    """M^+ of Eqs. 16-17 as a map of latent samples, omega = M^+ omega_hat.

    The learner's entry to the reprojection: with one coordination matrix the exact
    :class:`KronMap`, otherwise the fast path's :class:`SolveMap` (one LU, applied to the
    samples), or an explicit pseudoinverse (:class:`MatrixMap`) where the fast path does not
    apply (r > r_hat, a rank-deficient basis, an ill-conditioned system).

    Parameters
    ----------
    Omegas_hat, Omegas, g, phi, basis
        As in :func:`projection_matrix`.

    Returns
    -------
    remap : KronMap, SolveMap or MatrixMap
        With ``apply(X)`` for rows X (m, r_hat Nf) -> (m, r Nf), ``sandwich(S)`` and ``matrix()``.
    """
    Omegas_hat, Omegas = _check_pair(Omegas_hat, Omegas)
    Ns, _, r_hat = Omegas_hat.shape
    r = Omegas.shape[2]
    basis = _resolve_basis(g, phi, basis, Ns)
    if Ns == 1 and basis.k == basis.Nf:
        return KronMap(_kron_pinv(Omegas_hat[0], Omegas[0]), basis.Nf)
    AtA, AtB = _gram_blocks(Omegas_hat, Omegas, basis)
    if r <= r_hat and basis.k == basis.Nf:
        core = _pinv_core_factors(AtA, AtB, basis, r_hat, r)
        if core is not None:
            return SolveMap(*core, AtA, basis, r * basis.Nf)
    # fallback: form M and use an explicit (SVD-based if needed) pseudoinverse
    return MatrixMap(_pinv_explicit(_kron_conjugate(_solve_spd(AtA, AtB), basis)))


def reproject(mu_hat, Sigma_hat, Omegas_hat, Omegas, g, phi=None, *, basis=None):
    """KL-optimal weight distribution for new coordination matrices (Eqs. 16-17).

    mu = M^+ mu_hat and Sigma = M^+ [Sigma_hat + e e^T] M^+T with e = M mu - mu_hat; since
    M^+ (M M^+ - I) = 0, the outer-product term is annihilated exactly and
    Sigma = M^+ Sigma_hat M^+T (:func:`reproject_dense` keeps the literal form).

    Parameters
    ----------
    mu_hat : array_like, shape (r_hat Nf,)
        Old mean mu_hat_w, ordered [omega_1; ...; omega_r_hat].
    Sigma_hat : array_like, shape (r_hat Nf, r_hat Nf)
        Old covariance Sigma_hat_w (symmetric).
    Omegas_hat : array_like, shape (Ns, d, r_hat) or (d, r_hat)
        Old coordination matrices.
    Omegas : array_like, shape (Ns, d, r) or (d, r)
        New coordination matrices (r < r_hat after an IDR drop; r > r_hat is allowed too).
    g, phi, basis
        As in :func:`projection_matrix`.

    Returns
    -------
    mu : ndarray, shape (r Nf,)
        mu_w = M^+ mu_hat (Eq. 16).
    Sigma : ndarray, shape (r Nf, r Nf)
        Sigma_w of Eq. 17, symmetrised.
    """
    remap = latent_map(Omegas_hat, Omegas, g, phi, basis=basis)
    Omegas_hat = check_omegas("Omegas_hat", Omegas_hat)
    n_hat = Omegas_hat.shape[2] * (g.shape[1] if basis is None else basis.Nf)
    mu_hat, Sigma_hat = _check_distribution(mu_hat, Sigma_hat, n_hat)
    return remap.apply(mu_hat[None])[0], remap.sandwich(Sigma_hat)


def reprojection_operator(Omegas_hat, Omegas, g, phi=None, *, basis=None) -> np.ndarray:
    """The operator M^+ of Eqs. 16-17, explicitly: old latent weights -> new latent weights.

    With it, ``mu = M^+ mu_hat`` (Eq. 16) and ``Sigma = M^+ Sigma_hat M^+T`` (Eq. 17), and the
    REPS reuse buffer is carried over with the same matrix, ``w = M^+ w_hat``. The learner uses
    :func:`latent_map`, which applies it without forming it.

    Parameters
    ----------
    Omegas_hat, Omegas, g, phi, basis
        As in :func:`reproject`.

    Returns
    -------
    Mp : ndarray, shape (r Nf, r_hat Nf)
    """
    return latent_map(Omegas_hat, Omegas, g, phi, basis=basis).matrix()


def reprojection_operator_truncated(Omegas_hat, Omegas, g, phi=None, *, basis=None,
                                    min_sv: float = 0.5) -> np.ndarray:
    """M^+ of Eqs. 16-17 with the directions the old policy cannot represent cut off.

    In the orthonormalised coordinates of the fast path (module docstring), the old and new
    designs A~ (Nt d, r_hat k) and B~ (Nt d, r k) have Gram matrices A~^T A~ = L_A L_A^T and
    B~^T B~ = L_B L_B^T, and M_Q = (A~^T A~)^-1 A~^T B~. The singular values of
    W = L_A^-1 A~^T B~ L_B^-T are the cosines of the principal angles between the two spaces of
    forcing terms. Keeping those at or above ``min_sv``,

        M_Q^+ = L_B^-T W_k^+ L_A^T,   M^+ = (I kron R^-1) M_Q^+ (I kron R),

    so a new latent direction almost orthogonal to everything the old parametrisation could
    express (the old distribution carries no information about it) starts with zero mean and
    zero covariance instead of the huge values of the exact M^+ (observed: 800 times the mean
    norm when the PCA of Algorithm 1 swapped two nearly equal singular values). For r = r_hat
    with nothing cut it equals :func:`reprojection_operator`.

    Parameters
    ----------
    Omegas_hat, Omegas, g, phi, basis
        As in :func:`reproject`.
    min_sv : float
        Cut-off on the principal cosines, in (0, 1].

    Returns
    -------
    Mp : ndarray, shape (r Nf, r_hat Nf)
    """
    return latent_map_truncated(Omegas_hat, Omegas, g, phi, basis=basis, min_sv=min_sv).matrix()


def latent_map_truncated(Omegas_hat, Omegas, g=None, phi=None, *, basis=None,
                         min_sv: float = 0.5):
    """:func:`reprojection_operator_truncated` as a map of latent samples (see :func:`latent_map`).

    With one coordination matrix the grams are (Omega^T Omega) kron I and the truncated operator
    is C kron I_Nf with C from the same formulas on the small (r, r_hat) matrices.
    """
    Omegas_hat, Omegas = _check_pair(Omegas_hat, Omegas)
    min_sv = check_positive("min_sv", min_sv)
    basis = _resolve_basis(g, phi, basis, Omegas_hat.shape[0])
    if Omegas_hat.shape[0] == 1 and basis.k == basis.Nf:
        Oh, O = Omegas_hat[0], Omegas[0]
        return KronMap(_truncated_pinv(Oh.T @ Oh, Oh.T @ O, O.T @ O, min_sv), basis.Nf)
    AtA, AtB = _gram_blocks(Omegas_hat, Omegas, basis)
    BtB = _kron_gram(np.einsum("sda,pdb->spab", Omegas, Omegas), basis.H)
    return MatrixMap(_kron_conjugate(_truncated_pinv(AtA, AtB, BtB, min_sv), basis))


def _truncated_pinv(AtA, AtB, BtB, min_sv):
    """M_Q^+ = L_B^-T W_k^+ L_A^T with W = L_A^-1 A~^T B~ L_B^-T cut at ``min_sv``.

    L_A, L_B are Cholesky factors, applied by triangular solves; only when a Gram matrix is
    singular (a latent direction that excites nothing) a symmetric square root and least
    squares take their place.
    """
    L_A, tri_A = _sqrt_factor_tri(AtA)
    L_B, tri_B = _sqrt_factor_tri(BtB)
    if tri_A:
        W = sla.solve_triangular(L_A, AtB, lower=True, check_finite=False)
    else:
        W = np.linalg.pinv(L_A) @ AtB
    if tri_B:
        W = sla.solve_triangular(L_B, W.T, lower=True, check_finite=False).T  # W L_B^-T
    else:
        W = np.linalg.lstsq(L_B, W.T, rcond=PINV_RCOND)[0].T
    if W.shape[0] < LARGE_SYSTEM:
        U, S, Vt = np.linalg.svd(W, full_matrices=False)
        keep = S >= min_sv
        Wk_pinv = (Vt[keep].T / S[keep]) @ U[:, keep].T  # (r k, r_hat k)
    else:  # W_k^+ = V_k S_k^-2 V_k^T W^T from eigh(W^T W): half an SVD's work
        lam, V = np.linalg.eigh(W.T @ W)
        keep = lam >= min_sv**2
        Vk = V[:, keep]
        Wk_pinv = (Vk / lam[keep]) @ (Vk.T @ W.T)
    if tri_B:
        left = sla.solve_triangular(L_B.T, Wk_pinv, lower=False, check_finite=False)
    else:
        left = np.linalg.lstsq(L_B.T, Wk_pinv, rcond=PINV_RCOND)[0]
    return left @ L_A.T


def _sqrt_factor_tri(A: np.ndarray) -> tuple[np.ndarray, bool]:
    """(L, True) with the Cholesky factor L L^T = A, or (symmetric square root, False)."""
    try:
        return np.linalg.cholesky(A), True
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh(A)
        return V * np.sqrt(np.clip(w, 0.0, None))[None, :], False
