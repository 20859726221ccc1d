"""Ask/tell learner: REPS (or PI-BB) over DR-DMP weights with coordination-matrix updates.

One epoch (the paper's "policy update") is::

    batch = learner.ask()        # K samples omega_k ~ N(mu_w, Sigma_w) and their trajectories
    ...execute, score...
    learner.tell(rewards)        # (K,) returns or (K, Nt) per-timestep rewards

``tell`` pools the current batch with the samples of the previous ``reuse`` epochs, weights them
(REPS, Eqs. 3-4, or PI-BB), refits N(mu_w, Sigma_w) by weighted maximum likelihood in the latent
space, then, for the methods that learn Omega, recomputes the coordination matrices from the
reward-weighted excitations (Eq. 9, Algorithm 1, Eq. 24 and Algorithm 2 for N_s > 1; weighted EM for
EM DR-DMP; parameter-space PCA for pDR-DMP) and reprojects mu_w, Sigma_w and the reuse buffer onto
them (Eqs. 16-17).

Latent parametrisation (Eqs. 5, 23, 25): omega has r*N_f entries ordered [omega_1; ...; omega_r];
with W_lat = omega.reshape(r, N_f), the excitation is f_t = (sum_s phi_s(x_t) Omega_s) W_lat g(x_t).
pDR-DMP instead uses f_t = Psi_t^T Omega omega with Omega of shape (d*N_f, M_f) (Eq. 18).

The whole state saves to one ``.npz`` file of plain arrays plus a JSON header (no pickle), and a
run resumed from it continues bit-for-bit.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drdmp_core._coordination import Coordination, Demonstrations, coordination_family
from drdmp_core._dmp import DMP
from drdmp_core._gaussian import regularize_covariance
from drdmp_core._methods import MethodConfig
from drdmp_core._search import Adaptation, EpisodicSearch, SearchStep
from drdmp_core._validation import as_array, check_int, check_positive

__all__ = ["Batch", "Learner", "redraw_refused"]



_FORMAT = "drdmp-learner/2"
#: Older checkpoints this version reads (version 1 stored Sigma_w dense only).
_READS = ("drdmp-learner/1", _FORMAT)


def redraw_refused(params: np.ndarray, bad: np.ndarray, draw, check, max_redraws: int):
    """Rejection sampling of the refused rows of a batch (the first stage of ``Learner.ask``).

    Parameters
    ----------
    params : ndarray, shape (K, n)
        The batch's samples; the refused rows are replaced in place.
    bad : ndarray of int, shape (m,)
        Indices of the refused rows.
    draw : callable
        ``draw(m) -> ndarray (m, n)``: new samples of the search distribution.
    check : callable
        ``check(idx, cand) -> ndarray of bool (len(idx),)``: whether rows ``idx`` with the
        candidate samples ``cand`` could run.
    max_redraws : int
        Draws per refused row at most.

    Returns
    -------
    redrawn : ndarray of int, shape (K,)
        Draws made for each row.
    bad : ndarray of int
        The rows still refused after ``max_redraws`` draws.
    """
    redrawn = np.zeros(len(params), dtype=int)
    for _ in range(max_redraws):
        if bad.size == 0:
            break
        params[bad] = draw(bad.size)
        redrawn[bad] += 1
        bad = bad[~check(bad, params[bad])]
    return redrawn, bad


@dataclass(frozen=True)
class Batch:
    """The K rollouts proposed by :meth:`Learner.ask`.

    Attributes
    ----------
    params : ndarray, shape (K, n)
        Latent parameter samples omega_k (n = r*N_f, or M_f for pDR-DMP).
    noise : ndarray, shape (K, Nt, d)
        Exploration noise added to the d-dimensional acceleration commands (zeros if disabled).
    y, yd, ydd : ndarray, shape (K, Nt, d)
        Positions, velocities and accelerations of the K trajectories.
    f : ndarray, shape (K, Nt, d)
        Excitation f_t actually applied (including the noise).
    t : ndarray, shape (Nt,)
        Sample times.
    epoch : int
        Number of updates done before this batch (0 for the initial policy).
    redrawn : ndarray of int, shape (K,)
        How many times each rollout's sample was drawn again because the feasibility check of
        :meth:`Learner.ask` refused it (0 without a check).
    """

    params: np.ndarray
    noise: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    ydd: np.ndarray
    f: np.ndarray
    t: np.ndarray
    epoch: int
    redrawn: np.ndarray | None = None

    @property
    def size(self) -> int:
        """Number of rollouts K."""
        return int(self.params.shape[0])


class Learner:
    """REPS + DR-DMP learner with an ask/tell interface.

    Build one with :meth:`from_demonstrations`; see the module docstring for the algorithm. It
    holds an :class:`~drdmp_core._search.EpisodicSearch` (the distribution N(mu_w, Sigma_w), the
    reuse buffer, the random generator) and the coordination family of its method
    (:mod:`drdmp_core._coordination`), whose update is hooked into the search's ``tell``.

    Attributes
    ----------
    dmp : DMP
        The DMP (d DoF, N_f Gaussians, N_t steps).
    config : MethodConfig
        The method and its settings (assignable: a new ``eta`` or ``epsilon`` applies from the
        next update).
    search : EpisodicSearch
        The policy search over the latent weights.
    coordination : Coordination
        The coordination matrices and the filter memory of Algorithm 1.
    mu_w : ndarray, shape (n,)
        Mean of the latent weights.
    Sigma_w : ndarray, shape (n, n)
        Covariance of the latent weights.
    """

    def __init__(
        self,
        dmp: DMP,
        config: MethodConfig,
        *,
        Omegas: np.ndarray,
        mu_w: np.ndarray,
        Sigma_w: np.ndarray,
        F_co: np.ndarray,
        y0: np.ndarray,
        g: np.ndarray,
        rollouts: int,
        reuse: int,
        noise_std: float,
        ridge: float,
        rng: np.random.Generator,
        sigma_f2: float = 1.0,
    ) -> None:
        family = coordination_family(config, dmp)
        Omegas = as_array("Omegas", Omegas, ndim=3)
        family.check(Omegas)
        mu_w = as_array("mu_w", mu_w, shape=(family.latent_size(Omegas),), names=("n",))
        search = EpisodicSearch(
            mu_w, Sigma_w, check_int("rollouts", rollouts, minimum=2), config.rule,
            epsilon=config.epsilon, h=config.pibb_h,
            cov_rate=config.cov_rate, reuse=check_int("reuse", reuse, minimum=0),
            ridge=check_positive("ridge", ridge, allow_zero=True), rng=rng)
        self._setup(dmp, config, family, Omegas, F_co, sigma_f2, search, y0, g, noise_std)

    def _setup(self, dmp, config, family, Omegas, F_co, sigma_f2, search, y0, g,
               noise_std) -> None:
        self.dmp = dmp
        self._config = config
        self.family = family
        d, nt = dmp.n_dims, dmp.n_steps
        self.coordination = Coordination(
            Omegas=Omegas.copy(order="K"),
            F_co=as_array("F_co", F_co, shape=(d, nt), names=("d", "Nt")).copy(order="K"),
            sigma_f2=check_positive("sigma_f2", sigma_f2))
        if search.mu.size != family.latent_size(Omegas):
            raise ValueError(f"mu_w: expected {family.latent_size(Omegas)} entries (the latent "
                             f"size of Omegas {Omegas.shape}), got {search.mu.size}")
        self.search = search
        self.y0 = as_array("y0", y0, shape=(d,), names=("d",)).copy()
        self.goal = as_array("g", g, shape=(d,), names=("d",)).copy()
        self.noise_std = check_positive("noise_std", noise_std, allow_zero=True)
        self.epoch = 0
        self.rollouts_used = 0
        self.last_eta = float("nan")
        self.last_overlap = float("nan")
        self.omega_updates_truncated = 0
        self.history: list[dict] = []
        self._pending: Batch | None = None
        self._responses: np.ndarray | None = None
        self._free: tuple | None = None  # (y0, goal, free response) of the last noisy batch

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_demonstrations(
        cls,
        demos,
        method: str = "idr",
        ns: int = 1,
        r: int | None = None,
        rollouts: int = 20,
        reuse: int = 0,
        seed: int = 0,
        *,
        mf: int | None = None,
        n_basis: int = 20,
        duration: float = 1.0,
        Sigma_w=None,
        sigma_scale: float = 1.0,
        noise_std: float = 0.0,
        epsilon: float = 0.5,
        eta: float = 50.0,
        alpha: float = 0.5,
        rule: str = "reps",
        pibb_h: float = 10.0,
        cov_rate: float = 1.0,
        min_overlap: float = 0.5,
        ridge: float = 1e-8,
        pca_demos: str = "all",
        y0=None,
        g=None,
        dmp_kwargs: dict | None = None,
    ) -> Learner:
        """Initialise a learner from one or several demonstrations.

        Parameters
        ----------
        demos : ndarray, shape (N, Nt, d) or (Nt, d)
            Demonstrated trajectories (time-aligned, N_t samples over ``duration``).
        method, ns, r, mf, eta, alpha, epsilon, rule, pibb_h, cov_rate, min_overlap
            See :class:`MethodConfig`.
        rollouts : int
            Rollouts per update K (>= 2).
        reuse : int
            Number of previous epochs whose rollouts are reused in each update.
        seed : int
            Seed of the learner's random generator (sampling and exploration noise).
        n_basis : int
            Gaussians per DoF N_f.
        duration : float
            Duration of the motion in seconds.
        Sigma_w : ndarray, shape (d*N_f, d*N_f), optional
            Initial covariance of the full DMP weights; required with a single demonstration.
        sigma_scale : float
            Factor applied to the initial covariance (more or less exploration).
        noise_std : float
            Standard deviation of the exploration noise on the acceleration commands.
        ridge : float
            Relative regulariser added to Sigma_w after each update.
        pca_demos : {'mean', 'all'}
            What the initial PCA of Omega (Eq. 7; Eq. 24 per segment, Eq. 20 for pDR-DMP)
            decomposes: ``'mean'`` the excitation of the mean demonstration, ``'all'`` (the
            default) the excitations of every demonstration side by side,
            F = [f_de^1, ..., f_de^N] of shape (d, N Nt), each row centred by its mean over all
            N Nt columns. With many
            demonstrations the mean's excitation can have rank far below d while their spread
            does not. The filter memory F_co of Algorithm 1 is the mean either way (Eq. 9
            with equal weights).
        y0, g : ndarray, shape (d,), optional
            Start and goal; default the demonstrations' mean first and last points.
        dmp_kwargs : dict, optional
            Extra keywords of :class:`DMP` (alpha_z, beta_z, alpha_x, widths, ...).

        Returns
        -------
        learner : Learner
        """
        if pca_demos not in ("mean", "all"):
            raise ValueError(f"pca_demos: expected 'mean' or 'all', got {pca_demos!r}")
        Y = as_array("demos", demos, ndim=(2, 3))
        if Y.ndim == 2:
            Y = Y[None]
        n_demos, nt, d = Y.shape
        config = MethodConfig(method=method, r=r, ns=ns, mf=mf, eta=eta, alpha=alpha,
                              epsilon=epsilon, rule=rule, pibb_h=pibb_h, cov_rate=cov_rate,
                              min_overlap=min_overlap)
        dmp = DMP(n_dims=d, n_basis=n_basis, n_steps=nt, duration=duration, **(dmp_kwargs or {}))
        family = coordination_family(config, dmp)
        check_positive("sigma_scale", sigma_scale)
        if n_demos == 1 and Sigma_w is None:
            raise ValueError(
                f"Sigma_w: a single demonstration needs an initial covariance of shape "
                f"({d * n_basis}, {d * n_basis}), got None")
        mu_full, Sigma_full = dmp.fit_distribution(Y if n_demos > 1 else Y[0], Sigma_w=Sigma_w)
        demo = Demonstrations(f=dmp.forcing_from_demo(Y), mu_full=mu_full,
                              Sigma_full=sigma_scale * Sigma_full, pca=pca_demos)
        coordination, mu, Sigma = family.init(demo)
        y0 = Y[:, 0].mean(axis=0) if y0 is None else as_array("y0", y0, shape=(d,))
        g = Y[:, -1].mean(axis=0) if g is None else as_array("g", g, shape=(d,))
        return cls(dmp, config, Omegas=coordination.Omegas, mu_w=mu,
                   Sigma_w=regularize_covariance(Sigma, ridge=ridge), F_co=coordination.F_co,
                   y0=y0, g=g, rollouts=rollouts, reuse=reuse, noise_std=noise_std, ridge=ridge,
                   rng=np.random.default_rng(seed), sigma_f2=coordination.sigma_f2)

    # ------------------------------------------------------------------ properties
    @property
    def config(self) -> MethodConfig:
        """The method and its settings; assigning one with the same method, r, ns and mf
        changes eta, epsilon, alpha, rule, ... from the next update."""
        return self._config

    @config.setter
    def config(self, config: MethodConfig) -> None:
        old = self._config
        if (config.method, config.r, config.ns, config.mf) != (old.method, old.r, old.ns, old.mf):
            raise ValueError(f"config: the method, r, ns and mf of a learner cannot change "
                             f"(have {old.label}, got {config.label})")
        self._config = config
        self.family = coordination_family(config, self.dmp)
        self.search.configure(rule=config.rule, epsilon=config.epsilon, h=config.pibb_h,
                              cov_rate=config.cov_rate)

    @property
    def mu_w(self) -> np.ndarray:
        """ndarray, shape (n,): mean of the latent weights."""
        return self.search.mu

    @property
    def Sigma_w(self) -> np.ndarray:
        """ndarray, shape (n, n): covariance of the latent weights."""
        return self.search.Sigma

    @property
    def Omegas(self) -> np.ndarray:
        """ndarray, shape (Ns, d, r) ((1, d*N_f, M_f) for pDR-DMP): the coordination matrices."""
        return self.coordination.Omegas

    @property
    def F_co(self) -> np.ndarray:
        """ndarray, shape (d, Nt): the filter memory of Algorithm 1, line 2."""
        return self.coordination.F_co

    @property
    def sigma_f2(self) -> float:
        """The excitation noise variance of EM DR-DMP (1 otherwise)."""
        return self.coordination.sigma_f2

    @property
    def rng(self) -> np.random.Generator:
        """The generator of the samples and of the exploration noise."""
        return self.search.rng

    @property
    def rollouts(self) -> int:
        """Rollouts per update K."""
        return self.search.n_samples

    @property
    def reuse(self) -> int:
        """Previous updates whose rollouts are reused."""
        return self.search.reuse

    @property
    def ridge(self) -> float:
        """Relative ridge added to Sigma_w after each update."""
        return self.search.ridge

    @property
    def phi(self) -> np.ndarray | None:
        """ndarray, shape (Nt, Ns): segment activations (Eq. 22); None for pDR-DMP."""
        return self.family.phi

    @property
    def latent_dim(self) -> int:
        """Current latent dimension r (M_f for pDR-DMP)."""
        return int(self.Omegas.shape[2])

    @property
    def omega(self) -> list[np.ndarray]:
        """The N_s coordination matrices, each (d, r) ((d*N_f, M_f) for pDR-DMP)."""
        return [o.copy() for o in self.Omegas]

    @property
    def n_dims(self) -> int:
        return self.dmp.n_dims

    @property
    def pending(self) -> Batch | None:
        """The batch of the last ask() that has not been told yet."""
        return self._pending

    # ------------------------------------------------------------------ trajectories
    def _response_matrix(self) -> np.ndarray:
        """(4 Nt, S*N_f + 3): [y; yd; ydd; f] of [W_s; y0 - g; yd0; g] (DMP.response_matrix)."""
        if self._responses is None:
            self._responses = self.dmp.response_matrix(self.family.segment_basis())
        return self._responses

    def _free_response(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """DMP.free_response of (y0, goal), each (1, Nt, d), recomputed only when they change."""
        if (self._free is None or not np.array_equal(self._free[0], self.y0)
                or not np.array_equal(self._free[1], self.goal)):
            self._free = (self.y0.copy(), self.goal.copy(),
                          self.dmp.free_response(self.y0, self.goal))
        return self._free[2]

    def trajectories(self, params, noise=None) -> Batch:
        """Trajectories of given latent parameters (no sampling, no state change).

        Parameters
        ----------
        params : ndarray, shape (K, n)
            Latent weights.
        noise : ndarray, shape (K, Nt, d), optional
            Acceleration-command noise added to the excitation.

        Returns
        -------
        batch : Batch
        """
        params = as_array("params", params, shape=(None, self.mu_w.size),
                          names=("K", "n"))
        if noise is not None:
            noise = as_array("noise", noise, shape=(params.shape[0], self.dmp.n_steps,
                                                    self.dmp.n_dims), names=("K", "Nt", "d"))
        return self._trajectories(params, noise)

    def _trajectories(self, params: np.ndarray, noise: np.ndarray | None) -> Batch:
        """:meth:`trajectories` without input checks.

        Without noise, one matrix product gives all K rollouts (DMP.response_matrix). With
        exploration noise on the acceleration commands, the excitation f = f(params) + noise is
        formed first and integrated once (one filter pass: the response to the noise would
        cost a filter pass anyway, and the two are added before it, not after).
        """
        K = params.shape[0]
        nt, d = self.dmp.n_steps, self.dmp.n_dims
        Wcat = self.family.full_weights(self.Omegas, params)  # (K, S, d, Nf)
        m = Wcat.shape[1] * Wcat.shape[3]
        W = Wcat.transpose(1, 3, 0, 2).reshape(m, K * d)  # segment-major, as the basis
        if noise is None or not np.any(noise):
            Theta = np.empty((m + 3, K * d))
            Theta[:m] = W
            Theta[m] = np.tile(self.y0 - self.goal, K)
            Theta[m + 1] = 0.0
            Theta[m + 2] = np.tile(self.goal, K)
            out = self._response_matrix() @ Theta  # (4 Nt, K d)
            y, yd, ydd, f = out.reshape(4, nt, K, d).transpose(0, 2, 1, 3)
            noise = np.zeros((K, nt, d)) if noise is None else noise
        else:
            B = self._response_matrix()[3 * nt:, :m]  # the forcing rows: phi_s g
            f = (B @ W).reshape(nt, K, d).transpose(1, 0, 2) + noise
            y, yd, ydd = self.dmp._forcing_response_unchecked(f)  # f is finite: built here
            y0, yd0, ydd0 = self._free_response()
            y += y0
            yd += yd0
            ydd += ydd0
        return Batch(params=params, noise=noise, y=y, yd=yd, ydd=ydd, f=f, t=self.dmp.t,
                     epoch=self.epoch)

    def mean_trajectory(self) -> Batch:
        """The trajectory of the current mean mu_w, without noise (K = 1)."""
        return self.trajectories(self.mu_w[None])

    # ------------------------------------------------------------------ ask / tell
    def ask(self, feasible=None, *, max_redraws: int = 20, shrink_steps: int = 6) -> Batch:
        """Sample K parameter vectors and compute their trajectories.

        Asking again before :meth:`tell` returns the same pending batch (nothing is resampled, so
        a crashed executor can fetch its work again).

        Parameters
        ----------
        feasible : callable, optional
            ``feasible(batch) -> ndarray of bool, shape (m,)``: whether each rollout of a
            candidate batch of m rollouts could run (reachable, within the joint limits, ...).
            A refused sample is drawn again from the same N(mu_w, Sigma_w), up to
            ``max_redraws`` times (rejection sampling: the batch stays a sample of the search
            distribution restricted to what can run); one still refused is then pulled
            towards the mean, omega = mu_w + 0.5^j (omega - mu_w), j = 1 .. ``shrink_steps``,
            until accepted, and kept as it is if none is (whoever executes it still checks).
            Every redraw is counted in ``batch.redrawn``; the exploration noise of a rollout is
            kept.
        max_redraws, shrink_steps : int
            Bounds of the two stages above.

        Returns
        -------
        batch : Batch
            ``batch.y`` has shape (K, Nt, d).
        """
        if self._pending is not None:
            return self._pending
        params = self.search.ask()
        noise = None
        if self.noise_std > 0:
            K, nt, d = params.shape[0], self.dmp.n_steps, self.dmp.n_dims
            noise = self.rng.normal(0.0, self.noise_std, size=(K, nt, d))
        batch = self._trajectories(params, noise)
        if feasible is not None:
            batch = self._feasible_batch(batch, feasible, check_int(
                "max_redraws", max_redraws, minimum=0), check_int(
                "shrink_steps", shrink_steps, minimum=0))
            self.search.propose(batch.params)
        self._pending = batch
        return self._pending

    def _feasible_batch(self, batch: Batch, feasible, max_redraws: int,
                        shrink_steps: int) -> Batch:
        """Redraw (then shrink) the refused samples of ``batch``; see :meth:`ask`."""
        K = batch.size
        params, noise = batch.params.copy(), batch.noise

        def check(idx, cand):
            sub = self._trajectories(cand, noise[idx])
            ok = np.asarray(feasible(sub), dtype=bool).reshape(-1)
            if ok.shape != (idx.size,):
                raise ValueError(f"feasible: expected {idx.size} booleans, got shape {ok.shape}")
            return ok

        ok = np.asarray(feasible(batch), dtype=bool).reshape(-1)
        if ok.shape != (K,):
            raise ValueError(f"feasible: expected {K} booleans, got shape {ok.shape}")
        redrawn, bad = redraw_refused(params, np.flatnonzero(~ok), self.search.draw, check,
                                      max_redraws)
        mu = self.search.mu
        for j in range(1, shrink_steps + 1):
            if bad.size == 0:
                break
            cand = mu + 0.5**j * (params[bad] - mu)
            ok = check(bad, cand)
            params[bad[ok]] = cand[ok]
            bad = bad[~ok]
        out = self._trajectories(params, noise)
        return Batch(params=out.params, noise=out.noise, y=out.y, yd=out.yd, ydd=out.ydd,
                     f=out.f, t=out.t, epoch=out.epoch, redrawn=redrawn)

    def tell(self, rewards) -> dict:
        """Update the policy (and coordination matrices) from the rewards of the pending batch.

        Parameters
        ----------
        rewards : ndarray, shape (K,) or (K, Nt)
            Returns of the K rollouts, or per-timestep rewards (their sum is the return; they
            also give the timestep probabilities P_t^k of Eq. 9).

        Returns
        -------
        info : dict
            ``update``, ``reward_mean``, ``reward_std``, ``latent_dim``, ``eta``,
            ``rollouts_used``, ``omega_overlap``, ``omega_updates_truncated``, ``redrawn`` (the
            samples of this batch drawn again by the feasibility check of :meth:`ask`).
        """
        batch = self._pending
        if batch is None:
            raise ValueError("rewards: tell() called without a pending batch; call ask() first")
        K, nt = batch.size, self.dmp.n_steps
        R_in = as_array("rewards", rewards, ndim=(1, 2))
        if R_in.shape not in ((K,), (K, nt)):
            raise ValueError(
                f"rewards: expected shape (K,) = ({K},) or (K, Nt) = ({K}, {nt}), "
                f"got {R_in.shape}")
        per_step = R_in if R_in.ndim == 2 else None
        returns = R_in.sum(axis=1) if per_step is not None else R_in.copy()
        self.search.tell(returns, per_step, {"f": batch.f}, adapt=self._update)
        self.epoch += 1
        self.rollouts_used += K
        self._pending = None
        info = {"update": self.epoch, "reward_mean": float(returns.mean()),
                "reward_std": float(returns.std()), "latent_dim": self.latent_dim,
                "eta": self.last_eta, "rollouts_used": self.rollouts_used,
                "omega_overlap": (self.last_overlap if np.isfinite(self.last_overlap)
                                  else None),
                "omega_updates_truncated": self.omega_updates_truncated,
                "redrawn": int(batch.redrawn.sum()) if batch.redrawn is not None else 0}
        self.history.append(info)
        return info

    def _update(self, step: SearchStep):
        """One policy update after the search weighed the pool (the paper's loop, Algorithm 1).

        The search has weighed the pooled rollouts (REPS, Eq. 4); here the coordination family
        updates Omega from the reward-weighted excitations (Eq. 9 with the timestep
        probabilities P_t^k) and returns the map into the new coordinates (Eqs. 16-17), in which
        the search refits N(mu_w, Sigma_w) by weighted ML.
        """
        self.last_eta = step.eta
        upd = self.family.update(self.coordination, step, self.search.mu,
                                 self.search.covariance)
        self.coordination = upd.coordination
        self.last_overlap = upd.overlap
        self.omega_updates_truncated += int(upd.truncated)
        return Adaptation(remap=upd.remap, mu=upd.mu, Sigma=upd.Sigma)

    def latent_from_excitation(self, f) -> tuple[np.ndarray, np.ndarray]:
        """Latent parameters whose excitation best matches given excitations (least squares).

        Used to reuse rollouts recorded under another parameterisation (another method, Omega
        or r): the excitation f_t a rollout applied is method-independent.

        Parameters
        ----------
        f : ndarray, shape (K, Nt, d)

        Returns
        -------
        params : ndarray, shape (K, n)
        residual : ndarray, shape (K,)
            Relative residual ``|f - f(params)| / |f|`` of each fit (0: exactly representable).
        """
        nt, d = self.dmp.n_steps, self.dmp.n_dims
        f = as_array("f", f, shape=(None, nt, d), names=("K", "Nt", "d"))
        n = self.mu_w.size
        A = self.trajectories(np.eye(n)).f.reshape(n, nt * d).T  # (Nt d, n): f of unit samples
        F = f.reshape(f.shape[0], -1).T  # (Nt d, K)
        params = np.linalg.lstsq(A, F, rcond=None)[0].T
        res = np.linalg.norm(A @ params.T - F, axis=0) / np.maximum(np.linalg.norm(F, axis=0),
                                                                    1e-300)
        return params, res

    def observe(self, params, rewards) -> dict:
        """Update from rollouts that were not sampled by :meth:`ask` (off-policy reuse).

        Any pending batch is dropped; the rollouts ``params`` (K, n) with ``rewards`` (K,) or
        (K, Nt) are treated as if this policy had sampled them (no importance weighting: REPS
        then assumes they came from the current policy, see docs/bags.md).
        """
        params = as_array("params", params, shape=(None, self.mu_w.size), names=("K", "n"))
        self.search.propose(params)
        self._pending = self.trajectories(self.search.pending)
        return self.tell(rewards)

    # ------------------------------------------------------------------ persistence
    def save(self, path) -> Path:
        """Write the whole state to ``path`` (.npz of plain arrays + JSON header, no pickle).

        The write goes to a temporary file first and is renamed into place, so a crash during
        ``save`` never leaves a truncated checkpoint.
        """
        path = Path(path)
        st = self.search.get_state()
        header = {
            "format": _FORMAT,
            "config": self.config.to_dict(),
            "dmp": self.dmp.to_dict(),
            "rollouts": self.rollouts, "reuse": self.reuse, "noise_std": self.noise_std,
            "ridge": self.ridge, "sigma_f2": self.sigma_f2, "epoch": self.epoch,
            "rollouts_used": self.rollouts_used, "last_eta": self.last_eta,
            "last_overlap": self.last_overlap,
            "omega_updates_truncated": self.omega_updates_truncated,
            "history": self.history,
            "rng": st["rng_state"],
            "rng_name": st["rng_state"]["bit_generator"],
            "buffer": [{"has_R_t": b["R_t"] is not None} for b in st["buffer"]],
            "pending_epoch": None if self._pending is None else self._pending.epoch,
        }
        arrays = {"Omegas": self.Omegas, "mu_w": st["mu"], "F_co": self.F_co, "y0": self.y0,
                  "goal": self.goal}
        if st["Sigma_F"] is None:
            arrays["Sigma_w"] = st["Sigma"]
        else:  # Sigma_w = F^T F + c I (the form it is sampled from: a resume is exact)
            arrays["Sigma_F"] = st["Sigma_F"]
            header["Sigma_c"] = st["Sigma_c"]
        for i, b in enumerate(st["buffer"]):
            arrays[f"buf{i}_params"] = b["samples"]
            arrays[f"buf{i}_R"] = b["R"]
            arrays[f"buf{i}_f"] = b["extras"]["f"]
            if b["R_t"] is not None:
                arrays[f"buf{i}_R_t"] = b["R_t"]
        if self._pending is not None:
            arrays["pending_params"] = self._pending.params
            arrays["pending_noise"] = self._pending.noise
            if self._pending.redrawn is not None:
                arrays["pending_redrawn"] = self._pending.redrawn
        arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path) -> Learner:
        """Read a learner written by :meth:`save`, validating everything in it.

        Raises
        ------
        ValueError
            With the offending entry named, for a file that is not a learner checkpoint or whose
            header or arrays are malformed: wrong types (``"epoch": "2"``), shapes that do not
            fit the DMP and method, NaN/inf, a covariance that is not positive definite, an
            unknown random generator.
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                header = json.loads(bytes(z["header"]).decode())
                arrays = {k: z[k] for k in z.files if k != "header"}
        except (OSError, KeyError, ValueError, UnicodeDecodeError, EOFError) as exc:
            raise ValueError(f"path: {path} is not a readable {_FORMAT} file ({exc})") from None
        if not isinstance(header, dict) or header.get("format") not in _READS:
            got = header.get("format") if isinstance(header, dict) else type(header).__name__
            raise ValueError(f"path: expected a {_FORMAT} file, got {got!r}")
        try:
            return cls._from_checkpoint(header, arrays)
        except (KeyError, TypeError) as exc:
            raise ValueError(f"{path}: malformed checkpoint ({type(exc).__name__}: {exc})") \
                from None

    @classmethod
    def _from_checkpoint(cls, header: dict, arrays: dict) -> Learner:
        def integer(key, minimum=0):
            v = header[key]
            if isinstance(v, bool) or not isinstance(v, int):
                raise ValueError(f"header['{key}']: expected an integer, got {v!r}")
            return check_int(f"header['{key}']", v, minimum=minimum)

        def number(key, finite=True):
            v = header[key]
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ValueError(f"header['{key}']: expected a number, got {v!r}")
            if finite and not np.isfinite(v):
                raise ValueError(f"header['{key}']: expected a finite number, got {v!r}")
            return float(v)

        def array(key):
            if key not in arrays:
                raise ValueError(f"arrays: missing {key!r}")
            return arrays[key]

        if not isinstance(header["config"], dict) or not isinstance(header["dmp"], dict):
            raise ValueError("header: 'config' and 'dmp' must be objects")
        config = MethodConfig(**header["config"])
        dmp = DMP.from_dict(header["dmp"])
        if header.get("rng_name") != (header["rng"] or {}).get("bit_generator"):
            raise ValueError(f"header['rng_name']: {header.get('rng_name')!r} does not name the "
                             f"stored generator state")
        buffer_meta = header["buffer"]
        if not isinstance(buffer_meta, list) or not all(
                isinstance(m, dict) and isinstance(m.get("has_R_t"), bool) for m in buffer_meta):
            raise ValueError("header['buffer']: expected a list of {'has_R_t': bool}")
        if not isinstance(header["history"], list) or not all(
                isinstance(h, dict) for h in header["history"]):
            raise ValueError("header['history']: expected a list of objects")
        if "Sigma_F" in arrays:
            cov = {"Sigma_F": arrays["Sigma_F"], "Sigma_c": number("Sigma_c")}
        else:
            cov = {"Sigma": array("Sigma_w")}
        state = {
            **cov, "mu": array("mu_w"), "n_samples": integer("rollouts", 2),
            "rule": config.rule, "epsilon": config.epsilon, "h": config.pibb_h,
            "cov_rate": config.cov_rate, "reuse": integer("reuse"),
            "ridge": number("ridge"), "eta": number("last_eta", finite=False),
            "n_updates": integer("epoch"), "rng_state": header["rng"],
            "pending": arrays.get("pending_params"),
            "buffer": [{"samples": array(f"buf{i}_params"), "R": array(f"buf{i}_R"),
                        "R_t": array(f"buf{i}_R_t") if meta["has_R_t"] else None,
                        "extras": {"f": array(f"buf{i}_f")}}
                       for i, meta in enumerate(buffer_meta)],
        }
        search = EpisodicSearch.from_state(state)
        nt, d = dmp.n_steps, dmp.n_dims
        for i, b in enumerate(state["buffer"]):
            K = np.shape(b["samples"])[0]
            as_array(f"buf{i}_f", b["extras"]["f"], shape=(K, nt, d), names=("K", "Nt", "d"))
            if b["R_t"] is not None:
                as_array(f"buf{i}_R_t", b["R_t"], shape=(K, nt), names=("K", "Nt"))
        family = coordination_family(config, dmp)
        Omegas = as_array("Omegas", array("Omegas"), ndim=3)
        family.check(Omegas)
        learner = cls.__new__(cls)
        learner._setup(dmp, config, family, Omegas, array("F_co"), number("sigma_f2"), search,
                       array("y0"), array("goal"), number("noise_std"))
        learner.epoch = integer("epoch")
        learner.rollouts_used = integer("rollouts_used")
        learner.last_eta = number("last_eta", finite=False)
        learner.last_overlap = (number("last_overlap", finite=False)
                                if "last_overlap" in header else float("nan"))
        learner.omega_updates_truncated = (integer("omega_updates_truncated")
                                           if "omega_updates_truncated" in header else 0)
        learner.history = header["history"]
        pending_epoch = header["pending_epoch"]
        if pending_epoch is not None:
            if pending_epoch != learner.epoch or search.pending is None:
                raise ValueError(f"header['pending_epoch']: expected {learner.epoch} with "
                                 f"pending samples, got {pending_epoch!r}")
            batch = learner.trajectories(search.pending, array("pending_noise"))
            if "pending_redrawn" in arrays:
                redrawn = np.asarray(arrays["pending_redrawn"])
                if redrawn.shape != (batch.size,) or redrawn.dtype.kind not in "iu" or \
                        np.any(redrawn < 0):
                    raise ValueError(f"arrays['pending_redrawn']: expected {batch.size} "
                                     f"non-negative integers, got {redrawn!r}")
                batch = Batch(params=batch.params, noise=batch.noise, y=batch.y, yd=batch.yd,
                              ydd=batch.ydd, f=batch.f, t=batch.t, epoch=batch.epoch,
                              redrawn=redrawn.astype(int))
            learner._pending = batch
        elif search.pending is not None:
            raise ValueError("arrays: 'pending_params' without a header['pending_epoch']")
        return learner

    def __repr__(self) -> str:
        return (f"Learner({self.config.label}, d={self.dmp.n_dims}, r={self.latent_dim}, "
                f"K={self.rollouts}, reuse={self.reuse}, epoch={self.epoch})")
