"""Experiment 1 of the paper (Section IV-A): a 10-DoF planar arm learning to pass two via-points.

Set-up (paper, Section IV-A.1):

- d = 10 revolute joints in a plane, every link 1 m long;
- initial motion: a minimum-jerk trajectory of every joint from q_j(0) = 0 to q_j(1) = 2 pi / d in
  1 s, plus two Gaussian bumps per joint, A_a exp(-(t - c_a)^2 / d_a^2) with A_a ~ N(0, 1/(4d)),
  which gives the demonstrations the initial distribution is fitted to;
- reward Eq. 27, r_t = -sum_v delta(t = t_v) (x_t - x_v)^T C_x (x_t - x_v) - u_t^T C_u u_t, the
  via-point error of the end effector plus an acceleration penalty weighing the first joints most
  (they move the whole arm).

Choices the paper leaves open (documented here and in docs/benchmarks.md):

- 1/(4d) is read as the standard deviation of A_a (0.025 rad for d = 10). Read as a variance
  (standard deviation 0.16 rad) the bumps swamp the 0.63 rad motion and the demonstrations no
  longer look like one task;
- bumps centred at c = (0.3, 0.7) s with d_a = 0.1 s;
- via-points x_1 = (7.6, 4.5) m at t = 0.3 s and x_2 = (-2.0, 3.4) m at t = 0.6 s. The mean
  initial (minimum-jerk) motion passes (8.00, 5.21) and (-2.80, 2.92) at those instants: it misses
  them by 0.82 m and 0.93 m;
- C_x = c_x I_2 with c_x = 100 m^-2; C_u = c_u dt diag(w_j) with w_j = (d + 1 - j) / d (joint 1
  weighs 1, joint 10 weighs 0.1) and c_u = 0.025;
- N_t = 100 samples over 1 s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from drdmp_core._validation import as_array, check_int


def minimum_jerk(q0: np.ndarray, q1: np.ndarray, t: np.ndarray, duration: float) -> np.ndarray:
    """Minimum-jerk interpolation from ``q0`` to ``q1``.

    Parameters
    ----------
    q0, q1 : ndarray, shape (d,)
        Start and end positions.
    t : ndarray, shape (Nt,)
        Times in [0, duration].
    duration : float
        Motion duration.

    Returns
    -------
    q : ndarray, shape (Nt, d)
    """
    s = np.clip(np.asarray(t, dtype=float) / duration, 0.0, 1.0)
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5
    return q0[None, :] + blend[:, None] * (q1 - q0)[None, :]


def planar_forward_kinematics(q: np.ndarray, link_lengths: np.ndarray) -> np.ndarray:
    """End-effector position of a planar serial arm.

    Parameters
    ----------
    q : ndarray, shape (..., d)
        Joint angles (relative, radians).
    link_lengths : ndarray, shape (d,)
        Link lengths in metres.

    Returns
    -------
    x : ndarray, shape (..., 2)
    """
    cum = np.cumsum(q, axis=-1)
    return np.stack([(np.cos(cum) * link_lengths).sum(-1), (np.sin(cum) * link_lengths).sum(-1)],
                    axis=-1)


@dataclass(frozen=True)
class PlanarViaPointTask:
    """The planar via-point task with the paper's defaults (see the module docstring)."""

    n_dims: int = 10
    n_steps: int = 100
    duration: float = 1.0
    via_times: tuple[float, ...] = (0.3, 0.6)
    via_points: tuple[tuple[float, float], ...] = ((7.6, 4.5), (-2.0, 3.4))
    bump_centers: tuple[float, float] = (0.3, 0.7)
    bump_width: float = 0.1
    c_u: float = 0.025
    c_x: float = 100.0
    link_length: float = 1.0
    name: str = field(default="planar", init=False)

    def __post_init__(self) -> None:
        check_int("n_dims", self.n_dims, minimum=1)
        check_int("n_steps", self.n_steps, minimum=2)
        if len(self.via_times) != len(self.via_points):
            raise ValueError(
                f"via_points: expected {len(self.via_times)} points (one per via time), "
                f"got {len(self.via_points)}")

    @property
    def t(self) -> np.ndarray:
        """Sample times, shape (Nt,)."""
        return np.linspace(0.0, self.duration, self.n_steps)

    @property
    def links(self) -> np.ndarray:
        return np.full(self.n_dims, self.link_length)

    @property
    def via_indices(self) -> np.ndarray:
        """Timestep index of each via-point, shape (N_v,)."""
        return np.rint(np.asarray(self.via_times) / self.duration * (self.n_steps - 1)).astype(int)

    @property
    def accel_weights(self) -> np.ndarray:
        """w_j = (d + 1 - j) / d, shape (d,): the first joints' accelerations cost most."""
        d = self.n_dims
        return (d + 1 - np.arange(1, d + 1)) / d

    def nominal(self) -> np.ndarray:
        """The minimum-jerk motion without bumps, shape (Nt, d)."""
        d = self.n_dims
        return minimum_jerk(np.zeros(d), np.full(d, 2 * np.pi / d), self.t, self.duration)

    def demonstrations(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` demonstrations: the nominal motion plus two random Gaussian bumps per joint.

        Returns
        -------
        Y : ndarray, shape (n, Nt, d)
        """
        n = check_int("n", n, minimum=1)
        d, t = self.n_dims, self.t
        A = rng.normal(0.0, 1.0 / (4 * d), size=(n, 2, d))
        bumps = np.stack([np.exp(-((t - c) ** 2) / self.bump_width**2) for c in self.bump_centers])
        return self.nominal()[None] + np.einsum("nad,at->ntd", A, bumps)

    def rewards(self, y: np.ndarray, ydd: np.ndarray) -> np.ndarray:
        """Per-timestep rewards r_t of Eq. 27.

        Parameters
        ----------
        y, ydd : ndarray, shape (K, Nt, d)
            Joint positions and accelerations of K rollouts.

        Returns
        -------
        r : ndarray, shape (K, Nt)
            Negative costs; their sum over t is the return R.
        """
        shape = (None, self.n_steps, self.n_dims)
        names = ("K", "Nt", "d")
        y = as_array("y", y, shape=shape, names=names)
        ydd = as_array("ydd", ydd, shape=shape, names=names)
        dt = self.duration / (self.n_steps - 1)
        r = -self.c_u * dt * np.einsum("ktd,d->kt", ydd**2, self.accel_weights)
        for idx, xv in zip(self.via_indices, self.via_points, strict=True):
            x = planar_forward_kinematics(y[:, idx], self.links)
            r[:, idx] -= self.c_x * ((x - np.asarray(xv)) ** 2).sum(-1)
        return r

    def end_effector(self, y: np.ndarray) -> np.ndarray:
        """End-effector path, shape (K, Nt, 2), of joint trajectories y (K, Nt, d)."""
        return planar_forward_kinematics(as_array("y", y, ndim=(2, 3)), self.links)
