"""PCA initialisation of a coordination matrix (paper Section III-A, Eqs. 7-8).

Sign convention
---------------
The SVD fixes each singular vector only up to its sign. :func:`pca_coordination` makes the sign
deterministic: every column of ``Omega`` has its largest-magnitude entry positive (on ties, the
entry with the smallest row index among the largest magnitudes, up to a relative tolerance of
1e-12, is made positive). This does *not* make bases of different segments consistent with each
other; that is the job of Algorithm 2 (:func:`drdmp_core._mcmu.reorder_bases`).
"""

from __future__ import annotations

import numpy as np

from drdmp_core._validation import as_array, check_int

__all__ = ["canonical_signs", "pca_basis", "pca_coordination"]


def canonical_signs(U: np.ndarray) -> np.ndarray:
    """Flip the columns of ``U`` so that each column's largest-magnitude entry is positive.

    Parameters
    ----------
    U : ndarray, shape (d, r)
        Basis whose columns are defined up to sign (e.g. left singular vectors).

    Returns
    -------
    U : ndarray, shape (d, r)
        A copy with the sign convention of this module applied (zero columns are left as they are).
    """
    U = np.array(U, dtype=np.float64, copy=True)
    if U.size == 0:
        return U
    mag = np.abs(U)
    colmax = mag.max(axis=0)
    # first row whose magnitude is within 1e-12 (relative) of the column maximum: robust to ties
    # that rounding would otherwise break at random.
    near = mag >= colmax * (1.0 - 1e-12)
    idx = np.argmax(near, axis=0)
    signs = np.sign(U[idx, np.arange(U.shape[1])])
    signs[signs == 0] = 1.0
    return U * signs


def pca_basis(F, weights=None) -> tuple[np.ndarray, np.ndarray]:
    """All d principal directions of an excitation matrix (Eq. 7 and the SVD of Section III-A).

    Parameters
    ----------
    F : array_like, shape (d, Nt)
        Excitation matrix, one row per DoF and one column per timestep.
    weights : array_like, shape (Nt,), optional
        Non-negative column weights (see :func:`pca_coordination`).

    Returns
    -------
    U_pca : ndarray, shape (d, d)
        Orthonormal left singular vectors of F-bar, by decreasing singular value, signs fixed as in
        the module docstring.
    sigma : ndarray, shape (d,)
        Singular values sigma_1 >= ... >= sigma_d (zero-padded when Nt < d).
    """
    F = as_array("F", F, shape=(None, None), names=("d", "Nt"))
    d, Nt = F.shape
    if d < 1 or Nt < 1:
        raise ValueError(f"F: expected shape (d, Nt) with d >= 1 and Nt >= 1, got {F.shape}")
    if weights is None:
        Fbar = F - F.mean(axis=1, keepdims=True)
    else:
        w = as_array("weights", weights, shape=(Nt,), names=("Nt",))
        if np.any(w < 0):
            raise ValueError(f"weights: expected non-negative values, got minimum {w.min()!r}")
        total = w.sum()
        if not total > 0:
            raise ValueError("weights: expected at least one positive weight, got all zeros")
        mean = (F @ w) / total
        Fbar = (F - mean[:, None]) * np.sqrt(w)[None, :]
    if Nt > d:
        # F-bar = R^T Q^T with Fbar^T = Q R (thin QR): the left singular vectors and singular
        # values of F-bar are those of the small (d, d) R^T, without computing V (Nt, d).
        R = np.linalg.qr(Fbar.T, mode="r")
        U, s, _ = np.linalg.svd(R.T)
    else:
        # U must be (d, d); the full V (Nt, Nt) is only needed (and cheap) when Nt < d.
        U, s, _ = np.linalg.svd(Fbar, full_matrices=Nt < d)
    sigma = np.zeros(d)
    sigma[: s.size] = s
    return canonical_signs(U), sigma


def pca_coordination(F, r, weights=None) -> tuple[np.ndarray, np.ndarray]:
    """Coordination matrix Omega from a PCA of an excitation matrix (Eqs. 7-8).

    Each row (DoF) of ``F`` has its mean over the timesteps subtracted (Eq. 7, the F-bar matrix);
    the first ``r`` left singular vectors of the result, sorted by decreasing singular value, are
    the columns of Omega (Eq. 8). With ``weights`` this is a weighted PCA: the mean is the
    weighted mean and column t of F-bar is multiplied by sqrt(weights[t]) before the SVD (used by
    MCMU with the segment activations phi_s as weights); ``weights = ones`` is the plain PCA.

    Parameters
    ----------
    F : array_like, shape (d, Nt)
        Excitation matrix: the demonstrated f_de (Eq. 7) or the reward-weighted F_co (Eq. 9),
        one row per DoF and one column per timestep.
    r : int
        Number of principal directions kept, 1 <= r <= d.
    weights : array_like, shape (Nt,), optional
        Non-negative column weights (not all zero).

    Returns
    -------
    Omega : ndarray, shape (d, r)
        Orthonormal columns u_1..u_r (Eq. 8), signs fixed as in the module docstring.
    sigma : ndarray, shape (d,)
        All d singular values sigma_1 >= ... >= sigma_d of F-bar (zero-padded when Nt < d, since
        F-bar then has at most Nt non-zero singular values). Used by the IDR rule of Algorithm 1.

    Raises
    ------
    ValueError
        If F is not a finite 2-D array, r is not in [1, d], or the weights are malformed.
    """
    F = as_array("F", F, shape=(None, None), names=("d", "Nt"))
    r = check_int("r", r, minimum=1, maximum=max(F.shape[0], 1))
    U, sigma = pca_basis(F, weights)
    return U[:, :r].copy(), sigma
