"""Alternative sample weightings for Gaussian weighted-ML policy search.

The paper (Section IV) notes that its dimensionality reduction "does not depend on the REPS
algorithm, as [it] can be implemented with any PS procedure using Gaussian weighted maximum
likelihood estimation [...] such as PI2". These weightings plug into
:func:`drdmp_core._reps.weighted_ml` in place of the REPS weights of Eq. 4:

- :func:`pibb_weights`: PI-BB, the black-box PI2 of Stulp & Sigaud ("Path Integral Policy
  Improvement with Covariance Matrix Adaptation", ICML 2012), exponentiated normalised returns;
- :func:`rank_weights`: CMA-ES-style log-rank weights of the best samples (Hansen's
  :math:`\\log(\\mu + 1/2) - \\log i`).
"""

from __future__ import annotations

import numpy as np

from drdmp_core._validation import as_array, check_int, check_positive

__all__ = ["pibb_weights", "rank_weights"]


def _rewards(name: str, R) -> np.ndarray:
    R = as_array(name, R, shape=(None,), names=("N",))
    if R.size == 0:
        raise ValueError(f"{name}: expected at least one reward, got shape {R.shape}")
    return R


def pibb_weights(R, h=10.0) -> np.ndarray:
    """PI-BB sample weights (black-box PI2, the PI2 analogue of Eq. 4).

    .. math::  w_k \\propto \\exp\\left(-h\\,\\frac{S_{max} - R_k}{S_{max} - S_{min}}\\right),
               \\qquad \\sum_k w_k = 1,

    with :math:`S_{max}, S_{min}` the largest and smallest return of the batch (rewards: higher is
    better). The normalisation makes the weights invariant to affine reward rescaling; the ratio of
    the best to the worst weight is :math:`e^h`. All-equal returns give uniform weights.

    Parameters
    ----------
    R : ndarray, shape (N,)
        Returns of the N samples.
    h : float, optional
        Eliteness parameter :math:`h > 0` (Stulp & Sigaud use 10).

    Returns
    -------
    w : ndarray, shape (N,)
        Normalised weights, monotone non-decreasing in ``R``.
    """
    R = _rewards("R", R)
    h = check_positive("h", h)
    s_max = float(R.max())
    spread = s_max - float(R.min())
    if not spread > 0:
        return np.full(R.shape, 1.0 / R.size)
    w = np.exp(-h * (s_max - R) / spread)
    return w / w.sum()


def rank_weights(R, n_elite=None) -> np.ndarray:
    """CMA-ES-style log-rank weights of the best ``n_elite`` samples.

    The sample of rank ``i`` (``i = 1`` is the best) gets
    :math:`w_i \\propto \\log(n_{elite} + 1/2) - \\log i` for :math:`i \\le n_{elite}` and 0
    otherwise; weights sum to 1. Tied returns share the mean of their ranks' weights, so the
    weighting is permutation-invariant and all-equal returns give uniform weights.

    Parameters
    ----------
    R : ndarray, shape (N,)
        Returns of the N samples (higher is better).
    n_elite : int, optional
        Number of samples with non-zero weight, ``1 <= n_elite <= N``; default ``max(1, N // 2)``
        (the best half).

    Returns
    -------
    w : ndarray, shape (N,)
        Normalised weights, monotone non-decreasing in ``R``.
    """
    R = _rewards("R", R)
    N = R.size
    if n_elite is None:
        n_elite = max(1, N // 2)
    n_elite = check_int("n_elite", n_elite, minimum=1, maximum=N)
    ranks = np.arange(1, N + 1, dtype=float)
    base = np.where(ranks <= n_elite, np.log(n_elite + 0.5) - np.log(ranks), 0.0)
    order = np.argsort(-R, kind="stable")
    sorted_R = R[order]
    # Average the weights within each run of tied returns.
    starts = np.flatnonzero(np.r_[True, sorted_R[1:] != sorted_R[:-1]])
    sums = np.add.reduceat(base, starts)
    counts = np.diff(np.r_[starts, N])
    shared = np.repeat(sums / counts, counts)
    w = np.empty(N)
    w[order] = shared
    return w / w.sum()
