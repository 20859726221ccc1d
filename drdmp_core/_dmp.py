r"""Discrete Dynamic Movement Primitives (paper Eqs. 1-2), batched and affine in the weights.

Formulation
-----------
Transformation system (paper Eq. 1), per degree of freedom, in the paper's time-scaled form

.. math::

    \ddot y / \tau^2 = \alpha_z (\beta_z (g - y) - \dot y / \tau) + f(x),
    \qquad f(x) = \Psi^T \omega,\ \Psi = I_d \otimes \mathbf g(x),

with normalised basis functions (paper Eq. 2)

.. math::

    g_i(x) = \frac{\phi_i(x)}{\sum_j \phi_j(x)}\, x, \qquad
    \phi_i(x) = \exp(-\tfrac12 (x - c_i)^2 / d_i).

**Time constant.** ``tau`` is the paper's :math:`\tau`, which multiplies every time derivative, so
it is the *inverse* of the movement duration: ``tau = 1 / duration``. Writing :math:`T` for the
duration (movement_primitives' ``execution_time``) Eq. 1 is
:math:`\ddot y = (\alpha_z(\beta_z(g - y) - T\dot y) + f) / T^2`, i.e. exactly the form used by
movement_primitives (dfki-ric) with ``alpha_y = alpha_z`` and ``beta_y = beta_z``; the same weights
therefore produce the same forcing term and the same trajectory in both.

**Canonical system.** The phase obeys :math:`\dot x = -\alpha_x \tau x` (equivalently
:math:`T \dot x = -\alpha_x x`), solved in closed form: :math:`x(t) = \exp(-\alpha_x t / T)`,
:math:`x(0) = 1`. The paper prints :math:`\dot x = -\alpha_x x / \tau`; that is the same equation
written with :math:`\tau` as a duration (the usual ``execution_time`` form). We use the reading for
which Eqs. 1 and the phase scale together with the duration. The default
``alpha_x = ln(100)`` makes :math:`x(T) = 0.01` (movement_primitives' choice).

**Basis.** By default (as in movement_primitives) the ``N_f`` centres are the phase at ``N_f``
equally spaced times from 0 to ``T`` (``c_i = exp(-alpha_x i / (N_f - 1))``) and each Gaussian
has value 0.8 at the next centre: in movement_primitives' notation
``phi_i = exp(-h_i (x - c_i)^2)`` with ``h_i = -ln(0.8) / (c_{i+1} - c_i)^2`` (the last one
copies its neighbour). We store the paper's widths ``d_i = 1 / (2 h_i)``. A scalar ``widths``
multiplies these default ``d_i``; an array gives them explicitly.

**Integration.** Semi-implicit (symplectic) Euler on the grid ``t_n = n dt``, ``dt = T / (Nt - 1)``,
``n = 0 .. Nt-1``, with the forcing term sampled at the *end* of each step (as
movement_primitives' Euler integrator does)::

    y[0] = y0,  yd[0] = yd0,  ydd[0] = tau^2 (alpha_z (beta_z (g - y0) - yd0 / tau) + f[0])
    for n >= 1:
        ydd[n] = tau^2 (alpha_z (beta_z (g - y[n-1]) - yd[n-1] / tau) + f[n]),  f[n] = f(x(t_n))
        yd[n]  = yd[n-1] + dt * ydd[n]
        y[n]   = y[n-1]  + dt * yd[n]

``f[0]`` only enters ``ydd[0]`` (the acceleration at the initial state). The scheme is stable
only on a fine enough grid (with ``beta_z = alpha_z / 4``: ``alpha_z * tau * dt < 4 (sqrt(2) - 1)
~ 1.66``; the defaults with ``Nt = 1000`` give 0.025); no check is made.
The recursion is a linear time-invariant system in the goal-relative state ``(y - g, yd)``
driven by ``f``, so

.. math::

    y = y_{free}(y_0, \dot y_0, g) + L f,

with ``L`` lower-triangular Toeplitz (the same for every degree of freedom). :meth:`DMP.rollout`
precomputes, once, the responses ``L g(x)`` of the ``N_f`` basis columns and the free responses to
a unit initial offset and a unit initial velocity; a rollout is then one small matrix product.
Arbitrary forcing sequences are propagated with :func:`scipy.signal.lfilter` (second-order IIR
along time), never with a dense ``Nt x Nt`` product.

**Learning from demonstration.** :meth:`DMP.forcing_from_demo` isolates ``f`` from Eq. 1 with the
finite differences that *invert the integrator exactly*: ``yd[n] = (y[n] - y[n-1]) / dt``,
``ydd[n] = (yd[n] - yd[n-1]) / dt`` (the demonstration starts at rest, ``yd[0] = ydd[0] = 0``),
``g = y[Nt-1]``, and ``f[n]`` solved from the update above. Feeding this ``f`` back through the
integrator from ``y[0]`` at rest reproduces the demonstration to round-off; the weights are its
least-squares projection on the basis (optionally ridge-regularised).

**Time alignment of demonstrations.** An array ``Y`` must already have ``Nt`` samples. A *list*
of demonstrations may have different lengths: demonstration ``i`` with ``N_i`` samples is taken
as uniformly sampled over its own duration, mapped to normalised time ``s = k / (N_i - 1)``
(first sample at ``t = 0``, last sample at ``t = duration``) and resampled at the DMP's ``Nt``
times with a cubic spline (linear for two samples).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import lfilter

from drdmp_core._validation import as_array, check_int, check_positive

__all__ = [
    "DMP",
    "Trajectory",
    "basis_functions",
    "canonical_phase",
    "default_basis",
    "resample_demo",
]

_DEFAULT_OVERLAP = 0.8


@dataclass(frozen=True)
class Trajectory:
    """Result of :meth:`DMP.rollout` for ``K`` parameter samples.

    Attributes
    ----------
    y : ndarray, shape (K, Nt, d)
        Positions.
    yd : ndarray, shape (K, Nt, d)
        Velocities.
    ydd : ndarray, shape (K, Nt, d)
        Accelerations (the DMP's acceleration commands, Eq. 1).
    f : ndarray, shape (K, Nt, d)
        Forcing term ``f(x_t) = Psi_t^T omega`` at every sample.
    t : ndarray, shape (Nt,)
        Sample times, from 0 to the duration inclusive.
    """

    y: np.ndarray
    yd: np.ndarray
    ydd: np.ndarray
    f: np.ndarray
    t: np.ndarray


# ------------------------------------------------------------------------------------------------
# numerical kernels
# ------------------------------------------------------------------------------------------------


def canonical_phase(t: np.ndarray, alpha_x: float, duration: float) -> np.ndarray:
    """Phase of the canonical system, ``x' = -alpha_x * tau * x`` with ``x(0) = 1``.

    Parameters
    ----------
    t : ndarray, shape (Nt,)
        Times.
    alpha_x : float
        Decay constant of the canonical system.
    duration : float
        Movement duration ``T = 1 / tau``.

    Returns
    -------
    x : ndarray, shape (Nt,)
        ``exp(-alpha_x t / duration)``.
    """
    return np.exp(-alpha_x * np.asarray(t, dtype=float) / duration)


def default_basis(n_basis: int, alpha_x: float) -> tuple[np.ndarray, np.ndarray]:
    """Default centres ``c_i`` and paper widths ``d_i`` of the Gaussians of Eq. 2.

    Centres are the phase at ``n_basis`` equally spaced normalised times in [0, 1]; each Gaussian
    has value 0.8 at the following centre (the last copies the width of the one before).

    Parameters
    ----------
    n_basis : int
        Number of basis functions ``N_f``.
    alpha_x : float
        Decay constant of the canonical system.

    Returns
    -------
    centers : ndarray, shape (N_f,)
        Centres in phase space, decreasing from 1 to ``exp(-alpha_x)``.
    widths : ndarray, shape (N_f,)
        Widths ``d_i`` of ``phi_i(x) = exp(-0.5 (x - c_i)^2 / d_i)``.
    """
    if n_basis == 1:
        return np.ones(1), np.ones(1)
    centers = np.exp(-alpha_x * np.linspace(0.0, 1.0, n_basis))
    h = -np.log(_DEFAULT_OVERLAP) / np.diff(centers) ** 2
    h = np.append(h, h[-1])
    return centers, 0.5 / h


def basis_functions(x: np.ndarray, centers: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """Normalised, phase-weighted Gaussian basis of Eq. 2: ``g_i(x) = phi_i(x) / sum_j phi_j(x) x``.

    Parameters
    ----------
    x : ndarray, shape (Nt,)
        Phase values.
    centers : ndarray, shape (N_f,)
        Centres ``c_i``.
    widths : ndarray, shape (N_f,)
        Widths ``d_i`` (variances) of ``phi_i(x) = exp(-0.5 (x - c_i)^2 / d_i)``.

    Returns
    -------
    G : ndarray, shape (Nt, N_f)
        ``G[t, i] = g_i(x_t)``; every row sums to ``x_t``.
    """
    x = np.asarray(x, dtype=float)
    logphi = -0.5 * (x[:, None] - centers[None, :]) ** 2 / widths[None, :]
    logphi -= logphi.max(axis=1, keepdims=True)  # the normalisation cancels this shift
    phi = np.exp(logphi)
    return phi / phi.sum(axis=1, keepdims=True) * x[:, None]


def _filter_coefficients(dt: float, tau: float, alpha_z: float, beta_z: float):
    """Transfer functions of the integrator from ``u = tau^2 f`` to ``(y - g, yd, ydd)``.

    With zero initial state the update of the module docstring gives, for ``n >= 1``,
    ``e[n] = (2 - k dt^2 - c dt) e[n-1] - (1 - c dt) e[n-2] + dt^2 u[n]`` with
    ``k = tau^2 alpha_z beta_z``, ``c = tau alpha_z``, ``e = y - g``; ``yd = (e[n] - e[n-1]) / dt``
    and ``ydd = (yd[n] - yd[n-1]) / dt`` share its denominator.

    Returns
    -------
    den : ndarray, shape (3,)
        Common denominator in powers of ``z^-1``.
    num_y, num_yd, num_ydd : ndarray
        Numerators for position, velocity and acceleration.
    dt : float
        The step (the velocity and acceleration numerators are differences divided by it).
    """
    k = tau**2 * alpha_z * beta_z
    c = tau * alpha_z
    den = np.array([1.0, -(2.0 - k * dt**2 - c * dt), 1.0 - c * dt])
    num_y = np.array([dt**2])
    num_yd = np.array([dt, -dt])
    num_ydd = np.array([1.0, -2.0, 1.0])
    return den, num_y, num_yd, num_ydd, dt


def _forced_response(U: np.ndarray, coeffs, axis: int) -> tuple[np.ndarray, ...]:
    """Response ``(y, yd, ydd)`` to inputs ``U = tau^2 f`` along ``axis`` from zero state and goal.

    Parameters
    ----------
    U : ndarray, shape (..., Nt, ...)
        Scaled forcing ``tau^2 f``; time runs along ``axis``. Overwritten (the callers pass
        a temporary): its first step is set to 0 before filtering.
    coeffs : tuple
        Output of :func:`_filter_coefficients`.
    axis : int
        Time axis.

    Returns
    -------
    y, yd, ydd : ndarray, same shape as ``U``
    """
    den, num_y, _, _, dt = coeffs
    first, later, earlier = ([slice(None)] * U.ndim for _ in range(3))
    first[axis], later[axis], earlier[axis] = 0, slice(1, None), slice(None, -1)
    first, later, earlier = tuple(first), tuple(later), tuple(earlier)
    u0 = U[first].copy()
    U[first] = 0.0  # u[0] acts on ydd[0] only, not on the state
    # one filter for e = y - g; yd and ydd are its backward differences (the numerators
    # num_yd, num_ydd of _filter_coefficients), with e[-1] = e[0] = 0 and yd[0] = 0
    y = lfilter(num_y, den, U, axis=axis)
    return y, *_backward_differences(y, dt, first, later, earlier, u0)


def _backward_differences(y, dt, first, later, earlier, u0):
    """yd = diff(y, prepend=0) / dt and ydd = diff(yd, prepend=0) / dt with ydd[0] = u0.

    The same operations as ``np.diff(..., prepend=0.0) / dt`` (bit for bit), written into
    preallocated arrays instead of concatenating a padded copy first.

    Parameters
    ----------
    y : ndarray, shape (..., Nt, ...)
        Positions, time along the axis that ``first``, ``later`` and ``earlier`` index.
    dt : float
    first, later, earlier : tuple of slices
        Index the first step, steps 1..Nt-1 and steps 0..Nt-2 along the time axis.
    u0 : ndarray, shape of ``y[first]``
        The scaled forcing of the first step, which is ydd[0].

    Returns
    -------
    yd, ydd : ndarray, shape of ``y``
    """
    yd = np.empty_like(y)
    yd[first] = y[first]
    np.subtract(y[later], y[earlier], out=yd[later])
    yd /= dt
    ydd = np.empty_like(yd)
    ydd[first] = u0
    np.subtract(yd[later], yd[earlier], out=ydd[later])
    ydd[later] /= dt
    return yd, ydd


def _free_coefficients(n_steps: int, dt: float, tau: float, alpha_z: float, beta_z: float):
    """Free response of ``(y - g, yd, ydd)`` to unit initial offset and unit initial velocity.

    Returns
    -------
    R : ndarray, shape (3, Nt, 2)
        ``R[q, n, j]``: quantity ``q`` (0: ``y - g``, 1: ``yd``, 2: ``ydd``) at step ``n`` for the
        initial state ``(y0 - g, yd0) = e_j``.
    """
    k = tau**2 * alpha_z * beta_z
    c = tau * alpha_z
    # state s = (e, yd); ydd[n] = -k e[n-1] - c yd[n-1]
    acc = np.array([-k, -c])
    A = np.array([[1.0 - k * dt**2, dt * (1.0 - c * dt)], [-k * dt, 1.0 - c * dt]])
    R = np.empty((3, n_steps, 2))
    S = np.eye(2)
    R[0, 0], R[1, 0], R[2, 0] = S[0], S[1], acc @ S
    for n in range(1, n_steps):  # once per DMP (cached); a 2x2 product per step
        R[2, n] = acc @ S
        S = A @ S
        R[0, n], R[1, n] = S[0], S[1]
    return R


def resample_demo(Y: np.ndarray, n_steps: int) -> np.ndarray:
    """Resample one demonstration to ``n_steps`` samples in normalised time.

    Sample ``k`` of ``N`` is placed at normalised time ``k / (N - 1)``; the result is the cubic
    spline (not-a-knot; linear for two samples) through them at ``n_steps`` equally spaced
    normalised times in [0, 1]. The first and last samples (start and goal) are kept exactly; a
    demonstration that already has ``n_steps`` samples is returned unchanged.

    Parameters
    ----------
    Y : ndarray, shape (N, d)
        Demonstration with ``N >= 2`` samples.
    n_steps : int
        Number of output samples ``Nt``.

    Returns
    -------
    Yr : ndarray, shape (Nt, d)
    """
    Y = as_array("Y", Y, shape=(None, None), names=("N", "d"))
    n_steps = check_int("n_steps", n_steps, minimum=2)
    if Y.shape[0] < 2:
        raise ValueError(f"Y: expected at least 2 samples, got shape {Y.shape}")
    if Y.shape[0] == n_steps:
        return Y.copy()
    s = np.linspace(0.0, 1.0, Y.shape[0])
    sn = np.linspace(0.0, 1.0, n_steps)
    if Y.shape[0] == 2:
        out = Y[0] + sn[:, None] * (Y[1] - Y[0])
    else:
        out = CubicSpline(s, Y, axis=0)(sn)
    out[0], out[-1] = Y[0], Y[-1]  # start and goal are kept exactly
    return out


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


# ------------------------------------------------------------------------------------------------
# the DMP
# ------------------------------------------------------------------------------------------------


class DMP:
    r"""Discrete DMP of paper Eqs. 1-2 for ``d`` degrees of freedom, batched over rollouts.

    See the module docstring for the exact formulation, conventions and integration scheme.

    Parameters
    ----------
    n_dims : int
        Number of degrees of freedom ``d`` (>= 1).
    n_basis : int
        Number of Gaussian basis functions per degree of freedom ``N_f`` (>= 1).
    n_steps : int
        Number of time samples ``Nt`` (>= 2), from 0 to ``duration`` inclusive.
    duration : float, optional
        Movement duration ``T`` (> 0); default 1. Ignored if ``tau`` is given.
    alpha_z : float, optional
        Damping gain ``alpha_z`` of Eq. 1 (> 0); default 25.
    beta_z : float, optional
        Stiffness ratio ``beta_z`` of Eq. 1 (> 0); default ``alpha_z / 4`` (critical damping).
    alpha_x : float, optional
        Decay of the canonical system (> 0); default ``ln(100)`` so that ``x(duration) = 0.01``.
    widths : None, float or array_like of shape (N_f,), optional
        Widths ``d_i`` of Eq. 2. ``None``: the default (overlap 0.8 between neighbours); a float:
        a factor on the default widths; an array: the widths themselves (all > 0).
    centers : array_like of shape (N_f,), optional
        Centres ``c_i`` in phase space; default: phase at equally spaced times.
    tau : float, optional
        The paper's time constant (> 0), ``tau = 1 / duration``; overrides ``duration``.

    Attributes
    ----------
    t : ndarray, shape (Nt,)
        Sample times ``0, dt, ..., duration``.
    dt : float
        Time step ``duration / (Nt - 1)``.
    tau : float
        The paper's ``tau = 1 / duration``.
    x : ndarray, shape (Nt,)
        Phase ``x(t) = exp(-alpha_x t / duration)``.
    basis : ndarray, shape (Nt, N_f)
        ``g_i(x_t)`` of Eq. 2.
    centers, widths : ndarray, shape (N_f,)
        ``c_i`` and ``d_i`` of Eq. 2.
    """

    def __init__(
        self,
        n_dims: int,
        n_basis: int,
        n_steps: int,
        duration: float = 1.0,
        alpha_z: float = 25.0,
        beta_z: float | None = None,
        alpha_x: float | None = None,
        widths=None,
        centers=None,
        *,
        tau: float | None = None,
    ) -> None:
        self.n_dims = check_int("n_dims", n_dims, minimum=1)
        self.n_basis = check_int("n_basis", n_basis, minimum=1)
        self.n_steps = check_int("n_steps", n_steps, minimum=2)
        if tau is not None:
            self.tau = check_positive("tau", tau)
            self.duration = 1.0 / self.tau
        else:
            self.duration = check_positive("duration", duration)
            self.tau = 1.0 / self.duration
        self.alpha_z = check_positive("alpha_z", alpha_z)
        self.beta_z = self.alpha_z / 4.0 if beta_z is None else check_positive("beta_z", beta_z)
        self.alpha_x = (
            float(np.log(100.0)) if alpha_x is None else check_positive("alpha_x", alpha_x)
        )
        self.dt = self.duration / (self.n_steps - 1)

        c0, w0 = default_basis(self.n_basis, self.alpha_x)
        if centers is not None:
            c0 = as_array("centers", centers, shape=(self.n_basis,), names=("N_f",)).copy()
        if widths is None:
            w = w0
        elif np.ndim(widths) == 0:
            w = w0 * check_positive("widths", widths)
        else:
            w = as_array("widths", widths, shape=(self.n_basis,), names=("N_f",)).copy()
            if np.any(w <= 0):
                raise ValueError(f"widths: expected all entries > 0, got min {w.min()!r}")
        self.centers = _readonly(np.asarray(c0, dtype=float))
        self.widths = _readonly(np.asarray(w, dtype=float))
        self.t = _readonly(np.linspace(0.0, self.duration, self.n_steps))
        self.x = _readonly(canonical_phase(self.t, self.alpha_x, self.duration))
        self.basis = _readonly(basis_functions(self.x, self.centers, self.widths))

    def __repr__(self) -> str:
        return (
            f"DMP(n_dims={self.n_dims}, n_basis={self.n_basis}, n_steps={self.n_steps}, "
            f"duration={self.duration!r}, alpha_z={self.alpha_z!r}, beta_z={self.beta_z!r}, "
            f"alpha_x={self.alpha_x!r})"
        )

    def to_dict(self) -> dict:
        """Plain-data description (JSON-serialisable; floats round-trip exactly)."""
        return {
            "n_dims": self.n_dims, "n_basis": self.n_basis, "n_steps": self.n_steps,
            "duration": self.duration, "alpha_z": self.alpha_z, "beta_z": self.beta_z,
            "alpha_x": self.alpha_x, "widths": self.widths.tolist(),
            "centers": self.centers.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> DMP:
        """Inverse of :meth:`to_dict`."""
        return cls(**d)

    # -------------------------------------------------------------------- cached linear maps ---
    @cached_property
    def _coeffs(self):
        return _filter_coefficients(self.dt, self.tau, self.alpha_z, self.beta_z)

    @cached_property
    def _free(self) -> np.ndarray:
        """(3, Nt, 2): free responses to unit initial offset / velocity."""
        R = _free_coefficients(self.n_steps, self.dt, self.tau, self.alpha_z, self.beta_z)
        return _readonly(R)

    @cached_property
    def _basis_resp(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return tuple(_readonly(r) for r in self.basis_response(self.basis))

    @cached_property
    def _rollout_matrix(self) -> np.ndarray:
        """(4 Nt, N_f + 3): rows map [omega_j, y0_j - g_j, yd0_j, g_j] to (y, yd, ydd, f)_j."""
        return _readonly(self.response_matrix(self.basis, self._basis_resp))

    def response_matrix(self, B, responses=None) -> np.ndarray:
        """The affine map of Eq. 1 from forcing coefficients and boundary values to a trajectory.

        For a forcing term f = B c (one DoF), the rollout is [y; yd; ydd; f] = T [c; y0 - g;
        yd0; g], every quantity stacked over the Nt timesteps: one matrix product integrates
        any number of DoF and samples at once (the columns of the right-hand side).

        Parameters
        ----------
        B : ndarray, shape (Nt, m)
            Forcing columns (e.g. the basis g_i(x_t), or phi_s(x_t) g_i(x_t) for MCMU).
        responses : tuple of three ndarray, shape (Nt, m), optional
            :meth:`basis_response` of ``B``, if already computed.

        Returns
        -------
        T : ndarray, shape (4 Nt, m + 3)
        """
        B = as_array("B", B, shape=(self.n_steps, None), names=("Nt", "m"))
        Nt, m = B.shape
        Ry, Ryd, Rydd = self.basis_response(B) if responses is None else responses
        T = np.zeros((4, Nt, m + 3))
        for q, R in enumerate((Ry, Ryd, Rydd, B)):
            T[q, :, :m] = R
        T[:3, :, m : m + 2] = self._free
        T[0, :, m + 2] = 1.0  # y = g + ...
        return T.reshape(4 * Nt, m + 3)

    @cached_property
    def _projector(self) -> np.ndarray:
        """(N_f, Nt): least-squares projector ``pinv(G)`` of forcing samples onto weights."""
        return _readonly(np.linalg.pinv(self.basis))

    # ------------------------------------------------------------------------ validation -------
    def _demos(self, Y) -> tuple[np.ndarray, bool]:
        """Return demos as (N, Nt, d) and whether the input was a single (Nt, d) array."""
        d, Nt = self.n_dims, self.n_steps
        if isinstance(Y, Sequence) and not isinstance(Y, str) and len(Y) > 0:
            if all(np.ndim(y) == 2 for y in Y):
                out = np.empty((len(Y), Nt, d))
                for i, y in enumerate(Y):
                    yi = as_array(f"Y[{i}]", y, shape=(None, d), names=("N_i", "d"))
                    if yi.shape[0] < 2:
                        raise ValueError(f"Y[{i}]: expected at least 2 samples, got {yi.shape}")
                    out[i] = resample_demo(yi, Nt)
                return out, False
        a = as_array("Y", Y, ndim=(2, 3))
        if a.ndim == 2:
            as_array("Y", a, shape=(Nt, d), names=("Nt", "d"))
            return a[None], True
        as_array("Y", a, shape=(None, Nt, d), names=("N", "Nt", "d"))
        if a.shape[0] < 1:
            raise ValueError("Y: expected at least one demonstration, got shape (0, ...)")
        return a, False

    def _weights(self, W) -> np.ndarray:
        d, Nf = self.n_dims, self.n_basis
        a = as_array("W", W, ndim=(2, 3))
        if a.shape[-2:] != (d, Nf) or (a.ndim == 3 and a.shape[0] < 1):
            raise ValueError(
                f"W: expected shape (d, Nf) = ({d}, {Nf}) or (K, d, Nf) = (?, {d}, {Nf}), "
                f"got {tuple(a.shape)}"
            )
        return a if a.ndim == 3 else a[None]

    def _points(self, name: str, v, K: int | None) -> np.ndarray:
        d = self.n_dims
        a = as_array(name, v, ndim=(1, 2))
        if a.shape[-1] != d or (a.ndim == 2 and K is not None and a.shape[0] not in (1, K)):
            k = "K" if K is None else str(K)
            raise ValueError(
                f"{name}: expected shape (d,) = ({d},) or (K, d) = ({k}, {d}), got {tuple(a.shape)}"
            )
        return a if a.ndim == 2 else a[None]

    def _batch(self, K0: int, **arrays) -> tuple[int, dict[str, np.ndarray]]:
        """Validate ``(d,)``/``(K, d)`` arrays and broadcast them (and ``K0``) to a common K."""
        K = K0
        out = {}
        for name, v in arrays.items():
            if v is None:
                continue
            a = self._points(name, v, None)
            if a.shape[0] != 1 and K != 1 and a.shape[0] != K:
                raise ValueError(
                    f"{name}: expected shape (d,) = ({self.n_dims},) or (K, d) = ({K}, "
                    f"{self.n_dims}) to match the other arguments, got {tuple(a.shape)}"
                )
            K = max(K, a.shape[0])
            out[name] = a
        return K, {n: np.broadcast_to(a, (K, self.n_dims)) for n, a in out.items()}

    # --------------------------------------------------------------------------- learning ------
    def forcing_from_demo(self, Y) -> np.ndarray:
        r"""Isolate the excitation ``f`` of Eq. 1 from demonstrations (``f_de`` of Eq. 7).

        Uses the finite differences that invert the integrator exactly (module docstring):
        ``f[n] = ydd[n] / tau^2 - alpha_z (beta_z (g - y[n-1]) - yd[n-1] / tau)`` with backward
        differences, rest at ``t = 0`` and ``g = y[Nt-1]``.

        Parameters
        ----------
        Y : ndarray, shape (Nt, d) or (N, Nt, d), or list of ndarray of shape (N_i, d)
            Demonstrated positions (a list is resampled to ``Nt``, see module docstring).

        Returns
        -------
        F : ndarray, shape (Nt, d) or (N, Nt, d)
            Forcing term samples ``f_de(x_t)``; 2-D for a single ``(Nt, d)`` array.
        """
        Yn, single = self._demos(Y)
        F = self._forcing(Yn)
        return F[0] if single else F

    def _forcing(self, Yn: np.ndarray) -> np.ndarray:
        dt, tau, az, bz = self.dt, self.tau, self.alpha_z, self.beta_z
        V = np.zeros_like(Yn)
        V[:, 1:] = np.diff(Yn, axis=1) / dt
        A = np.zeros_like(Yn)
        A[:, 1:] = np.diff(V, axis=1) / dt
        g = Yn[:, -1:, :]
        Yprev = np.concatenate([Yn[:, :1], Yn[:, :-1]], axis=1)
        Vprev = np.concatenate([V[:, :1], V[:, :-1]], axis=1)  # V[0] = 0: rest before t = 0
        return A / tau**2 - az * (bz * (g - Yprev) - Vprev / tau)

    def fit(self, Y, reg: float = 0.0) -> np.ndarray:
        r"""Least-squares DMP weights of demonstrations (paper Sec. II-A).

        For every degree of freedom ``j``, ``omega_j = argmin ||G omega_j - f_de^(j)||^2 +
        reg ||omega_j||^2`` with ``G = basis`` (Nt, N_f) and ``f_de`` from
        :meth:`forcing_from_demo`.

        Parameters
        ----------
        Y : ndarray, shape (Nt, d) or (N, Nt, d), or list of ndarray of shape (N_i, d)
            Demonstrations (a list is resampled to ``Nt``, see module docstring).
        reg : float, optional
            Ridge coefficient (>= 0); default 0 (plain least squares via the pseudo-inverse).

        Returns
        -------
        W : ndarray, shape (d, N_f) or (N, d, N_f)
            Weights; row ``j`` is ``omega_j``. 2-D for a single ``(Nt, d)`` array.
        """
        reg = check_positive("reg", reg, allow_zero=True)
        Yn, single = self._demos(Y)
        F = self._forcing(Yn)  # (N, Nt, d)
        if reg == 0.0:
            P = self._projector
        else:
            G = self.basis
            P = np.linalg.solve(G.T @ G + reg * np.eye(self.n_basis), G.T)
        W = np.einsum("ft,ntd->ndf", P, F)
        return W[0] if single else W

    def fit_distribution(self, Y, Sigma_w=None, reg: float = 1e-6):
        r"""Gaussian ``omega ~ N(mu_w, Sigma_w)`` over the flattened weights (paper Sec. II-B).

        ``omega = [omega_1; ...; omega_d]`` is the row-major flatten of ``W`` (d, N_f).

        Parameters
        ----------
        Y : ndarray, shape (Nt, d) or (N, Nt, d), or list of ndarray of shape (N_i, d)
            Demonstrations.
        Sigma_w : None, float, array_like of shape (d N_f,) or (d N_f, d N_f), optional
            Covariance to use (a float is ``Sigma_w * I``, a vector a diagonal). Required for a
            single demonstration; with several it replaces the sample covariance.
        reg : float, optional
            Added to the diagonal of the sample covariance (>= 0), default 1e-6, so that it is
            positive definite with fewer demonstrations than ``d N_f``.

        Returns
        -------
        mu_w : ndarray, shape (d N_f,)
            Mean of the per-demonstration weights.
        Sigma_w : ndarray, shape (d N_f, d N_f)
            Maximum-likelihood covariance (divided by N) of the weights plus ``reg * I``, or the
            given ``Sigma_w``.

        Raises
        ------
        ValueError
            For a single demonstration without ``Sigma_w``, or malformed arguments.
        """
        reg = check_positive("reg", reg, allow_zero=True)
        W = self.fit(Y)
        Wn = W.reshape(-1, self.n_dims * self.n_basis)  # (N, d Nf), row-major = paper order
        n = Wn.shape[1]
        mu_w = Wn.mean(axis=0)
        if Sigma_w is not None:
            if np.ndim(Sigma_w) == 0:
                return mu_w, check_positive("Sigma_w", Sigma_w) * np.eye(n)
            S = as_array("Sigma_w", Sigma_w, ndim=(1, 2))
            if S.ndim == 1:
                S = as_array("Sigma_w", S, shape=(n,), names=("d*N_f",))
                if np.any(S < 0):
                    raise ValueError("Sigma_w: expected a non-negative diagonal")
                return mu_w, np.diag(S)
            S = as_array("Sigma_w", S, shape=(n, n), names=("d*N_f", "d*N_f"))
            if not np.allclose(S, S.T, rtol=1e-10, atol=1e-12 * np.abs(S).max()):
                raise ValueError("Sigma_w: expected a symmetric matrix")
            return mu_w, S.copy()
        if Wn.shape[0] < 2:
            raise ValueError(
                "Sigma_w: required for a single demonstration (the paper's user-provided initial "
                "covariance), got None"
            )
        D = Wn - mu_w
        return mu_w, D.T @ D / Wn.shape[0] + reg * np.eye(n)

    # -------------------------------------------------------------------------- responses ------
    def basis_response(self, B) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Trajectories produced by each forcing column of ``B`` from zero state and zero goal.

        Parameters
        ----------
        B : ndarray, shape (Nt, m)
            Column ``j`` is a forcing sequence ``f(x_t)`` (e.g. a basis ``phi_s(t) g_i(x_t)``).

        Returns
        -------
        Ry, Ryd, Rydd : ndarray, shape (Nt, m)
            Positions, velocities and accelerations: ``y = y_free + Ry @ c`` for ``f = B @ c``.
        """
        B = as_array("B", B, shape=(self.n_steps, None), names=("Nt", "m"))
        return _forced_response(self.tau**2 * B, self._coeffs, axis=0)

    def forcing_response(self, F) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Trajectories produced by forcing sequences ``F`` from zero state and zero goal.

        Parameters
        ----------
        F : ndarray, shape (K, Nt, d) or (Nt, d)
            Forcing term samples (e.g. exploration noise on the acceleration commands).

        Returns
        -------
        y, yd, ydd : ndarray, shape (K, Nt, d)
            ``K = 1`` for a 2-D ``F``.
        """
        Nt, d = self.n_steps, self.n_dims
        F = as_array("F", F, ndim=(2, 3))
        if F.ndim == 2:
            F = as_array("F", F, shape=(Nt, d), names=("Nt", "d"))[None]
        else:
            as_array("F", F, shape=(None, Nt, d), names=("K", "Nt", "d"))
        return self._forcing_response_unchecked(F)

    def _forcing_response_unchecked(self, F: np.ndarray) -> tuple[np.ndarray, ...]:
        """:meth:`forcing_response` of a finite (K, Nt, d) array, without the input checks (for
        the learner, which builds F itself)."""
        return _forced_response(self.tau**2 * F, self._coeffs, axis=1)

    def free_response(self, y0, g, yd0=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unforced part of the rollout (``f = 0``) from ``(y0, yd0)`` towards ``g``.

        Parameters
        ----------
        y0 : ndarray, shape (d,) or (K, d)
            Initial positions.
        g : ndarray, shape (d,) or (K, d)
            Goals ``G`` of Eq. 1.
        yd0 : ndarray, shape (d,) or (K, d), optional
            Initial velocities (default 0).

        Returns
        -------
        y, yd, ydd : ndarray, shape (K, Nt, d)
        """
        _, a = self._batch(1, y0=y0, g=g, yd0=yd0)
        E = a["y0"] - a["g"]
        R = self._free  # (3, Nt, 2)
        out = [R[q, None, :, 0, None] * E[:, None, :] for q in range(3)]
        if "yd0" in a:
            for q in range(3):
                out[q] = out[q] + R[q, None, :, 1, None] * a["yd0"][:, None, :]
        out[0] = out[0] + a["g"][:, None, :]
        return tuple(out)

    def rollout(self, W, y0, g, yd0=None) -> Trajectory:
        """Integrate Eq. 1 for ``K`` weight samples at once (affine in the weights).

        Parameters
        ----------
        W : ndarray, shape (K, d, N_f) or (d, N_f)
            Weights ``omega`` reshaped row-major (``W[k, j]`` is ``omega_j`` of sample ``k``).
        y0 : ndarray, shape (d,) or (K, d)
            Initial positions.
        g : ndarray, shape (d,) or (K, d)
            Goals ``G``.
        yd0 : ndarray, shape (d,) or (K, d), optional
            Initial velocities (default 0).

        Returns
        -------
        traj : Trajectory
            ``y, yd, ydd, f`` of shape (K, Nt, d) and ``t`` of shape (Nt,). The four arrays are
            strided views of one (4, Nt, K, d) buffer (the fastest layout for the product);
            use :func:`numpy.ascontiguousarray` where a contiguous array is needed.
        """
        Wk = self._weights(W)
        K, a = self._batch(Wk.shape[0], y0=y0, g=g, yd0=yd0)
        Nt, d, Nf = self.n_steps, self.n_dims, self.n_basis
        # Theta[:, k*d + j] = [omega_j^(k); y0_j - g_j; yd0_j; g_j]; one (4 Nt, Nf+3) product
        Theta = np.empty((Nf + 3, K, d))
        Theta[:Nf] = np.broadcast_to(Wk.transpose(2, 0, 1), (Nf, K, d))
        Theta[Nf] = a["y0"] - a["g"]
        Theta[Nf + 1] = a["yd0"] if "yd0" in a else 0.0
        Theta[Nf + 2] = a["g"]
        out = self._rollout_matrix @ Theta.reshape(Nf + 3, K * d)  # (4 Nt, K d)
        y, yd, ydd, f = out.reshape(4, Nt, K, d).transpose(0, 2, 1, 3)
        return Trajectory(y=y, yd=yd, ydd=ydd, f=f, t=self.t)
