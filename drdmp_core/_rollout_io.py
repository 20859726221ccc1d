"""Plain-data messages between the learner, the executor and the reward (no ROS here).

A rollout travels as three JSON documents (docs/ros_stack.md): the learner's *request* (the
latent sample omega_k and the excitation f_t it produces), the executor's *result* (status and
per-step acceleration costs) and the vision *reward terms*. The same dictionaries are used by
the ROS nodes and by the in-process loop (:mod:`drdmp_core.tasks._cloth_stages`), so both
compute bit-identical numbers: floats are written with Python's ``repr`` (``json.dumps``),
which round-trips float64 exactly.

Durations are carried in integer nanoseconds, as ``builtin_interfaces/Duration`` does;
:func:`duration_ns` and :func:`step_from_ns` are the only conversions, used on both sides.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from drdmp_core._dmp import DMP, Trajectory
from drdmp_core._validation import as_array, check_int

__all__ = [
    "RolloutRequest",
    "dumps",
    "duration_ns",
    "integrate_request",
    "make_requests",
    "parse_request",
    "rollout_id",
    "step_from_ns",
]


def rollout_id(epoch: int, index: int) -> str:
    """The identifier of rollout ``index`` of update ``epoch``, e.g. ``"e0003-k07"``."""
    return f"e{int(epoch):04d}-k{int(index):02d}"


def duration_ns(seconds: float) -> int:
    """A duration in whole nanoseconds (rounded), as a ROS Duration carries it."""
    if not math.isfinite(seconds) or seconds < 0:
        raise ValueError(f"seconds: expected a finite duration >= 0, got {seconds!r}")
    return round(float(seconds) * 1e9)


def step_from_ns(total_ns: int, n_points: int) -> float:
    """Sampling step (s) of ``n_points`` equally spaced samples spanning ``total_ns`` (>= 1)."""
    total_ns = check_int("total_ns", total_ns, minimum=1)
    n_points = check_int("n_points", n_points, minimum=2)
    return (int(total_ns) / 1e9) / (n_points - 1)


def _clean(value):
    """Replace non-finite floats by None so that the JSON is standard."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, np.generic):
        return _clean(value.item())
    return value


def dumps(obj: dict) -> str:
    """JSON text of a message dictionary (arrays as nested lists, NaN/inf as null)."""
    return json.dumps(_clean(obj), allow_nan=False, separators=(",", ":"))


@dataclass(frozen=True)
class RolloutRequest:
    """One rollout the learner asks for.

    Attributes
    ----------
    rollout_id : str
    epoch, index : int
        Update number and position in the batch (0 <= index < K).
    params : ndarray, shape (n,)
        The latent sample omega_k.
    dmp : DMP
        The DMP whose transformation system (Eq. 1) is integrated.
    y0, g : ndarray, shape (d,)
        Start and goal.
    f : ndarray, shape (Nt, d)
        Excitation f_t of the sample (the forcing term of Eq. 1).
    attempt : int
        Execution attempt, 0 first: the learner asks again with ``attempt + 1`` for a rollout
        whose images never came (the executor executes it again instead of repeating its
        cached result). The rollout, its sample and its reward slot stay the same.
    """

    rollout_id: str
    epoch: int
    index: int
    params: np.ndarray
    dmp: DMP
    y0: np.ndarray
    g: np.ndarray
    f: np.ndarray
    attempt: int = 0

    def to_dict(self) -> dict:
        return {"rollout_id": self.rollout_id, "epoch": self.epoch, "index": self.index,
                "attempt": self.attempt, "params": self.params, "dmp": self.dmp.to_dict(),
                "y0": self.y0, "g": self.g, "f": self.f}


def make_requests(learner, batch) -> list[RolloutRequest]:
    """The K requests of a learner's pending batch.

    Parameters
    ----------
    learner : Learner
    batch : Batch
        ``learner.ask()``.

    Returns
    -------
    requests : list of RolloutRequest, length K
    """
    return [RolloutRequest(rollout_id=rollout_id(batch.epoch, k), epoch=batch.epoch, index=k,
                           params=batch.params[k].copy(), dmp=learner.dmp,
                           y0=learner.y0.copy(), g=learner.goal.copy(), f=batch.f[k].copy())
            for k in range(batch.size)]


def _field(obj: dict, key: str, kind):
    if key not in obj:
        raise ValueError(f"request: missing field {key!r}")
    value = obj[key]
    if kind is int and not (isinstance(value, int) and not isinstance(value, bool)):
        raise ValueError(f"request.{key}: expected an integer, got {value!r}")
    if kind is str and not (isinstance(value, str) and value):
        raise ValueError(f"request.{key}: expected a non-empty string, got {value!r}")
    return value


def parse_request(obj) -> RolloutRequest:
    """Validate a request (a dict, or its JSON text) and build a :class:`RolloutRequest`.

    Raises
    ------
    ValueError
        With the offending field named: missing fields, wrong types, shapes that do not fit
        the DMP, NaN or infinite values.
    """
    if isinstance(obj, (str, bytes)):
        try:
            obj = json.loads(obj)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"request: not valid JSON ({exc})") from None
    if not isinstance(obj, dict):
        raise ValueError(f"request: expected a JSON object, got {type(obj).__name__}")
    rid = _field(obj, "rollout_id", str)
    epoch = _field(obj, "epoch", int)
    index = _field(obj, "index", int)
    attempt = _field(obj, "attempt", int) if "attempt" in obj else 0  # older recordings: none
    if attempt < 0:
        raise ValueError(f"request.attempt: expected an integer >= 0, got {attempt}")
    spec = _field(obj, "dmp", dict)
    if not isinstance(spec, dict):
        raise ValueError("request.dmp: expected an object")
    try:
        dmp = DMP.from_dict(spec)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"request.dmp: {exc}") from None
    d, nt = dmp.n_dims, dmp.n_steps
    try:
        params = as_array("request.params", _field(obj, "params", list), ndim=1)
        y0 = as_array("request.y0", _field(obj, "y0", list), shape=(d,), names=("d",))
        g = as_array("request.g", _field(obj, "g", list), shape=(d,), names=("d",))
        f = as_array("request.f", _field(obj, "f", list), shape=(nt, d), names=("Nt", "d"))
    except (TypeError, ValueError) as exc:
        raise ValueError(str(exc)) from None
    return RolloutRequest(rollout_id=rid, epoch=epoch, index=index, params=params, dmp=dmp,
                          y0=y0, g=g, f=f, attempt=attempt)


def integrate_request(request: RolloutRequest) -> Trajectory:
    """Integrate Eq. 1 for the request's excitation, from y0 towards g.

    Returns
    -------
    traj : Trajectory
        ``traj.y``, ``traj.yd``, ``traj.ydd``, ``traj.f``: shape (1, Nt, d).
    """
    dmp = request.dmp
    y, yd, ydd = dmp.free_response(request.y0, request.g)
    fy, fyd, fydd = dmp.forcing_response(request.f)
    return Trajectory(t=dmp.t, y=y + fy, yd=yd + fyd, ydd=ydd + fydd, f=request.f[None].copy())
