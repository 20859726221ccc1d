"""The executor's safety envelope (drdmp_core._envelope) and the dual-arm scene's limits.

The expected slow-down factors come from the analytic derivatives of sinusoids sampled so that
the peaks fall on samples; the tolerance is the finite-difference error measured against those
derivatives (central differences: about (omega h)^2 / 6 for qd, (omega h)^2 / 3 for qdd).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from drdmp_core._envelope import JointLimits, check_envelope, finite_differences
from drdmp_core._rollout_io import duration_ns, step_from_ns

NAMES = ("shoulder", "elbow", "wrist")
T = 2.0
NT = 201  # h = 0.01 s
TOTAL = duration_ns(T)
OMEGA = 2.0 * np.pi / T  # one period over the motion: peaks at t = T/4, T/2, 3T/4 (samples)
t = np.linspace(0.0, T, NT)
H = T / (NT - 1)


def _limits(velocity=(1.0, 1.0, 1.0), acceleration=(10.0, 10.0, 10.0), lower=-5.0, upper=5.0):
    n = len(NAMES)
    return JointLimits(names=NAMES, lower=np.full(n, lower), upper=np.full(n, upper),
                       velocity=velocity, acceleration=acceleration)


def _within(q, dt, limits):
    qd, qdd = finite_differences(q, dt)
    return bool(np.all(np.abs(qd) <= limits.velocity) and np.all(np.abs(qdd)
                                                                  <= limits.acceleration))


def _interior_error(fd, exact, margin):
    """Largest |fd - exact| away from the one-sided edge differences, shape (n,)."""
    return np.abs(fd - exact)[margin:-margin].max(axis=0)


# ---------------------------------------------------------------- trajectories
def _velocity_limited(ratio=1.5):
    """Joint 'elbow' moves A (1 - cos wt): peak speed A w = ratio * v at t = T/4 (sample 50);
    its peak acceleration A w^2 is half the limit. Returns q, qd, qdd (Nt, 3) and limits."""
    v, A = 0.8, ratio * 0.8 / OMEGA
    limits = _limits(velocity=(1.0, v, 1.0), acceleration=(10.0, 2 * A * OMEGA**2, 10.0))
    q = np.zeros((NT, 3))
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    q[:, 1] = 0.3 + A * (1 - np.cos(OMEGA * t))
    qd[:, 1] = A * OMEGA * np.sin(OMEGA * t)
    qdd[:, 1] = A * OMEGA**2 * np.cos(OMEGA * t)
    # a slower joint and a joint at rest
    q[:, 0] = 0.2 * np.sin(OMEGA * t)
    qd[:, 0] = 0.2 * OMEGA * np.cos(OMEGA * t)
    qdd[:, 0] = -0.2 * OMEGA**2 * np.sin(OMEGA * t)
    q[:, 2] = -1.0
    return q, qd, qdd, limits


def _acceleration_limited(ratio=2.25):
    """Joint 'wrist' moves A sin wt: peak acceleration A w^2 = ratio * a at t = T/4; its peak
    speed A w is 0.8 v (under sqrt(ratio))."""
    A = 0.5
    a, v = A * OMEGA**2 / ratio, A * OMEGA / 0.8
    limits = _limits(velocity=(1.0, 1.0, v), acceleration=(10.0, 10.0, a))
    q = np.zeros((NT, 3))
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    q[:, 2] = A * np.sin(OMEGA * t)
    qd[:, 2] = A * OMEGA * np.cos(OMEGA * t)
    qdd[:, 2] = -A * OMEGA**2 * np.sin(OMEGA * t)
    q[:, 0] = 0.1 * t
    qd[:, 0] = 0.1
    return q, qd, qdd, limits


# ---------------------------------------------------------------- within limits
def test_a_smooth_trajectory_within_the_limits_passes_unchanged():
    q, _, _, _ = _velocity_limited(0.9)
    limits = _limits(velocity=(1.0, 1.0, 1.0), acceleration=(10.0, 10.0, 10.0))
    res = check_envelope(q, TOTAL, limits, mode="scale")
    assert res.ok and res.reason == ""
    assert res.time_scale == 1.0 and res.total_ns == TOTAL
    assert res.dt == step_from_ns(TOTAL, NT) == T / (NT - 1)
    assert 0.0 < res.peak_velocity_ratio < 1.0 and 0.0 < res.peak_acceleration_ratio < 1.0
    assert check_envelope(q, TOTAL, limits, mode="reject") == res


def test_finite_differences_are_numpy_gradient_twice():
    q, qd_exact, qdd_exact, _ = _velocity_limited()
    qd, qdd = finite_differences(q, H)
    assert np.array_equal(qd, np.gradient(q, H, axis=0))
    assert np.array_equal(qdd, np.gradient(np.gradient(q, H, axis=0), H, axis=0))
    w = OMEGA * H
    assert _interior_error(qd, qd_exact, 1).max() <= 1.01 * w**2 / 6 * np.abs(qd_exact).max()
    assert _interior_error(qdd, qdd_exact, 2).max() <= 1.01 * w**2 / 3 * np.abs(qdd_exact).max()


# ---------------------------------------------------------------- scaling
@pytest.mark.parametrize("ratio", [1.5, 1.1, 2.7])
def test_a_too_fast_trajectory_is_slowed_by_the_velocity_ratio(ratio):
    q, qd_exact, _, limits = _velocity_limited(ratio)
    res = check_envelope(q, TOTAL, limits, mode="scale", max_time_scale=3.0)
    assert res.ok and res.reason == ""
    # the expected factor is the analytic peak speed over the limit; the finite differences
    # the envelope uses underestimate it by the measured error (about (wh)^2/6 = 6.6e-4)
    qd, _ = finite_differences(q, H)
    fd_error = (_interior_error(qd, qd_exact, 1) / limits.velocity).max()
    assert 0 < fd_error < 2e-3
    assert abs(res.time_scale - ratio) <= fd_error + 1e-8
    assert abs(res.peak_velocity_ratio - ratio) <= fd_error + 1e-9
    # consistent outputs, the duration rounded up to whole ns
    assert isinstance(res.total_ns, int) and res.total_ns > TOTAL
    assert res.time_scale == res.total_ns / TOTAL
    assert res.dt == step_from_ns(res.total_ns, NT)
    # the returned step keeps every joint within its limits, and is not needlessly slow
    assert _within(q, res.dt, limits)
    qd_s, _ = finite_differences(q, res.dt)
    assert (np.abs(qd_s) / limits.velocity).max() >= 1.0 - 1e-8
    assert not _within(q, step_from_ns(res.total_ns - 2, NT), limits)


@pytest.mark.parametrize("ratio", [2.25, 2.0, 1.2])
def test_an_acceleration_limited_trajectory_is_slowed_by_the_square_root(ratio):
    q, _, qdd_exact, limits = _acceleration_limited(ratio)
    res = check_envelope(q, TOTAL, limits, mode="scale")
    assert res.ok
    _, qdd = finite_differences(q, H)
    fd_error = (_interior_error(qdd, qdd_exact, 2) / limits.acceleration).max()
    assert 0 < fd_error < 5e-3 * ratio
    assert abs(res.peak_acceleration_ratio - ratio) <= fd_error + 1e-9
    assert res.peak_velocity_ratio < 0.81
    # sqrt is monotone: bound the factor by the square roots of ratio -/+ the measured error
    assert math.sqrt(ratio - fd_error) - 1e-8 <= res.time_scale <= math.sqrt(ratio + fd_error)
    assert abs(res.time_scale - math.sqrt(ratio)) <= fd_error / (2 * math.sqrt(ratio - fd_error))
    assert _within(q, res.dt, limits)
    _, qdd_s = finite_differences(q, res.dt)
    assert (np.abs(qdd_s) / limits.acceleration).max() >= 1.0 - 1e-8


# ---------------------------------------------------------------- rejections
def test_reject_mode_names_the_joint_and_the_velocity_limit():
    q, _, _, limits = _velocity_limited(1.5)
    res = check_envelope(q, TOTAL, limits, mode="reject")
    assert not res.ok
    assert res.total_ns == TOTAL and res.time_scale == 1.0 and res.dt == step_from_ns(TOTAL, NT)
    assert "joint elbow" in res.reason and "velocity" in res.reason
    assert "50 %" in res.reason and "at sample 50" in res.reason  # 1.5x at t = T/4


def test_reject_mode_names_the_joint_and_the_acceleration_limit():
    q, _, _, limits = _acceleration_limited(2.25)
    res = check_envelope(q, TOTAL, limits, mode="reject")
    assert not res.ok and res.time_scale == 1.0 and res.total_ns == TOTAL
    assert "joint wrist" in res.reason and "acceleration" in res.reason
    assert "velocity" not in res.reason


def test_beyond_max_time_scale_is_rejected():
    q, _, _, limits = _velocity_limited(1.5)
    res = check_envelope(q, TOTAL, limits, mode="scale", max_time_scale=1.4)
    assert not res.ok and res.time_scale == 1.0 and res.total_ns == TOTAL
    assert "max_time_scale 1.4" in res.reason and "joint elbow" in res.reason
    assert "time scale of 1.50" in res.reason
    assert check_envelope(q, TOTAL, limits, mode="scale", max_time_scale=1.6).ok
    res = check_envelope(q, TOTAL, limits, mode="scale", max_time_scale=1.0)
    assert not res.ok and "max_time_scale 1" in res.reason


@pytest.mark.parametrize("mode", ["scale", "reject"])
@pytest.mark.parametrize(("joint", "value", "sample"), [(1, 5.2, 120), (2, -5.01, 0),
                                                        (0, 7.0, NT - 1)])
def test_positions_out_of_range_are_rejected_whatever_the_mode(mode, joint, value, sample):
    q, _, _, limits = _velocity_limited(1.2)  # too fast as well: scaling would fix that
    q = q.copy()
    q[sample, joint] = value
    res = check_envelope(q, TOTAL, limits, mode=mode, max_time_scale=3.0)
    assert not res.ok and res.time_scale == 1.0 and res.total_ns == TOTAL
    assert f"joint {NAMES[joint]} leaves its position range" in res.reason
    assert f"at sample {sample}" in res.reason and "[-5.000, 5.000]" in res.reason


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_positions_are_rejected(bad):
    q, _, _, limits = _velocity_limited(0.5)
    q = q.copy()
    q[10, 0] = bad
    res = check_envelope(q, TOTAL, limits)
    assert not res.ok and "NaN or infinite" in res.reason and res.time_scale == 1.0


def test_check_envelope_argument_errors():
    q, _, _, limits = _velocity_limited(0.5)
    with pytest.raises(ValueError, match=r"mode: expected one of \('scale', 'reject'\)"):
        check_envelope(q, TOTAL, limits, mode="clip")
    with pytest.raises(ValueError, match=r"max_time_scale: expected >= 1, got 0.5"):
        check_envelope(q, TOTAL, limits, max_time_scale=0.5)
    with pytest.raises(ValueError, match=r"max_time_scale"):
        check_envelope(q, TOTAL, limits, max_time_scale=float("nan"))
    with pytest.raises(ValueError, match=r"q: expected shape \(Nt, n\) = \(\?, 3\), got "
                                         r"\(201, 2\)"):
        check_envelope(q[:, :2], TOTAL, limits)
    with pytest.raises(ValueError, match=r"n_points: expected an integer >= 2"):
        check_envelope(q[:1], TOTAL, limits)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("total_ns", [0, -TOTAL])
def test_a_non_positive_duration_is_refused(total_ns):
    q, _, _, _ = _velocity_limited(0.5)
    limits = _limits(velocity=(1.0, 1.0, 1.0), acceleration=(10.0, 10.0, 10.0))
    assert check_envelope(q, TOTAL, limits).ok  # fine over its real duration
    try:  # not the scaling case, which would hang on a negative total_ns
        res = check_envelope(q, total_ns, limits, mode="scale")
    except ValueError as exc:
        assert "total_ns" in str(exc)
        return
    assert not res.ok, res


# ---------------------------------------------------------------- property
@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 4), nt=st.integers(3, 80),
       total_ns=st.integers(10**7, 10**10), max_time_scale=st.floats(1.0, 5.0),
       log_speed=st.floats(-0.8, 0.6), mode=st.sampled_from(["scale", "scale", "reject"]))
def test_whatever_passes_stays_within_the_limits(seed, n, nt, total_ns, max_time_scale,
                                                 log_speed, mode):
    speed = 10.0**log_speed  # limits relative to the trajectory's own scale
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, nt)[:, None]
    n_waves = rng.integers(1, 4)
    amp = rng.uniform(-1.0, 1.0, size=(n_waves, n))
    freq = rng.uniform(0.1, 3.0, size=(n_waves, n))
    phase = rng.uniform(0.0, 2 * np.pi, size=(n_waves, n))
    q = rng.uniform(-1, 1, size=n) + sum(amp[i] * np.sin(2 * np.pi * freq[i] * s + phase[i])
                                         for i in range(n_waves))
    T_s = total_ns / 1e9
    v = speed * rng.uniform(0.5, 2.0, size=n) * np.abs(amp).sum(axis=0) * 2 * np.pi / T_s
    a = speed * rng.uniform(0.5, 2.0, size=n) * np.abs(amp).sum(axis=0) * (2 * np.pi / T_s) ** 2
    # a negative margin puts the trajectory outside its range, but never below a valid range
    margin = np.maximum(rng.uniform(-0.02, 0.5, size=n), -np.ptp(q, axis=0) / 2)
    limits = JointLimits(names=tuple(f"j{i}" for i in range(n)), lower=q.min(axis=0) - margin,
                         upper=q.max(axis=0) + margin, velocity=v + 1e-12, acceleration=a + 1e-12)
    res = check_envelope(q, total_ns, limits, mode=mode, max_time_scale=max_time_scale)
    event("ok, unchanged" if res.ok and res.time_scale == 1.0 else "ok, slowed" if res.ok else
          "rejected: position" if "position" in res.reason else "rejected: speed")
    if res.ok:
        assert res.reason == ""
        assert np.all(q >= limits.lower) and np.all(q <= limits.upper)
        assert res.dt == step_from_ns(res.total_ns, nt)
        assert _within(q, res.dt, limits)
        assert res.total_ns >= total_ns and res.time_scale >= 1.0
        assert res.time_scale <= max_time_scale + 10 / total_ns
        if mode == "reject":
            assert res.total_ns == total_ns and res.time_scale == 1.0
    else:
        assert res.reason and res.total_ns == total_ns and res.time_scale == 1.0
        in_range = np.all(q >= limits.lower) and np.all(q <= limits.upper)
        assert in_range != ("position range" in res.reason)
        if in_range and mode == "scale":
            assert "max_time_scale" in res.reason
            assert max(res.peak_velocity_ratio, math.sqrt(res.peak_acceleration_ratio)) \
                > max_time_scale
        if in_range:
            assert not _within(q, step_from_ns(total_ns, nt), limits)


# ---------------------------------------------------------------- JointLimits
def test_joint_limits_convert_to_float_arrays():
    lim = JointLimits(names=("a", "b"), lower=[-1, -2], upper=[1, 2], velocity=[1, 2],
                      acceleration=(3, 4))
    for key in ("lower", "upper", "velocity", "acceleration"):
        value = getattr(lim, key)
        assert isinstance(value, np.ndarray) and value.dtype == np.float64 and value.shape == (2,)


@pytest.mark.parametrize(("changes", "message"), [
    ({"lower": [-1.0]}, r"lower: expected shape \(n,\) = \(2,\), got \(1,\)"),
    ({"upper": [[1.0, 1.0]]}, r"upper: expected shape \(n,\) = \(2,\), got \(1, 2\)"),
    ({"velocity": [1.0, 1.0, 1.0]}, r"velocity: expected shape \(n,\) = \(2,\), got \(3,\)"),
    ({"acceleration": [1.0, np.nan]}, r"acceleration: expected finite values"),
    ({"lower": [-1.0, -np.inf]}, r"lower: expected finite values"),
    ({"lower": [2.0, -1.0]}, r"lower: expected lower <= upper"),
    ({"velocity": [1.0, 0.0]}, r"velocity, acceleration: expected limits > 0"),
    ({"acceleration": [-1.0, 1.0]}, r"velocity, acceleration: expected limits > 0"),
    ({"velocity": ["fast", 1.0]}, r"velocity: expected a numeric array"),
])
def test_joint_limits_validation(changes, message):
    args = {"names": ("a", "b"), "lower": [-1.0, -1.0], "upper": [1.0, 1.0],
            "velocity": [1.0, 1.0], "acceleration": [1.0, 1.0], **changes}
    with pytest.raises(ValueError, match=message):
        JointLimits(**args)


# ---------------------------------------------------------------- the dual-arm scene
@pytest.fixture(scope="module")
def scene():
    from drdmp_core.sim._scene import DualArmScene

    return DualArmScene.from_yaml()


def _urdf_limits():
    """Joint name -> (lower, upper, velocity) read straight from the committed WAM URDF."""
    from drdmp_core.sim._wam_urdf import default_urdf_path

    out = {}
    for joint in ET.parse(default_urdf_path()).getroot().iter("joint"):
        lim = joint.find("limit")
        if joint.get("type") == "revolute" and lim is not None:
            out[joint.get("name")] = tuple(float(lim.get(k)) for k in ("lower", "upper",
                                                                       "velocity"))
    return out


def test_joint_limits_of_the_dual_arm_scene_are_the_urdfs(scene):
    from drdmp_core.tasks._cloth_stages import joint_limits

    urdf = _urdf_limits()
    assert sorted(urdf) == [f"wam_j{i}" for i in range(1, 8)]
    lim = joint_limits(scene, [10.0] * 7)
    expected_names = tuple(f"{arm}_wam_j{i}" for arm in ("left", "right") for i in range(1, 8))
    assert len(lim.names) == 14 and lim.names == expected_names == scene.joint_names
    for j, name in enumerate(lim.names):
        lo, hi, v = urdf[name.split("_", 1)[1]]
        assert (lim.lower[j], lim.upper[j], lim.velocity[j]) == (lo, hi, v), name
    assert np.array_equal(lim.acceleration, np.full(14, 10.0))
    per_joint = np.arange(1.0, 15.0)
    assert np.array_equal(joint_limits(scene, per_joint).acceleration, per_joint)
    assert np.array_equal(joint_limits(scene, per_joint[:7]).acceleration,
                          np.tile(per_joint[:7], 2))


def test_joint_limits_of_the_scene_reject_bad_accelerations(scene):
    from drdmp_core.tasks._cloth_stages import joint_limits

    with pytest.raises(ValueError, match=r"acceleration: expected shape \(nq,\) = \(14,\), got "
                                         r"\(5,\)"):
        joint_limits(scene, [1.0] * 5)
    with pytest.raises(ValueError, match=r"velocity, acceleration: expected limits > 0"):
        joint_limits(scene, [0.0] * 7)
    with pytest.raises(ValueError, match=r"acceleration: expected finite"):
        joint_limits(scene, [np.nan] * 14)
