"""Conversions between standard ROS messages and numpy arrays (joint trajectories, states,
matrices, JSON strings). Time is handled in integer nanoseconds throughout."""

from __future__ import annotations

import json

import numpy as np
from builtin_interfaces.msg import Duration, Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from drdmp_core._rollout_io import dumps

__all__ = [
    "array_to_multiarray",
    "dict_to_stamp",
    "joint_trajectory",
    "json_message",
    "ns_to_dict",
    "ns_to_stamp",
    "parse_json_message",
    "stamp_to_dict",
    "stamp_to_ns",
    "trajectory_arrays",
]


_NS = 1_000_000_000
_INT32 = (-(2**31), 2**31 - 1)


def stamp_to_ns(stamp) -> int:
    """``builtin_interfaces/Time`` or ``Duration`` -> integer nanoseconds."""
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def ns_to_stamp(ns: int, cls=Time):
    """Integer nanoseconds -> ``builtin_interfaces/Time`` (or ``cls=Duration``), ``nanosec`` in
    [0, 1e9).

    Raises
    ------
    ValueError
        If ``ns`` is not an integer or its seconds do not fit in an int32.
    """
    if isinstance(ns, bool) or not isinstance(ns, int | np.integer):
        raise ValueError(f"ns: expected integer nanoseconds, got {ns!r}")
    sec, nanosec = divmod(int(ns), _NS)
    if not _INT32[0] <= sec <= _INT32[1]:
        raise ValueError(f"ns: expected seconds within int32, got {sec} s")
    return cls(sec=sec, nanosec=nanosec)


def stamp_to_dict(stamp: Time) -> dict:
    """``builtin_interfaces/Time`` -> ``{"sec": S, "nanosec": N}``."""
    return {"sec": int(stamp.sec), "nanosec": int(stamp.nanosec)}


def dict_to_stamp(d) -> Time:
    """``{"sec": S, "nanosec": N}`` (integers, N in [0, 1e9)) -> ``builtin_interfaces/Time``.

    Raises
    ------
    ValueError
        On anything else: not a mapping, missing keys, non-integer or out-of-range values.
    """
    if not isinstance(d, dict) or set(d) != {"sec", "nanosec"}:
        raise ValueError(f"stamp: expected {{'sec': S, 'nanosec': N}}, got {d!r}")
    sec, nanosec = d["sec"], d["nanosec"]
    for name, v in (("sec", sec), ("nanosec", nanosec)):
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(f"stamp.{name}: expected an integer, got {v!r}")
    if not _INT32[0] <= sec <= _INT32[1]:
        raise ValueError(f"stamp.sec: expected an int32, got {sec}")
    if not 0 <= nanosec < _NS:
        raise ValueError(f"stamp.nanosec: expected an integer in [0, 1e9), got {nanosec}")
    return Time(sec=sec, nanosec=nanosec)

def ns_to_dict(ns: int) -> dict:
    """Integer nanoseconds -> ``{"sec": S, "nanosec": N}`` (the JSON form of a stamp)."""
    return stamp_to_dict(ns_to_stamp(ns))


def json_message(obj: dict) -> String:
    """A std_msgs/String carrying ``obj`` as JSON (floats round-trip exactly)."""
    return String(data=dumps(obj))


def parse_json_message(msg: String, required: tuple[str, ...] = ()) -> dict:
    """The JSON object of a std_msgs/String; ValueError naming what is wrong."""
    try:
        obj = json.loads(msg.data)
    except json.JSONDecodeError as exc:
        raise ValueError(f"not valid JSON ({exc})") from None
    if not isinstance(obj, dict):
        raise ValueError(f"expected a JSON object, got {type(obj).__name__}")
    return require_fields(obj, required)


def require_fields(obj: dict, required: tuple[str, ...]) -> dict:
    """``obj`` itself if it has every key of ``required``; ValueError naming the missing ones."""
    missing = [k for k in required if k not in obj]
    if missing:
        raise ValueError(f"missing field(s) {', '.join(missing)}")
    return obj


def point_times_ns(total_ns: int, n_points: int) -> np.ndarray:
    """Times from start (ns, int64) of ``n_points`` equally spaced points over ``total_ns``."""
    k = np.arange(n_points, dtype=np.int64)
    return (k * int(total_ns) + (n_points - 1) // 2) // (n_points - 1)


def joint_trajectory(names, q, total_ns: int, stamp_ns: int, qd=None) -> JointTrajectory:
    """A JointTrajectory of equally spaced points.

    Parameters
    ----------
    names : sequence of str, length n
    q : ndarray, shape (Nt, n)
        Positions (rad).
    total_ns : int
        Time from start of the last point.
    stamp_ns : int
        header.stamp: when the trajectory starts.
    qd : ndarray, shape (Nt, n), optional
        Velocities.
    """
    q = np.asarray(q, dtype=np.float64)
    msg = JointTrajectory()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.joint_names = list(names)
    for k, t in enumerate(point_times_ns(total_ns, q.shape[0])):
        p = JointTrajectoryPoint()
        p.positions = q[k].tolist()
        if qd is not None:
            p.velocities = np.asarray(qd[k], dtype=np.float64).tolist()
        p.time_from_start = ns_to_stamp(int(t), Duration)
        msg.points.append(p)
    return msg


def trajectory_arrays(msg: JointTrajectory, names) -> tuple[np.ndarray, np.ndarray]:
    """Positions of a JointTrajectory in the order ``names``, and the point times.

    Returns
    -------
    q : ndarray, shape (Nt, n)
    t_ns : ndarray, shape (Nt,), int64
        time_from_start of every point.

    Raises
    ------
    ValueError
        Joint names that differ from ``names`` (as a set), duplicated names, points whose
        position count differs from the joint count, non-finite positions, fewer than two
        points, or times that do not increase.
    """
    names = list(names)
    got = list(msg.joint_names)
    if len(set(got)) != len(got):
        raise ValueError(f"joint_names: duplicated names in {got}")
    if sorted(got) != sorted(names):
        raise ValueError(f"joint_names: expected {names} (any order), got {got}")
    if len(msg.points) < 2:
        raise ValueError(f"points: expected at least 2, got {len(msg.points)}")
    order = [got.index(n) for n in names]
    q = np.empty((len(msg.points), len(names)))
    t = np.empty(len(msg.points), dtype=np.int64)
    for k, p in enumerate(msg.points):
        if len(p.positions) != len(got):
            raise ValueError(f"points[{k}].positions: expected {len(got)} values, "
                             f"got {len(p.positions)}")
        q[k] = np.asarray(p.positions, dtype=np.float64)[order]
        t[k] = stamp_to_ns(p.time_from_start)
    if not np.all(np.isfinite(q)):
        bad = int(np.argwhere(~np.isfinite(q))[0, 0])
        raise ValueError(f"points[{bad}].positions: NaN or infinite value")
    if np.any(np.diff(t) <= 0):
        raise ValueError("points: time_from_start must increase strictly")
    return q, t


def joint_state(names, q, qd, stamp_ns: int) -> JointState:
    """A JointState message (positions, velocities; no efforts)."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.name = list(names)
    msg.position = np.asarray(q, dtype=np.float64).tolist()
    msg.velocity = np.asarray(qd, dtype=np.float64).tolist()
    return msg


def array_to_multiarray(a, labels) -> Float64MultiArray:
    """A Float64MultiArray of ``a`` (row-major) with one labelled dimension per axis."""
    a = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
    if len(labels) != a.ndim:
        raise ValueError(f"labels: expected {a.ndim} labels, got {len(labels)}")
    msg = Float64MultiArray()
    stride = a.size
    for label, size in zip(labels, a.shape, strict=False):
        msg.layout.dim.append(MultiArrayDimension(label=label, size=int(size),
                                                  stride=int(stride)))
        stride = stride // size if size else 0
    msg.data = a.ravel().tolist()
    return msg


def multiarray_to_array(msg: Float64MultiArray) -> np.ndarray:
    """Inverse of :func:`array_to_multiarray`."""
    shape = tuple(int(d.size) for d in msg.layout.dim)
    return np.asarray(msg.data, dtype=np.float64).reshape(shape)
