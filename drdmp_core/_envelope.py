"""The executor's safety envelope: joint position, velocity and acceleration limits.

A joint trajectory sampled every ``dt`` is checked with the same finite differences the
acceleration cost uses (``numpy.gradient`` twice). Velocities scale with 1/s and accelerations
with 1/s^2 when the motion is slowed down by a factor s, so a trajectory that is too fast can
be made admissible by

    s = max(1, max_j |qd_j| / v_max_j, sqrt(max_j |qdd_j| / a_max_j)),

which the ``"scale"`` mode does (up to ``max_time_scale``); ``"reject"`` refuses any
violation. Positions cannot be fixed by timing: out-of-range positions are always rejected.
The scaled duration is rounded *up* to whole nanoseconds (what a ROS Duration carries) and the
limits are checked again on the rounded step, so no trajectory that passes leaves the limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drdmp_core._rollout_io import step_from_ns
from drdmp_core._validation import as_array, check_int, check_positive

__all__ = ["EnvelopeResult", "JointLimits", "check_envelope", "finite_differences"]

MODES = ("scale", "reject")


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits of the robot (both arms concatenated).

    Attributes
    ----------
    names : tuple of str, length n
    lower, upper : ndarray, shape (n,)
        Position limits (rad).
    velocity : ndarray, shape (n,)
        Speed limits (rad/s), > 0.
    acceleration : ndarray, shape (n,)
        Acceleration limits (rad/s^2), > 0.
    """

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.names)
        for key in ("lower", "upper", "velocity", "acceleration"):
            object.__setattr__(self, key, as_array(key, getattr(self, key), shape=(n,),
                                                   names=("n",)))
        if np.any(self.lower > self.upper):
            raise ValueError("lower: expected lower <= upper for every joint")
        if np.any(self.velocity <= 0) or np.any(self.acceleration <= 0):
            raise ValueError("velocity, acceleration: expected limits > 0 for every joint")


@dataclass(frozen=True)
class EnvelopeResult:
    """Outcome of :func:`check_envelope`.

    Attributes
    ----------
    ok : bool
        True if the (possibly slowed-down) trajectory is within every limit.
    total_ns : int
        Duration of the admissible trajectory (ns); the sampling step is
        ``step_from_ns(total_ns, Nt)``.
    dt : float
        That sampling step (s).
    time_scale : float
        Slow-down factor applied (1.0 = unchanged).
    reason : str
        Why the trajectory was rejected ("" when ``ok``).
    peak_velocity_ratio, peak_acceleration_ratio : float
        Largest |qd| / v_max and |qdd| / a_max of the trajectory before scaling.
    """

    ok: bool
    total_ns: int
    dt: float
    time_scale: float
    reason: str
    peak_velocity_ratio: float
    peak_acceleration_ratio: float


def finite_differences(q, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations of a sampled trajectory (second-order differences).

    Parameters
    ----------
    q : array_like, shape (Nt, n)
    dt : float

    Returns
    -------
    qd, qdd : ndarray, shape (Nt, n)
    """
    q = as_array("q", q, ndim=2)
    qd = np.gradient(q, dt, axis=0)
    return qd, np.gradient(qd, dt, axis=0)


def _worst(ratio: np.ndarray, names, what: str) -> str:
    t, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    return (f"joint {names[j]} exceeds its {what} limit by "
            f"{100.0 * (ratio[t, j] - 1.0):.0f} % at sample {t}")


def check_envelope(q, total_ns: int, limits: JointLimits, *, mode: str = "scale",
                   max_time_scale: float = 3.0) -> EnvelopeResult:
    """Check a joint trajectory against the limits; slow it down if allowed.

    Parameters
    ----------
    q : array_like, shape (Nt, n)
        Joint positions sampled at equal steps over ``total_ns`` nanoseconds.
    total_ns : int
        Duration of the trajectory.
    limits : JointLimits
    mode : {"scale", "reject"}
    max_time_scale : float
        Largest slow-down ``"scale"`` may apply (>= 1).

    Returns
    -------
    result : EnvelopeResult
    """
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {MODES}, got {mode!r}")
    check_positive("max_time_scale", max_time_scale)
    if max_time_scale < 1.0:
        raise ValueError(f"max_time_scale: expected >= 1, got {max_time_scale!r}")
    total_ns = check_int("total_ns", total_ns, minimum=1)
    n = len(limits.names)
    q = as_array("q", q, shape=(None, n), names=("Nt", "n"), finite=False)
    nt = q.shape[0]
    dt = step_from_ns(total_ns, nt)

    def result(ok, ns, scale, reason, v=float("nan"), a=float("nan")):
        return EnvelopeResult(ok=ok, total_ns=int(ns), dt=step_from_ns(ns, nt),
                              time_scale=float(scale), reason=reason,
                              peak_velocity_ratio=float(v), peak_acceleration_ratio=float(a))

    if not np.all(np.isfinite(q)):
        return result(False, total_ns, 1.0, "the trajectory contains NaN or infinite positions")
    below = (limits.lower - q) / np.maximum(limits.upper - limits.lower, 1e-12)
    above = (q - limits.upper) / np.maximum(limits.upper - limits.lower, 1e-12)
    if np.any(below > 0) or np.any(above > 0):
        t, j = np.unravel_index(int(np.argmax(np.maximum(below, above))), q.shape)
        return result(False, total_ns, 1.0,
                      f"joint {limits.names[j]} leaves its position range "
                      f"[{limits.lower[j]:.3f}, {limits.upper[j]:.3f}] rad at sample {t} "
                      f"({q[t, j]:.3f} rad)")
    qd, qdd = finite_differences(q, dt)
    rv = np.abs(qd) / limits.velocity
    ra = np.abs(qdd) / limits.acceleration
    v, a = float(rv.max()), float(ra.max())
    scale = max(1.0, v, math.sqrt(a))
    if scale <= 1.0:
        return result(True, total_ns, 1.0, "", v, a)
    what = _worst(rv, limits.names, "velocity") if v >= math.sqrt(a) else \
        _worst(ra, limits.names, "acceleration")
    if mode == "reject":
        return result(False, total_ns, 1.0, what, v, a)
    if scale > max_time_scale:
        return result(False, total_ns, 1.0,
                      f"{what}; slowing it down would need a time scale of {scale:.2f} > "
                      f"max_time_scale {max_time_scale:g}", v, a)
    ns = math.ceil(total_ns * scale)
    while True:  # rounding to ns can leave a limit exceeded by one ulp: lengthen until it is not
        qd, qdd = finite_differences(q, step_from_ns(ns, nt))
        if np.all(np.abs(qd) <= limits.velocity) and np.all(np.abs(qdd) <= limits.acceleration):
            break
        ns += 1
    return result(True, ns, ns / total_ns, "", v, a)
