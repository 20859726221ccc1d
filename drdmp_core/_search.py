"""A small ask/tell episodic policy-search optimiser (REPS, PI-BB or rank weights).

:class:`EpisodicSearch` keeps a Gaussian search distribution
:math:`\\mathcal{N}(\\mu_\\omega, \\Sigma_\\omega)` over a parameter vector, proposes samples with
:meth:`EpisodicSearch.ask` and, given their returns, updates the distribution with
:meth:`EpisodicSearch.tell` by Gaussian weighted maximum likelihood with the REPS weights of
Eq. 4 (:mod:`drdmp_core._reps`), the PI-BB weights or CMA-ES-style rank weights
(:mod:`drdmp_core._pibb`). Its whole state is a dict of plain numpy arrays and numbers
(:meth:`EpisodicSearch.get_state` / :meth:`EpisodicSearch.from_state`), so a resumed run continues
bit-for-bit.
"""

from __future__ import annotations

import copy

import numpy as np

from drdmp_core._pibb import pibb_weights, rank_weights
from drdmp_core._reps import (
    regularize_covariance,
    reps_weights,
    sample_gaussian,
    weighted_ml,
)
from drdmp_core._validation import as_array, check_int, check_positive

__all__ = ["EpisodicSearch"]

RULES = ("reps", "pibb", "rank")

_STATE_KEYS = (
    "mu",
    "Sigma",
    "n_samples",
    "rule",
    "epsilon",
    "h",
    "reuse",
    "ridge",
    "eta",
    "n_updates",
    "pending",
    "buffer_samples",
    "buffer_rewards",
    "rng_state",
)


def _check_rng(rng) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
    return rng


def _check_cov(name: str, Sigma, n: int) -> np.ndarray:
    Sigma = as_array(name, Sigma, shape=(n, n), names=("n", "n"))
    if not np.allclose(Sigma, Sigma.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(Sigma).max())):
        raise ValueError(
            f"{name}: expected a symmetric matrix, got max |S - S^T| = "
            f"{float(np.abs(Sigma - Sigma.T).max())!r}"
        )
    try:
        np.linalg.cholesky(0.5 * (Sigma + Sigma.T))
    except np.linalg.LinAlgError:
        raise ValueError(
            f"{name}: expected a positive-definite matrix, got min eigenvalue "
            f"{float(np.linalg.eigvalsh(0.5 * (Sigma + Sigma.T)).min())!r}"
        ) from None
    return 0.5 * (Sigma + Sigma.T)


class EpisodicSearch:
    """Ask/tell episodic policy search with Gaussian weighted-ML updates (Eqs. 3-4).

    Each epoch: :meth:`ask` draws ``n_samples`` parameter vectors
    :math:`\\omega_k \\sim \\mathcal{N}(\\mu_\\omega, \\Sigma_\\omega)`; the caller evaluates
    them and passes their returns to :meth:`tell`, which weighs every sample in the buffer with the
    chosen rule and refits :math:`\\mu_\\omega, \\Sigma_\\omega` by
    :func:`~drdmp_core._reps.weighted_ml`, then regularises :math:`\\Sigma_\\omega` with
    :func:`~drdmp_core._reps.regularize_covariance` (relative ridge ``ridge``).

    Sample reuse: the buffer holds the current batch and the last ``reuse`` batches (so up to
    ``(reuse + 1) * n_samples`` samples enter each update), as in the paper's "reusing the data of
    up to the previous 4 epochs"; old samples are weighed by their returns like the new ones (no
    importance correction).

    :meth:`ask` is idempotent until :meth:`tell`: asking again returns the same pending batch
    (useful after a crash between ask and tell).

    Parameters
    ----------
    mu0 : ndarray, shape (n,)
        Initial mean :math:`\\mu_\\omega`.
    Sigma0 : ndarray, shape (n, n)
        Initial covariance :math:`\\Sigma_\\omega`, symmetric positive definite.
    n_samples : int
        Samples (rollouts) per epoch, >= 2.
    rule : {"reps", "pibb", "rank"}, optional
        Sample weighting: episodic REPS (Eq. 4, KL bound ``epsilon``), PI-BB (eliteness ``h``) or
        CMA-ES log-rank weights of the best half of the buffer.
    epsilon : float, optional
        REPS KL bound :math:`\\epsilon_{KL}` (paper: 0.5).
    h : float, optional
        PI-BB eliteness parameter.
    reuse : int, optional
        Number of previous batches reused in each update, >= 0 (paper: 4).
    ridge : float, optional
        Relative ridge added to :math:`\\Sigma_\\omega` after each update, >= 0.
    rng : numpy.random.Generator
        Source of randomness (required).
    """

    def __init__(
        self,
        mu0,
        Sigma0,
        n_samples,
        rule="reps",
        *,
        epsilon=0.5,
        h=10.0,
        reuse=0,
        ridge=1e-8,
        rng=None,
    ):
        mu0 = as_array("mu0", mu0, shape=(None,), names=("n",))
        if mu0.size == 0:
            raise ValueError(f"mu0: expected shape (n,) with n >= 1, got {mu0.shape}")
        n = mu0.shape[0]
        self._mu = mu0.copy()
        self._Sigma = _check_cov("Sigma0", Sigma0, n).copy()
        self._n_samples = check_int("n_samples", n_samples, minimum=2)
        if rule not in RULES:
            raise ValueError(f"rule: expected one of {RULES}, got {rule!r}")
        self._rule = str(rule)
        self._epsilon = check_positive("epsilon", epsilon)
        self._h = check_positive("h", h)
        self._reuse = check_int("reuse", reuse, minimum=0)
        self._ridge = check_positive("ridge", ridge, allow_zero=True)
        self._rng = _check_rng(rng)
        self._eta = float("nan")
        self._n_updates = 0
        self._pending: np.ndarray | None = None
        self._buf_samples: list[np.ndarray] = []
        self._buf_rewards: list[np.ndarray] = []

    # ------------------------------------------------------------------ properties
    @property
    def mu(self) -> np.ndarray:
        """ndarray, shape (n,): current mean :math:`\\mu_\\omega` (a copy)."""
        return self._mu.copy()

    @property
    def Sigma(self) -> np.ndarray:
        """ndarray, shape (n, n): current covariance :math:`\\Sigma_\\omega` (a copy)."""
        return self._Sigma.copy()

    @property
    def eta(self) -> float | None:
        """float or None: the REPS temperature of the last update (None before any / not REPS)."""
        return None if np.isnan(self._eta) else self._eta

    @property
    def n_updates(self) -> int:
        """int: number of completed :meth:`tell` calls."""
        return self._n_updates

    @property
    def n_samples(self) -> int:
        """int: samples per epoch."""
        return self._n_samples

    @property
    def rule(self) -> str:
        """str: the weighting rule."""
        return self._rule

    # ------------------------------------------------------------------ ask / tell
    def ask(self) -> np.ndarray:
        """Propose this epoch's samples.

        Returns
        -------
        samples : ndarray, shape (n_samples, n)
            :math:`\\omega_k \\sim \\mathcal{N}(\\mu_\\omega, \\Sigma_\\omega)`; the same batch is
            returned again until :meth:`tell` is called.
        """
        if self._pending is None:
            self._pending = sample_gaussian(self._mu, self._Sigma, self._n_samples, self._rng)
        return self._pending.copy()

    def _weights(self, R: np.ndarray) -> np.ndarray:
        if self._rule == "reps":
            w, eta = reps_weights(R, self._epsilon)
            self._eta = float(eta)
            return w
        if self._rule == "pibb":
            return pibb_weights(R, self._h)
        return rank_weights(R)

    def tell(self, R) -> None:
        """Update :math:`\\mu_\\omega, \\Sigma_\\omega` from the returns of the pending samples.

        Parameters
        ----------
        R : ndarray, shape (n_samples,)
            Returns of the samples of the last :meth:`ask` (higher is better), finite.

        Raises
        ------
        ValueError
            If called before :meth:`ask`, or ``R`` has the wrong shape or NaN/inf entries.
        """
        if self._pending is None:
            raise ValueError("R: tell() called before ask(); there are no pending samples to score")
        R = as_array("R", R, shape=(self._n_samples,), names=("n_samples",)).copy()
        self._buf_samples.append(self._pending)
        self._buf_rewards.append(R)
        keep = self._reuse + 1
        self._buf_samples = self._buf_samples[-keep:]
        self._buf_rewards = self._buf_rewards[-keep:]
        self._pending = None
        X = np.concatenate(self._buf_samples, axis=0)
        Rall = np.concatenate(self._buf_rewards, axis=0)
        w = self._weights(Rall)
        mu, Sigma = weighted_ml(X, w)
        self._mu = mu
        self._Sigma = regularize_covariance(Sigma, ridge=self._ridge)
        self._n_updates += 1

    # ------------------------------------------------------------------ state
    def get_state(self) -> dict:
        """The full state as a dict of plain numpy arrays, numbers and strings (no pickle needed).

        Returns
        -------
        state : dict
            Keys ``mu`` (n,), ``Sigma`` (n, n), ``n_samples``, ``rule``, ``epsilon``, ``h``,
            ``reuse``, ``ridge``, ``eta`` (nan if none yet), ``n_updates``, ``pending``
            (n_samples, n) or (0, n) if no batch is pending, ``buffer_samples`` (B, n_samples, n),
            ``buffer_rewards`` (B, n_samples) and ``rng_state`` (the generator's
            ``bit_generator.state`` dict of str and int).
        """
        n = self._mu.shape[0]
        if self._buf_samples:
            bs = np.stack(self._buf_samples)
            br = np.stack(self._buf_rewards)
        else:
            bs = np.zeros((0, self._n_samples, n))
            br = np.zeros((0, self._n_samples))
        pending = self._pending.copy() if self._pending is not None else np.zeros((0, n))
        return {
            "mu": self._mu.copy(),
            "Sigma": self._Sigma.copy(),
            "n_samples": self._n_samples,
            "rule": self._rule,
            "epsilon": self._epsilon,
            "h": self._h,
            "reuse": self._reuse,
            "ridge": self._ridge,
            "eta": self._eta,
            "n_updates": self._n_updates,
            "pending": pending,
            "buffer_samples": bs,
            "buffer_rewards": br,
            "rng_state": copy.deepcopy(self._rng.bit_generator.state),
        }

    @classmethod
    def from_state(cls, state: dict) -> EpisodicSearch:
        """Rebuild a search from :meth:`get_state`'s dict; it continues bit-for-bit.

        Parameters
        ----------
        state : dict
            As returned by :meth:`get_state` (arrays may come back as lists or 0-d arrays, e.g.
            from ``numpy.load`` or JSON).

        Returns
        -------
        search : EpisodicSearch
        """
        if not isinstance(state, dict):
            raise ValueError(f"state: expected a dict, got {type(state).__name__}")
        missing = [k for k in _STATE_KEYS if k not in state]
        if missing:
            raise ValueError(f"state: missing keys {missing}")
        rng_state = state["rng_state"]
        if not isinstance(rng_state, dict) or "bit_generator" not in rng_state:
            raise ValueError("state['rng_state']: expected a bit_generator.state dict")
        bg_name = str(rng_state["bit_generator"])
        bg_cls = getattr(np.random, bg_name, None)
        if not (isinstance(bg_cls, type) and issubclass(bg_cls, np.random.BitGenerator)):
            raise ValueError(f"state['rng_state']: unknown bit generator {bg_name!r}")
        bg = bg_cls()
        bg.state = copy.deepcopy(rng_state)
        rng = np.random.Generator(bg)
        rule = state["rule"]
        rule = str(rule.item() if isinstance(rule, np.ndarray) else rule)
        self = cls(
            state["mu"],
            state["Sigma"],
            int(state["n_samples"]),
            rule,
            epsilon=float(state["epsilon"]),
            h=float(state["h"]),
            reuse=int(state["reuse"]),
            ridge=float(state["ridge"]),
            rng=rng,
        )
        n = self._mu.shape[0]
        # The stored covariance is used as is (the constructor only checked it).
        self._Sigma = as_array("state['Sigma']", state["Sigma"], shape=(n, n)).copy()
        self._eta = float(state["eta"])
        self._n_updates = check_int("state['n_updates']", int(state["n_updates"]), minimum=0)
        pending = as_array("state['pending']", state["pending"], shape=(None, n))
        if pending.shape[0] not in (0, self._n_samples):
            raise ValueError(
                f"state['pending']: expected shape (0, {n}) or ({self._n_samples}, {n}), "
                f"got {pending.shape}"
            )
        self._pending = pending.copy() if pending.shape[0] else None
        bs = as_array(
            "state['buffer_samples']", state["buffer_samples"], shape=(None, self._n_samples, n)
        )
        br = as_array(
            "state['buffer_rewards']", state["buffer_rewards"], shape=(bs.shape[0], self._n_samples)
        )
        if bs.shape[0] > self._reuse + 1:
            raise ValueError(
                f"state['buffer_samples']: expected at most reuse + 1 = {self._reuse + 1} "
                f"batches, got {bs.shape[0]}"
            )
        self._buf_samples = [b.copy() for b in bs]
        self._buf_rewards = [r.copy() for r in br]
        return self
